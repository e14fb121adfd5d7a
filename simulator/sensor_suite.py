"""The vehicle's sensor set: IMU, magnetometer, barometer and GPS from one config and seed.

`SensorSuite.update` is called once per IMU sample (the HIL_SENSOR rate) with the true
kinematic state; the IMU is sampled every call, the magnetometer and barometer at their
own rates, the GPS at its rate and delay. Each sensor draws from its own independent
stream spawned from one ``numpy.random.SeedSequence``, so changing one sensor's use of
randomness (or switching it to noise-free) does not change the others' noise.

Faults (:class:`simulator.fault_set.SensorFaults`, handed in by the plant with
:meth:`SensorSuite.set_faults`) are applied to the samples after they are drawn: a bias
step, extra noise from a fifth stream of the same seed (so the sensors' own streams are
untouched), a stuck output, a sensor without data, a lost GPS. With no fault the samples
are exactly those of a suite without fault support.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from .fault_set import SensorFaults
from .sensors import (
    Barometer,
    BaroParams,
    BaroReading,
    Gps,
    GpsParams,
    GpsReading,
    Imu,
    ImuParams,
    ImuReading,
    Magnetometer,
    MagParams,
    MagReading,
    _check_params,
    _NormalPool,
    _RateGate,
    isa_altitude_m,
)

GPS_NO_FIX_ACCURACY_M = 655.35
"""Accuracy a receiver without fix reports [m] (HIL_GPS eph/epv 65535: unknown)."""

__all__ = ["SensorConfig", "SensorReadings", "SensorSuite"]

# the noise fields SensorConfig.noise_scaled multiplies (IMU, GPS)
_IMU_NOISE_FIELDS = ("accel_noise_density_m_s2_sqrt_hz", "gyro_noise_density_rad_s_sqrt_hz",
                     "accel_bias_random_walk_m_s3_sqrt_hz",
                     "gyro_bias_random_walk_rad_s2_sqrt_hz")
_GPS_NOISE_FIELDS = ("horizontal_noise_std_m", "vertical_noise_std_m",
                     "velocity_noise_std_m_s", "wander_std_m", "wander_vertical_std_m")


@dataclass(frozen=True)
class SensorConfig:
    """Parameters of all sensors and the rates of the on-demand ones.

    The barometer's and the GPS's home altitudes must agree (ValueError otherwise).
    """

    imu: ImuParams = field(default_factory=ImuParams, metadata={"doc": "IMU error model"})
    mag: MagParams = field(default_factory=MagParams, metadata={"doc": "earth field, noise"})
    baro: BaroParams = field(default_factory=BaroParams, metadata={"doc": "site, noise"})
    gps: GpsParams = field(default_factory=GpsParams, metadata={"doc": "GNSS receiver"})
    mag_rate_hz: float = field(
        default=100.0, metadata={"unit": "Hz", "doc": "magnetometer output rate"})
    baro_rate_hz: float = field(
        default=50.0, metadata={"unit": "Hz", "doc": "barometer output rate"})

    def __post_init__(self) -> None:
        _check_params(self, positive=("mag_rate_hz", "baro_rate_hz"))
        for name, cls in (("imu", ImuParams), ("mag", MagParams), ("baro", BaroParams),
                          ("gps", GpsParams)):
            if not isinstance(getattr(self, name), cls):
                raise ValueError(f"{name} must be a {cls.__name__}")
        if self.baro.home_alt_amsl_m != self.gps.home_alt_amsl_m:
            raise ValueError(
                f"baro.home_alt_amsl_m ({self.baro.home_alt_amsl_m}) and gps.home_alt_amsl_m "
                f"({self.gps.home_alt_amsl_m}) must be equal")

    def noise_scaled(self, k: float) -> SensorConfig:
        """A copy whose every sensor noise std is ``k`` times this one's (k >= 0).

        Scaled: the IMU's white-noise densities and bias random walks, the
        magnetometer's and the barometer's white noise, the GPS's white position and
        velocity noise and its wander (a receiver that reports its accuracy from its
        noise, ``eph_m`` / ``epv_m`` None, reports the scaled figure). Not scaled: the
        IMU's turn-on biases (an offset, not noise), rates and delays. ``k`` 1 returns
        this config itself.
        """
        k = float(k)
        if not (math.isfinite(k) and k >= 0.0):
            raise ValueError(f"noise scale must be finite and >= 0, got {k!r}")
        if k == 1.0:
            return self
        imu, mag, baro, gps = self.imu, self.mag, self.baro, self.gps
        return replace(
            self,
            imu=replace(imu, **{n: k * getattr(imu, n) for n in _IMU_NOISE_FIELDS}),
            mag=replace(mag, noise_std_gauss=k * mag.noise_std_gauss),
            baro=replace(baro, noise_std_hpa=k * baro.noise_std_hpa),
            gps=replace(gps, **{n: k * getattr(gps, n) for n in _GPS_NOISE_FIELDS}))



@dataclass(frozen=True, slots=True)
class SensorReadings:
    """What the sensors produced at one `SensorSuite.update`: None where nothing is new.

    The None/not-None pattern maps to HIL_SENSOR.fields_updated (IMU always; mag and
    baro when present) and to whether a HIL_GPS is due.
    """

    imu: ImuReading
    mag: MagReading | None
    baro: BaroReading | None
    gps: GpsReading | None


class SensorSuite:
    """IMU + magnetometer + barometer + GPS with independent, seeded noise streams.

    Parameters
    ----------
    config : SensorConfig
    seed : int, numpy.random.SeedSequence or None
        Root of the four sensors' streams (None: fresh OS entropy; see `entropy` to
        replay such a run).
    noise_free : bool
        Make every sensor noise-free (rates, delays and range clipping still apply).

    Attributes
    ----------
    imu, mag, baro, gps : Imu, Magnetometer, Barometer, Gps
        The sensors, usable directly (e.g. ``suite.gps.set_enabled(False)``).
    entropy : int
        Entropy of the root SeedSequence: ``SensorSuite(config, seed=entropy)`` replays.
    """

    def __init__(self, config: SensorConfig | None = None, seed=None, noise_free: bool = False):
        self.config = config if config is not None else SensorConfig()
        if not isinstance(seed, np.random.SeedSequence):
            if seed is not None and not isinstance(seed, (int, np.integer)):
                raise ValueError(f"seed must be an int, a SeedSequence or None, got {seed!r}")
            seed = np.random.SeedSequence(seed)
        self.entropy = seed.entropy
        self.noise_free = bool(noise_free)
        r_imu, r_mag, r_baro, r_gps = (np.random.default_rng(s) for s in seed.spawn(4))
        c = self.config
        self.imu = Imu(c.imu, r_imu, self.noise_free)
        self.mag = Magnetometer(c.mag, r_mag, self.noise_free)
        self.baro = Barometer(c.baro, r_baro, self.noise_free)
        self.gps = Gps(c.gps, r_gps, self.noise_free)
        self._mag_gate = _RateGate(c.mag_rate_hz)
        self._baro_gate = _RateGate(c.baro_rate_hz)
        self._seed = seed
        self._fault_noise: _NormalPool | None = None  # spawned at the first noise burst
        self.faults: SensorFaults | None = None
        # per sensor: the value it repeats while stuck (a 3-vector or a sample)
        self._stuck: dict[str, Any] = {}

    def set_faults(self, faults: SensorFaults | None) -> None:
        """The sensor faults in force (:class:`simulator.fault_set.SensorFaults` or None).

        A sensor that stops being stuck forgets the value it repeated.
        """
        self.faults = faults
        stuck = faults.stuck if faults is not None else ()
        self._stuck = {k: v for k, v in self._stuck.items() if k in stuck}
        if faults is not None and faults.noise_scale and self._fault_noise is None:
            self._fault_noise = _NormalPool(np.random.default_rng(self._seed.spawn(1)[0]))

    def reset(self) -> None:
        """Reset every sensor (a power cycle: noise streams continue) and the schedules."""
        for block in (self.imu, self.mag, self.baro, self.gps, self._mag_gate, self._baro_gate):
            block.reset()
        self._stuck = {}

    def update(
        self,
        time_s: float,
        dt_s: float,
        *,
        specific_force_frd_m_s2: Sequence[float],
        omega_frd_rad_s: Sequence[float],
        q_ned_from_frd_wxyz: Sequence[float],
        pos_ned_m: Sequence[float],
        vel_ned_m_s: Sequence[float],
    ) -> SensorReadings:
        """Sample the sensors that are due at ``time_s`` [s].

        Parameters
        ----------
        time_s : float
            Current time [s], non-decreasing.
        dt_s : float
            Interval since the previous call (the IMU sample interval) [s], > 0.
        specific_force_frd_m_s2, omega_frd_rad_s : sequence of 3 float
            True specific force [m/s^2] and body rates [rad/s], body FRD.
        q_ned_from_frd_wxyz : sequence of 4 float
            True attitude, unit quaternion (w, x, y, z) rotating FRD into NED.
        pos_ned_m, vel_ned_m_s : sequence of 3 float
            True position relative to home [m] and velocity [m/s], NED.
        """
        imu = self.imu.sample(time_s, specific_force_frd_m_s2, omega_frd_rad_s, dt_s)
        mag = (self.mag.sample_quaternion(time_s, q_ned_from_frd_wxyz)
               if self._mag_gate.due(time_s) else None)
        gps = self.gps.update(time_s, pos_ned_m, vel_ned_m_s)  # validates pos_ned_m
        baro = self.baro.sample(time_s, -pos_ned_m[2]) if self._baro_gate.due(time_s) else None
        if self.faults is not None:
            return self._faulted(self.faults, imu, mag, baro, gps, dt_s)
        return SensorReadings(imu, mag, baro, gps)

    # Faults ----------------------------------------------------------------------------
    def _faulted(self, f: SensorFaults, imu: ImuReading, mag: MagReading | None,
                 baro: BaroReading | None, gps: GpsReading | None,
                 dt_s: float) -> SensorReadings:
        accel = self._vector(f, "accel", imu.accel_frd_m_s2, self._sigma("accel", dt_s))
        gyro = self._vector(f, "gyro", imu.gyro_frd_rad_s, self._sigma("gyro", dt_s))
        accel = self._hold(f, "accel", accel)
        gyro = self._hold(f, "gyro", gyro)
        imu = ImuReading(imu.time_s, accel, gyro)
        if mag is not None:
            field_frd = self._vector(f, "mag", mag.field_frd_gauss, self._sigma("mag", dt_s))
            mag = (None if "mag" in f.off
                   else MagReading(mag.time_s, self._hold(f, "mag", field_frd)))
        if baro is not None:
            baro = None if "baro" in f.off else self._faulted_baro(f, baro)
        if gps is not None:
            gps = self._faulted_gps(f, gps)
        return SensorReadings(imu, mag, baro, gps)

    def _sigma(self, sensor: str, dt_s: float) -> float:
        """White-noise std of one sample [sensor unit] (0 when noise-free)."""
        if self.noise_free:
            return 0.0
        c = self.config
        if sensor == "accel":
            return c.imu.accel_noise_density_m_s2_sqrt_hz / math.sqrt(dt_s)
        if sensor == "gyro":
            return c.imu.gyro_noise_density_rad_s_sqrt_hz / math.sqrt(dt_s)
        return c.mag.noise_std_gauss if sensor == "mag" else c.baro.noise_std_hpa

    def _extra_noise(self, f: SensorFaults, sensor: str, sigma: float, n: int) -> list[float]:
        """Noise that, added to the sensor's own, multiplies its std by the burst's
        scale k: std sigma sqrt(k^2 - 1), independent of the sensor's stream."""
        k = f.noise_scale.get(sensor)
        if k is None or sigma == 0.0 or k == 1.0:
            return [0.0] * n
        pool = self._fault_noise
        assert pool is not None, "set_faults spawns the pool with the first noise burst"
        s = sigma * math.sqrt(k * k - 1.0)
        return [s * z for z in pool.take(n)]

    def _vector(self, f: SensorFaults, sensor: str, v: Sequence[float],
                sigma: float) -> tuple[float, float, float]:
        bias = f.bias.get(sensor, (0.0, 0.0, 0.0))
        n = self._extra_noise(f, sensor, sigma, 3)
        return (v[0] + bias[0] + n[0], v[1] + bias[1] + n[1], v[2] + bias[2] + n[2])

    def _hold(self, f: SensorFaults, sensor: str, value: Any) -> Any:
        """The sensor's stuck value if it is stuck (the first one under the fault)."""
        if sensor not in f.stuck:
            return value
        return self._stuck.setdefault(sensor, value)

    def _faulted_baro(self, f: SensorFaults, baro: BaroReading) -> BaroReading:
        if "baro" in f.stuck and "baro" in self._stuck:
            held: BaroReading = self._stuck["baro"]
            return replace(held, time_s=baro.time_s)
        p = baro.abs_pressure_hpa + f.bias.get("baro", (0.0,))[0]
        p += self._extra_noise(f, "baro", self._sigma("baro", 1.0), 1)[0]
        if p != baro.abs_pressure_hpa:
            baro = BaroReading(baro.time_s, p, isa_altitude_m(p), baro.temperature_degc)
        return self._hold(f, "baro", baro)

    def _faulted_gps(self, f: SensorFaults, gps: GpsReading) -> GpsReading | None:
        if f.gps_mode == "no_data":
            return None
        if "gps" in f.stuck:
            held: GpsReading = self._stuck.setdefault("gps", gps)
            gps = replace(held, time_s=gps.time_s)
        elif "gps" in f.noise_scale:
            gps = self._noisy_gps(f, gps)
        if f.gps_mode == "no_fix":
            gps = replace(gps, fix_type=0, satellites_visible=0,
                          eph_m=GPS_NO_FIX_ACCURACY_M, epv_m=GPS_NO_FIX_ACCURACY_M)
        return gps

    def _noisy_gps(self, f: SensorFaults, gps: GpsReading) -> GpsReading:
        """Extra position (in NED, as the receiver's own) and velocity noise."""
        p = self.config.gps
        sh = 0.0 if self.noise_free else p.horizontal_noise_std_m
        sv = 0.0 if self.noise_free else p.vertical_noise_std_m
        su = 0.0 if self.noise_free else p.velocity_noise_std_m_s
        dn, de = self._extra_noise(f, "gps", sh, 2)
        dd = self._extra_noise(f, "gps", sv, 1)[0]
        vel = self._extra_noise(f, "gps", su, 3)
        proj = self.gps._proj
        n, e, d = proj.to_ned(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m)
        lat, lon, alt = proj.to_geodetic(n + dn, e + de, d + dd)
        vn, ve, vd = gps.vel_ned_m_s
        return replace(gps, lat_deg=lat, lon_deg=lon, alt_amsl_m=alt,
                       vel_ned_m_s=(vn + vel[0], ve + vel[1], vd + vel[2]))
