"""LQG: the LQR of :mod:`firmware_py.laws.lqr` on the estimate of a steady-state Kalman
filter of the hover model, fed by the raw sensors.

The filter (one per channel, decoupled at hover like the regulator) runs on the
discrete-time hover model (zero-order hold at the sensor period), driven by the law's
own commanded force and torques, and corrected by:

=========  =========================================  =================================
channel    states                                     measurements
=========  =========================================  =================================
altitude   altitude h, climb rate v, thrust dF,       baro altitude h; vertical
           thrust error d (h'' = (dF + d)/m)          acceleration (dF + d)/m
roll       roll, p, torque, gyro bias, air speed s    gyro p + bias; the specific
           along body y, torque error                 force along body y, -f_y = k s
pitch      pitch, q, torque, gyro bias, air speed s   gyro q + bias; the specific
           along body -x, torque error                force along body x, f_x = k s
yaw        yaw, r, torque, gyro bias, torque error    gyro r + bias; magnetometer
                                                      heading (tilt-compensated with
                                                      the filter's roll and pitch, plus
                                                      the declination)
=========  =========================================  =================================

A multirotor's accelerometer does not measure its tilt in flight: its rotors' thrust is
along body -z whatever the attitude, so the specific force's direction (the tilt of a
vehicle at rest) is tilted only by the drag. The roll and pitch models therefore carry
the air speed ``s`` the tilt builds up (``s' = g angle - k s``, ``k`` the vehicle
configuration's ``drag_1_s``, its drag over its mass) and measure the horizontal
specific force as what the drag makes of it (``k s``); at rest or in steady flight
(``s' = 0``) that is ``g`` times the tilt, the accelerometer's direction, and in between
the filter knows it is not. (Measuring the force rather than its direction also keeps
the measurement when the thrust is near zero, where the direction is noise.)

Gains: the steady-state Kalman gain from the discrete algebraic Riccati equation of the
dual problem (:func:`scipy.linalg.solve_discrete_are` on ``(A^T, C^T)``), process and
measurement noise from the intensities of :class:`LqgParams` (variance = intensity /
period). A cycle with a sensor missing (a baro or magnetometer sample not sent) uses
the gain of the measurements that came, from the same steady-state covariance.

Start: while the law is not flying (after :meth:`LqgLaw.reset`, on the ground), the
filter aligns from the sensors as a vehicle at rest (tilt from the accelerometer,
heading from the magnetometer, gyro bias the gyro's mean, altitude the baro's); a law
switched to in flight starts from the complementary filter's estimate it is given
(``update``'s arguments) instead. Until then those arguments are what it flies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from quadbase.units import check_ranges, param

from ..commander_types import Severity
from ..config import VehicleConfig
from ..control import Setpoint
from . import LawDesignError
from .hover_model import Channel, channel_gain
from .lqr import LqrLaw, LqrParams

__all__ = ["LqgLaw", "LqgParams", "kalman_gain"]

_isfinite = math.isfinite
_TWO_PI = 2.0 * math.pi
_ALIGN_S = 10.0
"""Averaging time of the at-rest alignment [s]: a running mean over the samples at rest
until then, a low-pass of that time constant after (the gyro bias it finds is what the
tilt integrates in flight: 0.1 deg/s of error is 1 degree in 10 s)."""
_ALIGN_MIN_S = 2.0
"""Samples at rest it takes for the alignment to start the filter [s]; with fewer (the
flight controller fed the law only from the take-off on) the filter starts from the
complementary filter's estimate instead."""


