"""Scenarios: timed set-point or stick schedules, like the report's Simulink signal builder.

A scenario is a TOML file. Shipped ones live in ``quadbase/scenarios/`` and are found by
name (``load_scenario("report-altitude-step")``); any other file is loaded by path.

Layout::

    name = "report-roll-step"               # default: the file's stem
    description = "12 deg roll step while holding 1 m"
    duration_s = 9.0                        # > 0
    airframe = "report"                     # optional suggestion: preset name or file
    gains = "report"                        # optional suggestion: gain-set name
    gps_realistic = false                   # optional: the plant's GPS wanders
    log_sensors = false                     # optional: log raw IMU, battery, true rates
    start = "hover"                         # "ground" (default) or "hover" ...
    initial_altitude_m = 1.0                # ... at this altitude (required with "hover")
    input = "setpoint"                      # or "sticks"
    mode = "stabilized"                     # flight-mode name: required with "sticks"

    [channels.altitude]                     # setpoint: altitude [m, up], roll/pitch/yaw [deg]
    points = [[0.0, 1.0]]                   # sticks: throttle [0, 1], roll/pitch/yaw [-1, 1]
    [channels.roll]
    interp = "step"                         # "step" (default) or "linear"
    points = [[0.0, 0.0], [2.0, 12.0], [5.0, 0.0]]
    measure_at_s = 2.0                      # optional: the step metrics.json measures

    [[events]]                              # optional; non-decreasing t_s in [0, duration_s)
    t_s = 0.0
    action = "arm"                          # arm, disarm, takeoff, land, mode, fault
    [[events]]
    t_s = 1.0
    action = "takeoff"
    altitude_m = 2.0                        # takeoff: required, >= 0
    [[events]]
    t_s = 3.0
    action = "mode"
    name = "althold"                        # mode: required
    [[events]]
    t_s = 4.0
    action = "fault"
    fault = { kind = "motor", index = 0, efficiency = 0.5 }   # fault: see below

Channel semantics: ``points`` are ``[t_s, value]`` breakpoints. ``"step"`` holds each
value from its time until the next breakpoint (times strictly increasing). ``"linear"``
interpolates between breakpoints (times non-decreasing; a repeated time is a jump, the
later value applies from that time on). Before the first breakpoint the first value
holds, after the last one the last value holds. ``measure_at_s`` (optional, in
``[0, duration_s)``) picks the transition that ``metrics.json`` measures: the first
set-point change at or after that time (default: the channel's first change, or the
initial step from the ground; see `quadbase.metrics`). A channel the file does not list is not
*commanded* (not in :attr:`Scenario.channels`) but :meth:`Scenario.setpoint` still
returns its neutral value: 0 for angles and sticks, the initial altitude for altitude.

Fault events: ``fault`` is a table with a ``kind`` and that kind's fields, as the
dataclasses of :mod:`quadbase.faults` define them (units in the names)::

    { kind = "motor", index = 0, efficiency = 0.5 }     # 0: failed; duration_s optional
    { kind = "motor_stuck", index = 2 }
    { kind = "bias", sensor = "gyro", bias = [0.05, 0, 0] }   # accel m/s^2, gyro rad/s,
    { kind = "bias", sensor = "baro", bias = 1.0 }            # mag gauss, baro hPa
    { kind = "noise_burst", sensor = "accel", sigma_scale = 20, duration_s = 1.5 }
    { kind = "stuck", sensor = "mag" }                  # accel, gyro, mag, baro, gps
    { kind = "sensor_off", sensor = "baro" }            # mag, baro
    { kind = "gps_loss", mode = "no_data", duration_s = 10 }  # or mode = "no_fix"
    { kind = "battery", voltage_drop_v = 3.7 }          # extra_resistance_ohm, capacity_loss
    { kind = "gust", amplitude_m_s = 6, from_direction_deg = 270, duration_s = 2 }
    { kind = "clear", target = "motor" }                # all, motor, a sensor, battery, gust

In process (``quadsitl fly --in-process``) the runner injects them into the plant at
the event's time.

Navigation (position hold, go-to, missions, return-to-launch)::

    input = "events"                        # no channels: the events command everything
    mode = "loiter"                         # optional: the mode ``arm`` selects

    [environment]                           # optional: the plant's wind
    wind_m_s = 5.0                          # mean wind speed [m/s] (default 0: still air)
    wind_from_deg = 270.0                   # where it blows from, clockwise from north
    turbulence = "moderate"                 # none (default), light, moderate, severe

    [fence]                                 # optional: a geofence around home
    radius_m = 60.0                         # FENCE_RADIUS [m]
    max_altitude_m = 30.0                   # FENCE_ALT_MAX [m above home]
    polygon = [[-10, -10], [40, -10], [40, 40], [-10, 40]]   # inclusion, [north, east] m
    action = "rtl"                          # "rtl" (default), "land", "report"

    [[events]]
    t_s = 1.0
    action = "goto"                         # GUIDED position target
    north_m = 30.0                          # local frame [m] from home ...
    east_m = 40.0
    altitude_m = 5.0                        # required: above home [m], >= 0
    yaw_deg = 90.0                          # optional heading [deg]
    speed_m_s = 5.0                         # optional horizontal speed [m/s], > 0
    # lat_deg = 47.39, lon_deg = 8.55       # ... or a WGS-84 point instead
    [[events]]
    t_s = 2.0
    action = "mission"                      # upload a mission (AUTO flies it)
    waypoints = [[20, 0, 5], [20, 20, 5]]   # [north_m, east_m, altitude_m] from home
    speed_m_s = 5.0                         # optional: a DO_CHANGE_SPEED first
    acceptance_radius_m = 2.0               # optional (default 2 m)
    rtl = true                              # optional: a RETURN_TO_LAUNCH item last
    # file = "square.plan"                  # instead of waypoints: a QGroundControl
                                            # .plan or QGC WPL 110 file, relative to
                                            # this scenario's folder
    [[events]]
    t_s = 3.0
    action = "mode"
    name = "auto"                           # also loiter, poshold, rtl (ArduCopter's
                                            # LOITER 5, POSHOLD 16, AUTO 3, RTL 6)

``input = "events"`` flies on events alone: no set-point or stick channel is sent (a
hovering start still takes off in GUIDED to ``initial_altitude_m``). With the other
inputs the navigation events work too. The expected flight the metrics measure and the
track plot draws (:meth:`Scenario.nav_plan`, a `quadbase.nav_plan.NavPlan`) comes from
the events, nothing is written twice: a ``goto`` is a route to its point (arrival radius
``acceptance_radius_m``, default 1 m); a ``mission`` is a route through its waypoints
from the first ``mode = "auto"`` at or after it (a trailing ``rtl`` adds home, radius
1 m); ``mode = "rtl"`` is a route home; ``mode = "loiter"`` or ``"poshold"`` is a hold
where the vehicle is. Each lasts until the next of them, another mode, ``takeoff``,
``land`` or ``disarm``. A run of a navigation scenario (:attr:`Scenario.navigation`)
records the position columns and gets the ``position`` metrics and the track plot.
``[environment]`` gives the plant's wind (``mean_wind_ned_m_s``, blowing towards
``wind_from_deg + 180``) and Dryden turbulence level (MIL-HDBK-1797, as
`simulator.environment` names them).

Validation (each error is a ``ValueError`` naming the file and the field): unknown keys,
channels, interpolations or actions; non-finite numbers; ``duration_s <= 0``; unsorted
times, negative times or times beyond ``duration_s``; altitude < 0 m; roll or pitch
beyond +-60 deg; throttle outside [0, 1]; roll/pitch/yaw sticks outside [-1, 1];
channels with ``input = "events"``; a ``goto`` with both or neither of north/east and
lat/lon, latitude beyond +-90 deg, longitude beyond +-180 deg; a ``mission`` with both or
neither of ``waypoints`` and ``file``; speeds or radii <= 0, wind < 0; unknown
turbulence or fence action names; a fence polygon of fewer than 3 vertices.
"""

