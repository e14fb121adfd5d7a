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
    A specific force beyond ``impact_accel_m_s2`` (a crash's deceleration spike), or,
    within ``near_ground_m`` of the ground (the altitude estimate's zero), a descent
    faster than ``impact_descent_rate_m_s`` or a tilt beyond ``max_tilt_rad``.

Each detection latches (until :meth:`FailureDetector.reset`, e.g. on disarm) and says
when its condition began and when it was confirmed, and what was seen. The detector
runs only while armed; it is pure: time comes from the inputs' ``time_us``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, fields
from enum import Enum
from typing import Any

__all__ = [
    "Detection",
    "DetectorInputs",
    "DetectorStatus",
    "FailureDetector",
    "FailureDetectorParams",
    "FailureKind",
]


def _param(default: float, unit: str, lo: float, hi: float, doc: str) -> Any:
    return field(default=default, metadata={"unit": unit, "min": lo, "max": hi, "doc": doc})


@dataclass(frozen=True)
class FailureDetectorParams:
    """Thresholds and confirmation times (each field: unit, range, meaning)."""

    max_tilt_rad: float = _param(
        math.radians(60.0), "rad", 0.1, math.pi, "roll or pitch limit (PX4 FD_FAIL_R/P 60 deg)")
    tilt_time_s: float = _param(0.3, "s", 0.0, 5.0, "time beyond max_tilt_rad to confirm")
    max_attitude_error_rad: float = _param(
        math.radians(30.0), "rad", 0.05, math.pi, "attitude error limit while saturated")
    attitude_error_time_s: float = _param(
        0.5, "s", 0.0, 5.0, "time beyond max_attitude_error_rad, saturated, to confirm")
    max_yaw_rate_rad_s: float = _param(
        math.radians(250.0), "rad/s", 0.5, 50.0, "yaw rate limit (above any commanded)")
    yaw_rate_time_s: float = _param(0.3, "s", 0.0, 5.0, "time beyond the yaw-rate limit")
    motor_saturated_command: float = _param(
        0.95, "1", 0.5, 1.0, "a motor command at or above this is at full")
    motor_sag_rad: float = _param(
        math.radians(10.0), "rad", 0.01, 1.0, "sag of a full motor's corner to suspect it")
    motor_time_s: float = _param(
        0.15, "s", 0.0, 5.0, "time at full with its corner sagging to confirm a motor failure")
    impact_accel_m_s2: float = _param(
        3.0 * 9.80665, "m/s^2", 10.0, 1000.0, "specific-force magnitude of an impact")
    near_ground_m: float = _param(0.3, "m", 0.0, 10.0, "altitude estimate counted as ground")
    impact_descent_rate_m_s: float = _param(
        2.0, "m/s", 0.1, 50.0, "descent rate near the ground counted as an impact")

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


class _Timer:
    """How long a condition has held, in sensor time."""

    __slots__ = ("since_us",)

    def __init__(self) -> None:
        self.since_us: int | None = None

    def held_s(self, condition: bool, time_us: int) -> float:
        if not condition:
            self.since_us = None
            return -1.0
        if self.since_us is None:
            self.since_us = time_us
        return (time_us - self.since_us) / 1e6


class FailureDetector:
    """Watches each control cycle for a motor failure, a loss of control or an impact.

    Parameters
    ----------
    rotor_positions_frd_m : sequence of (x, y[, z])
        The rotors' positions in ESC output order [m], as the mixer has them.
    params : FailureDetectorParams, optional
    """

    def __init__(self, rotor_positions_frd_m: Sequence[Sequence[float]],
                 params: FailureDetectorParams | None = None) -> None:
        self.params = params or FailureDetectorParams()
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
        self._tilt = _Timer()
        self._error = _Timer()
        self._yaw = _Timer()
        self._motor = [_Timer() for _ in self._arms]
        self.status = DetectorStatus()

    def update(self, u: DetectorInputs) -> DetectorStatus:
        """Check one cycle's inputs; the (latched) detections so far."""
        if not u.armed:
            for t in (self._tilt, self._error, self._yaw, *self._motor):
                t.since_us = None
            return self.status
        if not _finite(u):
            return self.status
        self._check_motors(u)
        self._check_control(u)
        self._check_impact(u)
        return self.status

    def _latch(self, kind: FailureKind, onset_us: int | None, u: DetectorInputs,
               reason: str, motor: int | None = None) -> None:
        if self.status.first(kind) is not None:
            return
        det = Detection(kind, u.time_us if onset_us is None else onset_us, u.time_us,
                        motor, reason)
        self.status = DetectorStatus((*self.status.detections, det))

    def _check_motors(self, u: DetectorInputs) -> None:
        p = self.params
        if u.attitude_sp_rad is None or len(u.motor_commands) != len(self._arms):
            for t in self._motor:
                t.since_us = None
            return
        e_roll = u.roll_rad - u.attitude_sp_rad[0]
        e_pitch = u.pitch_rad - u.attitude_sp_rad[1]
        for i, ((x, y), cmd, timer) in enumerate(zip(self._arms, u.motor_commands,
                                                     self._motor)):
            sag = y * e_roll - x * e_pitch
            held = timer.held_s(cmd >= p.motor_saturated_command and sag > p.motor_sag_rad,
                                u.time_us)
            if held >= p.motor_time_s:
                self._latch(FailureKind.MOTOR_FAILURE, timer.since_us, u,
                            f"motor {i + 1} at {cmd:.2f} for {held:.2f} s, its corner "
                            f"{math.degrees(sag):.0f} deg low", motor=i)

    def _check_control(self, u: DetectorInputs) -> None:
        p = self.params
        tilt = max(abs(u.roll_rad), abs(u.pitch_rad))
        if self._tilt.held_s(tilt > p.max_tilt_rad, u.time_us) >= p.tilt_time_s:
            self._latch(FailureKind.LOSS_OF_CONTROL, self._tilt.since_us, u,
                        f"tilt {math.degrees(tilt):.0f} deg beyond "
                        f"{math.degrees(p.max_tilt_rad):.0f} deg")
        if u.attitude_sp_rad is not None:
            err = max(abs(u.roll_rad - u.attitude_sp_rad[0]),
                      abs(u.pitch_rad - u.attitude_sp_rad[1]))
            held = self._error.held_s(err > p.max_attitude_error_rad and u.saturated,
                                      u.time_us)
            if held >= p.attitude_error_time_s:
                self._latch(FailureKind.LOSS_OF_CONTROL, self._error.since_us, u,
                            f"attitude error {math.degrees(err):.0f} deg with the "
                            f"motors saturated for {held:.2f} s")
        yaw_rate = abs(u.rates_frd_rad_s[2])
        if self._yaw.held_s(yaw_rate > p.max_yaw_rate_rad_s, u.time_us) >= p.yaw_rate_time_s:
            self._latch(FailureKind.LOSS_OF_CONTROL, self._yaw.since_us, u,
                        f"yaw rate {math.degrees(yaw_rate):.0f} deg/s beyond "
                        f"{math.degrees(p.max_yaw_rate_rad_s):.0f} deg/s")

    def _check_impact(self, u: DetectorInputs) -> None:
        p = self.params
        f = 0.0 if u.accel_frd_m_s2 is None else math.sqrt(sum(a * a for a in u.accel_frd_m_s2))
        if f > p.impact_accel_m_s2:
            self._latch(FailureKind.IMPACT, None, u,
                        f"specific force {f:.0f} m/s^2 ({f / 9.80665:.1f} g)")
            return
        near = u.altitude_m < p.near_ground_m
        tilt = max(abs(u.roll_rad), abs(u.pitch_rad))
        if near and -u.climb_rate_m_s > p.impact_descent_rate_m_s:
            self._latch(FailureKind.IMPACT, None, u,
                        f"descending at {-u.climb_rate_m_s:.1f} m/s at "
                        f"{u.altitude_m:.2f} m")
        elif near and tilt > p.max_tilt_rad:
            self._latch(FailureKind.IMPACT, None, u,
                        f"tilted {math.degrees(tilt):.0f} deg at {u.altitude_m:.2f} m")


def _finite(u: DetectorInputs) -> bool:
    values = (u.roll_rad, u.pitch_rad, *u.rates_frd_rad_s, u.altitude_m, u.climb_rate_m_s,
              *(u.accel_frd_m_s2 or ()), *u.motor_commands)
    return all(math.isfinite(v) for v in values)


def _vec3(v: Sequence[float]) -> tuple[float, float, float]:
    """A 3-vector as a tuple; ValueError if it has not three components."""
    if len(v) != 3:
        raise ValueError(f"accel_frd_m_s2: needs 3 values, got {len(v)}")
    return v[0], v[1], v[2]