@dataclass(frozen=True)
class LqgParams:
    """Noise intensities (continuous time, per square root of a hertz) of the filter."""

    gyro_noise: float = param(3.4e-4, "rad/s/sqrt(Hz)", "gyro noise density", lo=1e-6, hi=1.0)
    acc_noise: float = param(0.02, "m/s^2/sqrt(Hz)", "horizontal specific-force noise "
                             "density (sensor noise and model error)", lo=1e-6, hi=100.0)
    head_noise: float = param(1e-3, "rad/sqrt(Hz)", "magnetometer-heading noise density",
                              lo=1e-6, hi=10.0)
    baro_noise: float = param(0.02, "m/sqrt(Hz)", "baro altitude noise density",
                              lo=1e-5, hi=10.0)
    accz_noise: float = param(0.02, "m/s^2/sqrt(Hz)", "vertical acceleration noise density",
                              lo=1e-5, hi=10.0)
    ang_dist: float = param(1.0, "rad/s^2/sqrt(Hz)", "angular acceleration disturbance "
                            "(torque errors, turbulence)", lo=1e-4, hi=100.0)
    vert_dist: float = param(1.0, "m/s^2/sqrt(Hz)", "vertical acceleration disturbance",
                             lo=1e-4, hi=100.0)
    lat_dist: float = param(4.0, "m/s^2/sqrt(Hz)", "horizontal acceleration disturbance "
                            "(gusts)", lo=1e-4, hi=100.0)
    thr_walk: float = param(0.3, "m/s^3/sqrt(Hz)", "random walk of the thrust's error "
                            "(thrust model, mass, battery), over the mass", lo=1e-6, hi=10.0)
    trq_walk: float = param(1.0, "rad/s^3/sqrt(Hz)", "random walk of the torques' error "
                            "(trim, rotor mismatch), over the inertia", lo=1e-6, hi=100.0)
    bias_walk: float = param(1e-3, "rad/s^2/sqrt(Hz)", "gyro bias random walk", lo=1e-7,
                             hi=1.0)
    act_noise: float = param(0.5, "1/sqrt(Hz)", "delivered force/torque uncertainty, "
                             "relative to what was commanded per unit time", lo=1e-4, hi=100.0)

    def __post_init__(self) -> None:
        check_ranges(self)


def kalman_gain(ad: np.ndarray, c: np.ndarray, qd: np.ndarray,
                rd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Steady-state Kalman filter of ``x+ = Ad x + w``, ``z = C x + v``.

    Returns
    -------
    p : ndarray (n, n)
        The a-priori (predicted) error covariance.
    l : ndarray (n, m)
        The measurement-update gain ``P C^T (C P C^T + R)^-1``.

    Raises
    ------
    LawDesignError
        No stabilising solution (an undetectable pair, a singular noise), or the
        filter's error dynamics are not stable.
    """
    try:
        import scipy.linalg  # on first design: the parameter table needs no scipy
        p = scipy.linalg.solve_discrete_are(ad.T, c.T, qd, rd)
        gain = p @ c.T @ np.linalg.inv(c @ p @ c.T + rd)
    except (np.linalg.LinAlgError, ValueError) as exc:
        raise LawDesignError(f"LQG: no steady-state Kalman filter ({exc})") from exc
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(gain))):
        raise LawDesignError("LQG: the Kalman gain is not finite")
    n = ad.shape[0]
    if not np.all(np.abs(np.linalg.eigvals((np.eye(n) - gain @ c) @ ad)) < 1.0):
        raise LawDesignError("LQG: the filter's error dynamics are not stable")
    return p, gain


def _discretise(a: np.ndarray, b: np.ndarray, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold (Ad, Bd) of ``x' = A x + B u`` over ``dt_s``."""
    n, m = b.shape
    big = np.zeros((n + m, n + m))
    big[:n, :n], big[:n, n:] = a, b
    import scipy.linalg  # on first design: the parameter table needs no scipy
    e = scipy.linalg.expm(big * dt_s)
    return e[:n, :n], e[:n, n:]


@dataclass(frozen=True)
class _Model:
    """One channel's filter model: x' = A x + B u + G w, z = C x + v (continuous)."""

    a: np.ndarray
    b: np.ndarray
    g: np.ndarray
    q: np.ndarray  # process-noise intensities (diagonal)
    c: np.ndarray
    r: np.ndarray  # measurement-noise intensities (diagonal)


def _models(vehicle: VehicleConfig, p: LqgParams) -> dict[Channel, _Model]:
    """The filter models of the four channels (see the module docstring)."""
    tau = max(vehicle.motor_time_constant_s, 1e-3)  # an ideal motor: a very fast lag
    g0, k = vehicle.gravity_m_s2, vehicle.drag_1_s
    out = {}
    gain = channel_gain(vehicle, Channel.ALTITUDE)
    # altitude: (h, v, dF, thrust error d), u = commanded dF
    a = np.zeros((4, 4))
    a[0, 1], a[1, 2], a[1, 3], a[2, 2] = 1.0, gain, gain, -1.0 / tau
    g = np.zeros((4, 3))
    g[1, 0] = g[2, 1] = g[3, 2] = 1.0
    act = p.act_noise / gain  # dF uncertainty [N/sqrt(Hz) per s]
    out[Channel.ALTITUDE] = _Model(
        a, np.array([[0.0], [0.0], [1.0 / tau], [0.0]]), g,
        np.diag([p.vert_dist ** 2, act ** 2, (p.thr_walk / gain) ** 2]),
        np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, gain, gain]]),
        np.diag([p.baro_noise ** 2, p.accz_noise ** 2]))
    for ch in (Channel.ROLL, Channel.PITCH):
        gain = channel_gain(vehicle, ch)
        # (angle, rate, torque, gyro bias, air speed, torque error), u = commanded torque
        a = np.zeros((6, 6))
        a[0, 1], a[1, 2], a[1, 5], a[2, 2] = 1.0, gain, gain, -1.0 / tau
        a[4, 0], a[4, 4] = g0, -k
        g = np.zeros((6, 5))
        g[1, 0] = g[2, 1] = g[3, 2] = g[4, 3] = g[5, 4] = 1.0
        out[ch] = _Model(
            a, np.array([[0.0], [0.0], [1.0 / tau], [0.0], [0.0], [0.0]]), g,
            np.diag([p.ang_dist ** 2, (p.act_noise / gain) ** 2, p.bias_walk ** 2,
                     p.lat_dist ** 2, (p.trq_walk / gain) ** 2]),
            np.array([[0.0, 1.0, 0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, k, 0.0]]),
            np.diag([p.gyro_noise ** 2, p.acc_noise ** 2]))
    gain = channel_gain(vehicle, Channel.YAW)
    # (yaw, rate, torque, gyro bias, torque error)
    a = np.zeros((5, 5))
    a[0, 1], a[1, 2], a[1, 4], a[2, 2] = 1.0, gain, gain, -1.0 / tau
    g = np.zeros((5, 4))
    g[1, 0] = g[2, 1] = g[3, 2] = g[4, 3] = 1.0
    out[Channel.YAW] = _Model(
        a, np.array([[0.0], [0.0], [1.0 / tau], [0.0], [0.0]]), g,
        np.diag([p.ang_dist ** 2, (p.act_noise / gain) ** 2, p.bias_walk ** 2,
                 (p.trq_walk / gain) ** 2]),
        np.array([[0.0, 1.0, 0.0, 1.0, 0.0], [1.0, 0.0, 0.0, 0.0, 0.0]]),
        np.diag([p.gyro_noise ** 2, p.head_noise ** 2]))
    return out