from __future__ import annotations

import bisect
import functools
import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any, Literal, cast

import numpy as np

from quadbase.faults import Fault, fault_from_dict
from quadbase.nav_plan import FENCE_ACTIONS, Fence, NavPlan, navigation_mode, plan_from_scenario

if sys.version_info >= (3, 11):
    import tomllib
else:  # pragma: no cover - exercised only on Python 3.10
    import tomli as tomllib

SETPOINT_CHANNELS = ("altitude", "roll", "pitch", "yaw")
"""Channels of ``input = "setpoint"``: altitude [m, up], roll, pitch, yaw [deg]."""

STICK_CHANNELS = ("throttle", "roll", "pitch", "yaw")
"""Channels of ``input = "sticks"``: throttle [0, 1], roll, pitch, yaw [-1, 1]."""

INPUTS = ("setpoint", "sticks", "events")
"""Input kinds: set-point channels, stick channels, or events only (no channels)."""
INTERPOLATIONS = ("step", "linear")
EVENT_ACTIONS = ("arm", "disarm", "takeoff", "land", "mode", "fault", "goto", "mission")
STARTS = ("ground", "hover")
MAX_TILT_DEG = 60.0
"""Largest roll or pitch set-point a scenario may command [deg]."""
Turbulence = Literal["none", "light", "moderate", "severe"]
TURBULENCE_LEVELS: tuple[Turbulence, ...] = ("none", "light", "moderate", "severe")
"""Dryden turbulence levels of ``[environment]`` (MIL-HDBK-1797 low altitude)."""

_TOP_KEYS = frozenset({"name", "description", "duration_s", "airframe", "gains", "start",
                       "initial_altitude_m", "input", "mode", "channels", "events",
                       "gps_realistic", "environment", "fence", "log_sensors"})
