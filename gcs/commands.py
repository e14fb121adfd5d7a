"""Command sequencing, mode names and parameter checks of the ground station (pure core).

Nothing here sends or reads anything: the link shell (:mod:`gcs.link`) feeds these
objects with what arrived and the time, and does what they say.

- :class:`CommandRetry`: the MAVLink command protocol's retry rules as a small state
  machine. A COMMAND_LONG is sent with ``confirmation`` 0; with no COMMAND_ACK within
  ``interval_s`` it is sent again with ``confirmation`` incremented, up to ``retries``
  more times; an ack ``IN_PROGRESS`` stops the resending and extends the wait by
  ``progress_timeout_s`` (each further IN_PROGRESS extends it again); any other ack
  ends it. With no final ack in time the outcome is a time-out.
- :class:`ModeTable`: flight-mode number <-> name, case-insensitive, with an error listing
  the known names: :data:`ARDUCOPTER` (ArduCopter's numbers, which the flight controller
  of this project uses by default) and :data:`PX4` (PX4's custom modes and pymavlink's
  names for them, ArduCopter's names taken as aliases, for a vehicle whose heartbeat says
  PX4). A take-off is no ArduCopter mode: the vehicle reports GUIDED while it climbs and
  EXTENDED_SYS_STATE's landed state TAKEOFF (:attr:`gcs.state.TelemetryState.activity`);
  NAV_TAKEOFF starts one. PX4 has a TAKEOFF mode (AUTO.TAKEOFF).
- Parameters: name checks (MAVLink param ids are at most 16 ASCII characters), value
  parsing (a number; infinities allowed, NaN never), the wire encoding of integer
  parameters (C cast or byte-wise), whether an echoed value is the one sent (float32
  rounding), and the parameter file format (``NAME VALUE`` lines, ``#`` comments, as
  MAVProxy writes).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from enum import Enum
from typing import Any

import numpy as np

from quadbase.px4_modes import px4_custom_mode, split_px4_custom_mode

__all__ = [
    "ARDUCOPTER", "ARDUCOPTER_MODES", "PX4", "PX4_ALIASES", "PX4_MODES", "PX4_VEHICLE_MODES",
    "VEHICLE_MODES", "MAV_RESULT_NAMES", "CommandOutcome",
    "CommandRetry",
    "ModeTable", "ParamFileError", "ParamValueError", "UnknownModeError", "WaitCondition",
    "check_param_name", "decode_param_value", "echo_matches", "encode_param_value",
    "format_param_file", "format_value", "is_integer_type", "parse_param_file",
    "parse_param_value", "px4_custom_mode", "result_name",
]

MAV_RESULT_ACCEPTED = 0
MAV_RESULT_IN_PROGRESS = 5
MAV_RESULT_NAMES: dict[int, str] = {
    0: "ACCEPTED", 1: "TEMPORARILY_REJECTED", 2: "DENIED", 3: "UNSUPPORTED", 4: "FAILED",
    5: "IN_PROGRESS", 6: "CANCELLED", 7: "COMMAND_LONG_ONLY", 8: "COMMAND_INT_ONLY",
    9: "COMMAND_UNSUPPORTED_MAV_FRAME",
}
"""MAV_RESULT values (MAVLink common.xml) and their names."""

ARDUCOPTER_MODES: dict[int, str] = {
    0: "STABILIZE", 1: "ACRO", 2: "ALT_HOLD", 3: "AUTO", 4: "GUIDED", 5: "LOITER", 6: "RTL",
    7: "CIRCLE", 9: "LAND", 11: "DRIFT", 13: "SPORT", 14: "FLIP",
    15: "AUTOTUNE", 16: "POSHOLD", 17: "BRAKE", 18: "THROW", 19: "AVOID_ADSB",
    20: "GUIDED_NOGPS", 21: "SMART_RTL",
    25: "SYSTEMID",
}
"""ArduCopter's custom-mode numbers (ArduPilot Copter ``mode.h``; 8, 10 and 12 are unused
there). ArduCopter has no TAKEOFF mode: it takes off in GUIDED on NAV_TAKEOFF, and so
does this project's flight controller."""

