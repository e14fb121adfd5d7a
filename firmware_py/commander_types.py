"""The commander's vocabulary: modes, states, results, its parameters, inputs and output.

Typed values shared by :mod:`firmware_py.commander` (the state machine) and the modules
that talk to it (the control loop, the ground-station link, the parameter table). Pure:
dataclasses and enums, no I/O.
"""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from enum import IntEnum
from typing import Any

from quadbase.units import param as _param

__all__ = [
    "CommandResult",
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

_US_PER_S = 1_000_000


class FlightMode(IntEnum):
    """Flight modes; the value is the mode's number, the name its label.

    The numbers are ArduCopter's (so tools that read our heartbeat with ArduCopter's
    mode map show the right name). TAKEOFF is no mode of ArduCopter, which takes off
    inside GUIDED: its value 12 (unused by ArduCopter, between DRIFT 11 and SPORT 13)
    is only the commander's id, used in parameters (mode bit masks, ``COM_HOLD_MODE``
    choices); on the wire the vehicle reports GUIDED while it takes off
    (:attr:`custom_mode`), and the take-off shows as EXTENDED_SYS_STATE's landed state
    TAKEOFF.
    """

    STABILIZE = 0
    """Sticks -> attitude set-point, throttle stick -> collective thrust."""
    ALT_HOLD = 2
    """Sticks -> attitude; throttle stick -> climb rate, altitude hold when centred."""
    AUTO = 3
    """The stored mission (`firmware_py.navigator`); needs a position estimate."""
    GUIDED = 4
    """Position, velocity, altitude or attitude targets from a ground station,
    companion computer or scenario; stays GUIDED after a take-off (ArduCopter)."""
    LOITER = 5
    """Sticks -> horizontal velocity, centred sticks hold the position; throttle stick
    -> climb rate as in ALT_HOLD. Needs a position estimate."""
    RTL = 6
    """Return to launch: climb to RTL_ALT, fly home, descend and land there, disarm.
    Needs a position estimate."""
    LAND = 9
    """Automatic descent at ``land_descent_rate_m_s`` (holding the horizontal position
    when there is a position estimate), touchdown, auto-disarm; stays LAND after."""
    TAKEOFF = 12
    """Automatic climb to the takeoff target, then GUIDED if the take-off was asked
    for in GUIDED, else ``hold_mode`` (LOITER falls back to ALT_HOLD without a position
    estimate)."""
    AUTOTUNE = 15
    """Entered hovering: twitches each axis of AUTOTUNE_AXES, fits its model and
    retunes its gains, within a safety band (`firmware_py.autotune`); holds with the
    new gains at the end, which a disarm in AUTOTUNE keeps."""
    POSHOLD = 16
    """As LOITER here (ArduCopter's POSHOLD mixes the sticks into the attitude directly;
    this one shapes them into a velocity, so the two fly alike)."""
    SYSTEMID = 25
    """The excitation flight for parameter estimation (`firmware_py.sysid`): chirps and
    doublets (``SID_*``) around the hover of its entry, then ALT_HOLD; entered only
    armed and flying, aborted to ALT_HOLD when the vehicle leaves its band."""

    @property
    def custom_mode(self) -> int:
        """The HEARTBEAT ``custom_mode`` number (ArduCopter's): TAKEOFF reports GUIDED (4)."""
        return 4 if self is FlightMode.TAKEOFF else int(self)

    @classmethod
    def parse(cls, mode: Any) -> FlightMode | None:
        """Return the mode for a member, number or (case-insensitive) name, else None."""
        if isinstance(mode, cls):
            return mode
        if isinstance(mode, numbers.Integral) and not isinstance(mode, bool):
            try:
                return cls(int(mode))
            except ValueError:
                return None
        if isinstance(mode, str):
            return cls.__members__.get(mode.strip().upper())
        return None


_MANUAL_MODES = frozenset({FlightMode.STABILIZE, FlightMode.ALT_HOLD})
_TASK_MODES = frozenset({FlightMode.TAKEOFF, FlightMode.LAND, FlightMode.RTL,
                         FlightMode.AUTO, FlightMode.SYSTEMID})
"""Modes that are no start-up mode (``default_mode``)."""
_POSITION_MODES = frozenset({FlightMode.AUTO, FlightMode.LOITER, FlightMode.RTL,
                             FlightMode.POSHOLD})
"""Modes that need a horizontal position estimate."""
_AUTO_LAND_MODES = frozenset({FlightMode.LAND, FlightMode.RTL, FlightMode.AUTO})
"""Modes that disarm ``land_disarm_delay_s`` after a touchdown."""
_NOT_ARMABLE = frozenset({FlightMode.LAND, FlightMode.RTL, FlightMode.SYSTEMID})
"""Modes in which arming is refused (ArduCopter's LAND and RTL do not allow arming;
SYSTEMID is entered only in flight)."""


class LinkLossAction(IntEnum):
    """What the vehicle does in the air when a link it has seen is lost (the numbers
    are PX4's ``NAV_RCL_ACT`` / ``NAV_DLL_ACT`` codes for the same actions)."""

    WARN = 0
    """Only a status text (PX4 0, "disabled")."""
    HOLD = 1
    """Hold altitude and heading, level, until the link returns or the operator takes
    over by a mode change (PX4 1, "hold")."""
    RTL = 2
    """Hold for ``failsafe_hold_s``, then RTL (LAND without a position estimate)
    (PX4 2, "return")."""
    LAND = 3
    """Hold for ``failsafe_hold_s``, then LAND (PX4 3, "land", after COM_FAIL_ACT_T)."""


class FailureAction(IntEnum):
    """What the vehicle does in the air when the failure detector confirms a motor
    failure or a loss of control (the FD_FAIL_ACT parameter)."""

    DISABLED = 0
    """The detector does not run for these: nothing is reported (impacts still are,
    see ``impact_disarms``)."""
    WARN = 1
    """Only a CRITICAL status text; the mode flies on."""
    DESCEND = 2
    """A CRITICAL status text and a failsafe descent: LAND level at
    ``failure_descent_rate_m_s`` with no heading to hold (only the yaw rate is damped;
    the mixer gives up yaw first when the motors saturate); mode changes other than
    LAND are refused until disarmed."""
    TERMINATE = 3
    """An EMERGENCY status text and the motors stopped at once (PX4's flight
    termination, FD_FAIL_R/P with CBRK_FLIGHTTERM cleared)."""


class VehicleState(IntEnum):
    """Coarse vehicle state."""

    DISARMED = 0
    ARMED = 1
    """Armed on the ground, motors at idle (landed)."""
    FLYING = 2
    LANDING = 3
    """Flying in LAND mode, descending towards touchdown."""

    @property
    def mav_state(self) -> int:
        """MAVLink ``MAV_STATE`` for the heartbeat: STANDBY (3) disarmed, else ACTIVE (4)."""
        return 3 if self is VehicleState.DISARMED else 4


_TRANSITIONS = frozenset({
    (VehicleState.DISARMED, VehicleState.ARMED),
    (VehicleState.ARMED, VehicleState.FLYING),
    (VehicleState.ARMED, VehicleState.LANDING),
    (VehicleState.ARMED, VehicleState.DISARMED),
    (VehicleState.FLYING, VehicleState.LANDING),
    (VehicleState.LANDING, VehicleState.FLYING),
    (VehicleState.FLYING, VehicleState.ARMED),
    (VehicleState.LANDING, VehicleState.ARMED),
    (VehicleState.FLYING, VehicleState.DISARMED),
    (VehicleState.LANDING, VehicleState.DISARMED),
})
"""Allowed (from, to) state changes; anything else is a programming error."""


class MavResult(IntEnum):
    """Outcome of a request, with MAVLink ``MAV_RESULT`` values."""

    ACCEPTED = 0
    TEMPORARILY_REJECTED = 1
    DENIED = 2
    UNSUPPORTED = 3
    FAILED = 4


class Severity(IntEnum):
    """Status text severity, with MAVLink ``MAV_SEVERITY`` values."""

    EMERGENCY = 0
    ALERT = 1
    CRITICAL = 2
    ERROR = 3
    WARNING = 4
    NOTICE = 5
    INFO = 6
    DEBUG = 7


Event = tuple[Severity, str]
"""A status text to send (STATUSTEXT): severity and text."""


@dataclass(frozen=True, slots=True)
class CommandResult:
    """Answer to a request (the COMMAND_ACK the shell sends).

    Attributes
    ----------
    accepted : bool
        True exactly when ``result`` is ACCEPTED.
    reason : str
        Human-readable reason, e.g. "Arming denied: estimator not converged".
    result : MavResult
        MAVLink result code.
    """

    accepted: bool
    reason: str
    result: MavResult

    def __post_init__(self) -> None:
        if self.accepted != (self.result is MavResult.ACCEPTED):
            raise ValueError(f"accepted: {self.accepted} contradicts result {self.result.name}")


def _ok(reason: str) -> CommandResult:
    return CommandResult(True, reason, MavResult.ACCEPTED)


def _no(result: MavResult, reason: str) -> CommandResult:
    return CommandResult(False, reason, result)


@dataclass(frozen=True)
class CommanderParams:
    """Commander limits and timings (see the field metadata for unit and meaning).

    Parameters
    ----------
    max_arming_tilt_rad : float
        Largest tilt (angle of body z from vertical) at which arming is allowed [rad].
    arm_throttle_max_norm : float
        Throttle stick must be at or below this to arm in a manual mode [0..1].
    hover_thrust_norm : float
        Approximate hover collective thrust command [0..1].
    landed_thrust_ratio : float
        Thrust below this fraction of the hover thrust counts as low [-].
    landed_climb_rate_max_m_s : float
        |climb rate| below this counts as not moving vertically [m/s].
    landed_time_s : float
        Landed conditions must hold this long to detect touchdown [s].
    landed_max_height_m : float
        Touchdown only below this height above the ground reference [m]; inf = no gate.
    liftoff_height_m : float
        Height above the ground reference (with thrust not low) that counts as liftoff [m].
    land_disarm_delay_s : float
        Auto-disarm delay after touchdown in LAND [s]; inf = never.
    ground_idle_disarm_delay_s : float
        Auto-disarm delay when armed on the ground with idle thrust, other modes [s].
    takeoff_altitude_default_m : float
        Takeoff height above ground when none is given (TAKEOFF mode selected) [m].
    takeoff_altitude_min_m, takeoff_altitude_max_m : float
        Accepted range of takeoff heights above ground [m].
    takeoff_tolerance_m : float
        Takeoff is complete within this distance below the target [m].
    land_descent_rate_m_s : float
        Descent speed set-point in LAND for the control layer [m/s], > 0.
    hold_mode : FlightMode
        Mode entered when a takeoff not asked for in GUIDED completes (ALT_HOLD, GUIDED
        or LOITER; LOITER falls back to ALT_HOLD without a position estimate).
    default_mode : FlightMode
        Mode at start-up and after a disarm in TAKEOFF or LAND (not TAKEOFF/LAND).
    rc_loss_exempt_modes : tuple of FlightMode
        Modes in which RC loss does not trigger the LAND failsafe.
    battery_low_lands : bool
        Whether a low battery in flight triggers a LAND failsafe (else only a warning).
    rc_loss_action, gcs_loss_action : LinkLossAction
        Response in the air to the loss of RC input / of the ground station's heartbeat
        (PX4 NAV_RCL_ACT, NAV_DLL_ACT); only a link that was seen can be lost.
    failsafe_hold_s : float
        How long a link-loss failsafe holds before it lands (PX4 COM_FAIL_ACT_T) [s];
        0 lands at once.
    imu_fail_time_s : float
        Accelerometer or gyro unhealthy this long while armed: no attitude, so the
        motors are stopped (PX4's flight termination) [s] of sensor time.
    baro_fail_time_s : float
        Barometer unhealthy this long in the air: LAND on the inertial climb-rate
        estimate [s] of sensor time.
    mag_fail_time_s : float
        Magnetometer unhealthy this long while armed: a warning that the heading may
        drift; the vehicle keeps flying [s] of sensor time.
    failure_action : FailureAction
        Response in the air to a motor failure or a loss of control confirmed by the
        failure detector (`firmware_py.failure_detector`).
    failure_descent_rate_m_s : float
        Descent-rate set-point of the failure descent [m/s], > 0.
    impact_disarms : bool
        An impact detected while armed disarms at once (no motor runs after a crash).
    """

    max_arming_tilt_rad: float = _param(math.radians(20.0), "rad", "max tilt to arm")
    arm_throttle_max_norm: float = _param(0.1, "stick 0..1", "max throttle stick to arm")
    hover_thrust_norm: float = _param(0.5, "0..1", "approximate hover thrust command")
    landed_thrust_ratio: float = _param(0.3, "-", "low-thrust fraction of hover thrust")
    landed_climb_rate_max_m_s: float = _param(0.2, "m/s", "max |climb rate| when landed")
    landed_time_s: float = _param(1.0, "s", "landed conditions hold time")
    landed_max_height_m: float = _param(math.inf, "m", "max height above ground when landed")
    liftoff_height_m: float = _param(0.5, "m", "height above ground that is liftoff")
    land_disarm_delay_s: float = _param(2.0, "s", "auto-disarm delay after LAND")
    ground_idle_disarm_delay_s: float = _param(10.0, "s", "auto-disarm delay when idle")
    takeoff_altitude_default_m: float = _param(2.5, "m", "default takeoff height")
    takeoff_altitude_min_m: float = _param(0.5, "m", "min takeoff height")
    takeoff_altitude_max_m: float = _param(100.0, "m", "max takeoff height")
    takeoff_tolerance_m: float = _param(0.3, "m", "takeoff done within this")
    land_descent_rate_m_s: float = _param(0.5, "m/s", "LAND descent speed set-point")
    hold_mode: FlightMode = _param(FlightMode.LOITER, "-", "mode after takeoff")
    default_mode: FlightMode = _param(FlightMode.ALT_HOLD, "-", "start-up mode")
    rc_loss_exempt_modes: tuple[FlightMode, ...] = _param((), "-", "no RC failsafe here")
    battery_low_lands: bool = _param(False, "-", "low battery triggers LAND")
    rc_loss_action: LinkLossAction = _param(LinkLossAction.LAND, "-",
                                            "RC lost in the air: warn, hold, or hold then land")
    gcs_loss_action: LinkLossAction = _param(
        LinkLossAction.WARN, "-", "GCS lost in the air: warn, hold, or hold then land "
        "(default warn, as PX4's NAV_DLL_ACT and ArduCopter's FS_GCS_ENABLE: one-shot "
        "ground-station commands leave gaps longer than any sensible timeout)")
    failsafe_hold_s: float = _param(5.0, "s", "link-loss hold before landing (0: land at once)")
    imu_fail_time_s: float = _param(0.5, "s", "IMU unhealthy this long: motors stopped")
    baro_fail_time_s: float = _param(1.0, "s", "baro unhealthy this long in the air: LAND")
    mag_fail_time_s: float = _param(1.0, "s", "mag unhealthy this long: heading warning")
    failure_action: FailureAction = _param(
        FailureAction.DESCEND, "-", "motor failure or loss of control in the air: "
        "nothing, warn, descend level without yaw, or stop the motors")
    failure_descent_rate_m_s: float = _param(1.0, "m/s", "failure descent speed set-point")
    impact_disarms: bool = _param(True, "-", "an impact detected while armed disarms")

    def __post_init__(self) -> None:
        for name in ("max_arming_tilt_rad", "arm_throttle_max_norm", "hover_thrust_norm",
                     "landed_thrust_ratio", "landed_climb_rate_max_m_s", "landed_time_s",
                     "liftoff_height_m", "takeoff_altitude_min_m", "takeoff_tolerance_m",
                     "land_descent_rate_m_s", "imu_fail_time_s", "baro_fail_time_s",
                     "mag_fail_time_s", "failure_descent_rate_m_s"):
            _require(name, getattr(self, name), finite=True)
        hold = self.failsafe_hold_s
        if not (_is_finite_number(hold) and hold >= 0.0):
            raise ValueError(f"failsafe_hold_s: must be a finite number >= 0, got {hold!r}")
        for name in ("rc_loss_action", "gcs_loss_action"):
            if not isinstance(getattr(self, name), LinkLossAction):
                raise ValueError(f"{name}: must be a LinkLossAction, got {getattr(self, name)!r}")
        if not isinstance(self.failure_action, FailureAction):
            raise ValueError(f"failure_action: must be a FailureAction, got "
                             f"{self.failure_action!r}")
        for name in ("landed_max_height_m", "land_disarm_delay_s",
                     "ground_idle_disarm_delay_s", "takeoff_altitude_max_m"):
            _require(name, getattr(self, name), finite=False)
        lo, hi = self.takeoff_altitude_min_m, self.takeoff_altitude_max_m
        if not lo <= self.takeoff_altitude_default_m <= hi:
            raise ValueError(f"takeoff_altitude_default_m: must lie in [{lo}, {hi}], got "
                             f"{self.takeoff_altitude_default_m!r}")
        if not isinstance(self.hold_mode, FlightMode) or self.hold_mode not in (
                FlightMode.ALT_HOLD, FlightMode.GUIDED, FlightMode.LOITER):
            raise ValueError(f"hold_mode: must be ALT_HOLD, GUIDED or LOITER, got "
                             f"{self.hold_mode!r}")
        if not isinstance(self.default_mode, FlightMode) or self.default_mode in _TASK_MODES:
            raise ValueError(f"default_mode: must not be TAKEOFF, LAND, RTL or AUTO, got "
                             f"{self.default_mode!r}")
        if not all(isinstance(m, FlightMode) for m in self.rc_loss_exempt_modes):
            raise ValueError("rc_loss_exempt_modes: must be a tuple of FlightMode")

    @property
    def landed_thrust_max_norm(self) -> float:
        """Thrust command below which thrust counts as low [0..1]."""
        return self.landed_thrust_ratio * self.hover_thrust_norm


def _require(name: str, value: Any, *, finite: bool) -> None:
    """Raise ValueError unless ``value`` is a number > 0 (and finite if asked)."""
    if (isinstance(value, bool) or not isinstance(value, numbers.Real)
            or value <= 0 or value != value):  # not > 0: NaN fails too
        raise ValueError(f"{name}: must be a number > 0, got {value!r}")
    if finite and not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")


@dataclass(frozen=True, slots=True)
class CommanderInputs:
    """What the commander sees of the vehicle in one control cycle.

    Attributes
    ----------
    time_us : int
        Sensor timestamp [us], >= 0, non-decreasing from cycle to cycle.
    estimator_converged : bool
        Attitude/altitude estimate is usable.
    roll_rad, pitch_rad : float
        Estimated attitude [rad], finite.
    sensors_healthy : bool
        All required sensors deliver fresh, plausible data.
    altitude_m : float
        Estimated altitude, positive up, in the estimator's frame [m], finite.
    climb_rate_m_s : float
        Estimated vertical speed, positive up [m/s], finite.
    thrust_cmd_norm : float
        Collective thrust command of the last control cycle [0..1].
    throttle_stick_norm : float or None
        RC throttle stick [0..1]; None without RC input.
    rc_lost : bool
        RC was present and has timed out (decided by the shell, in wall time).
    battery_low : bool
        Battery below its low threshold.
    sensors_reason : str
        Why sensors are unhealthy (e.g. "baro timeout"); empty if unknown/healthy.
    imu_healthy, baro_healthy, mag_healthy : bool
        Per-sensor health (IMU: accelerometer and gyro), for the sensor failsafes.
    imu_reason, baro_reason, mag_reason : str
        Why that sensor is unhealthy (for the status text).
    gcs_lost : bool
        A ground station was heard and its heartbeat timed out (the shell, wall time).
    position_valid : bool
        The horizontal position estimate is usable (GPS fused recently or
        dead-reckoning within its limit): the position modes need it.
    landing : bool
        The mode's own landing phase is being flown (RTL's or a mission's final
        descent): the state is LANDING, as in LAND.
    rebased : bool
        ``time_us`` starts a new time base (a restarted sender): the commander
        re-anchors its timers instead of seeing time go backwards.
    """

    time_us: int
    estimator_converged: bool
    roll_rad: float
    pitch_rad: float
    sensors_healthy: bool
    altitude_m: float
    climb_rate_m_s: float
    thrust_cmd_norm: float
    throttle_stick_norm: float | None = None
    rc_lost: bool = False
    battery_low: bool = False
    sensors_reason: str = ""
    imu_healthy: bool = True
    baro_healthy: bool = True
    mag_healthy: bool = True
    imu_reason: str = ""
    baro_reason: str = ""
    mag_reason: str = ""
    gcs_lost: bool = False
    rebased: bool = False
    position_valid: bool = False
    landing: bool = False

    def __post_init__(self) -> None:
        t = self.time_us
        if type(t) is not int and (isinstance(t, bool) or not isinstance(t, numbers.Integral)):
            raise ValueError(f"time_us: must be an int >= 0, got {t!r}")
        if t < 0:
            raise ValueError(f"time_us: must be an int >= 0, got {t!r}")
        r, p, a, c = self.roll_rad, self.pitch_rad, self.altitude_m, self.climb_rate_m_s
        total = r + p + a + c if (type(r) is float and type(p) is float and type(a) is float
                                  and type(c) is float) else math.nan
        if total - total != 0.0:  # not four floats, or one is NaN or inf: name it
            for name in ("roll_rad", "pitch_rad", "altitude_m", "climb_rate_m_s"):
                if not _is_finite_number(getattr(self, name)):
                    raise ValueError(
                        f"{name}: must be a finite number, got {getattr(self, name)!r}")
        _require_unit_interval("thrust_cmd_norm", self.thrust_cmd_norm)
        if self.throttle_stick_norm is not None:
            _require_unit_interval("throttle_stick_norm", self.throttle_stick_norm)
        if not isinstance(self.sensors_reason, str):
            raise ValueError(f"sensors_reason: must be a str, got {self.sensors_reason!r}")

    @property
    def tilt_rad(self) -> float:
        """Angle between body z and vertical [rad]: cos(tilt) = cos(roll) cos(pitch)."""
        c = math.cos(self.roll_rad) * math.cos(self.pitch_rad)
        return math.acos(max(-1.0, min(1.0, c)))

    @property
    def rc_present(self) -> bool:
        """RC input is available (a throttle stick and no RC loss)."""
        return self.throttle_stick_norm is not None and not self.rc_lost


def _is_finite_number(value: Any) -> bool:
    if type(value) is float:  # the per-cycle case, without the slower ABC check
        return math.isfinite(value)
    return (isinstance(value, numbers.Real) and not isinstance(value, bool)
            and math.isfinite(value))


def _require_unit_interval(name: str, value: Any) -> None:
    if not _is_finite_number(value) or not 0.0 <= value <= 1.0:
        raise ValueError(f"{name}: must be a number in [0, 1], got {value!r}")


@dataclass(frozen=True, slots=True)
class CommanderOutput:
    """Commander state after one cycle.

    Attributes
    ----------
    time_us : int
        Timestamp of the inputs this answers [us].
    state : VehicleState
        Vehicle state.
    mode : FlightMode
        Active flight mode.
    armed : bool
        Motors may spin (state is not DISARMED).
    landed : bool
        On the ground (DISARMED or ARMED); the control layer keeps idle thrust while
        landed unless asked to climb.
    takeoff_target_m : float or None
        Takeoff target altitude in the estimator's frame [m] while in TAKEOFF and in the
        hold mode it led to (the hold's initial set-point); None otherwise.
    ground_altitude_m : float
        Ground reference altitude in the estimator's frame [m].
    failsafe : bool
        A failsafe condition is present (RC or GCS lost, battery low, a failed sensor).
    events : tuple of (Severity, str)
        Status texts raised since the previous cycle, oldest first.
    failsafe_hold : bool
        A link-loss failsafe holds: the control layer holds altitude and heading,
        level, ignoring sticks and guided set-points.
    failure_descent : bool
        A failure descent is flown (``FailureAction.DESCEND``): the control layer
        descends level at ``failure_descent_rate_m_s`` and gives up yaw.
    """

    time_us: int
    state: VehicleState
    mode: FlightMode
    armed: bool
    landed: bool
    takeoff_target_m: float | None
    ground_altitude_m: float
    failsafe: bool
    events: tuple[Event, ...]
    failsafe_hold: bool = False
    failure_descent: bool = False


_AIR_STATES = frozenset({VehicleState.FLYING, VehicleState.LANDING})
_DISARMED, _ARMED = VehicleState.DISARMED, VehicleState.ARMED
_TAKEOFF = FlightMode.TAKEOFF
"""Members the per-cycle code compares with, as module constants: on CPython 3.11 looking
a member up on its Enum class costs ~0.16 us, a module global ~0.03 us."""
_SAME_ALTITUDE_M = 1e-3
"""Takeoff altitudes closer than this are the same request (retransmission)."""