_CHANNEL_KEYS = frozenset({"points", "interp", "measure_at_s"})
_GOTO_KEYS = {"north_m", "east_m", "lat_deg", "lon_deg", "altitude_m", "yaw_deg",
              "speed_m_s", "acceptance_radius_m"}
_MISSION_KEYS = {"waypoints", "file", "speed_m_s", "acceptance_radius_m", "rtl"}
_EVENT_KEYS = {"arm": set(), "disarm": set(), "takeoff": {"altitude_m"}, "land": set(),
               "mode": {"name"}, "fault": {"fault"}, "goto": _GOTO_KEYS,
               "mission": _MISSION_KEYS}
_ENVIRONMENT_KEYS = frozenset({"wind_m_s", "wind_from_deg", "turbulence"})
_FENCE_KEYS = frozenset({"radius_m", "max_altitude_m", "polygon", "action"})
_PACKAGE_DIR = "scenarios"


@dataclass(frozen=True)
class Track:
    """One commanded channel: breakpoints and how to interpolate between them.

    Attributes
    ----------
    name : str
        Channel name (``"altitude"``, ``"roll"``, ...).
    times_s : tuple of float
        Breakpoint times [s], sorted.
    values : tuple of float
        Values at the breakpoints, in the channel's unit (m, deg, or stick units).
    interp : str
        ``"step"`` or ``"linear"``.
    measure_at_s : float or None
        The metrics measure the first set-point change at or after this time [s]
        (None: the first change, or the initial step).
    """

    name: str
    times_s: tuple[float, ...]
    values: tuple[float, ...]
    interp: str
    measure_at_s: float | None = None

    def value(self, t_s: float) -> float:
        """The channel's value at time ``t_s`` [s] (scalar, no numpy: cheap at 250 Hz)."""
        k = bisect.bisect_right(self.times_s, t_s) - 1
        if k < 0:
            return self.values[0]
        if self.interp == "step" or k == len(self.times_s) - 1:
            return self.values[k]
        t0, t1 = self.times_s[k], self.times_s[k + 1]
        v0, v1 = self.values[k], self.values[k + 1]
        return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)

    def values_at(self, t_s: np.ndarray) -> np.ndarray:
        """The channel's values at an array of times [s] (vectorised)."""
        t = np.asarray(t_s, dtype=float)
        times = np.asarray(self.times_s)
        values = np.asarray(self.values)
        k = np.searchsorted(times, t, side="right") - 1
        if self.interp == "step":
            return values[np.clip(k, 0, len(values) - 1)]
        out = np.interp(t, times, values)
        # np.interp is ambiguous at a repeated time: the later value applies from it on.
        exact = (k >= 0) & np.isin(t, times)
        out[exact] = values[k[exact]]
        return out


@dataclass(frozen=True)
class Event:
    """A timed action.

    Attributes
    ----------
    t_s : float
        Time [s] at which the action fires.
    action : str
        One of :data:`EVENT_ACTIONS`.
    altitude_m : float or None
        Take-off altitude [m] (``takeoff`` only).
    name : str or None
        Flight-mode name (``mode`` only).
    fault : dict or None
        The fault's table as written (``fault`` only), validated against
        :mod:`quadbase.faults`; :attr:`fault_spec` is the typed fault.
    north_m, east_m : float or None
        ``goto``: target in the local frame [m] (or ``lat_deg``/``lon_deg``).
    lat_deg, lon_deg : float or None
        ``goto``: target WGS-84 latitude and longitude [deg] (or ``north_m``/``east_m``).
    yaw_deg : float or None
        ``goto``: heading to hold [deg] (None: the vehicle's choice).
    speed_m_s : float or None
        ``goto``, ``mission``: horizontal speed [m/s] (None: the vehicle's default).
    acceptance_radius_m : float or None
        ``goto``: arrival radius for the metrics [m]; ``mission``: every waypoint's
        acceptance radius [m] (None: the defaults of `quadbase.nav_plan`).
    waypoints : tuple of (north_m, east_m, altitude_m) or None
        ``mission``: inline waypoints [m] in the local frame, altitude above home.
    file : str or None
        ``mission``: a QGroundControl .plan or QGC WPL file as written (relative paths
        are relative to the scenario's folder: :meth:`Scenario.resolve_path`).
    rtl : bool
        ``mission``: a RETURN_TO_LAUNCH item after the waypoints.
    """

    t_s: float
    action: str
    altitude_m: float | None = None
    name: str | None = None
    fault: dict[str, Any] | None = field(default=None, hash=False, compare=True)
    north_m: float | None = None
    east_m: float | None = None
    lat_deg: float | None = None
    lon_deg: float | None = None
    yaw_deg: float | None = None
    speed_m_s: float | None = None
    acceptance_radius_m: float | None = None
    waypoints: tuple[tuple[float, float, float], ...] | None = None
    file: str | None = None
    rtl: bool = False

    @property
    def fault_spec(self) -> Fault | None:
        """The typed fault of a ``fault`` event (None for other actions)."""
        return fault_from_dict(self.fault) if self.fault is not None else None