_PARAM_ID_LEN = 16
# MAV_PARAM_TYPE (common.xml): 1 UINT8 ... 6 INT32, 9 REAL32.
_INT_TYPES: dict[int, type[np.integer]] = {
    1: np.uint8, 2: np.int8, 3: np.uint16, 4: np.int16, 5: np.uint32, 6: np.int32}
_FLOAT32_REL_TOL = 1e-6


def result_name(result: int) -> str:
    """``MAV_RESULT`` name of ``result`` (``"RESULT_<n>"`` for an unknown number)."""
    return MAV_RESULT_NAMES.get(int(result), f"RESULT_{int(result)}")


# ------------------------------------------------------------------ command retries
class RetryPhase(Enum):
    """Where a :class:`CommandRetry` is."""

    IDLE = "idle"
    WAITING = "waiting"
    IN_PROGRESS = "in progress"
    DONE = "done"


@dataclass(frozen=True)
class CommandOutcome:
    """How a command ended.

    Attributes
    ----------
    command : int
        ``MAV_CMD`` number.
    result : int or None
        ``MAV_RESULT`` of the final ack; None when it timed out.
    attempts : int
        How many times the command was sent.
    elapsed_s : float
        Time from the first send to the end [s].
    """

    command: int
    result: int | None
    attempts: int
    elapsed_s: float

    @property
    def accepted(self) -> bool:
        """True when the vehicle acked ACCEPTED."""
        return self.result == MAV_RESULT_ACCEPTED

    @property
    def timed_out(self) -> bool:
        """True when no final ack came."""
        return self.result is None

    @property
    def name(self) -> str:
        """``MAV_RESULT`` name, or ``"TIMEOUT"``."""
        return "TIMEOUT" if self.result is None else result_name(self.result)


class CommandRetry:
    """The send/resend/ack state machine of one COMMAND_LONG.

    Parameters
    ----------
    command : int
        ``MAV_CMD`` number (acks for other commands are ignored).
    retries : int
        Resends after the first send when no ack comes (>= 0).
    interval_s : float
        Wait for an ack after each send before resending [s] (> 0).
    progress_timeout_s : float
        How long an IN_PROGRESS ack extends the wait [s] (> 0).
    """

    def __init__(self, command: int, *, retries: int = 3, interval_s: float = 1.0,
                 progress_timeout_s: float = 10.0) -> None:
        if not isinstance(retries, int) or isinstance(retries, bool) or retries < 0:
            raise ValueError(f"retries: must be an integer >= 0, got {retries!r}")
        for name, v in (("interval_s", interval_s), ("progress_timeout_s", progress_timeout_s)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}: must be a finite number > 0, got {v!r}")
        self.command = int(command)
        self.retries = retries
        self.interval_s = float(interval_s)
        self.progress_timeout_s = float(progress_timeout_s)
        self.reset()

    def reset(self) -> None:
        """Back to before the first send."""
        self.phase = RetryPhase.IDLE
        self.attempts = 0
        self._t0 = 0.0
        self._deadline = 0.0
        self.outcome: CommandOutcome | None = None

    @property
    def done(self) -> bool:
        """True once the command has an outcome."""
        return self.phase is RetryPhase.DONE

    def start(self, now_s: float) -> int:
        """First send at ``now_s`` [s]; returns the ``confirmation`` to send (0)."""
        if self.phase is not RetryPhase.IDLE:
            raise ValueError("start: the command was already started (call reset first)")
        self._t0 = now_s
        return self._send(now_s)

    def _send(self, now_s: float) -> int:
        self.phase = RetryPhase.WAITING
        self.attempts += 1
        self._deadline = now_s + self.interval_s
        return self.attempts - 1

    def _finish(self, result: int | None, now_s: float) -> None:
        self.phase = RetryPhase.DONE
        self.outcome = CommandOutcome(self.command, result, self.attempts, now_s - self._t0)

    def on_ack(self, command: int, result: int, now_s: float) -> None:
        """Feed a COMMAND_ACK received at ``now_s`` [s]."""
        if (self.phase not in (RetryPhase.WAITING, RetryPhase.IN_PROGRESS)
                or int(command) != self.command):
            return
        if int(result) == MAV_RESULT_IN_PROGRESS:
            self.phase = RetryPhase.IN_PROGRESS
            self._deadline = now_s + self.progress_timeout_s
            return
        self._finish(int(result), now_s)

    def tick(self, now_s: float) -> int | None:
        """Advance to ``now_s`` [s]: the ``confirmation`` to resend now, or None."""
        if self.phase in (RetryPhase.IDLE, RetryPhase.DONE) or now_s < self._deadline:
            return None
        if self.phase is RetryPhase.WAITING and self.attempts <= self.retries:
            return self._send(now_s)
        self._finish(None, now_s)
        return None

    def next_event_s(self) -> float | None:
        """When :meth:`tick` next has something to do [s] (None when idle or done)."""
        return None if self.phase in (RetryPhase.IDLE, RetryPhase.DONE) else self._deadline


