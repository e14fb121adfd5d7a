"""The plant with its environment, sensors and seeds: one construction for every user.

The plant process (``quad-sim``), the in-process runner (`quadsitl.runner`), the
benchmarks and the tests all build their plant with :func:`build_plant`, so the same
options give the same vehicle, the same air and the same noise everywhere: sensor noise
from ``seed``, Dryden turbulence from ``seed + WIND_SEED_OFFSET`` (two independent
streams from one user-facing seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from .airframe import Airframe, get_airframe
from .environment import Wind, WindParams, ground_effect_gain
from .plant import Plant, PlantConfig
from .sensor_suite import SensorConfig, SensorSuite
from .sensors import GPS_REALISTIC, BaroParams, GpsParams

__all__ = ["DEFAULT_PHYSICS_RATE_HZ", "WIND_SEED_OFFSET", "build_plant"]

WIND_SEED_OFFSET = 1000
"""The turbulence generator is seeded with ``seed + WIND_SEED_OFFSET``."""

DEFAULT_PHYSICS_RATE_HZ = 250.0
"""The plant process's and the runner's physics rate [Hz] (one RK4 step per sample)."""


def build_plant(
    airframe: Airframe | str | Path = "report",
    *,
    physics_rate_hz: float = DEFAULT_PHYSICS_RATE_HZ,
    seed: int = 1,
    noise_free: bool = False,
    wind: WindParams | None = None,
    ground_effect: bool = False,
    home: Sequence[float] | None = None,
    gps_rate_hz: float | None = None,
    gps_realistic: bool = False,
    aerodynamics: bool = False,
    noise_scale: float = 1.0,
) -> Plant:
    """The plant, its sensor suite and its air, reset and ready to fly.

    Parameters
    ----------
    airframe : Airframe, str or Path
        The vehicle, or a preset name or TOML path (`simulator.airframe.get_airframe`).
    physics_rate_hz : float
        Integration rate [Hz].
    seed : int
        Sensor-noise seed; the turbulence takes ``seed + WIND_SEED_OFFSET``.
    noise_free : bool
        Ideal sensors (no noise, no bias; rates and delays still apply).
    wind : WindParams or None
        Mean wind and turbulence; None: still air (gusts can still be injected).
    ground_effect : bool
        Thrust gain near the ground (`simulator.environment.ground_effect_gain`).
    home : sequence of 3 float, or None
        Home point: latitude, longitude [deg], altitude AMSL [m] of the GPS and the
        barometer (None: PX4's default site). The magnetic field stays the default
        site's.
    gps_rate_hz : float or None
        GPS output rate [Hz] (None: the receiver's default).
    gps_realistic : bool
        A receiver whose position wanders (a time-correlated error,
        `simulator.sensors.GPS_REALISTIC`); False: white noise only.
    aerodynamics : bool
        Hub forces, blade flapping and translational lift with the airframe's
        coefficients (`simulator.aerodynamics`); False: the hover rotor model, exactly.
    noise_scale : float
        Every sensor's noise std times this (`SensorConfig.noise_scaled`; 1: as
        configured, exactly).

    Returns
    -------
    Plant
        At rest on the ground at home, sensors powered on.

    Raises
    ------
    ValueError
        An unknown preset or a bad value (named); OSError for an unreadable TOML file.
    """
    frame = airframe if isinstance(airframe, Airframe) else get_airframe(airframe)
    gps_options: dict[str, Any] = dict(GPS_REALISTIC) if gps_realistic else {}
    if gps_rate_hz is not None:
        gps_options["rate_hz"] = gps_rate_hz
    if home is not None:
        lat_deg, lon_deg, alt_amsl_m = home
        gps_options.update(home_lat_deg=lat_deg, home_lon_deg=lon_deg,
                           home_alt_amsl_m=alt_amsl_m)
    gps = GpsParams(**gps_options)
    baro = BaroParams(home_alt_amsl_m=gps.home_alt_amsl_m)
    config = SensorConfig(baro=baro, gps=gps).noise_scaled(noise_scale)
    sensors = SensorSuite(config, seed=seed, noise_free=noise_free)
    air = Wind(wind, rng=seed + WIND_SEED_OFFSET) if wind is not None else None
    plant = Plant(
        frame,
        PlantConfig(physics_rate_hz=physics_rate_hz, ground_effect=ground_effect,
                    aerodynamics=aerodynamics),
        wind=air,
        ground_effect_gain=ground_effect_gain if ground_effect else None,
        sensors=sensors,
    )
    # Power-cycled once more after construction: the IMU's turn-on biases are the second
    # draw of its noise stream, as every recorded run (and its hash) has them.
    plant.reset()
    return plant