@dataclass(frozen=True)
class Environment:
    """The plant's world a scenario asks for (``[environment]``).

    Attributes
    ----------
    wind_m_s : float
        Mean horizontal wind speed [m/s] (>= 0).
    wind_from_deg : float
        Direction the wind blows from, clockwise from north [deg] (270: from the west).
    turbulence : str
        Dryden turbulence level, one of :data:`TURBULENCE_LEVELS`.
    """

    wind_m_s: float = 0.0
    wind_from_deg: float = 0.0
    turbulence: Turbulence = "none"

    @property
    def mean_wind_ned_m_s(self) -> tuple[float, float, float]:
        """Mean air velocity NED [m/s], the direction it blows *towards* (as
        `simulator.environment.WindParams` takes it): from 270 deg is (0, +speed, 0)."""
        from_rad = math.radians(self.wind_from_deg)
        north, east = (-self.wind_m_s * math.cos(from_rad), -self.wind_m_s * math.sin(from_rad))
        tiny = 1e-12 * self.wind_m_s  # cos(270 deg) is -1.8e-16, not 0: no such draught
        return (0.0 if abs(north) < tiny else north, 0.0 if abs(east) < tiny else east, 0.0)

    @property
    def windy(self) -> bool:
        """True if the scenario asks for wind or turbulence."""
        return self.wind_m_s > 0.0 or self.turbulence != "none"


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario (see the module docstring for the file layout).

    Attributes
    ----------
    name, description : str
        Identification.
    duration_s : float
        Run length [s].
    input : str
        ``"setpoint"`` or ``"sticks"``.
    tracks : tuple of Track
        The commanded channels, in canonical order.
    events : tuple of Event
        Timed actions, in firing order.
    start : str
        ``"ground"`` or ``"hover"``.
    initial_altitude_m : float
        Start altitude [m] (0 on the ground).
    mode : str or None
        Flight-mode name to use (required for stick input).
    airframe, gains : str or None
        Suggested airframe preset/file and gain set; the runner may override them.
    gps_realistic : bool
        Fly with a GPS whose position wanders (the plant's ``gps-realistic`` option).
    log_sensors : bool
        Its runs' time series add the sensor columns (the raw IMU samples, the battery
        voltage and the true body rates: `firmware_py.flight_log.SENSOR_COLUMNS`), the
        input of parameter estimation.
    environment : Environment
        The plant's wind and turbulence (default: still air).
    fence : quadbase.nav_plan.Fence or None
        The geofence the scenario sets (None: none).
    source : str
        Where the scenario came from (file path), for logs and error messages.
    folder : str or None
        The folder relative paths in the scenario are relative to (None: the working
        directory).
    """

    name: str
    description: str
    duration_s: float
    input: str
    tracks: tuple[Track, ...]
    events: tuple[Event, ...] = ()
    start: str = "ground"
    initial_altitude_m: float = 0.0
    mode: str | None = None
    airframe: str | None = None
    gains: str | None = None
    environment: Environment = field(default_factory=Environment)
    fence: Fence | None = None
    source: str = "<dict>"
    folder: str | None = None
    gps_realistic: bool = False
    log_sensors: bool = False

    @property
    def channels(self) -> tuple[str, ...]:
        """Names of the commanded channels, in canonical order."""
        return tuple(track.name for track in self.tracks)

    @property
    def all_channels(self) -> tuple[str, ...]:
        """Every channel of this input kind (commanded or not; none for events)."""
        if self.input == "events":
            return ()
        return SETPOINT_CHANNELS if self.input == "setpoint" else STICK_CHANNELS

    @property
    def navigation(self) -> bool:
        """A navigation scenario: events-only input, a ``goto`` or ``mission`` event, a
        navigation mode (LOITER, POSHOLD, AUTO, RTL) or a fence. Its runs record the
        position columns and get the ``position`` metrics and the track plot."""
        if self.input == "events" or self.fence is not None:
            return True
        if self.mode is not None and is_navigation_mode(self.mode):
            return True
        return any(ev.action in ("goto", "mission")
                   or (ev.action == "mode" and is_navigation_mode(ev.name or ""))
                   for ev in self.events)

    def nav_plan(self, to_local: Any = None, load_mission: Any = None) -> NavPlan:
        """The expected flight the events ask for (module docstring, "Navigation").

        Parameters
        ----------
        to_local : callable ``(lat_deg, lon_deg) -> (north_m, east_m)``, optional
            Home's projection, for ``goto`` events given in latitude/longitude (without
            it they end the segment before them but are not measured).
        load_mission : callable ``(Path) -> sequence of Waypoint``, optional
            Reads a ``mission`` event's ``file`` (without it such a mission is a route
            without waypoints).
        """
        return plan_from_scenario(self, to_local=to_local, load_mission=load_mission,
                                  resolve=self.resolve_path)

    def resolve_path(self, path: str | Path) -> Path:
        """A path written in the scenario, relative to the scenario's folder."""
        p = Path(path)
        if p.is_absolute() or self.folder is None:
            return p
        return Path(self.folder) / p

    @property
    def measure_at_s(self) -> dict[str, float]:
        """Channel -> time [s] from which its metrics measure (channels that set one)."""
        return {t.name: t.measure_at_s for t in self.tracks if t.measure_at_s is not None}

    def track(self, channel: str) -> Track:
        """The :class:`Track` of a commanded channel; ``ValueError`` if not commanded."""
        for track in self.tracks:
            if track.name == channel:
                return track
        raise ValueError(f"channel: {channel!r} is not commanded by scenario {self.name!r}")

    def neutral(self, channel: str) -> float:
        """Value of an uncommanded channel: initial altitude for altitude, else 0."""
        return self.initial_altitude_m if channel == "altitude" else 0.0

    @functools.cached_property
    def _neutral_values(self) -> dict[str, float]:
        return {name: self.neutral(name) for name in self.all_channels}

    def setpoint(self, t_s: float) -> dict[str, float]:
        """Values of all channels of this input kind at time ``t_s`` [s]."""
        out = dict(self._neutral_values)
        for track in self.tracks:
            out[track.name] = track.value(t_s)
        return out

    def setpoints(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """Vectorised :meth:`setpoint`: arrays of every channel at the times ``t_s``."""
        t = np.asarray(t_s, dtype=float)
        out = {name: np.full(t.shape, self.neutral(name)) for name in self.all_channels}
        for track in self.tracks:
            out[track.name] = track.values_at(t)
        return out

    def setpoint_columns(self, t_s: np.ndarray) -> dict[str, np.ndarray]:
        """Set-points as time-series columns: ``sp_altitude_m``, ``sp_roll_deg``, ...

        Set-point input only (stick positions are not set-points); ``ValueError`` else.
        """
        if self.input != "setpoint":
            raise ValueError(f"input: scenario {self.name!r} commands sticks, not set-points")
        return {f"sp_{name}_{'m' if name == 'altitude' else 'deg'}": values
                for name, values in self.setpoints(t_s).items()}

    def events_between(self, t0_s: float, t1_s: float) -> list[Event]:
        """Events with ``t0_s <= t_s < t1_s``, in firing order.

        Half-open, so stepping ``t0 -> t1 -> t2 ...`` fires every event exactly once.
        """
        return [ev for ev in self.events if t0_s <= ev.t_s < t1_s]


# Loading -----------------------------------------------------------------------------

def shipped_scenarios() -> list[str]:
    """Names of the scenarios shipped with the project (``quadbase/scenarios/``)."""
    folder = resources.files("quadbase") / _PACKAGE_DIR
    return sorted(p.name[:-5] for p in folder.iterdir() if p.name.endswith(".toml"))


def load_scenario(name_or_path: str | Path) -> Scenario:
    """A shipped scenario by name, or a scenario loaded from a TOML file path.

    Raises
    ------
    ValueError
        Unknown name, missing file, invalid TOML, or invalid content (the message names
        the file and the field).
    """
    key = str(name_or_path)
    packaged = resources.files("quadbase") / _PACKAGE_DIR / f"{key}.toml"
    if "/" not in key and "\\" not in key and packaged.is_file():
        return _parse(packaged.read_text(encoding="utf-8"), f"{key}.toml", key,
                      str(resources.files("quadbase") / _PACKAGE_DIR))
    path = Path(key)
    if path.suffix == ".toml" or path.exists():
        try:
            text = path.read_text(encoding="utf-8")
        except FileNotFoundError:
            raise ValueError(f"scenario file {key!r} not found") from None
        return _parse(text, key, path.stem, str(path.parent))
    raise ValueError(
        f"unknown scenario {key!r}: use one of {shipped_scenarios()} or a .toml path")


def parse_scenario(text: str, source: str = "<string>") -> Scenario:
    """A scenario from TOML text; ``source`` names it in error messages."""
    return _parse(text, source, Path(source).stem)


def _parse(text: str, source: str, default_name: str, folder: str | None = None
           ) -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"scenario file {source!r} is not valid TOML: {exc}") from None
    try:
        return scenario_from_dict(data, default_name=default_name, source=source,
                                  folder=folder)
    except ValueError as exc:
        raise ValueError(f"{source}: {exc}") from None


