"""The vehicle's sensor set: IMU, magnetometer, barometer and GPS from one config and seed.

`SensorSuite.update` is called once per IMU sample (the HIL_SENSOR rate) with the true
kinematic state; the IMU is sampled every call, the magnetometer and barometer at their
own rates, the GPS at its rate and delay. Each sensor draws from its own independent
stream spawned from one ``numpy.random.SeedSequence``, so changing one sensor's use of
randomness (or switching it to noise-free) does not change the others' noise.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from .sensors import (
    Barometer,
    BaroParams,
    BaroSample,
    Gps,
    GpsParams,
    GpsSample,
    Imu,
    ImuParams,
    ImuSample,
    Magnetometer,
    MagParams,
    MagSample,
    _check_params,
    _RateGate,
)

__all__ = ["SensorConfig", "SensorReadings", "SensorSuite"]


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


@dataclass(frozen=True, slots=True)
class SensorReadings:
    """What the sensors produced at one `SensorSuite.update`: None where nothing is new.

    The None/not-None pattern maps to HIL_SENSOR.fields_updated (IMU always; mag and
    baro when present) and to whether a HIL_GPS is due.
    """

    imu: ImuSample
    mag: MagSample | None
    baro: BaroSample | None
    gps: GpsSample | None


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

    def reset(self) -> None:
        """Reset every sensor (a power cycle: noise streams continue) and the schedules."""
        for block in (self.imu, self.mag, self.baro, self.gps, self._mag_gate, self._baro_gate):
            block.reset()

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
        return SensorReadings(imu, mag, baro, gps)
