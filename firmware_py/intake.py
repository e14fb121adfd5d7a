"""Sensor intake: HIL_SENSOR / HIL_GPS contents -> validated, typed samples.

The intake is the flight controller's only door for sensor data (the role of PX4's
simulator bridge plus its sensor validation). It accepts any object that has the
HIL_SENSOR field names (a pymavlink message, or a plain dataclass with the same
attributes), checks every sensor for NaN/inf and range, keeps a per-sensor health
record with hysteresis, derives a clamped dt from consecutive ``time_usec`` values, and
references the barometric altitude to its value at start.

Time comes only from the samples. Any time base works (Unix epoch or zero at boot):
only integer differences of ``time_usec`` are used, so two runs that differ by a
constant time offset give bit-identical results.

HIL_SENSOR ``fields_updated`` bits: 0-2 accel, 3-5 gyro, 6-8 mag, 9 abs_pressure,
10 diff_pressure, 11 pressure_alt, 12 temperature, 31 simulation reset. A sensor is
looked at only when one of its bits is set; an ImuSample is produced only when both the
accelerometer and the gyroscope were updated and valid in the same message. The
barometer is updated by bit 9 or 11 and then needs abs_pressure, pressure_alt and
temperature all valid. diff_pressure (airspeed) is ignored.

GPS goes through :meth:`SensorIntake.update_gps` as an SI :class:`GpsSample`;
:func:`gps_sample_from_hil_gps` builds one from raw HIL_GPS integers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from firmware_py.messages import (
    BaroSample,
    GpsSample,
    ImuSample,
    IntakeResult,
    MagSample,
    SensorHealth,
    SensorStatus,
)
from quadbase.units import param as _param

from .config import STANDARD_GRAVITY_M_S2

"""Standard gravity [m/s^2] (CGPM 1901)."""

ACCEL_BITS = 0x7
GYRO_BITS = 0x38
MAG_BITS = 0x1C0
BARO_BITS = (1 << 9) | (1 << 11)
RESET_BIT = 1 << 31
UINT16_UNKNOWN = 65535
"""HIL_GPS marker for an unknown eph/epv."""


@dataclass(frozen=True, slots=True)
class IntakeParams:
    """Validation limits and timing of the sensor intake (see field metadata)."""

    accel_max_m_s2: float = _param(
        16.0 * STANDARD_GRAVITY_M_S2 * 1.5, "m/s^2", "largest accepted |accel| per axis")
    gyro_max_rad_s: float = _param(35.0, "rad/s", "largest accepted |gyro| per axis")
    mag_max_gauss: float = _param(4.0, "gauss", "largest accepted |mag| per axis")
    mag_min_gauss: float = _param(
        0.05, "gauss", "smallest accepted field magnitude (below: no usable heading)")
    pressure_min_hpa: float = _param(300.0, "hPa", "lowest accepted abs_pressure")
    pressure_max_hpa: float = _param(1200.0, "hPa", "highest accepted abs_pressure")
    pressure_alt_min_m: float = _param(-1000.0, "m", "lowest accepted pressure_alt (AMSL)")
    pressure_alt_max_m: float = _param(10000.0, "m", "highest accepted pressure_alt (AMSL)")
    temperature_min_degc: float = _param(-60.0, "degC", "lowest accepted temperature")
    temperature_max_degc: float = _param(100.0, "degC", "highest accepted temperature")
    dt_min_s: float = _param(0.0005, "s", "shortest dt passed on (shorter is clamped)")
    dt_max_s: float = _param(0.02, "s", "longest dt passed on (longer is clamped)")
    dt_nominal_s: float = _param(
        0.004, "s", "dt reported for the first message and after a reset or re-sync")
    recover_samples: int = _param(
        10, "1", "consecutive valid samples before a sensor is reported healthy")
    baro_ref_samples: int = _param(
        20, "1", "valid baro samples averaged as the altitude reference at start")
    imu_timeout_s: float = _param(0.1, "s", "accel/gyro unhealthy after this long without data")
    mag_timeout_s: float = _param(0.5, "s", "mag unhealthy after this long without data")
    baro_timeout_s: float = _param(0.5, "s", "baro unhealthy after this long without data")
    gps_timeout_s: float = _param(2.0, "s", "gps unhealthy after this long without a fix")
    time_resync_samples: int = _param(
        25, "1", "consecutive non-increasing (or too far ahead) time stamps after which "
        "the new time base is adopted (a restarted sender that did not set the reset bit)")
    time_jump_max_s: float = _param(
        2.0, "s", "largest forward jump of time_usec taken at once; a longer one is "
        "skipped like a backward one until time_resync_samples in a row confirm it")
    gps_min_fix_type: int = _param(3, "1", "lowest accepted GPS_FIX_TYPE (3 = 3D fix)")
    pass_while_recovering: bool = _param(
        True, "1", "pass valid samples on while the sensor is still reported unhealthy "
        "(recovering); False withholds them until it is healthy again")

    def __post_init__(self) -> None:
        for name in ("accel_max_m_s2", "gyro_max_rad_s", "mag_max_gauss", "dt_min_s",
                     "dt_nominal_s", "imu_timeout_s", "mag_timeout_s", "baro_timeout_s",
                     "gps_timeout_s", "time_jump_max_s"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ValueError(f"{name} must be finite and > 0, got {value!r}")
        for lo, hi in (("mag_min_gauss", "mag_max_gauss"), ("pressure_min_hpa",
                       "pressure_max_hpa"), ("pressure_alt_min_m", "pressure_alt_max_m"),
                       ("temperature_min_degc", "temperature_max_degc"),
                       ("dt_min_s", "dt_max_s")):
            if not getattr(self, lo) < getattr(self, hi):
                raise ValueError(f"{lo} must be < {hi}")
        if not self.dt_min_s <= self.dt_nominal_s <= self.dt_max_s:
            raise ValueError("dt_nominal_s must lie in [dt_min_s, dt_max_s]")
        for name in ("recover_samples", "baro_ref_samples", "time_resync_samples"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be >= 1, got {getattr(self, name)!r}")


def gps_sample_from_hil_gps(msg: Any) -> GpsSample:
    """Build an SI :class:`GpsSample` from the raw integers of a HIL_GPS message.

    Parameters
    ----------
    msg : object
        Anything with HIL_GPS attributes: ``time_usec`` [us], ``lat``/``lon`` [degE7],
        ``alt`` [mm AMSL], ``eph``/``epv`` [cm, 65535 = unknown], ``vn``/``ve``/``vd``
        [cm/s], ``fix_type``, ``satellites_visible`` [255 = unknown].

    Returns
    -------
    GpsSample
        Degrees, metres, m/s; unknown eph/epv become ``math.inf``, unknown
        satellites -1. Values are converted, not validated (see ``update_gps``).
    """
    eph, epv, sats = msg.eph, msg.epv, msg.satellites_visible
    return GpsSample(
        time_us=int(msg.time_usec),
        lat_deg=msg.lat * 1e-7,
        lon_deg=msg.lon * 1e-7,
        alt_amsl_m=msg.alt * 1e-3,
        vel_ned_m_s=(msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01),
        eph_m=math.inf if eph == UINT16_UNKNOWN else eph * 0.01,
        epv_m=math.inf if epv == UINT16_UNKNOWN else epv * 0.01,
        fix_type=int(msg.fix_type),
        satellites=-1 if sats == 255 else int(sats),
    )


class _Tracker:
    """Mutable health bookkeeping of one sensor (private to the intake)."""

    __slots__ = ("healthy", "streak", "rejects", "last_good_us", "status")

    def __init__(self) -> None:
        self.healthy = False
        self.streak = 0
        self.rejects = 0
        self.last_good_us: int | None = None
        self.status = SensorStatus()

    def good(self, t_us: int, need: int) -> bool:
        """Record a valid sample; return True if the status changed."""
        self.last_good_us = t_us
        if self.healthy:
            return False
        self.streak += 1
        if self.streak < need:
            return False
        self.healthy = True
        self.status = SensorStatus(True, "", self.rejects)
        return True

    def bad(self, reason: str) -> None:
        """Record a rejected sample."""
        self.healthy = False
        self.streak = 0
        self.rejects += 1
        self.status = SensorStatus(False, reason, self.rejects)

    def check_timeout(self, t_us: int, timeout_us: float) -> bool:
        """Mark unhealthy if no valid sample for longer than timeout; True if changed."""
        last = self.last_good_us
        if not self.healthy or last is None or t_us - last <= timeout_us:
            return False
        self.healthy = False
        self.streak = 0
        self.status = SensorStatus(False, "timeout", self.rejects)
        return True


def _vector_reason(names: tuple[str, str, str], values: tuple[float, float, float],
                   limit: float, unit: str) -> str:
    for name, value in zip(names, values, strict=True):
        if not math.isfinite(value):
            return f"{name} not finite"
        if abs(value) > limit:
            return f"|{name}| > {limit:g} {unit}"
    return "invalid"


def _range_reason(name: str, value: float, lo: float, hi: float, unit: str) -> str | None:
    if lo <= value <= hi:
        return None
    if not math.isfinite(value):
        return f"{name} not finite"
    return f"{name} outside [{lo:g}, {hi:g}] {unit}"


class SensorIntake:
    """Turns HIL_SENSOR / HIL_GPS contents into validated, typed samples.

    Parameters
    ----------
    params : IntakeParams, optional
        Limits and timing; defaults if omitted.

    Notes
    -----
    A rejected sample is not passed on; its sensor is reported unhealthy with a reason
    and a reject count, and is reported healthy again after ``recover_samples``
    consecutive valid samples. Whether valid samples are passed on during that recovery
    is ``pass_while_recovering``. A non-increasing ``time_usec``, or one more than
    ``time_jump_max_s`` ahead, skips the message (``time_ok`` False, dt 0), so one stray
    time stamp cannot move the clock; ``time_resync_samples`` of them in a row are a new
    time base, which is adopted (``rebased``). A rising reset bit (31) re-anchors time
    and the baro reference (``reset`` and ``rebased``).
    """

    def __init__(self, params: IntakeParams | None = None) -> None:
        self.params = params if params is not None else IntakeParams()
        p = self.params
        self._imu_timeout_us = p.imu_timeout_s * 1e6
        self._mag_timeout_us = p.mag_timeout_s * 1e6
        self._baro_timeout_us = p.baro_timeout_s * 1e6
        self._gps_timeout_us = p.gps_timeout_s * 1e6
        self._mag_min_sq = p.mag_min_gauss * p.mag_min_gauss
        self._acc_lim = p.accel_max_m_s2
        self._gyro_lim = p.gyro_max_rad_s
        self._dt_min_s = p.dt_min_s
        self._dt_max_s = p.dt_max_s
        self._jump_us = p.time_jump_max_s * 1e6
        self._need = p.recover_samples
        self._pass = p.pass_while_recovering
        self._dirty = False
        self.reset()

    def reset(self) -> None:
        """Forget all history: time base, baro reference and sensor health."""
        self._accel = _Tracker()
        self._gyro = _Tracker()
        self._mag = _Tracker()
        self._baro = _Tracker()
        self._gps = _Tracker()
        self._clock = _Tracker()
        self._dt_clamped = 0
        self._health = SensorHealth()
        self._reset_bit_seen = False
        self.last_imu: ImuSample | None = None
        """The last IMU sample passed on (telemetry's RAW_IMU; None before one)."""
        self.last_mag: MagSample | None = None
        """The last magnetometer sample passed on (None before one)."""
        self._restart_time()

    def _restart_time(self) -> None:
        self._last_us: int | None = None
        self._backward = 0
        self._adopted = False
        self._last_gps_us: int | None = None
        self._baro_ref_m: float | None = None
        self._baro_ref_sum = 0.0
        self._baro_ref_n = 0

    @property
    def health(self) -> SensorHealth:
        """Current health record (a new object only when something changed)."""
        return self._health

    @property
    def baro_reference_m(self) -> float | None:
        """Pressure altitude [m AMSL] taken as altitude zero; None until averaged."""
        return self._baro_ref_m

    def update(self, msg: Any) -> IntakeResult:
        """Validate one HIL_SENSOR message.

        Parameters
        ----------
        msg : object
            Anything with the HIL_SENSOR attributes (see module docstring).

        Returns
        -------
        IntakeResult
        """
        t = msg.time_usec
        if type(t) is not int or t < 0:
            t = self._coerce_time(t)
            if t is None:
                return self._skipped(self._last_us or 0, False)
        bits = msg.fields_updated
        if type(bits) is not int:
            bits = self._coerce_bits(bits)
        reset = False
        if bits & RESET_BIT or self._reset_bit_seen:
            reset = self._check_reset_bit(t, bits)
        last = self._last_us
        rebased = reset
        if last is not None and last < t <= last + self._jump_us and self._clock.healthy:
            self._last_us = t
            dt = (t - last) * 1e-6
            if not self._dt_min_s <= dt <= self._dt_max_s:
                dt = self._clamp_dt(t, dt)
        else:
            dt_or_skip = self._advance_clock(t)
            if dt_or_skip is None:
                return self._skipped(t, reset)
            dt = dt_or_skip
            rebased |= self._adopted
            self._adopted = False
        self._dirty = False
        imu = self._take_imu(msg, t, bits)
        mag = baro = alt = None
        if bits & MAG_BITS:
            mag = self._take_mag(msg, t)
            if mag is not None:
                self.last_mag = mag
        elif self._mag.healthy:
            self._dirty |= self._mag.check_timeout(t, self._mag_timeout_us)
        if bits & BARO_BITS:
            baro = self._take_baro(msg, t)
            if baro is not None and self._baro_ref_m is not None:
                alt = baro.pressure_alt_m - self._baro_ref_m
        elif self._baro.healthy:
            self._dirty |= self._baro.check_timeout(t, self._baro_timeout_us)
        if self._gps.healthy:
            self._dirty |= self._gps.check_timeout(t, self._gps_timeout_us)
        if self._dirty:
            self._rebuild_health(t)
        return IntakeResult(t, dt, imu, mag, baro, alt, self._health, True, reset, rebased)

    def _coerce_time(self, t: Any) -> int | None:
        """An integer time stamp >= 0 from ``t``, or None (the message is skipped)."""
        try:
            value = float(t)
        except (TypeError, ValueError, OverflowError):
            value = math.nan
        if math.isfinite(value) and value >= 0.0:
            return int(t) if isinstance(t, int) else int(value)
        self._clock.bad("time_usec negative" if value < 0.0 else "time_usec not finite")
        self._rebuild_health(self._last_us or 0)
        return None

    @staticmethod
    def _coerce_bits(bits: Any) -> int:
        """``fields_updated`` as an int; a non-integral value updates nothing."""
        try:
            value = float(bits)
        except (TypeError, ValueError, OverflowError):
            return 0
        return int(value) & 0xFFFFFFFF if math.isfinite(value) and value >= 0.0 else 0

    def _skipped(self, t: int, reset: bool) -> IntakeResult:
        return IntakeResult(t, 0.0, None, None, None, None, self._health, False, reset)

    def _check_reset_bit(self, t: int, bits: int) -> bool:
        """Act on a rising reset bit: re-anchor time and the baro reference."""
        reset_bit = bool(bits & RESET_BIT)
        reset = reset_bit and not self._reset_bit_seen
        self._reset_bit_seen = reset_bit
        if reset:
            self._restart_time()
            self._rebase_trackers(t)
        return reset

    def _rebase_trackers(self, t: int) -> None:
        """A new time base at ``t``: sensor timeouts count from here, and GPS samples
        on the new base are not refused as going backwards."""
        self._last_gps_us = None
        for tracker in (self._accel, self._gyro, self._mag, self._baro, self._gps):
            if tracker.last_good_us is not None:
                tracker.last_good_us = t

    def _advance_clock(self, t: int) -> float | None:
        """Slow path of the time stamp check: dt [s], or None to skip the message."""
        p = self.params
        last = self._last_us
        if last is not None and not last < t <= last + self._jump_us:
            self._backward += 1
            self._clock.bad(f"non-increasing time_usec ({t} <= {last})" if t <= last else
                            f"time_usec jumped {(t - last) * 1e-6:.3g} s ahead")
            self._rebuild_health(t)
            if self._backward < p.time_resync_samples:
                return None
            last = None  # the sender restarted its clock: adopt the new time base
            self._adopted = True
            self._rebase_trackers(t)
        self._backward = 0
        self._last_us = t
        if self._clock.good(t, p.recover_samples):
            self._rebuild_health(t)
        if last is None:
            return p.dt_nominal_s
        dt = (t - last) * 1e-6
        return dt if self._dt_min_s <= dt <= self._dt_max_s else self._clamp_dt(t, dt)

    def _clamp_dt(self, t: int, dt: float) -> float:
        self._dt_clamped += 1
        self._rebuild_health(t)
        return self._dt_min_s if dt < self._dt_min_s else self._dt_max_s

    def _rebuild_health(self, t: int) -> None:
        self._health = SensorHealth(
            t, self._accel.status, self._gyro.status, self._mag.status,
            self._baro.status, self._gps.status, self._clock.status, self._dt_clamped)

    def _take_imu(self, msg: Any, t: int, bits: int) -> ImuSample | None:
        acc = self._accel
        if bits & ACCEL_BITS:
            ax, ay, az = float(msg.xacc), float(msg.yacc), float(msg.zacc)
            lim = self._acc_lim
            acc_ok = -lim <= ax <= lim and -lim <= ay <= lim and -lim <= az <= lim
            if not acc_ok:
                acc.bad(_vector_reason(("xacc", "yacc", "zacc"), (ax, ay, az), lim, "m/s^2"))
                self._dirty = True
            elif acc.healthy:
                acc.last_good_us = t
            else:
                self._dirty |= acc.good(t, self._need)
        else:
            acc_ok = False
            self._dirty |= acc.check_timeout(t, self._imu_timeout_us)
        gyro = self._gyro
        if bits & GYRO_BITS:
            gx, gy, gz = float(msg.xgyro), float(msg.ygyro), float(msg.zgyro)
            lim = self._gyro_lim
            gyro_ok = -lim <= gx <= lim and -lim <= gy <= lim and -lim <= gz <= lim
            if not gyro_ok:
                gyro.bad(_vector_reason(("xgyro", "ygyro", "zgyro"), (gx, gy, gz), lim,
                                        "rad/s"))
                self._dirty = True
            elif gyro.healthy:
                gyro.last_good_us = t
            else:
                self._dirty |= gyro.good(t, self._need)
        else:
            gyro_ok = False
            self._dirty |= gyro.check_timeout(t, self._imu_timeout_us)
        if not (acc_ok and gyro_ok):
            return None
        if not (self._pass or (acc.healthy and gyro.healthy)):
            return None
        self.last_imu = imu = ImuSample(t, (ax, ay, az), (gx, gy, gz))
        return imu

    def _take_mag(self, msg: Any, t: int) -> MagSample | None:
        mx, my, mz = float(msg.xmag), float(msg.ymag), float(msg.zmag)
        lim = self.params.mag_max_gauss
        tracker = self._mag
        if not (-lim <= mx <= lim and -lim <= my <= lim and -lim <= mz <= lim):
            tracker.bad(_vector_reason(("xmag", "ymag", "zmag"), (mx, my, mz), lim, "gauss"))
        elif mx * mx + my * my + mz * mz < self._mag_min_sq:
            tracker.bad(f"|mag| < {self.params.mag_min_gauss:g} gauss")
        elif tracker.healthy:
            tracker.last_good_us = t
            return MagSample(t, (mx, my, mz))
        else:
            self._dirty |= tracker.good(t, self._need)
            return MagSample(t, (mx, my, mz)) if self._pass or tracker.healthy else None
        self._dirty = True
        return None

    def _take_baro(self, msg: Any, t: int) -> BaroSample | None:
        p = self.params
        pressure = float(msg.abs_pressure)
        alt_amsl = float(msg.pressure_alt)
        temp = float(msg.temperature)
        tracker = self._baro
        if not (p.pressure_min_hpa <= pressure <= p.pressure_max_hpa
                and p.pressure_alt_min_m <= alt_amsl <= p.pressure_alt_max_m
                and p.temperature_min_degc <= temp <= p.temperature_max_degc):
            tracker.bad(
                _range_reason("abs_pressure", pressure, p.pressure_min_hpa,
                              p.pressure_max_hpa, "hPa")
                or _range_reason("pressure_alt", alt_amsl, p.pressure_alt_min_m,
                                 p.pressure_alt_max_m, "m")
                or _range_reason("temperature", temp, p.temperature_min_degc,
                                 p.temperature_max_degc, "degC")
                or "invalid")
            self._dirty = True
            return None
        if tracker.healthy:
            tracker.last_good_us = t
        else:
            self._dirty |= tracker.good(t, self._need)
            if not (self._pass or tracker.healthy):
                return None
        if self._baro_ref_m is None:
            self._baro_ref_sum += alt_amsl
            self._baro_ref_n += 1
            if self._baro_ref_n >= p.baro_ref_samples:
                self._baro_ref_m = self._baro_ref_sum / self._baro_ref_n
        return BaroSample(t, pressure, alt_amsl, temp)

    def update_gps(self, sample: GpsSample) -> GpsSample | None:
        """Validate one GPS sample (SI units, see :func:`gps_sample_from_hil_gps`).

        Returns
        -------
        GpsSample or None
            The sample if accepted; None if rejected (see ``health.gps``).
        """
        p = self.params
        reason = _gps_reason(sample, p.gps_min_fix_type)
        last = self._last_gps_us
        if reason is None and last is not None and sample.time_us <= last:
            reason = f"non-increasing time_usec ({sample.time_us} <= {last})"
        if reason is not None:
            self._gps.bad(reason)
            self._rebuild_health(sample.time_us)
            return None
        self._last_gps_us = sample.time_us
        if self._gps.good(sample.time_us, p.recover_samples):
            self._rebuild_health(sample.time_us)
        if not (self._gps.healthy or p.pass_while_recovering):
            return None
        return sample


def _gps_reason(s: GpsSample, min_fix: int) -> str | None:
    checks = (
        _range_reason("lat_deg", s.lat_deg, -90.0, 90.0, "deg"),
        _range_reason("lon_deg", s.lon_deg, -180.0, 180.0, "deg"),
        _range_reason("alt_amsl_m", s.alt_amsl_m, -1000.0, 50000.0, "m"),
        _range_reason("eph_m", s.eph_m, 0.0, math.inf, "m"),
        _range_reason("epv_m", s.epv_m, 0.0, math.inf, "m"),
    )
    for reason in checks:
        if reason is not None:
            return reason
    if len(s.vel_ned_m_s) != 3 or not all(math.isfinite(v) for v in s.vel_ned_m_s):
        return "vel_ned_m_s not 3 finite values"
    if s.fix_type < min_fix:
        return f"fix_type {s.fix_type} < {min_fix}"
    return None