def scenario_from_dict(data: Mapping[str, Any], default_name: str = "custom",
                       source: str = "<dict>", folder: str | None = None) -> Scenario:
    """Build a :class:`Scenario` from plain data (the TOML layout); errors name the field.

    ``folder`` is where relative paths in it (a mission ``file``) are resolved from."""
    unknown = sorted(set(data) - _TOP_KEYS)
    if unknown:
        raise ValueError(f"unknown field(s) {unknown}; known: {sorted(_TOP_KEYS)}")
    duration = _number("duration_s", _require(data, "duration_s"))
    if duration <= 0.0:
        raise ValueError(f"duration_s: must be > 0, got {duration!r}")
    kind = _choice("input", data.get("input", "setpoint"), INPUTS)
    start, altitude0 = _start(data)
    mode = _optional_str(data, "mode")
    if kind == "sticks" and mode is None:
        raise ValueError("mode: required with input = 'sticks'")
    return Scenario(
        name=_optional_str(data, "name") or default_name,
        description=_optional_str(data, "description") or "",
        duration_s=duration, input=kind, tracks=_tracks(data, kind, duration),
        events=_events(data.get("events", []), duration),
        start=start, initial_altitude_m=altitude0, mode=mode,
        airframe=_optional_str(data, "airframe"), gains=_optional_str(data, "gains"),
        environment=_environment(data.get("environment", {})),
        fence=_fence(data["fence"]) if "fence" in data else None,
        source=source, folder=folder, gps_realistic=_flag(data, "gps_realistic"),
        log_sensors=_flag(data, "log_sensors"))


