"""Commander: arming, flight modes, takeoff/landing detection and failsafes.

A pure state machine. It never reads a clock: time comes in as ``time_us`` of the
sensor samples (any time base; only differences are used), once per control cycle
through :meth:`Commander.update`. Requests from a ground station or scenario
(:meth:`Commander.request_arm`, ``request_disarm``, ``request_mode``,
``request_takeoff``, ``request_land``) are answered at once with a
:class:`CommandResult` whose :class:`MavResult` has MAVLink ``MAV_RESULT`` values; the
status texts they cause come out with the next :meth:`Commander.update`.

Vehicle states and transitions (see ``_TRANSITIONS``)::

    DISARMED --arm--------------------------------------> ARMED (on ground, idle)
    DISARMED --arm in TAKEOFF mode-----> ARMED, then at once FLYING (default altitude)
    ARMED    --takeoff request / TAKEOFF mode-----------> FLYING (mode TAKEOFF)
    ARMED    --liftoff detected (thrust up, height)-----> FLYING, or LANDING in LAND
    ARMED    --disarm / auto-disarm delay / RC lost / failed IMU or baro--> DISARMED
    FLYING   --land request / LAND mode / failsafe------> LANDING (mode LAND)
    FLYING, LANDING --IMU failed (no attitude)----------> DISARMED (motors stopped)
    LANDING  --mode change away from LAND---------------> FLYING
    FLYING, LANDING --landed detected-------------------> ARMED (landed)
    FLYING, LANDING --forced disarm---------------------> DISARMED
    FLYING in TAKEOFF --within tolerance of target------> FLYING in ``hold_mode``

The types it takes and gives (modes, states, results, parameters, inputs, output) live
in :mod:`firmware_py.commander_types` and are re-exported here.

Decisions (PX4-like where PX4 has an answer):

- Result codes follow ``MAV_RESULT`` semantics: a refusal that can clear by itself or
  after another command (estimator converging, arming first, landing first) is
  ``TEMPORARILY_REJECTED``; invalid parameters (a NaN or out-of-range takeoff
  altitude) are ``DENIED``; an unknown mode is ``UNSUPPORTED``. ``FAILED`` is not
  produced by the commander (it is left to the shell, e.g. a malformed command).
- Arming checks: estimator converged, sensors healthy, tilt below the limit, no low
  battery and, in the manual modes (STABILIZE, ALT_HOLD) with RC present, throttle
  low. STABILIZE (direct throttle) needs RC; ALT_HOLD without RC treats the sticks as
  centred (hold) so a GCS-only user can arm and take off. ``force`` bypasses the checks
  (PX4's magic 21196) but not the need for one sensor sample (the ground altitude).
- GUIDED can be selected in any state (ArduCopter-like: select, arm, take off).
  TAKEOFF can be selected while disarmed (arming then takes off to the default
  altitude, as in PX4) or armed on the ground (takes off at once); it is refused while
  flying in another mode. LAND needs an armed vehicle; on the ground it makes the
  vehicle disarm after ``land_disarm_delay_s``. On disarm, TAKEOFF and LAND fall back
  to ``default_mode``; LAND, RTL and AUTO stay what they are (ArduCopter), and arming
  is refused in LAND and RTL until the mode is changed.
- A takeoff request sets FLYING at once (motors are commanded up, so a plain disarm
  is refused); landed detection is held off in TAKEOFF mode until liftoff.
- Landed detection (PX4's land detector, simplified): climb rate below
  ``landed_climb_rate_max_m_s`` and thrust below ``landed_thrust_ratio`` of the hover
  thrust (and, optionally, height above the ground reference below
  ``landed_max_height_m``) for ``landed_time_s``. Touchdown gives ARMED; in LAND the
  vehicle disarms after ``land_disarm_delay_s`` (PX4 COM_DISARM_LAND, 2 s), in other
  modes after ``ground_idle_disarm_delay_s`` of idle thrust (PX4 COM_DISARM_PRFLT,
  10 s), which also applies after arming without taking off.
- Failsafes (RC or GCS link lost: hold, then land; IMU, barometer or compass unhealthy
  for a configurable time) are in :mod:`firmware_py.commander_failsafes`, which says
  what a user sees. Without RC, arming is refused only where the sticks are needed
  (STABILIZE), as PX4's COM_RC_IN_MODE does: ALT_HOLD and GUIDED arm from a GCS even
  after RC used earlier was lost.
- A new sensor time base (``CommanderInputs.rebased``: a restarted sender) shifts every
  timer by the jump, so durations carry on; time going backwards without it is a
  programming error.
- Altitudes are positive up in the estimator's frame; the ground reference is the
  altitude tracked while on the ground with idle thrust and re-learnt at touchdown.
"""