# ------------------------------------------------------------------ flight modes
class UnknownModeError(ValueError):
    """A mode name or number the table does not know."""


@dataclass(frozen=True)
class ModeTable:
    """Flight-mode number <-> name.

    Parameters
    ----------
    modes : tuple of (int, str)
        ``(custom_mode, NAME)`` pairs; names upper case and unique.
    accepted : tuple of str or None
        The names the vehicle takes in DO_SET_MODE (`number` refuses the others, with
        this list); None: every name of ``modes``.
    aliases : tuple of (str, tuple of int)
        Other names the vehicle takes, each with the ``custom_mode`` numbers it covers
        (the first is the one asked for; the others count as that mode when the
        heartbeat shows them): ArduCopter's names on a PX4 vehicle.
    px4 : bool
        The numbers are PX4's (custom_mode = main_mode << 16 | sub_mode << 24), which
        DO_SET_MODE carries as main mode (param2) and sub-mode (param3).
    """

    modes: tuple[tuple[int, str], ...]
    accepted: tuple[str, ...] | None = None
    aliases: tuple[tuple[str, tuple[int, ...]], ...] = ()
    px4: bool = False

    @classmethod
    def from_mapping(cls, mapping: Mapping[int, str],
                     accepted: tuple[str, ...] | None = None) -> ModeTable:
        """Build from ``{number: name}`` (names are upper-cased), taking only the names
        ``accepted`` (all when None) in `number`."""
        pairs = tuple(sorted((int(k), str(v).upper()) for k, v in mapping.items()))
        names = [n for _, n in pairs]
        if len(set(names)) != len(names):
            raise ValueError(f"modes: duplicate names in {names}")
        if accepted is not None and not set(accepted) <= set(names):
            raise ValueError(f"accepted: {sorted(set(accepted) - set(names))} not in {names}")
        return cls(pairs, accepted)

    def name(self, number: int | None) -> str | None:
        """The name of mode ``number`` (``"MODE_<n>"`` when unknown, None for None)."""
        if number is None:
            return None
        for k, n in self.modes:
            if k == number:
                return n
        return f"MODE_{int(number)}"

    @property
    def offered(self) -> tuple[str, ...]:
        """The names the vehicle takes (:attr:`accepted`, else every name)."""
        return self.accepted if self.accepted is not None else tuple(n for _, n in self.modes)

    def _numbers(self, key: str) -> tuple[int, ...]:
        for k, n in self.modes:
            if n == key and n in self.offered:
                return (k,)
        for alias, numbers in self.aliases:
            if alias == key:
                return numbers
        return ()

    def number(self, name: str) -> int:
        """The number of mode ``name`` (case-insensitive; an alias gives its first
        number; a plain number is accepted).

        Raises
        ------
        UnknownModeError
            With the list of known names.
        """
        key = str(name).strip().upper()
        numbers = self._numbers(key)
        if numbers:
            return numbers[0]
        if key.isdigit():
            return int(key)
        known = ", ".join(self.offered) + (
            f"; also {', '.join(a for a, _ in self.aliases)}" if self.aliases else "")
        raise UnknownModeError(f"unknown mode {name!r} (this vehicle flies: {known})")

    def covers(self, name: str, number: int | None) -> bool:
        """True when the heartbeat's ``number`` is mode ``name`` (or one of the modes
        the alias ``name`` stands for); False for an unknown name or None."""
        if number is None:
            return False
        key = str(name).strip().upper()
        numbers = self._numbers(key) or ((int(key),) if key.isdigit() else ())
        return int(number) in numbers

    def aliases_of(self, name: str) -> tuple[str, ...]:
        """The aliases that ask for mode ``name`` (their first number is its number)."""
        numbers = self._numbers(str(name).strip().upper())
        return tuple(a for a, nums in self.aliases if numbers and nums[0] == numbers[0])

    def set_mode_params(self, number: int) -> tuple[int, int]:
        """DO_SET_MODE's param2 and param3 for mode ``number``: PX4's (main mode,
        sub-mode), else (the number, 0)."""
        if self.px4:
            return split_px4_custom_mode(int(number))
        return int(number), 0


