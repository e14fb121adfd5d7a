"""Tests of the NED <-> geodetic conversion (azimuthal equidistant, spherical earth)."""

import math

import numpy as np
import pytest

from quadbase.geo import EARTH_RADIUS_M, LocalProjection, geodetic_to_ned, ned_to_geodetic

M_PER_DEG = EARTH_RADIUS_M * math.pi / 180.0  # 111 194.9 m per degree of great circle
HOMES = [
    (47.397742, 8.545594, 488.0),  # PX4's default home, Zurich
    (0.0, 0.0, 0.0),
    (-33.8688, 151.2093, 58.0),  # southern hemisphere
    (64.1466, -21.9426, 20.0),  # high latitude, west
    (10.0, 179.9995, 5.0),  # next to the antimeridian
]


def great_circle_distance_m(lat1, lon1, lat2, lon2):
    """Haversine distance on the same sphere, computed independently."""
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dp, dl = p2 - p1, math.radians(lon2 - lon1)
    h = math.sin(dp / 2) ** 2 + math.cos(p1) * math.cos(p2) * math.sin(dl / 2) ** 2
    return 2 * EARTH_RADIUS_M * math.asin(math.sqrt(h))


def initial_bearing_rad(lat1, lon1, lat2, lon2):
    p1, p2 = math.radians(lat1), math.radians(lat2)
    dl = math.radians(lon2 - lon1)
    return math.atan2(math.sin(dl) * math.cos(p2),
                      math.cos(p1) * math.sin(p2) - math.sin(p1) * math.cos(p2) * math.cos(dl))


def test_one_km_north_is_1000_over_111195_degrees_of_latitude():
    lat, lon, alt = ned_to_geodetic(47.397742, 8.545594, 488.0, (1000.0, 0.0, 0.0))
    assert lat - 47.397742 == pytest.approx(1000.0 / 111195.0, rel=1e-5)
    assert lon == pytest.approx(8.545594, abs=1e-12)
    assert alt == pytest.approx(488.0)


@pytest.mark.parametrize("home_lat", [0.0, 30.0, 60.0])
def test_one_km_east_spans_longitude_scaled_by_cos_latitude(home_lat):
    lat, lon, _ = ned_to_geodetic(home_lat, 0.0, 0.0, (0.0, 1000.0, 0.0))
    assert lon == pytest.approx(1000.0 / (M_PER_DEG * math.cos(math.radians(home_lat))), rel=1e-4)
    # A great circle leaving eastward bends toward the equator (slightly, over 1 km).
    assert lat <= home_lat + 1e-12


def test_down_maps_to_altitude_below_home():
    _, _, alt = ned_to_geodetic(47.0, 8.0, 488.0, (0.0, 0.0, -25.0))
    assert alt == pytest.approx(513.0)


@pytest.mark.parametrize("home", HOMES)
def test_round_trip_is_exact_to_a_millimetre_over_a_few_km(home):
    proj = LocalProjection(*home)
    rng = np.random.default_rng(1)
    for n, e, d in rng.uniform(-5000.0, 5000.0, size=(200, 3)).tolist():
        back = proj.to_ned(*proj.to_geodetic(n, e, d))
        assert back == pytest.approx((n, e, d), abs=1e-3)


def test_round_trip_holds_far_from_home():
    proj = LocalProjection(47.397742, 8.545594, 488.0)
    rng = np.random.default_rng(3)
    for n, e in rng.uniform(-2.0e6, 2.0e6, size=(200, 2)).tolist():
        assert proj.to_ned(*proj.to_geodetic(n, e, 0.0)) == pytest.approx((n, e, 0.0), abs=1e-3)


@pytest.mark.parametrize("home", HOMES)
def test_distance_and_bearing_from_home_are_preserved(home):
    lat0, lon0, alt0 = home
    rng = np.random.default_rng(2)
    for n, e in rng.uniform(-5000.0, 5000.0, size=(50, 2)).tolist():
        lat, lon, _ = ned_to_geodetic(lat0, lon0, alt0, (n, e, 0.0))
        assert great_circle_distance_m(lat0, lon0, lat, lon) == pytest.approx(
            math.hypot(n, e), abs=1e-4)
        assert initial_bearing_rad(lat0, lon0, lat, lon) == pytest.approx(
            math.atan2(e, n), abs=1e-8)


def test_longitude_wraps_across_the_antimeridian():
    lat, lon, _ = ned_to_geodetic(0.0, 179.999, 0.0, (0.0, 1000.0, 0.0))
    assert -180.0 <= lon < -179.99
    assert geodetic_to_ned(0.0, 179.999, 0.0, lat, lon, 0.0) == pytest.approx(
        (0.0, 1000.0, 0.0), abs=1e-6)


def test_home_maps_to_origin():
    assert geodetic_to_ned(47.4, 8.5, 488.0, 47.4, 8.5, 488.0) == (0.0, 0.0, 0.0)
    assert ned_to_geodetic(47.4, 8.5, 488.0, (0.0, 0.0, 0.0)) == pytest.approx((47.4, 8.5, 488.0))


@pytest.mark.parametrize(
    "args",
    [
        (math.nan, 8.0, 0.0, (0.0, 0.0, 0.0)),
        (90.0, 8.0, 0.0, (0.0, 0.0, 0.0)),
        (47.0, math.inf, 0.0, (0.0, 0.0, 0.0)),
        (47.0, 8.0, 0.0, (0.0, 0.0)),
        (47.0, 8.0, 0.0, (0.0, math.nan, 0.0)),
    ],
)
def test_ned_to_geodetic_rejects_bad_arguments(args):
    with pytest.raises(ValueError):
        ned_to_geodetic(*args)


@pytest.mark.parametrize(
    "point", [(math.nan, 8.0, 0.0), (91.0, 8.0, 0.0), (47.0, 8.0, math.inf), (-47.0, -172.0, 0.0)]
)
def test_geodetic_to_ned_rejects_bad_points_and_the_antipode(point):
    with pytest.raises(ValueError):
        geodetic_to_ned(47.0, 8.0, 0.0, *point)