_ORDER = (Channel.ALTITUDE, Channel.ROLL, Channel.PITCH, Channel.YAW)
_HEADING = 7
"""Index of the heading in the measurement vector (baro altitude, vertical acceleration,
gyro x, -f_y, gyro y, f_x, gyro z, heading): its innovation is wrapped."""
_IMU, _MAG, _BARO = 1, 2, 4
"""Bits of the sensor pattern of a cycle (which samples came)."""


class _Bank:
    """The four channels' filters as one block-diagonal system (21 states, 8
    measurements), run with numpy: a product of that size is where numpy beats floats.

    ``x`` is the state (altitude h, v, dF, d; roll, p, torque, bias, s, torque error;
    pitch likewise; yaw, r, torque, bias, torque error). The gain of a cycle is that of
    the measurements that came (:data:`_IMU`, :data:`_MAG`, :data:`_BARO` bits), from
    each channel's steady-state covariance.
    """

    def __init__(self, models: dict[Channel, _Model]) -> None:
        self.models = models
        self.offsets: dict[Channel, slice] = {}
        n = 0
        for ch in _ORDER:
            k = models[ch].a.shape[0]
            self.offsets[ch] = slice(n, n + k)
            n += k
        self.n = n
        self.x = np.zeros(n)
        self._gains: tuple[np.ndarray, ...] = ()

    def design(self, dt_s: float) -> None:
        """Gains for the sensor period ``dt_s`` [s] (raises LawDesignError)."""
        n = self.n
        ad, bd, c = np.zeros((n, n)), np.zeros((n, 4)), np.zeros((8, n))
        designs = []
        for i, ch in enumerate(_ORDER):
            m, rows = self.models[ch], self.offsets[ch]
            ad_c, bd_c = _discretise(m.a, m.b, dt_s)
            rd = m.r / dt_s
            p, _ = kalman_gain(ad_c, m.c, m.g @ m.q @ m.g.T * dt_s, rd)
            ad[rows, rows], bd[rows, i], c[2 * i:2 * i + 2, rows] = ad_c, bd_c[:, 0], m.c
            designs.append((rows, p, rd, m.c))
        gains = []
        for pattern in range(8):
            imu, mag, baro = bool(pattern & _IMU), bool(pattern & _MAG), bool(pattern & _BARO)
            present = ((baro, imu), (imu, imu), (imu, imu), (imu, mag))
            gain = np.zeros((n, 8))
            for i, ((rows, p, rd, c_ch), came) in enumerate(zip(designs, present)):
                sel = [j for j in (0, 1) if came[j]]
                if sel:
                    cs, rs = c_ch[sel], rd[np.ix_(sel, sel)]
                    gain[rows, [2 * i + j for j in sel]] = p @ cs.T @ np.linalg.inv(
                        cs @ p @ cs.T + rs)
            gains.append(gain)
        self._ad, self._bd, self._c, self._gains = ad, bd, c, tuple(gains)

    def predict(self, u: tuple[float, float, float, float]) -> None:
        self.x = self._ad @ self.x + self._bd @ np.array(u)

    def correct(self, z: list[float], pattern: int) -> None:
        """Measurement update with ``z`` (8 values, those not in ``pattern`` ignored)."""
        if pattern:
            innovation = np.array(z) - self._c @ self.x
            innovation[_HEADING] = math.remainder(innovation[_HEADING], _TWO_PI)
            self.x = self.x + self._gains[pattern] @ innovation

    def get(self, ch: Channel) -> list[float]:
        return self.x[self.offsets[ch]].tolist()

    def set(self, ch: Channel, values: list[float]) -> None:
        self.x[self.offsets[ch]] = values