VEHICLE_MODES = ("STABILIZE", "ALT_HOLD", "GUIDED", "LAND", "AUTO", "LOITER", "RTL",
                 "POSHOLD", "AUTOTUNE",
                 "SYSTEMID")
"""The modes this project's flight controller takes in DO_SET_MODE (its commander's
`firmware_py.commander_types.FlightMode` on the wire; a test holds the two together):
ArduCopter's names and numbers (AUTO 3, LOITER 5, RTL 6, POSHOLD 16 the navigation ones)."""

ARDUCOPTER = ModeTable.from_mapping(ARDUCOPTER_MODES, accepted=VEHICLE_MODES)
"""The default table: what this project's flight controller reports (every ArduCopter
name shown, its own modes taken)."""


PX4_MODES: dict[str, tuple[int, int]] = {
    "MANUAL": (1, 0), "ALTCTL": (2, 0), "POSCTL": (3, 0), "TAKEOFF": (4, 2),
    "LOITER": (4, 3), "MISSION": (4, 4), "RTL": (4, 5), "LAND": (4, 6), "RTGS": (4, 7),
    "FOLLOWME": (4, 8), "ACRO": (5, 0), "OFFBOARD": (6, 0), "STABILIZED": (7, 0),
    "RATTITUDE": (8, 0),
}
"""PX4's mode names as pymavlink names them (``mavutil.px4_map``, ``interpret_px4_mode``)
-> (main mode, sub-mode) of PX4's ``px4_custom_mode.h``; LOITER is AUTO.LOITER (Hold)."""
PX4_VEHICLE_MODES = ("STABILIZED", "ALTCTL", "POSCTL", "LOITER", "MISSION", "RTL", "LAND",
                     "OFFBOARD")
"""The PX4 modes this project's flight controller takes with its PX4 personality and
reports back as asked (`firmware_py.autopilot_identity`; a test holds the two together).
It also takes MANUAL, flown and reported as STABILIZED, so not offered here, and
AUTO.TAKEOFF: a take-off is asked for with NAV_TAKEOFF (``quad-gcs takeoff``), which it
flies as AUTO.TAKEOFF; the heartbeat names it TAKEOFF, ``mode TAKEOFF`` is refused."""
PX4_ALIASES: dict[str, tuple[str, ...]] = {
    "STABILIZE": ("STABILIZED", "MANUAL"), "ALT_HOLD": ("ALTCTL",), "POSHOLD": ("POSCTL",),
    "GUIDED": ("LOITER", "OFFBOARD"), "AUTO": ("MISSION",),
}
"""ArduCopter's names on a PX4 vehicle -> the PX4 modes the flight controller flies them
as (the first is asked for). ArduCopter's LOITER is no alias: LOITER is PX4's Hold there
(ArduCopter's stick-steered LOITER is PX4's POSCTL, which POSHOLD names); RTL and LAND are
the same names."""


