"""A scenario applied to the flight controller on sensor time: the flight procedure.

One procedure, two shells. The in-process runner (`quadsitl.runner`) and the
flight-controller process (``python -m firmware_py --scenario ...``) both call
:meth:`ScenarioDriver.before_sample` with the ``time_usec`` of every HIL_SENSOR sample,
just before ``FlightController.handle_sensor`` runs the cycle for it; the driver says in
which phase that sample lies and hands the flight controller whatever set-points and
commands are due. Because everything is decided from sensor time, never from the wall
clock or from when a datagram happened to arrive, a scenario flown through the plant and
flight-controller processes in lockstep is the same flight, sample for sample, as the
in-process one.

The procedure (times in sensor time, from the first sample the driver sees):

``WARMUP``
    ``warmup_s`` on the ground, disarmed, nothing commanded: the estimator converges.
``SETTLE`` (scenarios with ``start = "hover"`` only)
    At the first sample at or after the end of the warm-up: GUIDED set-point at the
    scenario's initial altitude, arm, GUIDED; then ``hover_settle_s`` to climb and settle.
``SCENARIO``
    Scenario time ``t = (time_usec - start_us) / 1e6`` from the first sample after the
    previous phase. Before each sample: the events with ``t_s <= t`` not yet fired, in
    order, then the set-point (or stick positions) at ``t`` if it changed. Samples with
    ``time_usec - start_us < duration_us`` belong to the scenario.
``DONE``
    After the scenario's last sample (:attr:`ScenarioDriver.finished`), or when the
    take-off of a hovering start is refused (:attr:`ScenarioDriver.error`).

Boundaries are compared in integer microseconds, so the phases hold exactly
``ceil(duration / period)`` samples each (:func:`procedure_samples`). The sample period
is taken from the last two sample times (the plant's fixed sensor period), which tells
the driver that a sample is the scenario's last one without waiting for the next.

A scenario is anything with the attributes of :class:`ScenarioLike` (the loader and the
file format live in `quadbase.scenario`; this core does not import it).

``fault`` events are not the flight controller's: they go to the ``fault_sink`` the
driver is given (the in-process runner's hands them to its plant; a flight-controller
process would forward them to the plant over its HIL link), which returns the line for
the log or raises ValueError to refuse; without a sink they are logged as not applied.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from enum import Enum
from typing import Any, Protocol

from quadbase.mission_items import (
    MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION,
    MAV_CMD_NAV_WAYPOINT,
    MAV_FRAME_GLOBAL,
    MISSION_TYPE_FENCE,
    MISSION_TYPE_MISSION,
    MissionItem,
    MissionResult,
)
from quadbase.nav_plan import mission_items

from .commander import FlightMode
from .control import Setpoint
from .geofence import FENCE_ALT_MAX, FENCE_CIRCLE, FENCE_POLYGON, FenceAction
from .guided import NavTarget
from .loop import Sticks

__all__ = [
    "Phase",
    "ProcedureParams",
    "ScenarioDriver",
    "ScenarioLike",
    "apply_event",
    "apply_setpoint",
    "mode_from_name",
    "procedure_samples",
]

_MODE_ALIASES = {
    "stabilize": FlightMode.STABILIZE,
    "stabilized": FlightMode.STABILIZE,
    "althold": FlightMode.ALT_HOLD,
    "alt_hold": FlightMode.ALT_HOLD,
    "guided": FlightMode.GUIDED,
    "offboard": FlightMode.GUIDED,
    "takeoff": FlightMode.TAKEOFF,
    "land": FlightMode.LAND,
    "loiter": FlightMode.LOITER,
    "poshold": FlightMode.POSHOLD,
    "pos_hold": FlightMode.POSHOLD,
    "auto": FlightMode.AUTO,
    "rtl": FlightMode.RTL,
    "autotune": FlightMode.AUTOTUNE,
    "systemid": FlightMode.SYSTEMID,
    "sysid": FlightMode.SYSTEMID,
}


class ScenarioLike(Protocol):
    """What the driver reads from a scenario (see `quadbase.scenario.Scenario`).

    ``events`` are objects with ``t_s`` [s], ``action`` and, per action, ``altitude_m``
    or ``name``; ``setpoint(t_s)`` returns every channel's value at scenario time ``t_s``
    (altitude [m, up], roll/pitch/yaw [deg] for ``input == "setpoint"``; throttle,
    roll, pitch, yaw stick positions for ``input == "sticks"``; nothing for
    ``input == "events"``).
    """

    # read-only properties: a frozen dataclass (or anything with these attributes) fits
    @property
    def name(self) -> str: ...
    @property
    def duration_s(self) -> float: ...
    @property
    def input(self) -> str: ...
    @property
    def start(self) -> str: ...
    @property
    def initial_altitude_m(self) -> float: ...
    @property
    def mode(self) -> str | None: ...
    @property
    def events(self) -> Sequence[Any]: ...

    def setpoint(self, t_s: float) -> dict[str, float]: ...


@dataclass(frozen=True)
class ProcedureParams:
    """The phases before the scenario's time 0.

    Attributes
    ----------
    warmup_s : float
        Sensor time on the ground, disarmed, before anything happens [s] (estimator
        convergence, gyro calibration).
    hover_settle_s : float
        For ``start = "hover"``: sensor time from the GUIDED take-off to the initial
        altitude until the scenario's time 0 [s].
    """

    warmup_s: float = field(default=8.0, metadata={"unit": "s"})
    hover_settle_s: float = field(default=8.0, metadata={"unit": "s"})

    def __post_init__(self) -> None:
        for name in ("warmup_s", "hover_settle_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0.0):
                raise ValueError(f"{name}: must be a finite number >= 0, got {v!r}")


class Phase(Enum):
    """Where a sample lies in the procedure."""

    WARMUP = "warmup"
    SETTLE = "settle"
    SCENARIO = "scenario"
    DONE = "done"


def _us(seconds: float) -> int:
    return round(seconds * 1e6)


def procedure_samples(scenario: ScenarioLike, params: ProcedureParams,
                      period_s: float) -> int:
    """Number of sensor samples the whole procedure takes at a fixed ``period_s`` [s].

    A plant stopped after exactly this many samples (``--duration`` of
    ``procedure_samples(...) * period_s``) sends no sample the driver would not use.
    """
    if not (math.isfinite(period_s) and period_s > 0.0):
        raise ValueError(f"period_s: must be a positive number, got {period_s!r}")
    period_us = period_s * 1e6

    def count(seconds: float) -> int:  # samples k >= 0 with k * period < seconds
        return max(0, math.ceil(_us(seconds) / period_us - 1e-9))

    n = count(params.warmup_s)
    if scenario.start == "hover":
        n += count(params.hover_settle_s)
    return n + max(1, count(scenario.duration_s))


def mode_from_name(name: str) -> FlightMode:
    """The flight mode of a scenario's mode name (``"althold"``, ``"guided"``, ...)."""
    key = name.strip().lower().replace("-", "_")
    if key in _MODE_ALIASES:
        return _MODE_ALIASES[key]
    raise ValueError(f"unknown flight mode {name!r}: use one of {sorted(_MODE_ALIASES)}")


