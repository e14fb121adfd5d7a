"""Physical and statistical tests of the IMU, magnetometer, barometer and GPS models."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadbase.geo import EARTH_RADIUS_M, geodetic_to_ned
from simulator.sensors import (
    Barometer,
    BaroParams,
    Gps,
    GpsParams,
    GpsReading,
    Imu,
    ImuParams,
    Magnetometer,
    MagParams,
)

G = 9.80665
AT_REST = (0.0, 0.0, -G)
R_AIR_J_KG_K = 287.05287  # specific gas constant of dry air (ISA)

QUIET_IMU = dict(
    accel_noise_density_m_s2_sqrt_hz=0.0, gyro_noise_density_rad_s_sqrt_hz=0.0,
    accel_bias_random_walk_m_s3_sqrt_hz=0.0, gyro_bias_random_walk_rad_s2_sqrt_hz=0.0,
    accel_turn_on_bias_std_m_s2=0.0, gyro_turn_on_bias_std_rad_s=0.0,
    accel_range_m_s2=None, gyro_range_rad_s=None,
)


def imu_with(**changes) -> ImuParams:
    return ImuParams(**{**QUIET_IMU, **changes})


def errors(imu: Imu, n: int, dt: float) -> np.ndarray:
    """(n, 6) accel+gyro errors of an IMU fed a vehicle at rest."""
    out = np.empty((n, 6))
    for k in range(n):
        s = imu.sample(k * dt, AT_REST, (0.0, 0.0, 0.0), dt)
        out[k, :3] = np.subtract(s.accel_frd_m_s2, AT_REST)
        out[k, 3:] = s.gyro_frd_rad_s
    return out


# IMU ---------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("accel", "gyro"),
    [(AT_REST, (0.0, 0.0, 0.0)), ((1.5, -2.25, -12.0), (0.3, -0.7, 2.5)), ((0.0, 0.0, 0.0),) * 2],
)
def test_noise_free_imu_returns_the_truth_exactly(accel, gyro):
    imu = Imu(ImuParams(), rng=1, noise_free=True)
    for k in range(10):
        s = imu.sample(0.004 * k, accel, gyro, 0.004)
        assert s.accel_frd_m_s2 == accel
        assert s.gyro_frd_rad_s == gyro
        assert s.time_s == 0.004 * k


def test_noise_free_imu_never_draws_from_the_generator():
    rng = np.random.default_rng(5)
    before = rng.bit_generator.state
    imu = Imu(ImuParams(), rng=rng, noise_free=True)
    imu.sample(0.0, AT_REST, (0.0, 0.0, 0.0), 0.004)
    assert rng.bit_generator.state == before


def test_imu_sample_holds_python_float_tuples():
    s = Imu(rng=1).sample(0.0, np.array(AT_REST), np.zeros(3), 0.004)
    assert isinstance(s.accel_frd_m_s2, tuple) and isinstance(s.gyro_frd_rad_s, tuple)
    assert all(type(v) is float for v in s.accel_frd_m_s2 + s.gyro_frd_rad_s)


@pytest.mark.parametrize("dt", [0.001, 0.004])
def test_white_noise_std_is_density_over_sqrt_dt(dt):
    na, ng = 2.0e-3, 3.4e-4
    imu = Imu(imu_with(accel_noise_density_m_s2_sqrt_hz=na,
                       gyro_noise_density_rad_s_sqrt_hz=ng), rng=11)
    err = errors(imu, 20000, dt)
    expected = np.array([na] * 3 + [ng] * 3) / math.sqrt(dt)
    np.testing.assert_allclose(err.std(axis=0), expected, rtol=0.03)
    assert np.all(np.abs(err.mean(axis=0)) < 5 * expected / math.sqrt(len(err)))


def test_bias_random_walk_variance_grows_linearly_with_time():
    ra, rg, dt = 6.0e-3, 3.9e-5, 0.01
    at_quarter_s, at_1_s = [], []
    for seed in range(1000):
        imu = Imu(imu_with(accel_bias_random_walk_m_s3_sqrt_hz=ra,
                           gyro_bias_random_walk_rad_s2_sqrt_hz=rg), rng=seed)
        err = errors(imu, 100, dt)  # pure bias: no white noise, no turn-on bias
        at_quarter_s.append(err[24])  # after 25 steps: t = 0.25 s
        at_1_s.append(err[99])  # t = 1 s
    var_per_s = np.array([ra] * 3 + [rg] * 3) ** 2
    # Per axis, 1000 independent walks: ~4.5 % standard error on each variance.
    np.testing.assert_allclose(np.var(at_quarter_s, axis=0), 0.25 * var_per_s, rtol=0.18)
    np.testing.assert_allclose(np.var(at_1_s, axis=0), 1.0 * var_per_s, rtol=0.18)


def test_turn_on_bias_std_matches_parameter_and_is_constant_without_walk():
    sa, sg = 0.196, 0.0087
    first, later = [], []
    for seed in range(2000):
        imu = Imu(imu_with(accel_turn_on_bias_std_m_s2=sa, gyro_turn_on_bias_std_rad_s=sg),
                  rng=seed)
        e = errors(imu, 2, 0.004)
        first.append(e[0])
        later.append(e[1])
    np.testing.assert_allclose(np.std(first, axis=0), [sa] * 3 + [sg] * 3, rtol=0.05)
    np.testing.assert_array_equal(first, later)


def test_same_seed_gives_identical_streams_and_different_seeds_differ():
    def stream(seed):
        return errors(Imu(ImuParams(), rng=seed), 200, 0.004)

    np.testing.assert_array_equal(stream(42), stream(42))
    assert not np.any(stream(42) == stream(43))


def test_generator_and_int_seed_give_the_same_stream():
    a = errors(Imu(rng=np.random.default_rng(9)), 50, 0.004)
    b = errors(Imu(rng=9), 50, 0.004)
    np.testing.assert_array_equal(a, b)


@pytest.mark.parametrize("sign", [1.0, -1.0])
def test_outputs_saturate_at_the_configured_range(sign):
    imu = Imu(ImuParams(), noise_free=True)
    s = imu.sample(0.0, (sign * 200.0, 0.5, -G), (sign * 50.0, 0.1, 0.0), 0.004)
    assert s.accel_frd_m_s2 == (sign * 16.0 * G, 0.5, -G)
    assert s.gyro_frd_rad_s == (sign * math.radians(2000.0), 0.1, 0.0)


def test_no_range_means_no_clipping():
    imu = Imu(imu_with(), noise_free=True)
    s = imu.sample(0.0, (500.0, 0.0, -G), (100.0, 0.0, 0.0), 0.004)
    assert s.accel_frd_m_s2[0] == 500.0 and s.gyro_frd_rad_s[0] == 100.0


def test_reset_restarts_the_bias_from_turn_on():
    imu = Imu(imu_with(accel_bias_random_walk_m_s3_sqrt_hz=0.5,
                       gyro_bias_random_walk_rad_s2_sqrt_hz=0.5), rng=3)
    errors(imu, 100, 0.01)
    assert max(map(abs, imu.accel_bias_m_s2 + imu.gyro_bias_rad_s)) > 0.0
    imu.reset()
    assert imu.accel_bias_m_s2 + imu.gyro_bias_rad_s == (0.0,) * 6


@pytest.mark.parametrize(
    ("args", "name"),
    [
        ((math.nan, AT_REST, (0, 0, 0), 0.004), "time_s"),
        ((0.0, (0.0, -G), (0, 0, 0), 0.004), "specific_force_frd_m_s2"),
        ((0.0, (0.0, math.nan, -G), (0, 0, 0), 0.004), "specific_force_frd_m_s2"),
        ((0.0, AT_REST, (0, 0, 0, 0), 0.004), "omega_frd_rad_s"),
        ((0.0, AT_REST, (0, math.inf, 0), 0.004), "omega_frd_rad_s"),
        ((0.0, AT_REST, (0, 0, 0), 0.0), "dt_s"),
        ((0.0, AT_REST, (0, 0, 0), -0.004), "dt_s"),
        ((0.0, AT_REST, (0, 0, 0), math.nan), "dt_s"),
        ((0.0, AT_REST, (0, 0, 0), "0.004"), "dt_s"),
    ],
)
def test_imu_rejects_bad_arguments_naming_them(args, name):
    with pytest.raises(ValueError, match=name):
        Imu(rng=1).sample(*args)


@pytest.mark.parametrize(
    "change",
    [{"accel_noise_density_m_s2_sqrt_hz": -1.0}, {"gyro_turn_on_bias_std_rad_s": math.nan},
     {"accel_range_m_s2": 0.0}, {"gyro_range_rad_s": -1.0}],
)
def test_imu_params_reject_invalid_values(change):
    with pytest.raises(ValueError, match=next(iter(change))):
        ImuParams(**change)


# Magnetometer ------------------------------------------------------------------------


def quat_wxyz(rot: Rotation) -> tuple:
    x, y, z, w = rot.as_quat()
    return (w, x, y, z)


@pytest.mark.parametrize(
    ("inc", "dec", "expected"),
    [(0.0, 0.0, (1.0, 0.0, 0.0)), (90.0, 0.0, (0.0, 0.0, 1.0)), (0.0, 90.0, (0.0, 1.0, 0.0)),
     (-90.0, 0.0, (0.0, 0.0, -1.0)), (60.0, 0.0, (0.5, 0.0, math.sqrt(3) / 2))],
)
def test_earth_field_ned_follows_inclination_and_declination(inc, dec, expected):
    field = MagParams(field_strength_gauss=1.0, inclination_deg=inc, declination_deg=dec)
    assert field.field_ned_gauss == pytest.approx(expected, abs=1e-15)


def test_default_field_points_down_and_north_east_with_its_strength():
    fn, fe, fd = MagParams().field_ned_gauss
    assert fd > fn > fe > 0.0  # northern hemisphere, small easterly declination
    assert math.sqrt(fn * fn + fe * fe + fd * fd) == pytest.approx(0.48)


def test_level_north_facing_magnetometer_reads_the_ned_field():
    mag = Magnetometer(MagParams(), noise_free=True)
    expected = MagParams().field_ned_gauss
    assert mag.sample(0.0, np.eye(3)).field_frd_gauss == pytest.approx(expected, abs=1e-15)
    assert mag.sample_quaternion(0.0, (1.0, 0, 0, 0)).field_frd_gauss == pytest.approx(
        expected, abs=1e-15)


# Expected body field from the NED field (fn, fe, fd) for some attitudes.
ATTITUDES = [
    ("yaw 90 deg (facing east)", Rotation.from_euler("z", 90, degrees=True),
     lambda fn, fe, fd: (fe, -fn, fd)),
    ("yaw 180 deg (facing south)", Rotation.from_euler("z", 180, degrees=True),
     lambda fn, fe, fd: (-fn, -fe, fd)),
    ("roll 180 deg (inverted)", Rotation.from_euler("x", 180, degrees=True),
     lambda fn, fe, fd: (fn, -fe, -fd)),
    ("pitch 90 deg (nose up)", Rotation.from_euler("y", 90, degrees=True),
     lambda fn, fe, fd: (-fd, fe, fn)),
]


@pytest.mark.parametrize(("label", "rot", "expected"), ATTITUDES, ids=[a[0] for a in ATTITUDES])
def test_body_field_rotates_opposite_to_the_vehicle(label, rot, expected):
    mag = Magnetometer(MagParams(), noise_free=True)
    want = expected(*MagParams().field_ned_gauss)
    assert mag.sample(0.0, rot.as_matrix()).field_frd_gauss == pytest.approx(want, abs=1e-12)
    assert mag.sample_quaternion(0.0, quat_wxyz(rot)).field_frd_gauss == pytest.approx(
        want, abs=1e-12)


def test_matrix_and_quaternion_paths_agree_and_preserve_the_norm():
    mag = Magnetometer(MagParams(), noise_free=True)
    for rot in Rotation.random(100, random_state=4):
        b_mat = mag.sample(0.0, rot.as_matrix().tolist()).field_frd_gauss
        b_quat = mag.sample_quaternion(0.0, quat_wxyz(rot)).field_frd_gauss
        assert b_mat == pytest.approx(b_quat, abs=1e-12)
        assert math.hypot(*b_mat) == pytest.approx(0.48, abs=1e-12)


def test_slightly_unnormalised_quaternion_is_normalised():
    mag = Magnetometer(MagParams(), noise_free=True)
    q = np.array(quat_wxyz(Rotation.from_euler("zyx", [30, 10, -5], degrees=True)))
    a = mag.sample_quaternion(0.0, q).field_frd_gauss
    assert mag.sample_quaternion(0.0, q * 1.001).field_frd_gauss == pytest.approx(a, abs=1e-12)


def test_magnetometer_noise_std_matches_parameter():
    mag = Magnetometer(MagParams(noise_std_gauss=0.005), rng=8)
    truth = np.array(MagParams().field_ned_gauss)
    b = np.array([mag.sample(0.0, np.eye(3)).field_frd_gauss for _ in range(20000)])
    np.testing.assert_allclose((b - truth).std(axis=0), 0.005, rtol=0.03)


@pytest.mark.parametrize(
    "q", [(2.0, 0.0, 0.0, 0.0), (math.nan, 0.0, 0.0, 1.0), (1.0, 0.0, 0.0), (0.0,) * 4]
)
def test_magnetometer_rejects_bad_quaternions(q):
    with pytest.raises(ValueError, match="q_ned_from_frd_wxyz"):
        Magnetometer(rng=1).sample_quaternion(0.0, q)


@pytest.mark.parametrize(
    "rot", [np.eye(3)[:2], [[1, 0, 0], [0, 1, 0], [0, 0, math.nan]], [[1, 0, 0, 0]] * 3, "abc"]
)
def test_magnetometer_rejects_bad_rotation_matrices(rot):
    with pytest.raises(ValueError, match="rot_ned_from_frd"):
        Magnetometer(rng=1).sample(0.0, rot)


# Barometer ---------------------------------------------------------------------------


def quiet_baro(home_alt_m=0.0, **kw) -> Barometer:
    return Barometer(BaroParams(home_alt_amsl_m=home_alt_m, **kw), noise_free=True)


@pytest.mark.parametrize(
    ("alt_amsl_m", "pressure_hpa", "tol_hpa"),
    [(0.0, 1013.25, 1e-9), (1000.0, 898.75, 0.02), (11000.0, 226.32, 0.01)],
)
def test_pressure_follows_the_isa_table(alt_amsl_m, pressure_hpa, tol_hpa):
    s = quiet_baro().sample(0.0, alt_amsl_m)
    assert s.abs_pressure_hpa == pytest.approx(pressure_hpa, abs=tol_hpa)


def test_home_altitude_offsets_the_atmosphere():
    assert quiet_baro(488.0).sample(0.0, 512.0).abs_pressure_hpa == pytest.approx(
        quiet_baro(0.0).sample(0.0, 1000.0).abs_pressure_hpa, rel=1e-12)


@pytest.mark.parametrize("alt_m", [-50.0, 0.0, 12.5, 300.0, 4000.0])
def test_pressure_altitude_round_trips_to_altitude_amsl(alt_m):
    assert quiet_baro(488.0).sample(0.0, alt_m).pressure_alt_m == pytest.approx(
        488.0 + alt_m, abs=1e-6)


@pytest.mark.parametrize("alt_amsl_m", [0.0, 488.0, 3000.0])
def test_pressure_gradient_is_hydrostatic(alt_amsl_m):
    baro, h = quiet_baro(), 0.5
    dp_dh = (baro.sample(0.0, alt_amsl_m + h).abs_pressure_hpa
             - baro.sample(0.0, alt_amsl_m - h).abs_pressure_hpa) * 100.0 / (2 * h)
    p_pa = baro.sample(0.0, alt_amsl_m).abs_pressure_hpa * 100.0
    rho = p_pa / (R_AIR_J_KG_K * (288.15 - 0.0065 * alt_amsl_m))
    assert dp_dh == pytest.approx(-rho * G, rel=1e-3)


def test_temperature_defaults_to_isa_and_lapses_above_home():
    baro = quiet_baro(488.0)
    assert baro.sample(0.0, 0.0).temperature_degc == pytest.approx(15.0 - 0.0065 * 488.0)
    assert baro.sample(0.0, 1000.0).temperature_degc == pytest.approx(15.0 - 0.0065 * 1488.0)
    warm = quiet_baro(488.0, home_temperature_degc=25.0)
    assert warm.sample(0.0, 200.0).temperature_degc == pytest.approx(25.0 - 1.3)


def test_pressure_noise_std_matches_and_maps_to_altitude_noise():
    noise_hpa = 0.02
    baro = Barometer(BaroParams(home_alt_amsl_m=0.0, noise_std_hpa=noise_hpa), rng=6)
    samples = [baro.sample(0.0, 0.0) for _ in range(20000)]
    p = np.array([s.abs_pressure_hpa for s in samples])
    alt = np.array([s.pressure_alt_m for s in samples])
    assert p.std() == pytest.approx(noise_hpa, rel=0.03)
    rho0 = 101325.0 / (R_AIR_J_KG_K * 288.15)
    assert alt.std() == pytest.approx(noise_hpa * 100.0 / (rho0 * G), rel=0.03)  # ~17 cm


@pytest.mark.parametrize(("args", "name"), [((math.nan, 0.0), "time_s"),
                                            ((0.0, math.nan), "altitude_m"),
                                            ((0.0, 50000.0), "altitude")])
def test_barometer_rejects_bad_arguments(args, name):
    with pytest.raises(ValueError, match=name):
        Barometer(rng=1).sample(*args)


def test_baro_params_reject_negative_noise():
    with pytest.raises(ValueError, match="noise_std_hpa"):
        BaroParams(noise_std_hpa=-0.1)


# GPS ---------------------------------------------------------------------------------


def run_gps(gps, duration_s, dt_s, pos=lambda t: (0.0, 0.0, 0.0), vel=lambda t: (0.0, 0.0, 0.0)):
    """Call the GPS every step k * dt for t < duration; return the fixes produced."""
    fixes = []
    for k in range(round(duration_s / dt_s)):
        t = k * dt_s
        fix = gps.update(t, pos(t), vel(t))
        if fix is not None:
            fixes.append(fix)
    return fixes


def fix_ned(fix: GpsReading, p: GpsParams):
    return geodetic_to_ned(p.home_lat_deg, p.home_lon_deg, p.home_alt_amsl_m,
                           fix.lat_deg, fix.lon_deg, fix.alt_amsl_m)


@pytest.mark.parametrize("rate_hz", [5.0, 10.0])
@pytest.mark.parametrize("dt_s", [0.001, 0.003, 0.004])
def test_gps_outputs_at_its_rate(rate_hz, dt_s):
    fixes = run_gps(Gps(GpsParams(rate_hz=rate_hz, delay_s=0.0), noise_free=True), 10.0, dt_s)
    assert len(fixes) == round(10.0 * rate_hz)
    gaps = np.diff([f.time_s for f in fixes])
    assert np.all(gaps > 1.0 / rate_hz - dt_s - 1e-9) and np.all(gaps < 1.0 / rate_hz + dt_s)


@pytest.mark.parametrize("delay_s", [0.0, 0.11, 0.2])
def test_gps_fix_carries_the_state_of_delay_earlier(delay_s):
    params = GpsParams(delay_s=delay_s)
    fixes = run_gps(Gps(params, noise_free=True), 3.0, 0.001,
                    pos=lambda t: (2.0 * t, -1.0 * t, -0.5 * t),
                    vel=lambda t: (2.0, -1.0, -0.5 + t))
    assert len(fixes) > 20
    for f in fixes:
        t_valid = f.time_s - delay_s
        assert f.time_of_validity_s == pytest.approx(t_valid, abs=1e-9)
        assert fix_ned(f, params) == pytest.approx((2 * t_valid, -t_valid, -0.5 * t_valid),
                                                   abs=1e-6)
        assert f.vel_ned_m_s == pytest.approx((2.0, -1.0, -0.5 + t_valid), abs=1e-9)


def test_gps_position_step_appears_delay_later():
    params = GpsParams(delay_s=0.15, rate_hz=10.0)
    fixes = run_gps(Gps(params, noise_free=True), 5.0, 0.001,
                    pos=lambda t: (100.0 if t >= 3.0 else 0.0, 0.0, 0.0))
    moved = [f.time_s for f in fixes if fix_ned(f, params)[0] > 50.0]
    still = [f.time_s for f in fixes if fix_ned(f, params)[0] < 1e-6]
    assert len(moved) + len(still) == len(fixes)
    assert min(moved) >= 3.15 - 1e-9 and min(moved) < 3.15 + 0.1
    assert max(still) < 3.15


def test_gps_outputs_nothing_until_delay_of_history_exists():
    fixes = run_gps(Gps(GpsParams(delay_s=0.25, rate_hz=10.0), noise_free=True), 1.0, 0.001)
    assert min(f.time_s for f in fixes) == pytest.approx(0.3)


def test_one_km_north_fix_is_1000_over_111195_degrees_north_of_home():
    params = GpsParams(delay_s=0.0)
    fix = Gps(params, noise_free=True).update(0.0, (1000.0, 0.0, -20.0), (0.0, 0.0, 0.0))
    assert fix.lat_deg - params.home_lat_deg == pytest.approx(1000.0 / 111195.0, rel=1e-4)
    assert fix.lat_deg - params.home_lat_deg == pytest.approx(
        math.degrees(1000.0 / EARTH_RADIUS_M), rel=1e-12)
    assert fix.lon_deg == pytest.approx(params.home_lon_deg, abs=1e-12)
    assert fix.alt_amsl_m == pytest.approx(params.home_alt_amsl_m + 20.0)


def test_gps_reports_configured_quality_fields():
    fix = Gps(GpsParams(delay_s=0.0), noise_free=True).update(0.0, (0, 0, 0), (0, 0, 0))
    assert (fix.eph_m, fix.epv_m, fix.fix_type, fix.satellites_visible) == (0.3, 0.5, 3, 10)
    params = GpsParams(delay_s=0.0, eph_m=1.5, epv_m=2.5, fix_type=2, satellites_visible=6)
    fix = Gps(params, noise_free=True).update(0.0, (0, 0, 0), (0, 0, 0))
    assert (fix.eph_m, fix.epv_m, fix.fix_type, fix.satellites_visible) == (1.5, 2.5, 2, 6)


def test_gps_noise_std_matches_parameters():
    params = GpsParams(delay_s=0.0, horizontal_noise_std_m=0.8, vertical_noise_std_m=1.5,
                       velocity_noise_std_m_s=0.2)
    fixes = run_gps(Gps(params, rng=21), 300.0, 0.1, pos=lambda t: (30.0, -40.0, -10.0))
    err_pos = np.array([fix_ned(f, params) for f in fixes]) - (30.0, -40.0, -10.0)
    err_vel = np.array([f.vel_ned_m_s for f in fixes])
    np.testing.assert_allclose(err_pos.std(axis=0), [0.8, 0.8, 1.5], rtol=0.06)
    np.testing.assert_allclose(err_vel.std(axis=0), 0.2, rtol=0.06)


def test_lost_gps_outputs_nothing_then_resumes_on_schedule():
    params = GpsParams(delay_s=0.1, rate_hz=10.0)
    gps = Gps(params, noise_free=True)
    times = []
    for k in range(3000):
        t = k * 0.001
        if k == 1000:
            gps.set_enabled(False)
        if k == 2000:
            gps.set_enabled(True)
        fix = gps.update(t, (t, 0.0, 0.0), (1.0, 0.0, 0.0))
        if fix is not None:
            times.append(fix.time_s)
            assert fix_ned(fix, params)[0] == pytest.approx(t - 0.1, abs=1e-6)
    assert not any(1.0 <= t < 2.0 for t in times)
    assert min(t for t in times if t >= 2.0) == pytest.approx(2.0)
    assert gps.enabled


def test_gps_reset_forgets_history():
    gps = Gps(GpsParams(delay_s=0.2), noise_free=True)
    run_gps(gps, 1.0, 0.01)
    gps.reset()
    assert gps.update(0.0, (0, 0, 0), (0, 0, 0)) is None  # time may restart after reset


@pytest.mark.parametrize(
    ("vel", "speed", "course"),
    [((0.0, 1.0, 0.0), 1.0, 90.0), ((-2.0, 0.0, 1.0), 2.0, 180.0),
     ((0.0, -1.0, 0.0), 1.0, 270.0), ((3.0, 4.0, 0.0), 5.0, math.degrees(math.atan2(4, 3)))],
)
def test_ground_speed_and_course_over_ground(vel, speed, course):
    fix = Gps(GpsParams(delay_s=0.0), noise_free=True).update(0.0, (0, 0, 0), vel)
    assert fix.ground_speed_m_s == pytest.approx(speed)
    assert fix.course_over_ground_deg == pytest.approx(course)


def test_gps_rejects_time_going_backwards():
    gps = Gps(rng=1)
    gps.update(1.0, (0, 0, 0), (0, 0, 0))
    with pytest.raises(ValueError, match="time_s"):
        gps.update(0.5, (0, 0, 0), (0, 0, 0))


@pytest.mark.parametrize(
    ("pos", "vel", "name"),
    [((0, 0), (0, 0, 0), "pos_ned_m"), ((0, 0, math.nan), (0, 0, 0), "pos_ned_m"),
     ((0, 0, 0), (0, 0, 0, 0), "vel_ned_m_s"), ((0, 0, 0), None, "vel_ned_m_s")],
)
def test_gps_rejects_bad_vectors(pos, vel, name):
    with pytest.raises(ValueError, match=name):
        Gps(rng=1).update(0.0, pos, vel)


@pytest.mark.parametrize(
    "change", [{"rate_hz": 0.0}, {"delay_s": -0.1}, {"home_lat_deg": 95.0},
               {"horizontal_noise_std_m": math.nan}, {"eph_m": -1.0}, {"fix_type": 9},
               {"satellites_visible": -1}],
)
def test_gps_params_reject_invalid_values(change):
    with pytest.raises(ValueError, match=next(iter(change))):
        GpsParams(**change)