class LqgLaw:
    """LQR on a steady-state Kalman filter's estimate (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
    params : LqgParams, optional
        Noise intensities (defaults if None).
    lqr : LqrParams, optional
        The regulator's weights (defaults if None).
    declination_rad : float
        Magnetic declination, east positive [rad] (the attitude filter's
        ``mag_declination_rad``): true heading = magnetic heading + declination.
    rate_hz : float
        The sensor (control) rate the filter is designed for first [Hz]; another period
        seen in flight is designed for when it comes.

    Raises
    ------
    LawDesignError
        The regulator or a filter cannot be designed.
    """

    name = "lqg"
    wants_sensors = True

    def __init__(self, vehicle: VehicleConfig, params: LqgParams | None = None,
                 lqr: LqrParams | None = None, declination_rad: float = 0.0,
                 rate_hz: float = 250.0) -> None:
        if not (_isfinite(declination_rad) and _isfinite(rate_hz) and rate_hz > 0.0):
            raise ValueError("declination_rad and rate_hz: must be finite (rate_hz > 0)")
        self.params = params or LqgParams()
        self.lqr = LqrLaw(vehicle, lqr)
        self.vehicle = vehicle
        self.declination_rad = float(declination_rad)
        self.events = self.lqr.events
        self._flying: bool = False
        self._initialised: bool = False
        self._restart()
        self._bank = _Bank(_models(vehicle, self.params))
        self._design(1.0 / rate_hz)
        self.reset()

    # Design ---------------------------------------------------------------------------
    def _design(self, dt_s: float) -> None:
        self._bank.design(dt_s)
        self._dt_design_s = dt_s

    def redesign(self, vehicle: VehicleConfig | None = None, params: LqgParams | None = None,
                 lqr: LqrParams | None = None) -> None:
        """Design regulator and filters again (raises LawDesignError; then the law keeps
        its previous design)."""
        vehicle = vehicle or self.vehicle
        params = params or self.params
        bank = _Bank(_models(vehicle, params))
        bank.design(self._dt_design_s)
        bank.x = self._bank.x.copy()
        self.lqr.redesign(vehicle, lqr)
        self._bank, self.vehicle, self.params = bank, vehicle, params

    # Block interface ------------------------------------------------------------------
    @property
    def initialised(self) -> bool:
        """True once the filter is initialised (aligned on the ground or started from
        the complementary filter's estimate in flight)."""
        return self._initialised

    @property
    def ready(self) -> bool:
        """True: the law can take over at once (its filter is initialised, or starts
        from the estimate its first :meth:`update` is given)."""
        return True

    def reset(self) -> None:
        """Back on the ground (the flight controller calls this every cycle there): the
        regulator is reset and the filter aligns from the sensors at rest, continuing
        the alignment it has."""
        self.lqr.reset()
        if self._flying:  # landed: a new alignment at rest begins
            self._clear_alignment()
        self._flying = False
        self._u = (0.0, 0.0, 0.0, 0.0)

    def _restart(self) -> None:
        """Forget the filter's state and alignment (a new time base, a power cycle)."""
        self._initialised = False
        self._flying = False
        self._clear_alignment()
        self._last_gyro: tuple[float, float, float] | None = None

    def _clear_alignment(self) -> None:
        self._align: list[float] | None = None  # roll, pitch, gyro x/y/z
        self._align_baro_m: float | None = None
        self._align_n = 0
        self._align_s = 0.0
        self._heading_seen = False

    def seed(self, u) -> None:
        """Take over in flight from the output ``u`` (see :meth:`LqrLaw.seed`)."""
        self.lqr.seed(u)
        self._u = (float(u[0]) - self.vehicle.hover_thrust_n, float(u[1]), float(u[2]),
                   float(u[3]))
        # in the air: no alignment at rest; the next update starts the filter from the
        # estimate it is given
        self._flying = True
        self._initialised = False

    def estimate(self) -> tuple[tuple[float, float, float], tuple[float, float, float],
                                float, float]:
        """The filter's (euler [rad], body rates [rad/s], altitude [m, up], climb rate
        [m/s])."""
        x = self._bank.x.tolist()
        return (x[4], x[10], x[16]), (x[5], x[11], x[17]), x[0], x[1]

    @property
    def gyro_bias_rad_s(self) -> tuple[float, float, float]:
        """The filter's gyro bias estimate, body FRD [rad/s]."""
        x = self._bank.x
        return float(x[7]), float(x[13]), float(x[19])

    def observe(self, result) -> None:
        """One :class:`~firmware_py.messages.IntakeResult`: predict with the law's last
        command over its period, correct with the samples it holds."""
        if result.reset:
            self._restart()
        dt = result.dt_s
        if not (dt > 0.0 and _isfinite(dt)):
            return
        imu = result.imu
        if imu is not None:
            self._last_gyro = imu.gyro_frd_rad_s
        if not self._flying:
            self._align_at_rest(result, dt)
            return
        if not self._initialised:
            return
        if abs(dt - self._dt_design_s) > 0.1 * self._dt_design_s:
            # a design takes about 0.1 s: build the law with the control rate (rate_hz)
            try:
                self._design(dt)
                self.events.append((Severity.WARNING, f"LQG: filter designed again for "
                                    f"{1.0 / dt:.0f} Hz (built for another rate)"))
            except LawDesignError as exc:  # keep the previous gains
                self.events.append((Severity.WARNING, f"LQG: {exc}"))
                self._dt_design_s = dt
        self._predict()
        self._correct(result)

    def update(self, sp: Setpoint, euler_rad, rates_frd_rad_s, altitude_m: float,
               climb_rate_m_s: float, dt_s: float,
               limits=None) -> tuple[float, float, float, float]:
        """U1..U4 (arguments as :meth:`Controller.update`; the estimate arguments are
        used only until the filter is initialised)."""
        self._flying = True
        if not self._initialised:
            self._start_from(euler_rad, rates_frd_rad_s, altitude_m, climb_rate_m_s)
        if self._initialised:
            (roll, pitch, yaw), (p, q, r), altitude_m, climb_rate_m_s = self.estimate()
        else:
            roll, pitch, yaw = euler_rad
            p, q, r = rates_frd_rad_s
        u = self.lqr.control(sp, roll, pitch, yaw, p, q, r, altitude_m, climb_rate_m_s,
                             dt_s, limits)
        tilt = math.cos(roll) * math.cos(pitch)
        self._u = (u[0] * (tilt if tilt > 0.5 else 0.5) - self.vehicle.hover_thrust_n,
                   u[1], u[2], u[3])
        return u

    # Filter steps ---------------------------------------------------------------------
    def _predict(self) -> None:
        self._bank.predict(self._u)

    def _correct(self, result) -> None:
        bank = self._bank
        roll, pitch = float(bank.x[4]), float(bank.x[10])
        z = [0.0] * 8
        pattern = 0
        imu = result.imu
        if imu is not None and _finite3(imu.gyro_frd_rad_s) and _finite3(imu.accel_frd_m_s2):
            gx, gy, gz = imu.gyro_frd_rad_s
            ax, ay, az = imu.accel_frd_m_s2
            a_up = -az * math.cos(roll) * math.cos(pitch) - self.vehicle.gravity_m_s2
            z[1:7] = a_up, gx, -ay, gy, ax, gz
            pattern |= _IMU
        heading = self._heading(result.mag, roll, pitch)
        if heading is not None:
            z[_HEADING] = heading
            pattern |= _MAG
        baro = result.baro_alt_m
        if baro is not None and _isfinite(baro):
            z[0] = baro
            pattern |= _BARO
        bank.correct(z, pattern)
        bank.x[16] = math.remainder(bank.x[16], _TWO_PI)

    def _heading(self, mag, roll: float, pitch: float) -> float | None:
        """Tilt-compensated magnetometer heading plus the declination [rad] (None if no
        usable sample)."""
        if mag is None or not _finite3(mag.field_frd_gauss):
            return None
        mx, my, mz = mag.field_frd_gauss
        cr, sr, cp, s_p = math.cos(roll), math.sin(roll), math.cos(pitch), math.sin(pitch)
        hy = cr * my - sr * mz
        hx = cp * mx + s_p * (sr * my + cr * mz)
        if hx * hx + hy * hy < 1e-12:
            return None
        return math.atan2(-hy, hx) + self.declination_rad

    def _align_at_rest(self, result, dt_s: float) -> None:
        """On the ground: low-passed tilt, heading, gyro bias and baro altitude."""
        imu = result.imu
        if imu is None or not (_finite3(imu.accel_frd_m_s2) and _finite3(imu.gyro_frd_rad_s)):
            return
        ax, ay, az = imu.accel_frd_m_s2
        if ax * ax + ay * ay + az * az < 1.0:
            return
        sample = [math.atan2(-ay, -az), math.atan2(ax, math.hypot(ay, az)),
                  *imu.gyro_frd_rad_s]
        self._align_n += 1
        self._align_s += dt_s
        k = max(dt_s / _ALIGN_S, 1.0 / self._align_n)
        if self._align is None:
            self._align = sample
        else:
            al = self._align
            for i, v in enumerate(sample):
                al[i] += (v - al[i]) * k
        baro = result.baro_alt_m
        if baro is not None and _isfinite(baro):
            b = self._align_baro_m
            self._align_baro_m = baro if b is None else b + (baro - b) * k
        al = self._align
        bank = self._bank
        bank.set(Channel.ROLL, [al[0], 0.0, 0.0, al[2], 0.0, 0.0])
        bank.set(Channel.PITCH, [al[1], 0.0, 0.0, al[3], 0.0, 0.0])
        heading = self._heading(result.mag, al[0], al[1])
        yaw = bank.get(Channel.YAW)
        if heading is not None:
            yaw[0] = heading if not self._heading_seen else yaw[0] + math.remainder(
                heading - yaw[0], _TWO_PI) * k
            self._heading_seen = True
        self._initialised = self._heading_seen and self._align_s >= _ALIGN_MIN_S
        bank.set(Channel.YAW, [math.remainder(yaw[0], _TWO_PI), 0.0, 0.0, al[4], 0.0])
        bank.set(Channel.ALTITUDE, [self._align_baro_m or 0.0, 0.0, 0.0, 0.0])

    def _start_from(self, euler_rad, rates_frd_rad_s, altitude_m: float,
                    climb_rate_m_s: float) -> None:
        """In flight without an alignment: start from the complementary filter's
        estimate (its rates are bias-corrected: the bias is the gyro minus them)."""
        values = (*euler_rad, *rates_frd_rad_s, altitude_m, climb_rate_m_s)
        if self._last_gyro is None or not all(_isfinite(v) for v in values):
            return
        bias = [g - r for g, r in zip(self._last_gyro, rates_frd_rad_s)]
        bank = self._bank
        u = self._u
        bank.set(Channel.ROLL, [euler_rad[0], rates_frd_rad_s[0], u[1], bias[0], 0.0, 0.0])
        bank.set(Channel.PITCH, [euler_rad[1], rates_frd_rad_s[1], u[2], bias[1], 0.0, 0.0])
        bank.set(Channel.YAW, [euler_rad[2], rates_frd_rad_s[2], u[3], bias[2], 0.0])
        bank.set(Channel.ALTITUDE, [altitude_m, climb_rate_m_s, u[0], 0.0])
        self._initialised = True


def _finite3(v) -> bool:
    return _isfinite(v[0]) and _isfinite(v[1]) and _isfinite(v[2])