def apply_event(fc: Any, ev: Any, scenario: ScenarioLike,
                fault_sink: Callable[[Any], str] | None = None) -> str:
    """Execute one scenario event on the flight controller; a line for the run's log.

    ``arm`` also selects the scenario's mode: GUIDED for set-point input, else
    ``scenario.mode``. ``fault`` goes to ``fault_sink`` (see the module docstring).
    """
    action = ev.action
    if action == "fault":
        if fault_sink is None:
            return "fault: not applied (no link to the plant)"
        try:
            return f"fault: injected {fault_sink(ev)}"
        except ValueError as exc:
            return f"fault: refused: {exc}"
    if action == "arm":
        result = fc.arm()
        if scenario.input == "setpoint":
            fc.set_mode(FlightMode.GUIDED)
        elif scenario.mode:
            fc.set_mode(mode_from_name(scenario.mode))
    elif action == "disarm":
        result = fc.disarm()
    elif action == "takeoff":
        result = fc.takeoff(ev.altitude_m)
    elif action == "land":
        result = fc.land()
    elif action == "mode":
        result = fc.set_mode(mode_from_name(ev.name))
    elif action == "goto":
        return _goto(fc, ev)
    elif action == "mission":
        return _mission(fc, ev)
    else:
        return f"{action}: not supported in this version"
    return f"{action}: {'accepted' if result.accepted else 'refused: ' + result.reason}"


_FENCE_ACTIONS = {"report": FenceAction.REPORT_ONLY, "rtl": FenceAction.RTL_OR_LAND,
                  "land": FenceAction.ALWAYS_LAND}