def _tracks(data: Mapping[str, Any], kind: str, duration: float) -> tuple[Track, ...]:
    channels = data.get("channels", {})
    if kind == "events":
        if channels:
            raise ValueError("channels: not allowed with input = 'events' (the events "
                             "command the flight)")
        return ()
    if not isinstance(channels, Mapping) or not channels:
        raise ValueError("channels: must be a table with at least one channel")
    allowed = SETPOINT_CHANNELS if kind == "setpoint" else STICK_CHANNELS
    for name in channels:
        if name not in allowed:
            raise ValueError(f"channels.{name}: unknown channel for input = {kind!r}; "
                             f"use one of {list(allowed)}")
    return tuple(_track(name, channels[name], kind, duration)
                 for name in allowed if name in channels)


def _table(where: str, spec: Any, keys: frozenset[str]) -> Mapping[str, Any]:
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: must be a table, got {spec!r}")
    unknown = sorted(set(spec) - keys)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}; known: {sorted(keys)}")
    return spec


def _environment(spec: Any) -> Environment:
    spec = _table("environment", spec, _ENVIRONMENT_KEYS)
    wind = _number("environment.wind_m_s", spec.get("wind_m_s", 0.0))
    if wind < 0.0:
        raise ValueError(f"environment.wind_m_s: must be >= 0, got {wind!r}")
    return Environment(
        wind_m_s=wind,
        wind_from_deg=_number("environment.wind_from_deg", spec.get("wind_from_deg", 0.0)),
        turbulence=cast(Turbulence, _choice("environment.turbulence",
                                            spec.get("turbulence", "none"),
                                            TURBULENCE_LEVELS)))


def _fence(spec: Any) -> Fence:
    spec = _table("fence", spec, _FENCE_KEYS)
    radius = max_alt = None
    if "radius_m" in spec:
        radius = _positive("fence.radius_m", spec["radius_m"])
    if "max_altitude_m" in spec:
        max_alt = _positive("fence.max_altitude_m", spec["max_altitude_m"])
    polygon: tuple[tuple[float, float], ...] = ()
    if "polygon" in spec:
        polygon = tuple((p[0], p[1]) for p in _points("fence.polygon", spec["polygon"], 2))
        if len(polygon) < 3:
            raise ValueError(f"fence.polygon: needs at least 3 [north_m, east_m] "
                             f"vertices, got {len(polygon)}")
    action = _choice("fence.action", spec.get("action", "rtl"), FENCE_ACTIONS)
    if radius is None and max_alt is None and not polygon:
        raise ValueError("fence: give radius_m, max_altitude_m or polygon")
    return Fence(radius_m=radius, max_altitude_m=max_alt, polygon_ned_m=polygon,
                 action=action)


def _points(where: str, spec: Any, size: int) -> tuple[tuple[float, ...], ...]:
    """A non-empty list of ``size``-number lists, each finite."""
    if not isinstance(spec, list) or not spec:
        raise ValueError(f"{where}: must be a non-empty list of {size}-number lists")
    out = []
    for k, point in enumerate(spec):
        if not isinstance(point, list) or len(point) != size:
            raise ValueError(f"{where}[{k}]: must be a list of {size} numbers, got {point!r}")
        out.append(tuple(_number(f"{where}[{k}]", v) for v in point))
    return tuple(out)


def _flag(data: Mapping[str, Any], key: str) -> bool:
    value = data.get(key, False)
    if not isinstance(value, bool):
        raise ValueError(f"{key}: must be true or false, got {value!r}")
    return value


