"""Attitude and altitude estimation: complementary filters on intake samples.

:class:`AttitudeFilter` is a nonlinear complementary filter on the unit quaternion
(Mahony et al., "Nonlinear complementary filters on the special orthogonal group",
IEEE TAC 2008; the structure PX4's ``attitude_estimator_q`` uses): the gyro minus its
estimated bias is integrated; the accelerometer's gravity direction corrects roll and
pitch; the magnetometer corrects yaw only (its field is projected on the horizontal
plane and the correction is a rotation about the NED down axis, so it cannot tilt the
estimate); an integral term estimates the gyro bias. In flight, with GPS, roll and
pitch are corrected from the GPS velocity instead (a horizontal velocity integrated
from the rotated accelerometer, compared with the delayed GPS velocity; see
:class:`AttitudeFilter`), because a multirotor's accelerometer measures the thrust
direction, not gravity, whenever it accelerates.

:class:`AltitudeFilter` is a third-order complementary filter (baro altitude + vertical
acceleration) for altitude, climb rate and accelerometer bias.

:class:`Estimator` runs :class:`~firmware_py.messages.IntakeResult` records through both
and through the horizontal :class:`~firmware_py.position_estimator.PositionEstimator`
(predicted with the accelerometer the attitude filter rotates to NED), and hands
accepted :class:`~firmware_py.messages.GpsSample` records to the attitude filter
(velocity, with its time of validity) and the position estimator.

Everything is plain Python floats and ``math`` (no numpy): one cycle must cost a few
microseconds in CPython. Frames: NED world, FRD body, quaternion (w, x, y, z) rotating
body to NED, Euler Z-Y-X.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

from firmware_py.gyro_cal import GyroCalibration, GyroCalibrationParams
from firmware_py.messages import (
    AltitudeEstimate,
    AttitudeEstimate,
    GpsSample,
    IntakeResult,
    Quat,
    Vec3,
)
from quadbase.rotations import euler_to_quat, quat_to_euler
from quadbase.units import param as _param

from .config import STANDARD_GRAVITY_M_S2
from .position_estimator import PositionEstimate, PositionEstimator, PositionEstimatorParams

"""Standard gravity [m/s^2] (CGPM 1901)."""

_TWO_PI = 2.0 * math.pi


def _require_positive(obj: Any, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0.0):
            raise ValueError(f"{name} must be finite and > 0, got {value!r}")


def _vec3(name: str, value: Any) -> tuple[float, float, float]:
    """Unpack a finite 3-vector or raise ValueError naming the argument."""
    try:
        a, b, c = value
        s = a + b + c
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a sequence of 3 numbers, got {value!r}") from None
    if s - s != 0.0:
        raise ValueError(f"{name} must be finite, got {value!r}")
    return a, b, c


# (standard deviations)^2 of the low-passed correction's noise it may have and count as
# settled (see AttitudeFilter's notes)
_SETTLE_NOISE_Z2 = 4.0


@dataclass(frozen=True, slots=True)
class AttitudeFilterParams:
    """Gains and gates of :class:`AttitudeFilter` (see field metadata).

    Small-error dynamics, per axis: ``s^2 + k*s + k*kb`` with k = accel_gain_1_s (roll,
    pitch) or mag_gain_1_s (yaw) and kb = bias_gain_1_s. The defaults (k = 0.4,
    kb = k/4) make both loops critically damped with a double pole at -0.2 rad/s (a
    one-axis bias is learnt without overshoot); before convergence every gain is
    ``init_gain_scale`` times larger (same damping, double pole at -1 rad/s).

    While GPS-aided, each horizontal axis has the tilt error, the velocity error and
    the gyro-bias error coupled as ``s^3 + k1*s^2 + k2*s + k2*kb`` with
    k1 = gps_vel_gain_1_s, k2 = gps_tilt_gain_1_s2. The defaults (1.5, 0.75) give a
    velocity/tilt loop ``s^2 + 1.5 s + 0.75`` (0.87 rad/s, damping 0.87) and, with
    kb = 0.1, poles at -0.68 +- 0.32j and -0.13 rad/s (the slow one is bias
    learning). GPS velocity noise of 0.05 m/s per 10 Hz sample then moves the tilt by
    ``(0.05/g) * sqrt(0.1 * k2^2 / (2 k1))`` = 0.04 deg RMS; the GPS delay (0.11 s) and
    the sample hold cost about 8 deg of phase at the crossover.
    """

    accel_gain_1_s: float = _param(0.4, "1/s", "tilt correction rate per rad of tilt error")
    mag_gain_1_s: float = _param(0.4, "1/s", "heading correction rate per rad of yaw error")
    bias_gain_1_s: float = _param(
        0.1, "1/s", "gyro-bias learning rate per rad/s of correction (0: no bias learning)")
    gyro_bias_max_rad_s: float = _param(0.05, "rad/s", "bound on each estimated bias axis")
    bias_learn_innovation_rad: float = _param(
        math.radians(6.0), "rad", "bias is learnt only while both RMS innovations are "
        "below this (no wind-up during a large initial error or a manoeuvre)")
    accel_gate_min_g: float = _param(0.8, "g", "accel used only if |a| >= this")
    accel_gate_max_g: float = _param(1.2, "g", "accel used only if |a| <= this")
    gravity_m_s2: float = _param(STANDARD_GRAVITY_M_S2, "m/s^2", "local gravity")
    mag_declination_rad: float = _param(
        0.0, "rad", "magnetic declination, east positive (true = magnetic + declination)")
    mag_dt_max_s: float = _param(
        0.1, "s", "longest interval one mag sample's correction may cover")
    bias_learn_delay_s: float = _param(
        1.0, "s", "bias learning starts this long after initialisation, so that the "
        "alignment transient (an initial error from one noisy sample) does not wind it up")
    init_gain_scale: float = _param(
        5.0, "1", "multiplier of the three gains before convergence (fast alignment)")
    converge_innovation_rad: float = _param(
        math.radians(2.0), "rad", "low-passed mean accel and mag innovation (the estimate's "
        "systematic error; the sensor noise averages out) below which the filter counts "
        "as converging")
    converge_correction_rad_s: float = _param(
        0.005, "rad/s", "low-passed correction rate (what is left of the unlearnt gyro "
        "bias) below which the filter counts as converging")
    converge_time_s: float = _param(1.5, "s", "time meeting both conditions to converge")
    innovation_tau_s: float = _param(
        1.0, "s", "time constant of the innovation and correction low-pass filters")
    gps_vel_gain_1_s: float = _param(
        1.5, "1/s", "k1: velocity-estimate correction rate per m/s of GPS velocity error")
    gps_tilt_gain_1_s2: float = _param(
        0.75, "1/s^2", "k2: tilt correction rate [rad/s] per (velocity error / specific "
        "force) [s]")
    gps_accel_gain_1_s: float = _param(
        0.0, "1/s", "accel (gravity-direction) tilt gain while GPS-aided (0: off, so "
        "that a sustained acceleration does not drag the tilt towards level)")
    gps_timeout_s: float = _param(
        0.5, "s", "GPS aiding stops (accel tilt correction resumes) after this long "
        "without a GPS velocity")
    gps_hold_s: float = _param(
        0.25, "s", "longest time the correction rates of one GPS sample are applied")
    gps_reset_innovation_m_s: float = _param(
        5.0, "m/s", "a larger horizontal velocity innovation re-initialises the velocity "
        "estimate instead of correcting the tilt")
    gps_min_specific_force_g: float = _param(
        0.3, "g", "GPS corrects tilt only while the upward specific force is at least "
        "this (tilt is unobservable from velocity without it, e.g. in free fall)")
    velocity_buffer_len: int = _param(
        256, "samples", "IMU samples of velocity history kept for delayed GPS samples; "
        "must cover the GPS delay at the IMU rate (256: 1.0 s at 250 Hz)")

    def __post_init__(self) -> None:
        _require_positive(self, (
            "accel_gain_1_s", "mag_gain_1_s", "gravity_m_s2", "init_gain_scale",
            "converge_innovation_rad", "converge_correction_rad_s", "converge_time_s",
            "innovation_tau_s", "accel_gate_max_g", "mag_dt_max_s",
            "bias_learn_innovation_rad", "gps_vel_gain_1_s", "gps_tilt_gain_1_s2",
            "gps_timeout_s", "gps_hold_s", "gps_reset_innovation_m_s",
            "gps_min_specific_force_g"))
        if not (self.bias_gain_1_s >= 0.0 and self.gyro_bias_max_rad_s >= 0.0):
            raise ValueError("bias_gain_1_s and gyro_bias_max_rad_s must be >= 0")
        if not self.gps_accel_gain_1_s >= 0.0:
            raise ValueError(
                f"gps_accel_gain_1_s must be >= 0, got {self.gps_accel_gain_1_s!r}")
        if not (isinstance(self.velocity_buffer_len, int) and self.velocity_buffer_len >= 2):
            raise ValueError(
                f"velocity_buffer_len must be an int >= 2, got {self.velocity_buffer_len!r}")
        if not 0.0 < self.accel_gate_min_g < self.accel_gate_max_g:
            raise ValueError("need 0 < accel_gate_min_g < accel_gate_max_g")
        if not math.isfinite(self.mag_declination_rad):
            raise ValueError("mag_declination_rad must be finite")
        if not self.bias_learn_delay_s >= 0.0:
            raise ValueError("bias_learn_delay_s must be >= 0")


def attitude_from_accel_mag(accel_frd_m_s2: Vec3, mag_frd_gauss: Vec3,
                            declination_rad: float = 0.0) -> Quat:
    """Attitude of a vehicle at rest from its specific force and magnetic field.

    Roll and pitch come from the gravity direction, yaw from the field after removing
    roll and pitch (tilt compensation), plus the declination.

    Raises
    ------
    ValueError
        If the accel or the horizontal part of the field is (near) zero.
    """
    ax, ay, az = _vec3("accel_frd_m_s2", accel_frd_m_s2)
    mx, my, mz = _vec3("mag_frd_gauss", mag_frd_gauss)
    if ax * ax + ay * ay + az * az < 1e-6:
        raise ValueError("accel_frd_m_s2 has (near) zero norm: no gravity direction")
    roll = math.atan2(-ay, -az)
    pitch = math.atan2(ax, math.hypot(ay, az))
    cr, sr, cp, sp = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
    hy = cr * my - sr * mz
    hx = cp * mx + sp * (sr * my + cr * mz)
    if hx * hx + hy * hy < 1e-12:
        raise ValueError("mag_frd_gauss has no horizontal component: no heading")
    yaw = math.atan2(-hy, hx) + declination_rad
    yaw = math.remainder(yaw, _TWO_PI)
    return euler_to_quat(roll, pitch, yaw)


class AttitudeFilter:
    """Quaternion complementary filter: gyro + accel (tilt) + mag (heading) + gyro bias.

    Parameters
    ----------
    params : AttitudeFilterParams, optional

    Notes
    -----
    The filter starts uninitialised and takes its attitude from the first sample that
    has both an accel inside the gate and a mag (:func:`attitude_from_accel_mag`); or
    call :meth:`reset` with a quaternion. Bias learning starts ``bias_learn_delay_s``
    later and pauses while an innovation exceeds ``bias_learn_innovation_rad``. Until
    :attr:`converged` the gains are multiplied by ``init_gain_scale``. Converged means:
    the low-passed MEAN accel and mag innovations (signed: the accel's as a body
    vector) below ``converge_innovation_rad`` and the low-passed correction rate (the
    part of the gyro bias not yet learnt) within ``converge_correction_rad_s`` plus two
    standard deviations of its noise (its square below the threshold's plus
    ``4 (alpha / 2) Var(c)``, with the correction's variance ``Var(c)`` measured: a
    noisy magnetometer moves the low-passed correction more than the threshold, and so
    does the bias estimate itself at the alignment gains), both for
    ``converge_time_s``. It latches until the next reset.

    The mean, not the mean square: at rest the innovation is the estimate's error plus
    the sensors' noise, and only the error is systematic. A mean square counts the
    noise as error (a magnetometer of 2 deg heading noise would never pass a 2 deg
    threshold however right the attitude); the mean's residual noise is
    ``sigma * sqrt(alpha / 2)`` (``alpha = dt / innovation_tau_s`` per sample: 0.05 sigma
    at 250 Hz), and its lag only makes the criterion later than the true error (it
    follows a decaying error from above). The means start as running averages of the
    samples since the reset (weight ``1 / n`` until that is below ``alpha``), so an
    initial error counts from the first sample on. ``Var(c)`` is measured from the
    differences of successive innovations (``|dv|^2 / 2``), which see the noise but not
    the slow decay of an initial error.

    The correction of one mag sample covers the time since the previous one (up to
    ``mag_dt_max_s``), so the heading loop does not depend on the mag rate.

    **GPS-velocity-aided tilt.** In flight a multirotor's accelerometer measures mostly
    the thrust direction, not gravity: during a sustained 12 deg bank (2 m/s^2
    sideways) the gravity-direction correction would drag the tilt towards level by
    several degrees. So, like ArduPilot's DCM (which removes the GPS-measured
    acceleration) and PX4's EKF (which fuses GPS velocity), the filter also keeps a
    horizontal NED velocity estimate ``v`` integrated from ``R(q) f`` at every IMU sample
    (gravity has no horizontal part) and compares it with each GPS velocity
    (:meth:`update_velocity`) at the GPS sample's time of validity, looked up in a
    ring buffer of the integral. A tilt error ``phi`` (NED, small) makes the
    integrated acceleration wrong by ``phi x (R f)``, i.e. by ``(-F phi_e, F phi_n)``
    north/east for an upward specific force F (about g), so the velocity innovation
    ``e = v_gps - v`` grows at F times the tilt error. Each GPS sample sets, for the
    next ``gps_hold_s`` at most (until the next sample), a velocity correction
    ``k1 e`` [m/s^2] and a rotation rate ``k2 (e_e, -e_n, 0) / F`` [rad/s] about the
    NED north and east axes, applied to the current attitude through the same
    correction vector as the accel and mag terms (so it also feeds bias learning).
    The buffer holds the uncorrected integral and the corrections are kept as an
    offset, so a comparison at the time of validity sees every correction made since
    (a correction of ``v`` is a correction of all its later values). Vertical motion is
    left to :class:`AltitudeFilter`.

    A GPS velocity that arrives before convergence, after a gap longer than
    ``gps_timeout_s`` or with an innovation above ``gps_reset_innovation_m_s`` only
    (re)initialises ``v``; aiding starts with the first one after convergence that
    finds ``v`` initialised (no motion is needed: at rest the GPS reads zero). While
    aided the gravity-direction correction uses ``gps_accel_gain_1_s`` (default 0:
    off) and the tilt innovation for bias gating is the tilt implied by the velocity
    innovation, ``k1 |e| / g``. After ``gps_timeout_s`` without a GPS velocity the
    filter falls back to the accelerometer at ``accel_gain_1_s``. Before convergence
    (alignment, normally at rest) the accelerometer alone corrects tilt.
    """

    def __init__(self, params: AttitudeFilterParams | None = None) -> None:
        self.params = p = params if params is not None else AttitudeFilterParams()
        self._gate_lo_sq = (p.accel_gate_min_g * p.gravity_m_s2) ** 2
        self._gate_hi_sq = (p.accel_gate_max_g * p.gravity_m_s2) ** 2
        self._conv_sq = p.converge_innovation_rad ** 2
        self._settle_sq = p.converge_correction_rad_s ** 2
        self._learn_sq = p.bias_learn_innovation_rad ** 2
        self._inv_tau = 1.0 / p.innovation_tau_s
        self._declination = p.mag_declination_rad
        self._bias_max = p.gyro_bias_max_rad_s
        self._mag_dt_max = p.mag_dt_max_s
        self._gps_timeout = p.gps_timeout_s
        self._gps_hold = p.gps_hold_s
        self._k_acc_gps = p.gps_accel_gain_1_s
        self._buf_len = p.velocity_buffer_len
        self.reset()

    def reset(self, q_wxyz: Quat | None = None,
              gyro_bias_frd_rad_s: Vec3 = (0.0, 0.0, 0.0)) -> None:
        """Forget the state; with ``q_wxyz``, start from that attitude (not converged).

        Raises
        ------
        ValueError
            If ``q_wxyz`` is not 4 finite numbers of non-zero norm, or the bias is not
            3 finite numbers.
        """
        self._bx, self._by, self._bz = _vec3("gyro_bias_frd_rad_s", gyro_bias_frd_rad_s)
        self._rates: Vec3 = (0.0, 0.0, 0.0)
        self._accel_down = 0.0
        self._accel_n = self._accel_e = 0.0
        self._converged = False
        self._set_gain_scale(self.params.init_gain_scale)
        self._conv_timer_s = 0.0
        self._cx = self._cy = self._cz = 0.0
        # low-passed noise power of c per IMU sample [rad^2/s^2], and this sample's part
        self._c_var = self._c_var_in = 0.0
        self._acc_innov_sq = self._mag_innov_sq = 4.0 * self._conv_sq
        # low-passed mean innovations for convergence: accel (body vector), mag [rad]
        self._acc_mx = self._acc_my = self._acc_mz = self._mag_m = 0.0
        self._acc_n = self._mag_n = 0  # samples averaged so far (running mean first)
        self._acc_px = self._acc_py = self._acc_pz = self._mag_p = 0.0  # previous samples
        self._mag_elapsed_s = 0.0
        self._learning = False
        self._since_init_s = 0.0
        self._initialised = False
        self._reset_velocity()
        self._w, self._x, self._y, self._z = 1.0, 0.0, 0.0, 0.0
        if q_wxyz is not None:
            self._set_quaternion(q_wxyz)

    def _reset_velocity(self) -> None:
        """Forget the velocity estimate, its history and the GPS aiding state."""
        n = self.params.velocity_buffer_len
        self._time_s = 0.0  # filter time: sum of the IMU intervals since reset
        self._un = self._ue = 0.0  # uncorrected integral of the NE acceleration [m/s]
        self._von = self._voe = 0.0  # corrections so far: v = integral + offset [m/s]
        self._buf_t = [-math.inf] * n
        self._buf_n = [0.0] * n
        self._buf_e = [0.0] * n
        self._buf_i = 0  # next slot to write
        self._since_gps_s = math.inf
        self._vel_valid = False
        self._aided = False
        self._rvn = self._rve = 0.0  # velocity correction rate [m/s^2]
        self._rtn = self._rte = 0.0  # tilt correction rate about NED north, east [rad/s]

    def _set_gain_scale(self, scale: float) -> None:
        self._k_acc = self.params.accel_gain_1_s * scale
        self._k_mag = self.params.mag_gain_1_s * scale
        self._k_bias = self.params.bias_gain_1_s * scale

    def _set_quaternion(self, q: Any) -> None:
        try:
            w, x, y, z = (float(c) for c in q)
        except (TypeError, ValueError):
            raise ValueError(f"q_wxyz must be 4 numbers, got {q!r}") from None
        n = math.sqrt(w * w + x * x + y * y + z * z)
        if not (math.isfinite(n) and n > 1e-9):
            raise ValueError(f"q_wxyz must be finite with non-zero norm, got {q!r}")
        self._w, self._x, self._y, self._z = w / n, x / n, y / n, z / n
        self._initialised = True

    @property
    def initialised(self) -> bool:
        """True once the filter has an attitude."""
        return self._initialised

    @property
    def converged(self) -> bool:
        """True once aligned (see class notes); latched until reset."""
        return self._converged

    @property
    def q_wxyz(self) -> Quat:
        """Attitude quaternion (w, x, y, z), body FRD -> NED."""
        return (self._w, self._x, self._y, self._z)

    @property
    def gyro_bias_frd_rad_s(self) -> Vec3:
        """Estimated gyro bias [rad/s] (measured = true + bias)."""
        return (self._bx, self._by, self._bz)

    def set_gyro_bias(self, bias_frd_rad_s: Vec3) -> None:
        """Replace the gyro-bias estimate (e.g. by a calibration at rest), bounded."""
        lim = self._bias_max
        bx, by, bz = _vec3("bias_frd_rad_s", bias_frd_rad_s)
        self._bx, self._by, self._bz = (max(-lim, min(lim, v)) for v in (bx, by, bz))

    @property
    def rates_frd_rad_s(self) -> Vec3:
        """Last gyro sample minus the estimated bias [rad/s]."""
        return self._rates

    @property
    def accel_down_m_s2(self) -> float:
        """NED down component of the last accel sample [m/s^2] (about -g at rest).

        Rotated with the attitude predicted to the sample's time (before that sample's
        correction, which changes it by far less than the sensor's noise).
        """
        return self._accel_down

    @property
    def accel_ne_m_s2(self) -> tuple[float, float]:
        """NED north and east components of the last accel sample [m/s^2] (the
        horizontal kinematic acceleration: gravity has none), rotated like
        :attr:`accel_down_m_s2`; zero before initialisation."""
        return self._accel_n, self._accel_e

    @property
    def innovation_rms_rad(self) -> tuple[float, float]:
        """Low-passed RMS (tilt, mag heading) innovation [rad].

        The tilt innovation is the accelerometer's while not GPS-aided and the tilt
        implied by the GPS velocity innovation (``k1 |e| / g``) while aided.
        """
        return (math.sqrt(self._acc_innov_sq), math.sqrt(self._mag_innov_sq))

    @property
    def gps_aided(self) -> bool:
        """True while GPS velocity, not the accelerometer, corrects roll and pitch."""
        return self._aided

    @property
    def velocity_ne_m_s(self) -> tuple[float, float] | None:
        """Horizontal velocity estimate (north, east) [m/s]; None until a GPS velocity
        initialised it (and again after a GPS timeout)."""
        if not self._vel_valid:
            return None
        return (self._un + self._von, self._ue + self._voe)

    def euler_rad(self) -> tuple[float, float, float]:
        """(roll, pitch, yaw) [rad], Z-Y-X."""
        return quat_to_euler((self._w, self._x, self._y, self._z))

    def down_component(self, v_frd: Vec3) -> float:
        """NED down component of a body FRD vector, rotated by the current attitude."""
        w, x, y, z = self._w, self._x, self._y, self._z
        return (2.0 * (x * z - w * y) * v_frd[0] + 2.0 * (y * z + w * x) * v_frd[1]
                + (w * w - x * x - y * y + z * z) * v_frd[2])

    def estimate(self, time_us: int) -> AttitudeEstimate:
        """The current state as an :class:`AttitudeEstimate` stamped ``time_us``."""
        q = (self._w, self._x, self._y, self._z)
        roll, pitch, yaw = quat_to_euler(q)  # positional, not a *-call: once per cycle
        return AttitudeEstimate(time_us, q, roll, pitch, yaw, self._rates,
                                (self._bx, self._by, self._bz))

    def update(self, dt_s: float, gyro_frd_rad_s: Vec3, accel_frd_m_s2: Vec3,
               mag_frd_gauss: Vec3 | None = None) -> None:
        """Advance the filter by one IMU sample.

        Parameters
        ----------
        dt_s : float
            Time since the previous sample [s], in (0, 1].
        gyro_frd_rad_s : Vec3
            Measured body rates [rad/s].
        accel_frd_m_s2 : Vec3
            Measured specific force [m/s^2]; used for tilt only if its norm is inside
            the gate (so never when it is zero, e.g. in free fall).
        mag_frd_gauss : Vec3 or None
            Magnetic field [gauss] if a new sample arrived, else None.

        Raises
        ------
        ValueError
            If dt_s is not in (0, 1] or a vector is not 3 finite numbers.

        Notes
        -----
        The complementary filter the report's chapter 7 asks for, in Mahony's form
        (the gyro integrated, the other sensors feeding back correction rates), one
        method per step:

        1. :meth:`_predict`: ``q- = q * (1, (gyro - bias) dt / 2)``.
        2. :meth:`_integrate_velocity`: the NE velocity from ``R(q-) f`` (GPS aiding).
        3. Correction rates ``c`` [rad/s, body], summed:
           :meth:`_accel_tilt_correction` (gravity direction, ``accel_gain_1_s``),
           :meth:`_gps_tilt_correction` (GPS velocity innovation, ``gps_tilt_gain_1_s2``,
           while aided), :meth:`_mag_yaw_correction` (heading about NED down,
           ``mag_gain_1_s``).
        4. :meth:`_apply_correction`: ``q = normalise(q- * (1, c dt / 2))``.
        5. :meth:`_learn_bias`: ``bias -= bias_gain_1_s c dt`` (the integral term).
        """
        if not 0.0 < dt_s <= 1.0:
            raise ValueError(f"dt_s must be in (0, 1] s, got {dt_s!r}")
        try:
            gx, gy, gz = gyro_frd_rad_s
            ax, ay, az = accel_frd_m_s2
            mx, my, mz = (0.0, 0.0, 0.0) if mag_frd_gauss is None else mag_frd_gauss
            s = gx + gy + gz + ax + ay + az + mx + my + mz
        except (TypeError, ValueError):
            s = math.nan
        if s - s != 0.0:  # NaN or inf somewhere, or a bad shape: name the culprit
            _vec3("gyro_frd_rad_s", gyro_frd_rad_s)
            _vec3("accel_frd_m_s2", accel_frd_m_s2)
            _vec3("mag_frd_gauss", mag_frd_gauss)
            raise ValueError("inputs must be finite")  # only their sum overflowed
        if not self._initialised:
            self._try_initialise(ax, ay, az, mag_frd_gauss)
            self._rates = (gx - self._bx, gy - self._by, gz - self._bz)
            self._accel_down = self.down_component((ax, ay, az))
            return
        # Predict with the gyro; sum the correction rates c [rad/s, body] of the
        # accelerometer, GPS velocity and magnetometer at the predicted attitude; rotate
        # by c dt; learn the gyro bias from c (see Notes).
        w, x, y, z = self._predict(dt_s, gx, gy, gz)
        # Rows of R(q): north and east axes, and gravity's direction ("down"), in body.
        nx, ny, nz = 1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y - w * z), 2.0 * (x * z + w * y)
        ex, ey, ez = 2.0 * (x * y + w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z - w * x)
        dx, dy, dz = 2.0 * (x * z - w * y), 2.0 * (y * z + w * x), w * w - x * x - y * y + z * z
        self._accel_down = dx * ax + dy * ay + dz * az
        an, ae = nx * ax + ny * ay + nz * az, ex * ax + ey * ay + ez * az
        self._accel_n, self._accel_e = an, ae
        since = self._integrate_velocity(dt_s, an, ae)
        aided = self._aided
        alpha = dt_s * self._inv_tau  # of the innovation low-pass filters
        alpha = alpha if alpha < 1.0 else 1.0
        cx, cy, cz = self._accel_tilt_correction(ax, ay, az, dx, dy, dz, aided, alpha)
        if aided and since <= self._gps_hold:
            gps_x, gps_y, gps_z = self._gps_tilt_correction(dt_s, nx, ny, nz, ex, ey, ez)
            cx += gps_x
            cy += gps_y
            cz += gps_z
        self._mag_elapsed_s += dt_s
        if mag_frd_gauss is not None:
            k = self._mag_yaw_correction(dt_s, alpha, mx, my, mz, nx, ny, nz, ex, ey, ez)
            if k is not None:  # a rotation about the NED down axis only
                cx, cy, cz = cx + k * dx, cy + k * dy, cz + k * dz
        self._apply_correction(dt_s, w, x, y, z, cx, cy, cz)
        self._learn_bias(dt_s, cx, cy, cz)
        if not self._converged:
            self._check_convergence(dt_s, cx, cy, cz, alpha)

    def _predict(self, dt_s: float, gx: float, gy: float, gz: float) -> Quat:
        """Gyro prediction: ``q- = q * (1, omega dt / 2)`` with ``omega = gyro - bias``.

        The first-order step of ``q_dot = q * (0, omega) / 2`` (renormalised after the
        correction, :meth:`_apply_correction`). Stores the bias-corrected rates.
        """
        rx, ry, rz = gx - self._bx, gy - self._by, gz - self._bz
        self._rates = (rx, ry, rz)
        h = 0.5 * dt_s
        ox, oy, oz = rx * h, ry * h, rz * h
        w, x, y, z = self._w, self._x, self._y, self._z
        return (w - x * ox - y * oy - z * oz, x + w * ox + y * oz - z * oy,
                y + w * oy + z * ox - x * oz, z + w * oz + x * oy - y * ox)

    def _integrate_velocity(self, dt_s: float, accel_n_m_s2: float,
                            accel_e_m_s2: float) -> float:
        """Integrate the NE acceleration (``R(q) f``; gravity has no NE part) into the
        velocity history, and drop GPS aiding after ``gps_timeout_s`` without a GPS
        velocity. Returns the time since the last GPS velocity [s]."""
        t = self._time_s + dt_s
        self._time_s = t
        i = self._buf_i
        self._buf_t[i] = t
        self._buf_n[i] = self._un = self._un + accel_n_m_s2 * dt_s
        self._buf_e[i] = self._ue = self._ue + accel_e_m_s2 * dt_s
        i += 1
        self._buf_i = 0 if i == self._buf_len else i
        since = self._since_gps_s + dt_s
        self._since_gps_s = since
        if since > self._gps_timeout and self._vel_valid:
            self._vel_valid = self._aided = False  # GPS lost: back to the accelerometer
        return since

    def _accel_tilt_correction(self, ax: float, ay: float, az: float, dx: float, dy: float,
                               dz: float, aided: bool, alpha: float) -> Vec3:
        """Accelerometer tilt correction rate [rad/s, body]: ``k (u x d)``.

        ``u = -a / |a|`` is the measured gravity direction and ``d`` the estimated one
        (both body FRD); their cross product is the small rotation taking the estimate
        towards the measurement, about a horizontal axis. ``k`` is ``accel_gain_1_s``
        (times ``init_gain_scale`` before convergence), ``gps_accel_gain_1_s`` while
        GPS-aided; zero when ``|a|`` is outside the gate. Low-passes the innovation
        ``|u x d|^2`` (not while aided: the GPS sets it then) and, before convergence,
        ``u x d`` itself (its mean, :meth:`_check_convergence`).
        """
        n2 = ax * ax + ay * ay + az * az
        k = self._k_acc_gps if aided else self._k_acc
        if not (k > 0.0 and self._gate_lo_sq <= n2 <= self._gate_hi_sq):
            return 0.0, 0.0, 0.0
        kn = -1.0 / math.sqrt(n2)  # measured down = -a / |a|
        ux, uy, uz = ax * kn, ay * kn, az * kn
        vx, vy, vz = uy * dz - uz * dy, uz * dx - ux * dz, ux * dy - uy * dx
        if not aided:
            self._acc_innov_sq += (vx * vx + vy * vy + vz * vz - self._acc_innov_sq) * alpha
            if not self._converged:
                self._accel_innovation_stats(vx, vy, vz, k, alpha)
        return k * vx, k * vy, k * vz

    def _accel_innovation_stats(self, vx: float, vy: float, vz: float, k: float,
                                alpha: float) -> None:
        """Before convergence: low-pass the accel innovation ``v`` [rad, body] (its mean)
        and add this sample's noise power of the correction ``k v`` [rad^2/s^2] to
        ``_c_var_in``, from the difference to the previous sample (``|dv|^2 / 2``: the
        noise's variance, not the slow change of the error)."""
        n = self._acc_n + 1
        self._acc_n = n
        a = 1.0 / n if n * alpha < 1.0 else alpha
        self._acc_mx += (vx - self._acc_mx) * a
        self._acc_my += (vy - self._acc_my) * a
        self._acc_mz += (vz - self._acc_mz) * a
        if n > 1:
            dx, dy, dz = vx - self._acc_px, vy - self._acc_py, vz - self._acc_pz
            self._c_var_in += 0.5 * k * k * (dx * dx + dy * dy + dz * dz)
        self._acc_px, self._acc_py, self._acc_pz = vx, vy, vz

    def _gps_tilt_correction(self, dt_s: float, nx: float, ny: float, nz: float, ex: float,
                             ey: float, ez: float) -> Vec3:
        """GPS-velocity tilt correction rate [rad/s, body], held from the last GPS sample.

        The rates ``k2 (e_e, -e_n) / F`` about NED north and east that
        :meth:`update_velocity` set (``k2 = gps_tilt_gain_1_s2``, ``e`` the velocity
        innovation, ``F`` the upward specific force), rotated into body:
        ``R^T (r_n, r_e, 0)`` with the north and east rows ``n``, ``e`` of ``R``. Also
        applies that sample's velocity correction ``k1 e`` (``k1 = gps_vel_gain_1_s``)
        to the velocity estimate.
        """
        rn, re = self._rtn, self._rte
        self._von += self._rvn * dt_s
        self._voe += self._rve * dt_s
        return rn * nx + re * ex, rn * ny + re * ey, rn * nz + re * ez

    def _mag_yaw_correction(self, dt_s: float, alpha: float, mx: float, my: float,
                            mz: float, nx: float, ny: float, nz: float, ex: float,
                            ey: float, ez: float) -> float | None:
        """Magnetometer heading correction: a rate [rad/s] about the NED down axis.

        The field's horizontal NED components give the heading error ``err`` (measured
        heading minus ``mag_declination_rad``, wrapped to [-pi, pi]); the rate is
        ``-k err`` with ``k = mag_gain_1_s`` (times ``init_gain_scale`` before
        convergence), scaled by the time since the previous mag sample over ``dt_s``
        (at most ``mag_dt_max_s``) so the heading loop does not depend on the mag rate.
        Being about the down axis it cannot tilt the estimate. None if the field has no
        horizontal part. Low-passes the innovation ``err^2`` and, before convergence,
        ``err`` itself (its mean, :meth:`_check_convergence`).
        """
        hx = nx * mx + ny * my + nz * mz
        hy = ex * mx + ey * my + ez * mz
        span = self._mag_elapsed_s
        self._mag_elapsed_s = 0.0
        if not hx * hx + hy * hy > 1e-12:
            return None
        err = math.atan2(hy, hx) - self._declination
        if err > math.pi:
            err -= _TWO_PI
        elif err < -math.pi:
            err += _TWO_PI
        self._mag_innov_sq += (err * err - self._mag_innov_sq) * alpha
        span = span if span < self._mag_dt_max else self._mag_dt_max
        k = self._k_mag * span / dt_s
        if not self._converged:
            self._mag_innovation_stats(err, k, alpha)
        return -k * err

    def _mag_innovation_stats(self, err: float, k: float, alpha: float) -> None:
        """Before convergence: low-pass the heading innovation ``err`` [rad] (its mean)
        and add this sample's noise power of the correction ``k err`` [rad^2/s^2] to
        ``_c_var_in`` (``k`` [1/s] includes the span over ``dt_s``), from the difference
        to the previous mag sample."""
        n = self._mag_n + 1
        self._mag_n = n
        a = 1.0 / n if n * alpha < 1.0 else alpha
        self._mag_m += (err - self._mag_m) * a
        if n > 1:
            d = err - self._mag_p
            self._c_var_in += 0.5 * k * k * d * d
        self._mag_p = err

    def _apply_correction(self, dt_s: float, w: float, x: float, y: float, z: float,
                          cx: float, cy: float, cz: float) -> None:
        """Correction: ``q = q- * (1, c dt / 2)``, renormalised, with ``c`` the summed
        correction rate [rad/s, body]."""
        h = 0.5 * dt_s
        ox, oy, oz = cx * h, cy * h, cz * h
        w, x, y, z = (w - x * ox - y * oy - z * oz, x + w * ox + y * oz - z * oy,
                      y + w * oy + z * ox - x * oz, z + w * oz + x * oy - y * ox)
        k = 1.0 / math.sqrt(w * w + x * x + y * y + z * z)
        self._w, self._x, self._y, self._z = w * k, x * k, y * k, z * k

    def _learn_bias(self, dt_s: float, cx: float, cy: float, cz: float) -> None:
        """Gyro-bias learning, the integral term: ``b -= kb c dt``, bounded.

        ``kb = bias_gain_1_s`` (times ``init_gain_scale`` before convergence). Only
        from ``bias_learn_delay_s`` after initialisation and while both low-passed
        innovations are below ``bias_learn_innovation_rad`` (no wind-up during a large
        error or a manoeuvre); each axis within ``gyro_bias_max_rad_s``.
        """
        if not (self._learning and self._acc_innov_sq < self._learn_sq
                and self._mag_innov_sq < self._learn_sq):
            return
        k = self._k_bias * dt_s
        lim = self._bias_max
        bx, by, bz = self._bx - k * cx, self._by - k * cy, self._bz - k * cz
        self._bx = lim if bx > lim else (-lim if bx < -lim else bx)
        self._by = lim if by > lim else (-lim if by < -lim else by)
        self._bz = lim if bz > lim else (-lim if bz < -lim else bz)

    def _integral_at(self, time_s: float) -> tuple[float, float] | None:
        """The NE velocity integral at filter time ``time_s`` (linear interpolation
        between IMU samples; the newest if later); None if older than the history."""
        tb, bn, be = self._buf_t, self._buf_n, self._buf_e
        i = self._buf_i - 1  # the newest slot (index -1 wraps to the last)
        ti = tb[i]
        if time_s >= ti:
            return bn[i], be[i]
        for _ in range(len(tb) - 1):
            j = i - 1 if i > 0 else len(tb) - 1
            tj = tb[j]
            if tj <= time_s:
                if tj == -math.inf:
                    return None  # the history does not reach back that far yet
                f = (time_s - tj) / (ti - tj)
                return bn[j] + f * (bn[i] - bn[j]), be[j] + f * (be[i] - be[j])
            i, ti = j, tj
        return None

    def update_velocity(self, vel_ned_m_s: Vec3, age_s: float) -> bool:
        """Correct the tilt with a GPS velocity (see the class notes).

        Parameters
        ----------
        vel_ned_m_s : Vec3
            GPS velocity in NED [m/s]; the down component is not used.
        age_s : float
            How long before the latest IMU sample the velocity was valid [s] (GPS delay
            plus the time from the GPS output to that IMU sample); a slightly negative
            age (down to -0.1 s) counts as 0.

        Returns
        -------
        bool
            False if the sample was ignored: filter not initialised, or ``age_s``
            outside the velocity history.

        Raises
        ------
        ValueError
            If ``vel_ned_m_s`` is not 3 finite numbers or ``age_s`` is not finite.
        """
        vn, ve, _ = _vec3("vel_ned_m_s", vel_ned_m_s)
        if age_s - age_s != 0.0:
            raise ValueError(f"age_s must be finite, got {age_s!r}")
        if not self._initialised or age_s < -0.1:
            return False
        found = self._integral_at(self._time_s - (age_s if age_s > 0.0 else 0.0))
        if found is None:
            return False
        p = self.params
        en, ee = vn - found[0] - self._von, ve - found[1] - self._voe
        gap, self._since_gps_s = self._since_gps_s, 0.0
        e2 = en * en + ee * ee
        if not (self._converged and self._vel_valid
                and e2 <= p.gps_reset_innovation_m_s ** 2):
            # (Re)initialise the velocity estimate; no tilt information from this one.
            self._von += en
            self._voe += ee
            self._vel_valid = True
            self._rvn = self._rve = self._rtn = self._rte = 0.0
            return True
        self._aided = True
        k1, g = p.gps_vel_gain_1_s, p.gravity_m_s2
        self._rvn, self._rve = k1 * en, k1 * ee
        f_up = -self._accel_down
        if f_up >= p.gps_min_specific_force_g * g:
            k = p.gps_tilt_gain_1_s2 / f_up
            self._rtn, self._rte = k * ee, -k * en
        else:
            self._rtn = self._rte = 0.0
        alpha = gap * self._inv_tau
        alpha = alpha if alpha < 1.0 else 1.0
        self._acc_innov_sq += (k1 * k1 * e2 / (g * g) - self._acc_innov_sq) * alpha
        return True

    def _try_initialise(self, ax: float, ay: float, az: float, mag: Vec3 | None) -> None:
        n2 = ax * ax + ay * ay + az * az
        if mag is None or not self._gate_lo_sq <= n2 <= self._gate_hi_sq:
            return
        try:
            q = attitude_from_accel_mag((ax, ay, az), mag, self._declination)
        except ValueError:
            return  # field with no horizontal part: wait for a usable sample
        self._set_quaternion(q)

    def _check_convergence(self, dt_s: float, cx: float, cy: float, cz: float,
                           alpha: float) -> None:
        """Count time with small mean innovations and a settled bias; latch converged.

        The means are those the correction methods low-pass (see the class notes); an
        innovation not yet seen (no accel in the gate, no mag) does not count as small.
        """
        self._since_init_s += dt_s
        if self._since_init_s >= self.params.bias_learn_delay_s:
            self._learning = True
        self._cx += (cx - self._cx) * alpha
        self._cy += (cy - self._cy) * alpha
        self._cz += (cz - self._cz) * alpha
        mean_sq = self._cx * self._cx + self._cy * self._cy + self._cz * self._cz
        self._c_var += (self._c_var_in - self._c_var) * alpha
        self._c_var_in = 0.0
        # |LP(c)|^2 less (2 sigma)^2 of its noise, (alpha / 2) Var(c), against the threshold
        settled = mean_sq - self._c_var * (0.5 * _SETTLE_NOISE_Z2) * alpha
        mx, my, mz, mm = self._acc_mx, self._acc_my, self._acc_mz, self._mag_m
        if (settled < self._settle_sq and mx * mx + my * my + mz * mz < self._conv_sq
                and mm * mm < self._conv_sq and self._acc_n and self._mag_n):
            self._conv_timer_s += dt_s
            if self._conv_timer_s >= self.params.converge_time_s and self._learning:
                self._converged = True
                self._set_gain_scale(1.0)
        else:
            self._conv_timer_s = 0.0


@dataclass(frozen=True, slots=True)
class AltitudeFilterParams:
    """Tuning of :class:`AltitudeFilter` (see field metadata).

    The error dynamics have the characteristic polynomial ``(s + w)^3`` with
    ``w = bandwidth_rad_s`` (``(s + w)^2`` without accel-bias estimation): the filter
    trusts the accelerometer above ``w`` and the barometer below it.
    """

    bandwidth_rad_s: float = _param(1.0, "rad/s", "pole of the baro/accel error dynamics")
    estimate_accel_bias: bool = _param(True, "1", "third-order filter with accel bias state")
    accel_bias_max_m_s2: float = _param(1.0, "m/s^2", "bound on the vertical accel bias")
    gravity_m_s2: float = _param(STANDARD_GRAVITY_M_S2, "m/s^2", "local gravity")
    baro_dt_max_s: float = _param(
        0.2, "s", "longest interval one baro correction may cover (clamps after a gap)")
    gps_fallback_after_s: float = _param(
        0.5, "s", "without a baro sample this long, GPS vertical velocity corrects the "
        "climb rate (a failed barometer: the landing needs a climb rate that sees the "
        "touchdown)")
    gps_climb_gain_1_s: float = _param(
        2.0, "1/s", "gain of the GPS climb-rate correction in the baro fallback")

    def __post_init__(self) -> None:
        _require_positive(self, ("bandwidth_rad_s", "gravity_m_s2", "baro_dt_max_s",
                                 "gps_fallback_after_s", "gps_climb_gain_1_s"))
        if not self.accel_bias_max_m_s2 >= 0.0:
            raise ValueError("accel_bias_max_m_s2 must be >= 0")


class AltitudeFilter:
    """Baro + vertical-acceleration complementary filter (altitude up, climb rate up).

    States: altitude h [m], climb rate v [m/s], vertical accel bias b [m/s^2].
    Prediction at every IMU sample with the kinematic up acceleration
    ``a = -(f_down + g) - b``; correction with the baro error ``e = h_baro - h`` when a
    baro sample arrives, scaled by the time since the previous baro sample:
    ``h += k1 e T``, ``v += k2 e T``, ``b -= k3 e T`` with (k1, k2, k3) = (3w, 3w^2,
    w^3). Starts at the first baro altitude with v = 0.

    Baro fallback: once no baro sample came for ``gps_fallback_after_s`` (a failed
    barometer), a GPS vertical velocity ``v_gps`` corrects the climb rate and the bias,
    ``v += kg e T``, ``b -= (kg^2 / 4) e T`` with ``e = v_gps - v`` and T the time since
    the previous GPS correction (at most ``baro_dt_max_s``): the altitude then drifts
    only with the integral of the small velocity error, and a touchdown shows as a
    climb rate going to zero (the accelerometer alone keeps descending in its
    estimate when the ground stops the vehicle without a sharp impact).
    """

    def __init__(self, params: AltitudeFilterParams | None = None) -> None:
        self.params = p = params if params is not None else AltitudeFilterParams()
        w = p.bandwidth_rad_s
        if p.estimate_accel_bias:
            self._k1, self._k2, self._k3 = 3.0 * w, 3.0 * w * w, w * w * w
        else:
            self._k1, self._k2, self._k3 = 2.0 * w, w * w, 0.0
        self.reset()

    def reset(self) -> None:
        """Forget the state; re-initialise at the next baro sample."""
        self._h = self._v = self._b = 0.0
        self._baro_dt_s = 0.0
        self._gps_dt_s = 0.0
        self._initialised = False

    @property
    def baro_fallback(self) -> bool:
        """No baro sample for ``gps_fallback_after_s``: GPS climb rate is used."""
        return self._initialised and self._baro_dt_s > self.params.gps_fallback_after_s

    def update_gps_climb(self, climb_rate_m_s: float) -> bool:
        """Correct the climb rate with a GPS vertical velocity (up) [m/s] if the baro
        has fallen silent (see the class notes); returns True if it was used.

        Raises
        ------
        ValueError
            If ``climb_rate_m_s`` is not finite.
        """
        if climb_rate_m_s - climb_rate_m_s != 0.0:
            raise ValueError(f"climb_rate_m_s must be finite, got {climb_rate_m_s!r}")
        t, self._gps_dt_s = self._gps_dt_s, 0.0
        if not self.baro_fallback:
            return False
        p = self.params
        t = t if t < p.baro_dt_max_s else p.baro_dt_max_s
        k = p.gps_climb_gain_1_s
        e = (climb_rate_m_s - self._v) * t
        self._v += k * e
        lim = p.accel_bias_max_m_s2
        b = self._b - 0.25 * k * k * e
        self._b = lim if b > lim else (-lim if b < -lim else b)
        return True

    @property
    def initialised(self) -> bool:
        """True once a baro altitude has been received."""
        return self._initialised

    @property
    def altitude_m(self) -> float:
        """Altitude above the baro reference [m], up positive."""
        return self._h

    @property
    def climb_rate_m_s(self) -> float:
        """Vertical speed [m/s], up positive."""
        return self._v

    @property
    def accel_bias_m_s2(self) -> float:
        """Estimated bias of the up acceleration [m/s^2] (measured = true + bias)."""
        return self._b

    def update(self, dt_s: float, accel_down_m_s2: float,
               baro_alt_m: float | None = None) -> None:
        """Advance by one IMU sample, correcting with a baro sample if given.

        Parameters
        ----------
        dt_s : float
            Time since the previous update [s], in (0, 1].
        accel_down_m_s2 : float
            NED down component of the measured specific force [m/s^2] (about -g at
            rest).
        baro_alt_m : float or None
            Baro altitude above the start reference [m], up positive, if a new sample
            arrived.

        Raises
        ------
        ValueError
            If dt_s is not in (0, 1] or an input is not finite.
        """
        if not 0.0 < dt_s <= 1.0:
            raise ValueError(f"dt_s must be in (0, 1] s, got {dt_s!r}")
        if accel_down_m_s2 - accel_down_m_s2 != 0.0:
            raise ValueError(f"accel_down_m_s2 must be finite, got {accel_down_m_s2!r}")
        if baro_alt_m is not None and baro_alt_m - baro_alt_m != 0.0:
            raise ValueError(f"baro_alt_m must be finite, got {baro_alt_m!r}")
        if not self._initialised:
            if baro_alt_m is not None:
                self._h, self._v, self._b = float(baro_alt_m), 0.0, 0.0
                self._baro_dt_s = 0.0
                self._initialised = True
            return
        a = -(accel_down_m_s2 + self.params.gravity_m_s2) - self._b
        v = self._v
        self._h += (v + 0.5 * a * dt_s) * dt_s
        self._v = v + a * dt_s
        self._baro_dt_s += dt_s
        self._gps_dt_s += dt_s
        if baro_alt_m is None:
            return
        t = self._baro_dt_s
        t = t if t < self.params.baro_dt_max_s else self.params.baro_dt_max_s
        self._baro_dt_s = 0.0
        e = (baro_alt_m - self._h) * t
        self._h += self._k1 * e
        self._v += self._k2 * e
        if self._k3:
            lim = self.params.accel_bias_max_m_s2
            b = self._b - self._k3 * e
            self._b = lim if b > lim else (-lim if b < -lim else b)


@dataclass(frozen=True, slots=True)
class EstimatorParams:
    """Parameters of :class:`Estimator`.

    Attributes
    ----------
    attitude : AttitudeFilterParams
    altitude : AltitudeFilterParams
    position : PositionEstimatorParams
        Horizontal estimator (its ``gps_delay_s`` is its own: keep it equal to
        ``gps_delay_s`` here).
    dt_max_s : float
        Longest interval [s] one IMU update may integrate; intervals of messages
        without a usable IMU sample are added to the next update up to this bound.
    gps_aiding : bool
        Use GPS velocity to correct roll and pitch (False: accelerometer only).
    gps_delay_s : float
        GPS receiver latency [s]: a sample stamped ``time_us`` describes the state
        ``gps_delay_s`` earlier (PX4's EKF2_GPS_DELAY, default 110 ms).
    gps_min_fix_type : int
        Lowest MAVLink GPS_FIX_TYPE used for aiding (3: 3D fix).
    """

    attitude: AttitudeFilterParams = field(default_factory=AttitudeFilterParams)
    altitude: AltitudeFilterParams = field(default_factory=AltitudeFilterParams)
    dt_max_s: float = _param(0.02, "s", "longest interval one IMU update may integrate")
    gps_aiding: bool = _param(True, "1", "correct roll and pitch with GPS velocity")
    gps_delay_s: float = _param(
        0.11, "s", "GPS latency: a sample describes the state this long before its time_us")
    gps_min_fix_type: int = _param(3, "1", "lowest GPS_FIX_TYPE used for aiding (3: 3D)")
    gyro_calibration: GyroCalibrationParams | None = field(
        default_factory=GyroCalibrationParams,
        metadata={"doc": "gyro calibration at rest on start (None: off)"})
    position: PositionEstimatorParams = field(
        default_factory=PositionEstimatorParams,
        metadata={"doc": "horizontal position/velocity estimator"})

    def __post_init__(self) -> None:
        _require_positive(self, ("dt_max_s",))
        if not (math.isfinite(self.gps_delay_s) and self.gps_delay_s >= 0.0):
            raise ValueError(f"gps_delay_s must be finite and >= 0, got {self.gps_delay_s!r}")


class Estimator:
    """Runs intake results through the attitude and altitude filters.

    Parameters
    ----------
    params : EstimatorParams, optional
    """

    def __init__(self, params: EstimatorParams | None = None) -> None:
        self.params = params if params is not None else EstimatorParams()
        self.attitude_filter = AttitudeFilter(self.params.attitude)
        self.altitude_filter = AltitudeFilter(self.params.altitude)
        self.position_filter = PositionEstimator(self.params.position)
        self.gyro_calibration = GyroCalibration(self.params.gyro_calibration)
        if self.params.gyro_calibration is None:
            self.gyro_calibration.bias_rad_s = (0.0, 0.0, 0.0)  # off: counts as done
        self.reset()

    def reset(self) -> None:
        """Reset both filters and forget the last estimates."""
        if self.params.gyro_calibration is not None:
            self.gyro_calibration.reset()
        self.attitude_filter.reset()
        self.altitude_filter.reset()
        self.position_filter.reset()
        self._pending_dt_s = 0.0
        self._pending_baro_m: float | None = None
        self._pending_gps: GpsSample | None = None
        self._attitude: AttitudeEstimate | None = None
        self._altitude: AltitudeEstimate | None = None

    @property
    def attitude(self) -> AttitudeEstimate | None:
        """Latest attitude estimate (None before initialisation)."""
        return self._attitude

    @property
    def altitude(self) -> AltitudeEstimate | None:
        """Latest altitude estimate (None before the first baro altitude)."""
        return self._altitude

    @property
    def position(self) -> PositionEstimate | None:
        """Latest horizontal estimate (None before the first good GPS fix)."""
        return self.position_filter.estimate

    def update_gps(self, sample: GpsSample) -> None:
        """Take one accepted GPS sample.

        The horizontal estimator fuses it now, against its history up to the last IMU
        sample (:meth:`PositionEstimator.fuse_gps`); the attitude filter compares its
        velocity with its own at the time of validity, ``time_us - gps_delay_s``, at
        the next IMU sample (samples below ``gps_min_fix_type`` are not used there).

        Raises
        ------
        ValueError
            If the sample's velocity is not 3 finite numbers.
        """
        _vec3("vel_ned_m_s", sample.vel_ned_m_s)
        self.position_filter.fuse_gps(sample)
        p = self.params
        if p.gps_aiding and sample.fix_type >= p.gps_min_fix_type:
            self._pending_gps = sample

    def update(self, result: IntakeResult
               ) -> tuple[AttitudeEstimate | None, AltitudeEstimate | None]:
        """Process one intake result.

        A result without an IMU sample changes no estimate: its interval (and its baro
        altitude, if any) is carried to the next IMU sample, as is a GPS sample given
        to :meth:`update_gps`. A result flagged ``reset`` resets both filters first.

        Returns
        -------
        (AttitudeEstimate or None, AltitudeEstimate or None)
            The latest estimates.
        """
        if result.reset:
            self.reset()
        elif result.rebased:
            self._pending_gps = None  # stamped on the old time base
            self.position_filter.rebase()
        imu = result.imu
        baro = result.baro_alt_m
        if imu is None:
            self._pending_dt_s += result.dt_s
            if baro is not None:
                self._pending_baro_m = baro
            return self._attitude, self._altitude
        dt = self._pending_dt_s + result.dt_s
        dt = dt if dt < self.params.dt_max_s else self.params.dt_max_s
        self._pending_dt_s = 0.0
        if baro is None:
            baro, self._pending_baro_m = self._pending_baro_m, None
        else:
            self._pending_baro_m = None
        mag = result.mag
        att = self.attitude_filter
        if not self.gyro_calibration.done:
            bias = self.gyro_calibration.update(dt, imu.gyro_frd_rad_s, imu.accel_frd_m_s2)
            if bias is not None:
                att.set_gyro_bias(bias)
        att.update(dt, imu.gyro_frd_rad_s, imu.accel_frd_m_s2,
                   None if mag is None else mag.field_frd_gauss)
        # The filters' own fields below, not their properties: this runs every cycle.
        if not att._initialised:
            return None, None
        t = imu.time_us
        gps = self._pending_gps
        if gps is not None:
            self._pending_gps = None
            att.update_velocity(gps.vel_ned_m_s,
                                (t - gps.time_us) * 1e-6 + self.params.gps_delay_s)
        self._attitude = att.estimate(t)
        self.position_filter.predict(t, dt, att._accel_n, att._accel_e)
        alt = self.altitude_filter
        alt.update(dt, att.accel_down_m_s2, baro)
        if gps is not None:
            alt.update_gps_climb(-gps.vel_ned_m_s[2])
        if alt._initialised:
            self._altitude = AltitudeEstimate(t, alt._h, alt._v)
        return self._attitude, self._altitude