def _px4_table() -> ModeTable:
    numbers = {name: px4_custom_mode(*pair) for name, pair in PX4_MODES.items()}
    table = ModeTable.from_mapping({n: name for name, n in numbers.items()},
                                   accepted=PX4_VEHICLE_MODES)
    aliases = tuple((alias, tuple(numbers[m] for m in modes))
                    for alias, modes in PX4_ALIASES.items())
    return ModeTable(table.modes, table.accepted, aliases, px4=True)


PX4 = _px4_table()
"""The table of a vehicle whose heartbeat says MAV_AUTOPILOT_PX4."""


# ------------------------------------------------------------------ parameters
class ParamValueError(ValueError):
    """A parameter name or value that cannot be sent."""


class ParamFileError(ValueError):
    """A malformed parameter file line."""


def check_param_name(name: str) -> str:
    """The MAVLink param id for ``name`` (upper case), or ParamValueError why not."""
    text = str(name).strip()
    if not text:
        raise ParamValueError("parameter name is empty")
    if len(text) > _PARAM_ID_LEN:
        raise ParamValueError(f"parameter name {text!r} is longer than {_PARAM_ID_LEN} characters")
    if not all(c.isascii() and (c.isalnum() or c == "_") for c in text):
        raise ParamValueError(f"parameter name {text!r}: only letters, digits and '_' allowed")
    return text.upper()


def parse_param_value(text: str) -> float:
    """A number from ``text`` (``"4.3"``, ``"1e-3"``, ``"7"``, ``"inf"``; never NaN)."""
    try:
        value = float(str(text).strip())
    except ValueError:
        raise ParamValueError(f"parameter value {text!r} is not a number") from None
    if math.isnan(value):
        raise ParamValueError(f"parameter value {text!r} is not a number")
    return value


def is_integer_type(param_type: int) -> bool:
    """True for the integer ``MAV_PARAM_TYPE`` values (1..6)."""
    return int(param_type) in _INT_TYPES


def encode_param_value(value: float, param_type: int, *, bytewise: bool) -> float:
    """The float put in PARAM_SET.param_value for ``value`` of type ``param_type``.

    Integer types are either C-cast to float (ArduPilot) or, ``bytewise``, their bytes
    stored in the float (the MAVLink standard, PX4).

    Raises
    ------
    ParamValueError
        An integer type given a non-integer or out-of-range value.
    """
    dtype = _INT_TYPES.get(int(param_type))
    if dtype is None:
        return float(np.float32(value))
    info = np.iinfo(dtype)
    if not math.isfinite(value) or value != int(value) or not info.min <= value <= info.max:
        raise ParamValueError(
            f"value {format_value(value)} does not fit an integer parameter "
            f"({info.min}..{info.max})")
    if not bytewise:
        return float(value)
    raw = np.zeros(1, dtype=np.uint32)
    raw.view(np.uint8)[:np.dtype(dtype).itemsize] = np.array([int(value)], dtype=dtype).view(
        np.uint8)
    return float(raw.view(np.float32)[0])


def decode_param_value(raw: float, param_type: int, *, bytewise: bool) -> float:
    """The parameter value from PARAM_VALUE.param_value (inverse of the encoding)."""
    dtype = _INT_TYPES.get(int(param_type))
    if dtype is None or not bytewise:
        return float(raw)
    data = np.array([raw], dtype=np.float32).view(np.uint8)
    return float(data[:np.dtype(dtype).itemsize].view(dtype)[0])


def echo_matches(sent: float, echoed: float, param_type: int) -> bool:
    """True when the echoed value is the value sent, up to float32 rounding."""
    if is_integer_type(param_type):
        return round(sent) == round(echoed)
    sent32 = float(np.float32(sent))
    return math.isclose(sent32, echoed, rel_tol=_FLOAT32_REL_TOL, abs_tol=1e-30)


