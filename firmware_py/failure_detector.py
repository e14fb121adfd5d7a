"""Failure detector: motor failure, loss of control and impact, from what the FC knows.

Like PX4's failure detector (attitude beyond limits for a confirmation time) and
ArduPilot's crash check (a large attitude error held while the outputs are saturated),
it watches the estimate, the set-points and the motor commands, never the plant:

``MOTOR_FAILURE``
    One motor commanded at (or near) full for ``motor_time_s`` while the corner of the
    frame it holds up sags by more than ``motor_sag_rad`` below the attitude set-point
    (a healthy motor at full lifts its corner back within a fraction of a second; a
    dead or weak one cannot). The sag of rotor i at (x_i, y_i) (body FRD) for attitude
    errors (e_roll, e_pitch) is ``(y_i e_roll - x_i e_pitch) / r_i``: a small-angle
    tilt of the frame about the axis through the centre, positive when the corner is
    lower than commanded. Names the motor.
``LOSS_OF_CONTROL``
    Roll or pitch beyond ``max_tilt_rad`` for ``tilt_time_s``; or an attitude error
    beyond ``max_attitude_error_rad`` with the mixer saturated for
    ``attitude_error_time_s``; or a yaw rate beyond ``max_yaw_rate_rad_s`` for
    ``yaw_rate_time_s`` (the spin a quad gets when it loses a rotor's reaction torque).
``IMPACT``
    A specific force beyond ``impact_accel_m_s2`` (a crash's deceleration spike) that
    the vehicle's own rotors cannot be producing, or, within ``near_ground_m`` of the
    ground (the altitude estimate's zero), a descent faster than
    ``impact_descent_rate_m_s`` or a tilt beyond ``max_tilt_rad``. The rotors push
    along body -z only, with at most ``max_thrust_accel_m_s2`` (full thrust over the
    mass): a specific force f (body FRD) is split into the part they can give,
    ``s = clamp(-f_z, 0, max_thrust_accel_m_s2)`` along -z, and the rest,
    ``|(f_x, f_y, f_z + s)|``, which only a contact (or drag) can give. A spike counts
    when that rest exceeds ``impact_thrust_margin_m_s2`` as well: a thrust-to-weight-4
    airframe climbing at full thrust feels 4 g, which is no impact, while a vehicle
    whose full thrust is below ``impact_accel_m_s2 - impact_thrust_margin_m_s2`` sees
    every spike beyond ``impact_accel_m_s2`` counted, as without the split.

Each detection latches (until :meth:`FailureDetector.reset`, e.g. on disarm) and says
when its condition began and when it was confirmed, and what was seen. The detector
runs only while armed; it is pure: time comes from the inputs' ``time_us``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, fields
from enum import Enum

from quadbase.units import param as _param

__all__ = [
    "Detection",
    "DetectorInputs",
    "DetectorStatus",
    "FailureDetector",
    "FailureDetectorParams",
    "FailureKind",
]




@dataclass(frozen=True)
class FailureDetectorParams:
    """Thresholds and confirmation times (each field: unit, range, meaning)."""

    max_tilt_rad: float = _param(math.radians(60.0), "rad", lo=0.1, hi=math.pi,
        doc="roll or pitch limit (PX4 FD_FAIL_R/P 60 deg)")
    tilt_time_s: float = _param(0.3, "s", lo=0.0, hi=5.0, doc="time beyond max_tilt_rad to confirm")
    max_attitude_error_rad: float = _param(math.radians(30.0), "rad", lo=0.05, hi=math.pi,
        doc="attitude error limit while saturated")
    attitude_error_time_s: float = _param(0.5, "s", lo=0.0, hi=5.0,
        doc="time beyond max_attitude_error_rad, saturated, to confirm")
    max_yaw_rate_rad_s: float = _param(math.radians(250.0), "rad/s", lo=0.5, hi=50.0,
        doc="yaw rate limit (above any commanded)")
    yaw_rate_time_s: float = _param(0.3, "s", lo=0.0, hi=5.0, doc="time beyond the yaw-rate limit")
    motor_saturated_command: float = _param(0.95, "1", lo=0.5, hi=1.0,
        doc="a motor command at or above this is at full")
    motor_sag_rad: float = _param(math.radians(10.0), "rad", lo=0.01, hi=1.0,
        doc="sag of a full motor's corner to suspect it")
    motor_time_s: float = _param(0.15, "s", lo=0.0, hi=5.0,
        doc="time at full with its corner sagging to confirm a motor failure")
    impact_accel_m_s2: float = _param(3.0 * 9.80665, "m/s^2", lo=10.0, hi=1000.0,
        doc="specific-force magnitude of an impact")
    near_ground_m: float = _param(0.3, "m", lo=0.0, hi=10.0,
        doc="altitude estimate counted as ground")
    impact_descent_rate_m_s: float = _param(2.0, "m/s", lo=0.1, hi=50.0,
        doc="descent rate near the ground counted as an impact")
    impact_thrust_margin_m_s2: float = _param(9.80665, "m/s^2", lo=0.0, hi=100.0,
        doc="specific force beyond what the rotors can give that is still no contact (drag)")

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"{f.name}: must be a finite number, got {v!r}")
            lo, hi = f.metadata["min"], f.metadata["max"]
            if not lo <= v <= hi:
                raise ValueError(f"{f.name}: {v!r} {f.metadata['unit']} outside [{lo:g}, {hi:g}]")


class FailureKind(Enum):
    MOTOR_FAILURE = "motor failure"
    LOSS_OF_CONTROL = "loss of control"
    IMPACT = "impact"


@dataclass(frozen=True)
class Detection:
    """One confirmed failure.

    Attributes
    ----------
    kind : FailureKind
    onset_us : int
        Sensor time the condition began [us].
    detected_us : int
        Sensor time it was confirmed [us].
    motor_index : int or None
        The suspected motor (``MOTOR_FAILURE`` only), 0-based ESC output.
    reason : str
        What was seen, for the log and a STATUSTEXT.
    """

    kind: FailureKind
    onset_us: int
    detected_us: int
    motor_index: int | None
    reason: str


@dataclass(frozen=True)
class DetectorStatus:
    """The detections so far (latched), oldest first."""

    detections: tuple[Detection, ...] = ()

    @property
    def failed(self) -> bool:
        return bool(self.detections)

    def first(self, kind: FailureKind) -> Detection | None:
        return next((d for d in self.detections if d.kind is kind), None)


@dataclass(frozen=True)
class DetectorInputs:
    """What one control cycle knows (SI units, radians, body FRD).

    ``attitude_sp_rad`` is the (roll, pitch) set-point, None when none is tracked;
    ``motor_commands`` the normalised ESC commands [0, 1]; ``saturated`` whether the
    mixer reduced any axis; ``accel_frd_m_s2`` the accelerometer's specific force
    (None: no accepted sample this cycle; the spike check is skipped).
    """

    time_us: int
    armed: bool
    roll_rad: float
    pitch_rad: float
    rates_frd_rad_s: tuple[float, float, float]
    attitude_sp_rad: tuple[float, float] | None
    motor_commands: tuple[float, ...]
    saturated: bool
    altitude_m: float
    climb_rate_m_s: float
    accel_frd_m_s2: tuple[float, float, float] | None

    @classmethod
    def from_cycle(cls, time_us: int, armed: bool, att, alt, setpoint, mixer,
                   accel_frd_m_s2: Sequence[float] | None) -> DetectorInputs:
        """From the flight controller's typed objects of one cycle: an AttitudeEstimate,
        an AltitudeEstimate, the Setpoint tracked (or None), the MixerOutput (or None)
        and the accepted accelerometer reading (or None)."""
        limits = mixer.limits if mixer is not None else None
        saturated = limits is not None and any(
            bool(getattr(limits, f.name)) for f in fields(limits))
        sp = None if setpoint is None else (setpoint.roll_rad, setpoint.pitch_rad)
        return cls(time_us, armed, att.roll_rad, att.pitch_rad, tuple(att.rates_frd_rad_s), sp,
                   tuple(mixer.commands) if mixer is not None else (), saturated,
                   alt.altitude_m, alt.climb_rate_m_s,
                   None if accel_frd_m_s2 is None else _vec3(accel_frd_m_s2))


class FailureDetector:
    """Watches each control cycle for a motor failure, a loss of control or an impact.

    Parameters
    ----------
    rotor_positions_frd_m : sequence of (x, y[, z])
        The rotors' positions in ESC output order [m], as the mixer has them.
    params : FailureDetectorParams, optional
    max_thrust_accel_m_s2 : float, optional
        The specific force the rotors give at full command: total maximum thrust over
        the mass [m/s^2], >= 0 (0: unknown, every spike beyond ``impact_accel_m_s2``
        counts).

    Notes
    -----
    The control loop calls :meth:`observe` with the cycle's numbers (no
    :class:`DetectorInputs` is built in the cycle); :meth:`update` takes the same values
    as one record. A condition's timer holds the sensor time it began [us] (None: not
    holding).
    """

    def __init__(self, rotor_positions_frd_m: Sequence[Sequence[float]],
                 params: FailureDetectorParams | None = None,
                 max_thrust_accel_m_s2: float = 0.0) -> None:
        self.params = params or FailureDetectorParams()
        if not (math.isfinite(max_thrust_accel_m_s2) and max_thrust_accel_m_s2 >= 0.0):
            raise ValueError(f"max_thrust_accel_m_s2: must be finite and >= 0, "
                             f"got {max_thrust_accel_m_s2!r}")
        self.max_thrust_accel_m_s2 = float(max_thrust_accel_m_s2)
        arms = []
        for i, pos in enumerate(rotor_positions_frd_m):
            x, y = float(pos[0]), float(pos[1])
            r = math.hypot(x, y)
            if not (math.isfinite(r) and r > 0.0):
                raise ValueError(f"rotor_positions_frd_m[{i}]: a rotor must be off the centre")
            arms.append((x / r, y / r))
        if not arms:
            raise ValueError("rotor_positions_frd_m: at least one rotor")
        self._arms = tuple(arms)
        self.reset()

    def reset(self) -> None:
        """Forget every detection and timer (on disarm, or a new flight)."""
        self._stop_timers()
        self.status = DetectorStatus()

    def _stop_timers(self) -> None:
        self._tilt_us: int | None = None
        self._error_us: int | None = None
        self._yaw_us: int | None = None
        self._motor_us: list[int | None] = [None] * len(self._arms)
        self._motor_timing = False  # a motor timer holds a start time

    def update(self, u: DetectorInputs) -> DetectorStatus:
        """Check one cycle's inputs; the (latched) detections so far."""
        if not u.armed:
            self._stop_timers()
            return self.status
        return self.observe(u.time_us, u.roll_rad, u.pitch_rad, u.rates_frd_rad_s,
                            u.attitude_sp_rad, u.motor_commands, u.saturated, u.altitude_m,
                            u.climb_rate_m_s, u.accel_frd_m_s2)

    def observe(self, time_us: int, roll_rad: float, pitch_rad: float,
                rates_frd_rad_s: Sequence[float], attitude_sp_rad: Sequence[float] | None,
                motor_commands: Sequence[float], saturated: bool, altitude_m: float,
                climb_rate_m_s: float, accel_frd_m_s2: Sequence[float] | None = None,
                ) -> DetectorStatus:
        """Check one armed cycle, given as the fields of :class:`DetectorInputs`
        (the control loop's call); the (latched) detections so far. A cycle with a
        value that is not finite is skipped.

        The common case (nothing near a limit, no timer running) is a handful of
        comparisons; each check runs in full only when its condition holds or its timer
        is running."""
        p_rate, q_rate, yaw_rate = rates_frd_rad_s
        total = roll_rad + pitch_rad + p_rate + q_rate + yaw_rate + altitude_m + (
            climb_rate_m_s + sum(motor_commands))
        if accel_frd_m_s2 is None:
            force = ax = ay = az = 0.0
        else:
            ax, ay, az = accel_frd_m_s2
            total += ax + ay + az
            force = math.sqrt(ax * ax + ay * ay + az * az)
        if total - total != 0.0 and not _all_finite(  # NaN or inf, or only an overflow
                (roll_rad, pitch_rad, p_rate, q_rate, yaw_rate, altitude_m, climb_rate_m_s,
                 *(accel_frd_m_s2 or ()), *motor_commands)):
            return self.status
        p = self.params
        a_roll = roll_rad if roll_rad >= 0.0 else -roll_rad
        a_pitch = pitch_rad if pitch_rad >= 0.0 else -pitch_rad
        tilt = a_roll if a_roll >= a_pitch else a_pitch
        if attitude_sp_rad is not None:
            e_roll = roll_rad - attitude_sp_rad[0]
            e_pitch = pitch_rad - attitude_sp_rad[1]
            if len(motor_commands) != len(self._arms):
                self._stop_motor_timers()
            elif self._motor_timing or max(motor_commands) >= p.motor_saturated_command:
                self._check_motors(time_us, e_roll, e_pitch, motor_commands)
            if saturated or self._error_us is not None:
                self._check_error(time_us, e_roll, e_pitch, saturated)
        else:
            self._stop_motor_timers()
        if tilt > p.max_tilt_rad or self._tilt_us is not None:
            self._check_tilt(time_us, tilt)
        if yaw_rate > p.max_yaw_rate_rad_s or -yaw_rate > p.max_yaw_rate_rad_s or (
                self._yaw_us is not None):
            self._check_yaw(time_us, yaw_rate if yaw_rate >= 0.0 else -yaw_rate)
        spike = force > p.impact_accel_m_s2 and self._beyond_thrust(ax, ay, az)
        if spike or altitude_m < p.near_ground_m:
            self._check_impact(time_us, tilt, force, altitude_m, climb_rate_m_s, spike)
        return self.status

    def _latch(self, kind: FailureKind, onset_us: int | None, time_us: int,
               reason: str, motor: int | None = None) -> None:
        if self.status.first(kind) is not None:
            return
        det = Detection(kind, time_us if onset_us is None else onset_us, time_us,
                        motor, reason)
        self.status = DetectorStatus((*self.status.detections, det))

    def _stop_motor_timers(self) -> None:
        if self._motor_timing:
            self._motor_us = [None] * len(self._arms)
            self._motor_timing = False

    def _check_motors(self, time_us: int, e_roll: float, e_pitch: float,
                      commands: Sequence[float]) -> None:
        """A motor at full whose corner sags (see the module docstring)."""
        p = self.params
        full, sag_limit = p.motor_saturated_command, p.motor_sag_rad
        timers = self._motor_us
        timing = False
        for i, (x, y) in enumerate(self._arms):
            cmd = commands[i]
            sag = y * e_roll - x * e_pitch
            if not (cmd >= full and sag > sag_limit):
                timers[i] = None
                continue
            since = timers[i]
            if since is None:
                timers[i] = since = time_us
            timing = True
            held = (time_us - since) / 1e6
            if held >= p.motor_time_s:
                self._latch(FailureKind.MOTOR_FAILURE, since, time_us,
                            f"motor {i + 1} at {cmd:.2f} for {held:.2f} s, its corner "
                            f"{math.degrees(sag):.0f} deg low", motor=i)
        self._motor_timing = timing

    def _check_error(self, time_us: int, e_roll: float, e_pitch: float,
                     saturated: bool) -> None:
        """An attitude error beyond the limit with the mixer saturated."""
        p = self.params
        a_roll = e_roll if e_roll >= 0.0 else -e_roll
        a_pitch = e_pitch if e_pitch >= 0.0 else -e_pitch
        err = a_roll if a_roll >= a_pitch else a_pitch
        since = self._error_us = _held_since(
            self._error_us, saturated and err > p.max_attitude_error_rad, time_us)
        held = -1.0 if since is None else (time_us - since) / 1e6
        if held >= p.attitude_error_time_s:
            self._latch(FailureKind.LOSS_OF_CONTROL, since, time_us,
                        f"attitude error {math.degrees(err):.0f} deg with the "
                        f"motors saturated for {held:.2f} s")

    def _check_tilt(self, time_us: int, tilt: float) -> None:
        p = self.params
        since = self._tilt_us = _held_since(self._tilt_us, tilt > p.max_tilt_rad, time_us)
        if since is not None and (time_us - since) / 1e6 >= p.tilt_time_s:
            self._latch(FailureKind.LOSS_OF_CONTROL, since, time_us,
                        f"tilt {math.degrees(tilt):.0f} deg beyond "
                        f"{math.degrees(p.max_tilt_rad):.0f} deg")

    def _check_yaw(self, time_us: int, yaw_rate: float) -> None:
        p = self.params
        since = self._yaw_us = _held_since(self._yaw_us, yaw_rate > p.max_yaw_rate_rad_s,
                                           time_us)
        if since is not None and (time_us - since) / 1e6 >= p.yaw_rate_time_s:
            self._latch(FailureKind.LOSS_OF_CONTROL, since, time_us,
                        f"yaw rate {math.degrees(yaw_rate):.0f} deg/s beyond "
                        f"{math.degrees(p.max_yaw_rate_rad_s):.0f} deg/s")

    def _beyond_thrust(self, ax: float, ay: float, az: float) -> bool:
        """Whether the specific force (body FRD) [m/s^2] lies farther than
        ``impact_thrust_margin_m_s2`` from what the rotors can give (module docstring)."""
        a_max = self.max_thrust_accel_m_s2
        up = -az
        thrust = 0.0 if up < 0.0 else (a_max if up > a_max else up)
        rest_z = az + thrust
        return math.sqrt(ax * ax + ay * ay + rest_z * rest_z) > (
            self.params.impact_thrust_margin_m_s2)

    def _check_impact(self, time_us: int, tilt: float, force: float, altitude_m: float,
                      climb_rate_m_s: float, spike: bool) -> None:
        """``spike``: the specific force ``force`` [m/s^2] is beyond the impact limit and
        beyond what the rotors can give."""
        p = self.params
        if spike:
            self._latch(FailureKind.IMPACT, None, time_us,
                        f"specific force {force:.0f} m/s^2 ({force / 9.80665:.1f} g)")
            return
        if altitude_m >= p.near_ground_m:
            return
        if -climb_rate_m_s > p.impact_descent_rate_m_s:
            self._latch(FailureKind.IMPACT, None, time_us,
                        f"descending at {-climb_rate_m_s:.1f} m/s at {altitude_m:.2f} m")
        elif tilt > p.max_tilt_rad:
            self._latch(FailureKind.IMPACT, None, time_us,
                        f"tilted {math.degrees(tilt):.0f} deg at {altitude_m:.2f} m")


def _held_since(since_us: int | None, condition: bool, time_us: int) -> int | None:
    """A condition's timer after this cycle: its start [us], None when it does not hold."""
    if not condition:
        return None
    return time_us if since_us is None else since_us


def _all_finite(values: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in values)


def _vec3(v: Sequence[float]) -> tuple[float, float, float]:
    """A 3-vector as a tuple; ValueError if it has not three components."""
    if len(v) != 3:
        raise ValueError(f"accel_frd_m_s2: needs 3 values, got {len(v)}")
    return v[0], v[1], v[2]