def apply_fence(fc: Any, fence: Any) -> str:
    """A scenario's ``[fence]``: FENCE_* enabled with its radius, altitude and action,
    an inclusion polygon stored as the fence list (placed around home)."""
    types = ((FENCE_CIRCLE if fence.radius_m is not None else 0)
             | (FENCE_ALT_MAX if fence.max_altitude_m is not None else 0))
    old = fc.geofence.params
    home = fc.home
    if fence.polygon_ned_m:
        projection = fc.estimator.position_filter.projection
        if home is None or projection is None:
            return "fence: refused: no home yet for its polygon"
        n = len(fence.polygon_ned_m)
        items = []
        for seq, (north, east) in enumerate(fence.polygon_ned_m):
            lat, lon, _ = projection.to_geodetic(home.north_m + north, home.east_m + east, 0.0)
            items.append(MissionItem.from_float_xy(
                seq, MAV_FRAME_GLOBAL, MAV_CMD_NAV_FENCE_POLYGON_VERTEX_INCLUSION, lat, lon,
                0.0, param1=float(n), mission_type=MISSION_TYPE_FENCE))
        result, why = fc.missions.replace(MISSION_TYPE_FENCE, items)
        if result != MissionResult.ACCEPTED:
            return f"fence: refused ({result}): {why}"
        types |= FENCE_POLYGON
    fc.geofence.params = replace(
        old, enabled=True, types=types, action=_FENCE_ACTIONS[fence.action],
        radius_m=fence.radius_m if fence.radius_m is not None else old.radius_m,
        alt_max_m=fence.max_altitude_m if fence.max_altitude_m is not None else old.alt_max_m)
    return f"fence: enabled (FENCE_TYPE {types}, action {fence.action})"


def _goto(fc: Any, ev: Any) -> str:
    """A scenario go-to: GUIDED (if not already) and a position target, from home."""
    home = fc.home
    if home is None:
        return "goto: refused: no home yet (no position estimate)"
    if getattr(ev, "lat_deg", None) is not None:
        north, east = fc.estimator.position_filter.to_ne(ev.lat_deg, ev.lon_deg)
    else:
        north, east = home.north_m + ev.north_m, home.east_m + ev.east_m
    yaw = None if getattr(ev, "yaw_deg", None) is None else math.radians(ev.yaw_deg)
    if fc.commander.mode is not FlightMode.GUIDED:
        result = fc.set_mode(FlightMode.GUIDED)
        if not result.accepted:
            return f"goto: refused: {result.reason}"
    if getattr(ev, "speed_m_s", None) is not None:
        fc.set_speed(ev.speed_m_s)
    fc.set_guided_target(NavTarget(north_m=north, east_m=east,
                                   altitude_m=home.ref_altitude_m + ev.altitude_m,
                                   yaw_rad=yaw))
    return "goto: accepted"


def _mission(fc: Any, ev: Any) -> str:
    """A scenario's inline mission, stored as an upload would store it (home's slot at 0
    when the store keeps ArduPilot's convention)."""
    if getattr(ev, "waypoints", None) is None:
        return "mission: not applied (mission files are read by the ground station)"
    store = fc.missions
    items = mission_items(ev, first_seq=store.first_seq)
    if store.first_seq == 1:
        home = fc.home
        lat, lon, alt = (home.lat_deg, home.lon_deg, home.alt_amsl_m) if home else (0, 0, 0)
        items.insert(0, MissionItem.from_float_xy(0, MAV_FRAME_GLOBAL, MAV_CMD_NAV_WAYPOINT,
                                                  lat, lon, alt))
    result, why = store.replace(MISSION_TYPE_MISSION, items)
    if result != MissionResult.ACCEPTED:
        return f"mission: refused ({result}): {why}"
    return f"mission: stored {len(items)} items"


def apply_setpoint(fc: Any, scenario: ScenarioLike, sp: Mapping[str, float]) -> None:
    """Hand one set-point (the scenario's channels at one time) to the flight controller.

    Nothing for ``input == "events"``: such a scenario has no channels, its events
    command the flight."""
    if scenario.input == "events":
        return
    if scenario.input == "setpoint":
        fc.set_guided(Setpoint(
            altitude_m=sp["altitude"],
            roll_rad=math.radians(sp["roll"]),
            pitch_rad=math.radians(sp["pitch"]),
            yaw_rad=math.radians(sp["yaw"]),
        ))
    else:
        fc.set_sticks(Sticks(sp["throttle"], sp["roll"], sp["pitch"], sp["yaw"]))


