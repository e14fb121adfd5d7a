"""Local NED <-> geodetic (latitude, longitude, altitude) conversion around a home point.

The horizontal mapping is the azimuthal equidistant projection on a spherical earth of
radius ``EARTH_RADIUS_M`` = 6 371 000 m (the mean earth radius PX4 uses for its local
map projection), centred on the home point: a point at north ``n`` and east ``e`` lies
on the great circle leaving home with bearing ``atan2(e, n)``, at great-circle distance
``hypot(n, e)``. Distances and bearings from home are therefore exact on the sphere, and
a 1 km north offset is ``1000 / 111 195`` degrees of latitude.

The vertical is a flat offset: ``alt = home_alt - down`` (no earth-curvature drop,
which is 0.08 m at 1 km), as PX4 does, so NED and geodetic round-trip exactly.
This is a sphere, not WGS-84: over a few km the difference is a scale error of at most
a few tenths of a percent, irrelevant to a simulator and its flight controller as long
as both use the same mapping.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = [
    "EARTH_RADIUS_M",
    "PX4_HOME",
    "PX4_HOME_DECLINATION_DEG",
    "LocalProjection",
    "geodetic_to_ned",
    "ned_to_geodetic",
]

EARTH_RADIUS_M = 6_371_000.0
"""Mean earth radius of the spherical model [m]."""
PX4_HOME = (47.397742, 8.545594, 488.0)
"""PX4 SITL's default home point (Zurich): latitude [deg], longitude [deg], altitude
AMSL [m]. The plant's default site and the flight controller's default home."""
PX4_HOME_DECLINATION_DEG = 2.9
"""Magnetic declination at :data:`PX4_HOME` [deg, east positive], approximately, from
the World Magnetic Model for the early 2020s: the plant's earth field and the flight
controller's default ``--declination``."""


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return value


def _wrap_lon_deg(lon_deg: float) -> float:
    """Longitude wrapped into [-180, 180) degrees."""
    return (lon_deg + 180.0) % 360.0 - 180.0


class LocalProjection:
    """Azimuthal equidistant projection around a fixed home point.

    Build it once and convert many points: the home point's trigonometry is cached.

    Parameters
    ----------
    home_lat_deg : float
        Home latitude [deg], strictly between -90 and 90 (north is undefined at a pole).
    home_lon_deg : float
        Home longitude [deg].
    home_alt_m : float
        Home altitude above mean sea level [m]; NED down = 0 there.
    """

    def __init__(self, home_lat_deg: float, home_lon_deg: float, home_alt_m: float) -> None:
        lat = _finite("home_lat_deg", home_lat_deg)
        if not -90.0 < lat < 90.0:
            raise ValueError(f"home_lat_deg must be in (-90, 90), got {lat!r}")
        self.home_lat_deg = lat
        self.home_lon_deg = _finite("home_lon_deg", home_lon_deg)
        self.home_alt_m = _finite("home_alt_m", home_alt_m)
        lat0 = math.radians(lat)
        self._lat0 = lat0
        self._lon0 = math.radians(self.home_lon_deg)
        self._sin_lat0 = math.sin(lat0)
        self._cos_lat0 = math.cos(lat0)

    def to_geodetic(
        self, north_m: float, east_m: float, down_m: float
    ) -> tuple[float, float, float]:
        """Latitude [deg], longitude [deg, in [-180, 180)] and altitude AMSL [m] of a NED point.

        Raises
        ------
        ValueError
            If a coordinate is not finite.
        """
        x = _finite("north_m", north_m) / EARTH_RADIUS_M
        y = _finite("east_m", east_m) / EARTH_RADIUS_M
        alt = self.home_alt_m - _finite("down_m", down_m)
        c = math.hypot(x, y)  # angular distance from home [rad]
        if c == 0.0:
            return self.home_lat_deg, _wrap_lon_deg(self.home_lon_deg), alt
        sin_c, cos_c = math.sin(c), math.cos(c)
        s = cos_c * self._sin_lat0 + x * sin_c * self._cos_lat0 / c
        lat = math.asin(max(-1.0, min(1.0, s)))
        dlon = math.atan2(y * sin_c, c * self._cos_lat0 * cos_c - x * self._sin_lat0 * sin_c)
        return math.degrees(lat), _wrap_lon_deg(math.degrees(self._lon0 + dlon)), alt

    def to_ned(self, lat_deg: float, lon_deg: float, alt_m: float) -> tuple[float, float, float]:
        """North, east, down [m] of a geodetic point relative to home.

        Raises
        ------
        ValueError
            If a coordinate is not finite, the latitude is outside [-90, 90], or the point
            is the antipode of home (where the projection is undefined).
        """
        lat_d = _finite("lat_deg", lat_deg)
        if not -90.0 <= lat_d <= 90.0:
            raise ValueError(f"lat_deg must be in [-90, 90], got {lat_d!r}")
        lat = math.radians(lat_d)
        dlon = math.radians(_finite("lon_deg", lon_deg)) - self._lon0
        down = self.home_alt_m - _finite("alt_m", alt_m)
        sin_lat, cos_lat = math.sin(lat), math.cos(lat)
        cos_dlon = math.cos(dlon)
        # (sin c cos az, sin c sin az) with c the angular distance from home, az the bearing.
        north = self._cos_lat0 * sin_lat - self._sin_lat0 * cos_lat * cos_dlon
        east = cos_lat * math.sin(dlon)
        sin_c = math.hypot(north, east)
        cos_c = self._sin_lat0 * sin_lat + self._cos_lat0 * cos_lat * cos_dlon
        if sin_c < 1e-9 and cos_c < 0.0:
            raise ValueError("lat_deg/lon_deg: the antipode of home has no defined direction")
        if sin_c > 0.0:
            k = math.atan2(sin_c, cos_c) / sin_c  # c / sin c, accurate for small and large c
            north, east = k * north, k * east
        return north * EARTH_RADIUS_M, east * EARTH_RADIUS_M, down


def _ned3(pos_ned_m: Sequence[float]) -> tuple[float, float, float]:
    try:
        n, e, d = pos_ned_m
    except (TypeError, ValueError):
        raise ValueError("pos_ned_m must be a sequence of 3 numbers (north, east, down)") from None
    return n, e, d


def ned_to_geodetic(
    home_lat_deg: float, home_lon_deg: float, home_alt_m: float, pos_ned_m: Sequence[float]
) -> tuple[float, float, float]:
    """Latitude [deg], longitude [deg] and altitude AMSL [m] of a NED position around home.

    For repeated conversions around one home point use `LocalProjection`.

    Parameters
    ----------
    home_lat_deg, home_lon_deg : float
        Home point [deg]; latitude strictly inside (-90, 90).
    home_alt_m : float
        Home altitude above mean sea level [m].
    pos_ned_m : sequence of 3 float
        Position (north, east, down) relative to home [m].
    """
    n, e, d = _ned3(pos_ned_m)
    return LocalProjection(home_lat_deg, home_lon_deg, home_alt_m).to_geodetic(n, e, d)


def geodetic_to_ned(
    home_lat_deg: float,
    home_lon_deg: float,
    home_alt_m: float,
    lat_deg: float,
    lon_deg: float,
    alt_m: float,
) -> tuple[float, float, float]:
    """North, east, down [m] relative to home of a point at (lat, lon, alt AMSL).

    Inverse of `ned_to_geodetic`. Parameters are in degrees and metres AMSL.
    """
    return LocalProjection(home_lat_deg, home_lon_deg, home_alt_m).to_ned(lat_deg, lon_deg, alt_m)