def _start(data: Mapping[str, Any]) -> tuple[str, float]:
    start = _choice("start", data.get("start", "ground"), STARTS)
    if start == "ground":
        if "initial_altitude_m" in data:
            raise ValueError("initial_altitude_m: only allowed with start = 'hover'")
        return start, 0.0
    altitude = _number("initial_altitude_m", _require(data, "initial_altitude_m"))
    if altitude <= 0.0:
        raise ValueError(f"initial_altitude_m: must be > 0 with start = 'hover', "
                         f"got {altitude!r}")
    return start, altitude


def _track(name: str, spec: Any, kind: str, duration: float) -> Track:
    where = f"channels.{name}"
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: must be a table with 'points'")
    unknown = sorted(set(spec) - _CHANNEL_KEYS)
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown}")
    interp = _choice(f"{where}.interp", spec.get("interp", "step"), INTERPOLATIONS)
    points = spec.get("points")
    if not isinstance(points, list) or not points:
        raise ValueError(f"{where}.points: must be a non-empty list of [t_s, value]")
    times: list[float] = []
    values: list[float] = []
    for k, point in enumerate(points):
        field_name = f"{where}.points[{k}]"
        if not isinstance(point, list) or len(point) != 2:
            raise ValueError(f"{field_name}: must be [t_s, value], got {point!r}")
        t = _number(f"{field_name} time", point[0])
        v = _number(f"{field_name} value", point[1])
        _check_time(field_name, t, times[-1] if times else None, interp, duration)
        _check_range(field_name, name, kind, v)
        times.append(t)
        values.append(v)
    measure_at = None
    if "measure_at_s" in spec:
        measure_at = _number(f"{where}.measure_at_s", spec["measure_at_s"])
        if not 0.0 <= measure_at < duration:
            raise ValueError(f"{where}.measure_at_s: {measure_at!r} s outside "
                             f"[0, duration_s = {duration!r})")
        if not any(times[k] >= measure_at and values[k] != values[k - 1]
                   for k in range(1, len(times))):
            raise ValueError(f"{where}.measure_at_s: no set-point change at or after "
                             f"{measure_at!r} s")
    return Track(name=name, times_s=tuple(times), values=tuple(values), interp=interp,
                 measure_at_s=measure_at)


def _check_time(where: str, t: float, previous: float | None, interp: str,
                duration: float) -> None:
    if t < 0.0 or t > duration:
        raise ValueError(f"{where}: time {t!r} s outside [0, duration_s = {duration!r}]")
    if previous is None:
        return
    if t < previous or (interp == "step" and t == previous):
        order = "strictly increasing" if interp == "step" else "non-decreasing"
        raise ValueError(f"{where}: times must be {order} ({t!r} after {previous!r})")


def _check_range(where: str, channel: str, kind: str, value: float) -> None:
    if kind == "setpoint":
        if channel == "altitude" and value < 0.0:
            raise ValueError(f"{where}: altitude must be >= 0 m, got {value!r}")
        if channel in ("roll", "pitch") and abs(value) > MAX_TILT_DEG:
            raise ValueError(f"{where}: {channel} {value!r} deg beyond "
                             f"+-{MAX_TILT_DEG:g} deg")
        return
    low = 0.0 if channel == "throttle" else -1.0
    if not low <= value <= 1.0:
        raise ValueError(f"{where}: {channel} stick {value!r} outside [{low:g}, 1]")


def _events(specs: Any, duration: float) -> tuple[Event, ...]:
    if not isinstance(specs, list):
        raise ValueError("events: must be an array of tables ([[events]])")
    events: list[Event] = []
    for k, spec in enumerate(specs):
        event = _event(f"events[{k}]", spec, duration)
        if events and event.t_s < events[-1].t_s:
            raise ValueError(f"events[{k}].t_s: events must be in time order "
                             f"({event.t_s!r} after {events[-1].t_s!r})")
        events.append(event)
    return tuple(events)


def _event(where: str, spec: Any, duration: float) -> Event:
    if not isinstance(spec, Mapping):
        raise ValueError(f"{where}: must be a table")
    action = _choice(f"{where}.action", _require(spec, "action", where), EVENT_ACTIONS)
    unknown = sorted(set(spec) - {"t_s", "action"} - _EVENT_KEYS[action])
    if unknown:
        raise ValueError(f"{where}: unknown field(s) {unknown} for action {action!r}")
    t = _number(f"{where}.t_s", _require(spec, "t_s", where))
    if not 0.0 <= t < duration:
        raise ValueError(f"{where}.t_s: {t!r} s outside [0, duration_s = {duration!r})")
    if action == "takeoff":
        altitude = _number(f"{where}.altitude_m", _require(spec, "altitude_m", where))
        if altitude < 0.0:
            raise ValueError(f"{where}.altitude_m: must be >= 0, got {altitude!r}")
        return Event(t_s=t, action=action, altitude_m=altitude)
    if action == "mode":
        name = _require(spec, "name", where)
        if not isinstance(name, str) or not name:
            raise ValueError(f"{where}.name: must be a non-empty string, got {name!r}")
        return Event(t_s=t, action=action, name=name)
    if action == "goto":
        return _goto(where, spec, t)
    if action == "mission":
        return _mission(where, spec, t)
    if action == "fault":
        fault = _require(spec, "fault", where)
        if not isinstance(fault, Mapping):
            raise ValueError(f"{where}.fault: must be a table, got {fault!r}")
        try:
            fault_from_dict(fault)
        except (TypeError, ValueError) as exc:
            raise ValueError(f"{where}.fault.{exc}" if _names_field(exc)
                             else f"{where}.fault: {exc}") from None
        return Event(t_s=t, action=action, fault=dict(fault))
    return Event(t_s=t, action=action)