class ScenarioDriver:
    """Apply a scenario to a flight controller, sample by sample (see the module doc).

    Parameters
    ----------
    scenario : ScenarioLike
    params : ProcedureParams or None
    fault_sink : callable ``(event) -> str`` or None
        Where ``fault`` events go (see the module docstring).

    Attributes
    ----------
    phase : Phase
        Phase of the latest sample.
    scenario_time_s : float or None
        Scenario time of the latest sample [s] (None before the scenario).
    setpoint : dict or None
        The set-point applied for the latest scenario sample.
    events : list of (float, str)
        Fired events: scenario time [s] and outcome (the warm-up take-off of a hovering
        start is not listed; it is not the scenario's).
    start_us, first_us : int or None
        Sensor times of the scenario's first sample and of the first sample seen [us].
    error : str or None
        Why the procedure stopped early (a refused take-off after the warm-up).
    """

    def __init__(self, scenario: ScenarioLike, params: ProcedureParams | None = None,
                 fault_sink: Callable[[Any], str] | None = None) -> None:
        if scenario.start == "hover" and not scenario.initial_altitude_m > 0.0:
            raise ValueError("scenario: a hovering start needs initial_altitude_m > 0")
        self.scenario = scenario
        self.params = params or ProcedureParams()
        self.fault_sink = fault_sink
        self._warmup_us = _us(self.params.warmup_s)
        self._settle_us = _us(self.params.hover_settle_s)
        self._duration_us = _us(scenario.duration_s)
        self._events = sorted(scenario.events, key=lambda ev: ev.t_s)
        self._event_us = [_us(ev.t_s) for ev in self._events]
        self.reset()

    def reset(self) -> None:
        """Back to before the first sample."""
        self.phase = Phase.WARMUP
        self.scenario_time_s: float | None = None
        self.setpoint: dict[str, float] | None = None
        self.events: list[tuple[float, str]] = []
        self.first_us: int | None = None
        self.settle_us: int | None = None
        self.start_us: int | None = None
        self.error: str | None = None
        self._last_us: int | None = None
        self._period_us: int | None = None
        self._last_scenario_us: int | None = None
        self._next_event = 0
        self._finished = False

    @property
    def finished(self) -> bool:
        """True once the latest sample was the scenario's last one (or it failed)."""
        return self._finished

    @property
    def scenario_elapsed_s(self) -> float:
        """Sensor time covered by the scenario's samples so far [s] (samples x period)."""
        if self._last_scenario_us is None or self.start_us is None:
            return 0.0
        return (self._last_scenario_us + (self._period_us or 0) - self.start_us) / 1e6

    @property
    def period_us(self) -> int | None:
        """Sensor period seen in the last two samples [us] (None before two samples)."""
        return self._period_us

    def before_sample(self, fc: Any, time_us: int) -> Phase:
        """Apply what is due before ``fc`` handles the sample at ``time_us``; its phase.

        A sample that is not newer than the previous one (a resent sample) changes
        nothing and is reported as the previous sample's phase.
        """
        if self._last_us is not None and time_us <= self._last_us:
            return self.phase
        if self._last_us is not None:
            self._period_us = time_us - self._last_us
        self._last_us = time_us
        if self.first_us is None:
            self.first_us = time_us
        if self.phase is Phase.DONE:
            return self.phase
        if self.phase is Phase.WARMUP:
            if time_us - self.first_us < self._warmup_us:
                return self._end_check(time_us)
            self._end_warmup(fc, time_us)
        if self.phase is Phase.SETTLE:
            assert self.settle_us is not None, "set on entering SETTLE"
            if time_us - self.settle_us < self._settle_us:
                return self._end_check(time_us)
            self.phase = Phase.SCENARIO
            self.start_us = time_us
        if self.phase is Phase.DONE:
            return self.phase
        self._scenario_step(fc, time_us)
        return self._end_check(time_us)

    def _end_warmup(self, fc: Any, time_us: int) -> None:
        fence = getattr(self.scenario, "fence", None)
        if fence is not None:
            self.events.append((0.0, apply_fence(fc, fence)))
        if self.scenario.start != "hover":
            self.phase = Phase.SCENARIO
            self.start_us = time_us
            return
        if self.scenario.input == "events":  # a navigation scenario: climb holding position
            fc.set_guided_target(NavTarget(altitude_m=self.scenario.initial_altitude_m))
        else:
            fc.set_guided(Setpoint(altitude_m=self.scenario.initial_altitude_m))
        result = fc.arm()
        if not result.accepted:
            self.error = f"could not arm after warm-up: {result.reason}"
            self.phase = Phase.DONE
            self._finished = True
            return
        fc.set_mode(FlightMode.GUIDED)
        self.phase = Phase.SETTLE
        self.settle_us = time_us

    def _scenario_step(self, fc: Any, time_us: int) -> None:
        assert self.start_us is not None, "set on entering SCENARIO"
        elapsed = time_us - self.start_us
        if elapsed >= self._duration_us and elapsed > 0:
            self.phase = Phase.DONE
            self._finished = True
            return
        t = elapsed / 1e6
        self.scenario_time_s = t
        self._last_scenario_us = time_us
        events, stamps = self._events, self._event_us
        while self._next_event < len(events) and stamps[self._next_event] <= elapsed:
            self.events.append((t, apply_event(fc, events[self._next_event], self.scenario,
                                               self.fault_sink)))
            self._next_event += 1
        sp = self.scenario.setpoint(t)
        if sp != self.setpoint:
            apply_setpoint(fc, self.scenario, sp)
        self.setpoint = sp

    def _end_check(self, time_us: int) -> Phase:
        """Mark the scenario's last sample (the next one would be past its end)."""
        if (self.phase is Phase.SCENARIO and self._period_us and self.start_us is not None
                and time_us + self._period_us - self.start_us >= self._duration_us):
            self._finished = True
        return self.phase