def format_value(value: float) -> str:
    """A parameter value as a person writes it (``4.3``, ``7``, ``1e-06``)."""
    if float(value).is_integer() and abs(value) < 1e15:
        return str(int(value))
    return f"{float(np.float32(value)):.7g}"


def format_param_file(params: Iterable[tuple[str, float]]) -> str:
    """``NAME VALUE`` lines, sorted by name, ending with a newline."""
    lines = [f"{name:<16} {format_value(value)}" for name, value in sorted(params)]
    return "\n".join(lines) + ("\n" if lines else "")


def parse_param_file(text: str) -> list[tuple[str, float]]:
    """``(NAME, value)`` pairs of a parameter file.

    Lines are ``NAME VALUE`` or ``NAME,VALUE`` (MAVProxy and Mission Planner); blank
    lines and ``#`` comments are skipped; extra columns (e.g. a type) are ignored.

    Raises
    ------
    ParamFileError
        Naming the line number and the problem; also for a name given twice.
    """
    out: list[tuple[str, float]] = []
    seen: dict[str, int] = {}
    for number, line in enumerate(text.splitlines(), start=1):
        body = line.split("#", 1)[0].replace(",", " ").split()
        if not body:
            continue
        if len(body) < 2:
            raise ParamFileError(f"line {number}: expected NAME VALUE, got {line.strip()!r}")
        try:
            name = check_param_name(body[0])
            value = parse_param_value(body[1])
        except ParamValueError as exc:
            raise ParamFileError(f"line {number}: {exc}") from None
        if name in seen:
            raise ParamFileError(f"line {number}: {name} already set on line {seen[name]}")
        seen[name] = number
        out.append((name, value))
    return out


# ------------------------------------------------------------------ wait conditions
@dataclass(frozen=True)
class WaitCondition:
    """What ``wait`` waits for; every given part must hold at once.

    Attributes
    ----------
    alt_m : float or None
        Height above home to reach [m].
    within_m : float
        Tolerance on ``alt_m`` [m] (> 0).
    landed : bool
        The vehicle reports ON_GROUND (EXTENDED_SYS_STATE), or is disarmed when it does
        not send its landed state.
    armed : bool or None
        The armed flag of the heartbeat (True armed, False disarmed).
    mode : str or None
        Mode name (case-insensitive).
    """

    alt_m: float | None = None
    within_m: float = 0.5
    landed: bool = False
    armed: bool | None = None
    mode: str | None = None

    def __post_init__(self) -> None:
        if self.alt_m is not None and not math.isfinite(self.alt_m):
            raise ValueError(f"alt: must be finite, got {self.alt_m!r}")
        if not (math.isfinite(self.within_m) and self.within_m > 0):
            raise ValueError(f"within: must be a finite number > 0, got {self.within_m!r}")
        if self.alt_m is None and not self.landed and self.armed is None and self.mode is None:
            raise ValueError("nothing to wait for: give --alt, --landed, --armed, "
                             "--disarmed or --mode")

    def unmet(self, state: Any) -> list[str]:
        """What does not hold yet in ``state`` (a :class:`gcs.state.TelemetryState`)."""
        out = []
        if self.alt_m is not None:
            alt = state.altitude_m
            if alt is None or abs(alt - self.alt_m) > self.within_m:
                now = "unknown" if alt is None else f"{alt:.2f} m"
                out.append(f"altitude {now}, want {self.alt_m:g} +- {self.within_m:g} m")
        if self.landed:
            on_ground = state.on_ground if state.on_ground is not None else (
                state.armed is False)
            if not on_ground:
                out.append(f"not landed ({state.landed_name or 'landed state unknown'})")
        if self.armed is not None and state.armed is not self.armed:
            out.append("not armed" if self.armed else "not disarmed")
        if self.mode is not None and not state.in_mode(self.mode):
            out.append(f"mode {state.mode_name}, want {self.mode.upper()}")
        return out

    def met(self, state: Any) -> bool:
        """True when every part holds in ``state``."""
        return not self.unmet(state)