from __future__ import annotations

import math
from typing import Any

from .commander_failsafes import FailsafesMixin
from .commander_types import (
    _AIR_STATES,
    _ARMED,
    _AUTO_LAND_MODES,
    _DISARMED,
    _MANUAL_MODES,
    _NOT_ARMABLE,
    _POSITION_MODES,
    _SAME_ALTITUDE_M,
    _TAKEOFF,
    _TRANSITIONS,
    _US_PER_S,
    CommanderInputs,
    CommanderOutput,
    CommanderParams,
    CommandResult,
    Event,
    FailureAction,
    FlightMode,
    LinkLossAction,
    MavResult,
    Severity,
    VehicleState,
    _is_finite_number,
    _no,
    _ok,
)

__all__ = [
    "CommandResult",
    "Commander",
    "CommanderInputs",
    "CommanderOutput",
    "CommanderParams",
    "Event",
    "FailureAction",
    "FlightMode",
    "LinkLossAction",
    "MavResult",
    "Severity",
    "VehicleState",
]


class Commander(FailsafesMixin):
    """Arming, mode and failsafe state machine; call :meth:`update` every control cycle.

    Parameters
    ----------
    params : CommanderParams, optional
        Limits and timings; defaults to ``CommanderParams()``.
    """

    __slots__ = (
        "_p", "_state", "_mode", "_last", "_ground_m", "_takeoff_rel_m", "_takeoff_target_m",
        "_airborne", "_landed_since_us", "_ground_since_us", "_events", "_after_takeoff",
        "_touched_down",
    )  # and the failsafes' slots (FailsafesMixin.__slots__)

    def __init__(self, params: CommanderParams | None = None) -> None:
        params = CommanderParams() if params is None else params
        if not isinstance(params, CommanderParams):
            raise ValueError(f"params: expected CommanderParams, got {type(params).__name__}")
        self._p = params
        self.reset()

    def reset(self) -> None:
        """Disarm, return to ``default_mode`` and forget all history and pending events."""
        self._state = VehicleState.DISARMED
        self._mode = self._p.default_mode
        self._last: CommanderInputs | None = None
        self._ground_m = 0.0
        self._takeoff_rel_m: float | None = None
        self._takeoff_target_m: float | None = None
        self._airborne = False
        self._landed_since_us: int | None = None
        self._ground_since_us: int | None = None
        self._events: list[Event] = []
        self._after_takeoff: FlightMode | None = None  # None: hold_mode
        self._touched_down = False  # landed in this arming: RTL/AUTO disarm as LAND does
        self._reset_failsafes()

    @property
    def params(self) -> CommanderParams:
        """Limits and timings in use."""
        return self._p

    @params.setter
    def params(self, params: CommanderParams) -> None:
        if not isinstance(params, CommanderParams):
            raise ValueError(f"params: expected CommanderParams, got {type(params).__name__}")
        self._p = params

    def arming_refusal(self) -> str | None:
        """Why an arm request would be refused now (None: it would be accepted)."""
        if self.armed:
            return None
        if self._last is None:
            return "no sensor data"
        return self._arming_refusal(self._last)

    @property
    def state(self) -> VehicleState:
        """Current vehicle state."""
        return self._state

    @property
    def mode(self) -> FlightMode:
        """Current flight mode."""
        return self._mode

    @property
    def armed(self) -> bool:
        """True unless DISARMED."""
        return self._state is not _DISARMED

    # ----------------------------------------------------------------- cycle
    def update(self, inputs: CommanderInputs) -> CommanderOutput:
        """Advance the state machine by one control cycle.

        Parameters
        ----------
        inputs : CommanderInputs
            This cycle's vehicle data; ``time_us`` must not go backwards.

        Returns
        -------
        CommanderOutput
            State, mode and the status texts raised since the last call.
        """
        if not isinstance(inputs, CommanderInputs):
            raise ValueError(f"inputs: expected CommanderInputs, got {type(inputs).__name__}")
        last = self._last
        if last is not None and inputs.rebased:
            self._shift_timers(inputs.time_us - last.time_us)
        elif last is not None and inputs.time_us < last.time_us:
            raise ValueError(f"time_us: went backwards from {last.time_us} to "
                             f"{inputs.time_us} (without rebased)")
        first = last is None
        self._last = inputs
        self._track_ground(inputs, first)
        self._check_links(inputs)
        self._check_battery(inputs)
        self._check_sensor_failsafes(inputs)
        self._check_position(inputs)
        if self._state is _ARMED:
            self._step_on_ground(inputs)
        elif self._state in _AIR_STATES:
            self._step_in_air(inputs)
        return self._output(inputs)

    def _check_position(self, inp: CommanderInputs) -> None:
        """A position mode without a position estimate flies on as ALT_HOLD (the
        autopilots' answer to a lost GPS); RTL's or a mission's landing phase is
        LANDING."""
        if self._mode in _POSITION_MODES and not inp.position_valid and self.armed:
            old = self._mode
            self._set_mode(FlightMode.ALT_HOLD)
            self._emit(Severity.CRITICAL, f"Position lost (GPS): {old.name} -> ALT_HOLD")
            return
        if inp.landing and self._state is VehicleState.FLYING and (
                self._mode in _AUTO_LAND_MODES):
            self._set_state(VehicleState.LANDING)

    def _shift_timers(self, offset_us: int) -> None:
        """Re-anchor every stored time stamp on a new time base (durations carry on)."""
        if self._landed_since_us is not None:
            self._landed_since_us += offset_us
        if self._ground_since_us is not None:
            self._ground_since_us += offset_us
        self._shift_failsafe_timers(offset_us)

    def _track_ground(self, inp: CommanderInputs, first: bool) -> None:
        idle = inp.thrust_cmd_norm < self._p.landed_thrust_max_norm
        if first or self._state is _DISARMED or (self._state is _ARMED and idle):
            self._ground_m = inp.altitude_m

    def _step_on_ground(self, inp: CommanderInputs) -> None:
        p = self._p
        if inp.thrust_cmd_norm >= p.landed_thrust_max_norm:
            self._ground_since_us = inp.time_us
            if inp.altitude_m - self._ground_m > p.liftoff_height_m:
                self._set_state(VehicleState.LANDING if self._mode is FlightMode.LAND
                                else VehicleState.FLYING)
                self._airborne = True
                self._touched_down = False
                self._emit(Severity.INFO, "Takeoff detected")
            return
        in_land = self._mode is FlightMode.LAND or (
            self._touched_down and self._mode in _AUTO_LAND_MODES)
        delay_s = p.land_disarm_delay_s if in_land else p.ground_idle_disarm_delay_s
        if _elapsed_s(self._ground_since_us, inp.time_us) >= delay_s:
            self._disarm(Severity.INFO, "Disarmed: landed" if in_land
                         else "Disarmed: idle on ground")

    def _step_in_air(self, inp: CommanderInputs) -> None:
        height_m = inp.altitude_m - self._ground_m
        if height_m > self._p.liftoff_height_m:
            self._airborne = True
        if self._mode is _TAKEOFF and self._takeoff_target_m is not None and (
                inp.altitude_m >= self._takeoff_target_m - self._p.takeoff_tolerance_m):
            self._mode = self._mode_after_takeoff(inp)  # the target is the hold set-point
            self._emit(Severity.INFO, f"Takeoff complete, {self._mode.name}")
        if self._landed_for_long_enough(inp, height_m):
            self._set_state(VehicleState.ARMED)
            self._ground_m = inp.altitude_m
            self._clear_takeoff()
            self._touched_down = True
            self._emit(Severity.INFO, "Landing detected")

    def _mode_after_takeoff(self, inp: CommanderInputs) -> FlightMode:
        mode = self._after_takeoff or self._p.hold_mode
        if mode in _POSITION_MODES and not inp.position_valid:
            return FlightMode.ALT_HOLD
        return mode

    def _landed_for_long_enough(self, inp: CommanderInputs, height_m: float) -> bool:
        p = self._p
        waiting_for_liftoff = self._mode is _TAKEOFF and not self._airborne
        landed_now = (abs(inp.climb_rate_m_s) < p.landed_climb_rate_max_m_s
                      and inp.thrust_cmd_norm < p.landed_thrust_max_norm
                      and height_m < p.landed_max_height_m)
        if waiting_for_liftoff or not landed_now:
            self._landed_since_us = None
            return False
        if self._landed_since_us is None:
            self._landed_since_us = inp.time_us
        return _elapsed_s(self._landed_since_us, inp.time_us) >= p.landed_time_s

    # ------------------------------------------------------------- failsafes
    def _check_battery(self, inp: CommanderInputs) -> None:
        if not inp.battery_low or self._battery_latched:
            self._battery_latched = inp.battery_low
            return
        self._battery_latched = True
        if (self._p.battery_low_lands and self._state in _AIR_STATES
                and self._mode is not FlightMode.LAND):
            self._enter_land()
            self._emit(Severity.CRITICAL, "Failsafe: battery low, landing")
        else:
            self._emit(Severity.WARNING, "Battery low")

    # -------------------------------------------------------------- requests
    def request_arm(self, force: bool = False) -> CommandResult:
        """Arm if the pre-arm checks pass (or ``force``); idempotent when armed.

        Parameters
        ----------
        force : bool
            Bypass the checks (MAVLink's 21196); one sensor sample is still needed.

        Returns
        -------
        CommandResult
            ACCEPTED, or TEMPORARILY_REJECTED with "Arming denied: <why>".
        """
        if self.armed:
            return _ok("Armed")
        if self._last is None:
            return _no(MavResult.TEMPORARILY_REJECTED, "Arming denied: no sensor data")
        refusal = None if force else self._arming_refusal(self._last)
        if refusal is not None:
            return _no(MavResult.TEMPORARILY_REJECTED, f"Arming denied: {refusal}")
        self._set_state(VehicleState.ARMED)
        self._ground_m = self._last.altitude_m
        if force:
            self._emit(Severity.WARNING, "Armed: checks bypassed")
        else:
            self._emit(Severity.INFO, "Armed")
        if self._mode is FlightMode.TAKEOFF:
            self._start_takeoff(self._p.takeoff_altitude_default_m)
        return _ok("Armed")

    def _arming_refusal(self, inp: CommanderInputs) -> str | None:
        max_tilt = self._p.max_arming_tilt_rad
        if not inp.estimator_converged:
            return "estimator not converged"
        if not inp.sensors_healthy:
            return _sensors_text(inp, "sensors unhealthy")
        if inp.tilt_rad >= max_tilt:
            return (f"vehicle not level (tilt {math.degrees(inp.tilt_rad):.1f} deg, "
                    f"max {math.degrees(max_tilt):.1f} deg)")
        if inp.battery_low:
            return "battery low"
        if self._mode in _NOT_ARMABLE:
            return f"mode {self._mode.name} not armable (change mode first)"
        if self._mode in _POSITION_MODES and not inp.position_valid:
            return f"{self._mode.name} needs a position estimate (GPS)"
        if self._mode in _MANUAL_MODES:
            return self._manual_arming_refusal(inp)
        return None

    def _manual_arming_refusal(self, inp: CommanderInputs) -> str | None:
        limit = self._p.arm_throttle_max_norm
        throttle = inp.throttle_stick_norm  # None without RC
        if throttle is None or not inp.rc_present:  # ALT_HOLD without RC: sticks centred
            return "STABILIZE needs RC" if self._mode is FlightMode.STABILIZE else None
        if throttle > limit:
            return f"throttle not low ({throttle:.2f} > {limit:.2f})"
        return None

    def request_disarm(self, force: bool = False) -> CommandResult:
        """Disarm on the ground; in flight only with ``force`` (a motor kill).

        Parameters
        ----------
        force : bool
            Disarm even while FLYING or LANDING.

        Returns
        -------
        CommandResult
            ACCEPTED (also when already disarmed), or TEMPORARILY_REJECTED in flight.
        """
        if not self.armed:
            return _ok("Disarmed")
        if self._state in _AIR_STATES:
            if not force:
                return _no(MavResult.TEMPORARILY_REJECTED, "Disarm denied: vehicle is flying")
            self._disarm(Severity.CRITICAL, "Disarmed: forced in flight")
        else:
            self._disarm(Severity.INFO, "Disarmed")
        return _ok("Disarmed")

    def request_mode(self, mode: Any) -> CommandResult:
        """Switch flight mode (a :class:`FlightMode`, its number or its name).

        Parameters
        ----------
        mode : FlightMode, int or str
            Requested mode; anything else, or an unknown number/name, is UNSUPPORTED.

        Returns
        -------
        CommandResult
            ACCEPTED (also when already in the mode), UNSUPPORTED, or
            TEMPORARILY_REJECTED (STABILIZE armed without RC; TAKEOFF while flying;
            LAND while disarmed).
        """
        new = FlightMode.parse(mode)
        if new is None:
            return _no(MavResult.UNSUPPORTED, f"Mode change denied: unknown mode {mode!r}")
        if new is FlightMode.LAND:
            return self.request_land()
        refusal = self._failure_mode_refusal(new)
        if refusal is not None:
            return refusal
        if self.armed and self._baro_failed() and new is not FlightMode.STABILIZE:
            return _no(MavResult.TEMPORARILY_REJECTED,
                       f"Mode change denied: barometer failed, no {new.name}")
        if new is FlightMode.TAKEOFF:
            return self._request_takeoff_mode()
        if new in _POSITION_MODES and not (self._last is not None
                                           and self._last.position_valid):
            return _no(MavResult.TEMPORARILY_REJECTED,
                       f"Mode change denied: {new.name} needs a position estimate (GPS)")
        rc_ok = self._last is not None and self._last.rc_present
        if new is FlightMode.STABILIZE and self.armed and not rc_ok:
            return _no(MavResult.TEMPORARILY_REJECTED, "Mode change denied: STABILIZE needs RC")
        if self.failsafe_hold:  # the operator takes over (also re-selecting the mode)
            self._end_hold()
            self._emit(Severity.NOTICE, f"Failsafe hold ended by mode change: {new.name}")
        if new is self._mode:
            return _ok(f"Mode {new.name}")
        self._set_mode(new)
        return _ok(f"Mode {new.name}")

    def _request_takeoff_mode(self) -> CommandResult:
        if self._mode is FlightMode.TAKEOFF:
            rel_m = self._takeoff_rel_m
            return _ok("Mode TAKEOFF" if rel_m is None else f"Takeoff to {rel_m:g} m")
        if not self.armed:
            self._set_mode(FlightMode.TAKEOFF)
            return _ok("Mode TAKEOFF")
        return self.request_takeoff(self._p.takeoff_altitude_default_m)

    def request_takeoff(self, altitude_m: float,
                        then: FlightMode | None = None) -> CommandResult:
        """Climb to ``altitude_m`` above the ground reference in TAKEOFF mode.

        Parameters
        ----------
        altitude_m : float
            Target height above the ground [m], within the takeoff range.
        then : FlightMode, optional
            The mode once the take-off is complete (GUIDED: PX4's Hold after its
            AUTO.TAKEOFF); None: GUIDED if the take-off began in GUIDED, else
            ``hold_mode``.

        Returns
        -------
        CommandResult
            ACCEPTED (also for a retransmission or a new target during the takeoff),
            DENIED for a bad altitude, TEMPORARILY_REJECTED when disarmed or already
            flying in another mode.
        """
        lo, hi = self._p.takeoff_altitude_min_m, self._p.takeoff_altitude_max_m
        if not _is_finite_number(altitude_m):
            return _no(MavResult.DENIED, f"Takeoff denied: altitude {altitude_m!r} not finite")
        if not lo <= altitude_m <= hi:
            return _no(MavResult.DENIED,
                       f"Takeoff denied: altitude {altitude_m:g} m outside {lo:g}..{hi:g} m")
        if not self.armed:
            return _no(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: not armed")
        if self._baro_failed():
            return _no(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: barometer failed")
        text = f"Takeoff to {altitude_m:g} m"
        repeat = (self._takeoff_rel_m is not None
                  and abs(self._takeoff_rel_m - altitude_m) < _SAME_ALTITUDE_M)
        if repeat:
            return _ok(text)
        if self._state is not VehicleState.ARMED and self._mode is not FlightMode.TAKEOFF:
            return _no(MavResult.TEMPORARILY_REJECTED, "Takeoff denied: already flying")
        self._start_takeoff(float(altitude_m))
        if then is not None:
            self._after_takeoff = then
        return _ok(text)

    def request_land(self) -> CommandResult:
        """Switch to LAND: descend, detect touchdown, disarm after the delay.

        Returns
        -------
        CommandResult
            ACCEPTED (also when already landing), TEMPORARILY_REJECTED when disarmed.
        """
        if not self.armed:
            return _no(MavResult.TEMPORARILY_REJECTED, "Land denied: not armed")
        if self._mode is not FlightMode.LAND:
            self._enter_land()
            self._emit(Severity.INFO, "Landing")
        return _ok("Landing")

    def fence_breach(self, text: str, action: int) -> None:
        """A geofence breach in the air (the flight controller checks the fence): by
        FENCE_ACTION (ArduCopter's codes): 0 a text only; 2 LAND; 4 hold (LOITER), else
        LAND; 1, 3, 5 RTL, else LAND (no SmartRTL here). Already in RTL or LAND: said,
        no change."""
        if self._state not in _AIR_STATES:
            return
        if action == 0 or self._mode in (FlightMode.RTL, FlightMode.LAND):
            self._emit(Severity.CRITICAL, text)
            return
        position = self._last is not None and self._last.position_valid
        if action == 4 and position:
            self._set_mode(FlightMode.LOITER)
            self._emit(Severity.CRITICAL, f"{text}: holding (LOITER)")
        elif action != 2 and self._enter_rtl():
            self._emit(Severity.CRITICAL, f"{text}: returning to launch")
        else:
            self._enter_land()
            self._emit(Severity.CRITICAL, f"{text}: landing")

    # ----------------------------------------------------------- transitions
    def _set_state(self, new: VehicleState) -> None:
        if (self._state, new) not in _TRANSITIONS:
            raise RuntimeError(f"commander: no transition {self._state.name} -> {new.name}")
        self._state = new
        self._landed_since_us = None
        if new is VehicleState.ARMED:
            self._ground_since_us = self._now_us()
        if new in (VehicleState.ARMED, VehicleState.DISARMED):
            self._airborne = False

    def _set_mode(self, new: FlightMode) -> None:
        self._clear_takeoff()
        self._after_takeoff = None
        self._end_hold()
        if self._state is VehicleState.LANDING:
            self._set_state(VehicleState.FLYING)
        self._mode = new

    def _enter_land(self) -> None:
        self._set_mode(FlightMode.LAND)
        if self._state is VehicleState.FLYING:
            self._set_state(VehicleState.LANDING)
        elif self._state is VehicleState.ARMED:
            self._ground_since_us = self._now_us()

    def _enter_rtl(self) -> bool:
        """Switch to RTL if there is a position estimate; False (nothing done) if not."""
        if self._last is None or not self._last.position_valid:
            return False
        self._set_mode(FlightMode.RTL)
        return True

    def _start_takeoff(self, altitude_m: float) -> None:
        if self._mode is not FlightMode.TAKEOFF:
            after = FlightMode.GUIDED if self._mode is FlightMode.GUIDED else None
            self._set_mode(FlightMode.TAKEOFF)
            self._after_takeoff = after
        self._takeoff_rel_m = altitude_m
        self._takeoff_target_m = self._ground_m + altitude_m
        if self._state is VehicleState.ARMED:
            self._set_state(VehicleState.FLYING)
        self._emit(Severity.INFO, f"Takeoff to {altitude_m:g} m")

    def _disarm(self, severity: Severity, text: str) -> None:
        self._set_state(VehicleState.DISARMED)
        self._clear_takeoff()
        self._end_hold()
        self._failure_descent = False
        self._touched_down = False
        if self._mode is FlightMode.TAKEOFF:  # LAND, RTL and AUTO stay, as ArduCopter's
            self._mode = self._p.default_mode
        self._emit(severity, text)

    def _clear_takeoff(self) -> None:
        self._takeoff_rel_m = self._takeoff_target_m = None

    def disarm_on_ground(self, text: str) -> None:
        """Disarm now, for a landing another part of the flight controller saw (the
        motor-out law's touchdown: the spin stopped), saying ``text``."""
        if self.armed:
            self._disarm(Severity.INFO, text)

    def _emit(self, severity: Severity, text: str) -> None:
        self._events.append((severity, text))

    def announce(self, severity: Severity, text: str) -> None:
        """A status text from another part of the flight controller (the control-law
        selector, the motor-out law): sent with the next :meth:`update`'s events."""
        self._events.append((severity, text))

    def _now_us(self) -> int | None:
        return None if self._last is None else self._last.time_us

    def _output(self, inp: CommanderInputs) -> CommanderOutput:
        events = tuple(self._events)
        self._events.clear()
        return CommanderOutput(
            time_us=inp.time_us, state=self._state, mode=self._mode, armed=self.armed,
            landed=self._state is _DISARMED or self._state is _ARMED,
            takeoff_target_m=self._takeoff_target_m, ground_altitude_m=self._ground_m,
            failsafe=self._failsafe_active(), events=events,
            failsafe_hold=self.failsafe_hold, failure_descent=self._failure_descent)


def _elapsed_s(since_us: int | None, now_us: int) -> float:
    """Seconds from ``since_us`` to ``now_us``; 0 when there is no start time."""
    return 0.0 if since_us is None else (now_us - since_us) / _US_PER_S


def _sensors_text(inp: CommanderInputs, head: str) -> str:
    return f"{head}: {inp.sensors_reason}" if inp.sensors_reason else head