def _goto(where: str, spec: Mapping[str, Any], t: float) -> Event:
    local = [k for k in ("north_m", "east_m") if k in spec]
    wgs84 = [k for k in ("lat_deg", "lon_deg") if k in spec]
    if local and wgs84:
        raise ValueError(f"{where}: give north_m/east_m or lat_deg/lon_deg, not both")
    if len(local) != 2 and len(wgs84) != 2:
        raise ValueError(f"{where}: give both north_m and east_m (or lat_deg and lon_deg)")
    fields: dict[str, Any] = {k: _number(f"{where}.{k}", spec[k]) for k in local + wgs84}
    if wgs84 and abs(fields["lat_deg"]) > 90.0:
        raise ValueError(f"{where}.lat_deg: {fields['lat_deg']!r} beyond +-90 deg")
    if wgs84 and abs(fields["lon_deg"]) > 180.0:
        raise ValueError(f"{where}.lon_deg: {fields['lon_deg']!r} beyond +-180 deg")
    altitude = _number(f"{where}.altitude_m", _require(spec, "altitude_m", where))
    if altitude < 0.0:
        raise ValueError(f"{where}.altitude_m: must be >= 0 (above home), got {altitude!r}")
    if "yaw_deg" in spec:
        fields["yaw_deg"] = _number(f"{where}.yaw_deg", spec["yaw_deg"])
    for key in ("speed_m_s", "acceptance_radius_m"):
        if key in spec:
            fields[key] = _positive(f"{where}.{key}", spec[key])
    return Event(t_s=t, action="goto", altitude_m=altitude, **fields)


def _mission(where: str, spec: Mapping[str, Any], t: float) -> Event:
    if ("waypoints" in spec) == ("file" in spec):
        raise ValueError(f"{where}: give waypoints or file (one of them)")
    fields: dict[str, Any] = {}
    if "waypoints" in spec:
        points = _points(f"{where}.waypoints", spec["waypoints"], 3)
        for k, (_, _, altitude) in enumerate(points):
            if altitude < 0.0:
                raise ValueError(f"{where}.waypoints[{k}]: altitude must be >= 0 "
                                 f"(above home), got {altitude!r}")
        fields["waypoints"] = tuple((n, e, a) for n, e, a in points)
    else:
        path = spec["file"]
        if not isinstance(path, str) or not path.strip():
            raise ValueError(f"{where}.file: must be a non-empty path string, got {path!r}")
        fields["file"] = path
    for key in ("speed_m_s", "acceptance_radius_m"):
        if key in spec:
            fields[key] = _positive(f"{where}.{key}", spec[key])
    rtl = spec.get("rtl", False)
    if not isinstance(rtl, bool):
        raise ValueError(f"{where}.rtl: must be true or false, got {rtl!r}")
    return Event(t_s=t, action="mission", rtl=rtl, **fields)


def is_navigation_mode(name: str) -> bool:
    """Does the mode name select LOITER, POSHOLD, AUTO or RTL?"""
    return navigation_mode(name) is not None


# Field helpers -----------------------------------------------------------------------

def _names_field(exc: Exception) -> bool:
    """Does a fault's error start with the name of its field (``efficiency: ...``)?"""
    head = str(exc).split(":", 1)[0]
    return head.isidentifier()


def _require(data: Mapping[str, Any], key: str, where: str = "") -> Any:
    if key not in data:
        raise ValueError(f"{where + '.' if where else ''}{key}: missing")
    return data[key]


def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return value


def _positive(name: str, value: Any) -> float:
    value = _number(name, value)
    if value <= 0.0:
        raise ValueError(f"{name}: must be > 0, got {value!r}")
    return value


def _choice(name: str, value: Any, options: tuple[str, ...]) -> str:
    if value not in options:
        raise ValueError(f"{name}: unknown value {value!r}; use one of {list(options)}")
    return value


def _optional_str(data: Mapping[str, Any], key: str) -> str | None:
    value = data.get(key)
    if value is not None and not isinstance(value, str):
        raise ValueError(f"{key}: must be a string, got {value!r}")
    return value

