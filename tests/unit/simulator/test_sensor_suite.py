"""Tests of the composed sensor suite: rates, seeding, noise-free switch, wiring."""

import math
from dataclasses import replace

import numpy as np
import pytest

from simulator.sensor_suite import SensorConfig, SensorSuite
from simulator.sensors import BaroParams, GpsParams, Imu, isa_pressure_hpa

G = 9.80665
YAW_90 = (math.cos(math.pi / 4), 0.0, 0.0, math.sin(math.pi / 4))


def run(suite, duration_s=1.0, dt_s=0.004, pos=(1.0, 2.0, -10.0), q=YAW_90):
    readings = []
    for k in range(round(duration_s / dt_s)):
        readings.append(suite.update(
            k * dt_s, dt_s, specific_force_frd_m_s2=(0.0, 0.0, -G),
            omega_frd_rad_s=(0.0, 0.0, 0.1), q_ned_from_frd_wxyz=q,
            pos_ned_m=pos, vel_ned_m_s=(0.5, 0.0, 0.0)))
    return readings


def imu_stream(readings):
    return [r.imu.accel_frd_m_s2 + r.imu.gyro_frd_rad_s for r in readings]


def test_each_sensor_reports_at_its_own_rate():
    config = SensorConfig(gps=GpsParams(delay_s=0.0), mag_rate_hz=100.0, baro_rate_hz=50.0)
    readings = run(SensorSuite(config, seed=1), duration_s=1.0, dt_s=0.004)
    assert len(readings) == 250
    assert sum(r.mag is not None for r in readings) == 100
    assert sum(r.baro is not None for r in readings) == 50
    assert sum(r.gps is not None for r in readings) == 10


def test_same_seed_replays_and_other_seeds_differ():
    a, b, c = (imu_stream(run(SensorSuite(seed=s), 0.2)) for s in (7, 7, 8))
    assert a == b
    assert a != c


def test_entropy_of_an_unseeded_suite_replays_it():
    first = SensorSuite()
    assert imu_stream(run(first, 0.2)) == imu_stream(run(SensorSuite(seed=first.entropy), 0.2))


def test_sensor_streams_are_independent_of_each_other():
    # Sampling the magnetometer four times as often must not change the IMU's noise.
    slow = SensorSuite(SensorConfig(mag_rate_hz=10.0), seed=3)
    fast = SensorSuite(SensorConfig(mag_rate_hz=250.0), seed=3)
    assert imu_stream(run(slow, 0.5)) == imu_stream(run(fast, 0.5))


def test_imu_stream_is_the_first_spawned_child_of_the_seed():
    child = np.random.SeedSequence(5).spawn(4)[0]
    alone = Imu(SensorConfig().imu, rng=np.random.default_rng(child))
    expected = [alone.sample(k * 0.004, (0.0, 0.0, -G), (0.0, 0.0, 0.1), 0.004)
                for k in range(50)]
    got = [r.imu for r in run(SensorSuite(seed=5), 0.2)]
    assert got == expected


def test_noise_free_suite_reports_the_truth():
    config = SensorConfig(gps=GpsParams(delay_s=0.0))
    readings = run(SensorSuite(config, seed=1, noise_free=True), 0.2, pos=(1.0, 2.0, -10.0))
    first = readings[0]
    assert first.imu.accel_frd_m_s2 == (0.0, 0.0, -G)
    assert first.imu.gyro_frd_rad_s == (0.0, 0.0, 0.1)
    fn, fe, fd = config.mag.field_ned_gauss
    assert first.mag.field_frd_gauss == pytest.approx((fe, -fn, fd), abs=1e-12)  # facing east
    assert first.baro.abs_pressure_hpa == pytest.approx(isa_pressure_hpa(488.0 + 10.0))
    assert first.baro.pressure_alt_m == pytest.approx(498.0, abs=1e-6)
    assert first.gps.alt_amsl_m == pytest.approx(498.0)
    assert first.gps.vel_ned_m_s == (0.5, 0.0, 0.0)


def test_reset_restarts_schedules_and_the_gps_history():
    suite = SensorSuite(seed=2)
    run(suite, 1.0)
    suite.reset()
    again = run(suite, 0.1)
    assert again[0].mag is not None and again[0].baro is not None
    assert all(r.gps is None for r in again)  # no fix before delay_s of new history


def test_config_rejects_inconsistent_home_altitudes():
    with pytest.raises(ValueError, match="home_alt_amsl_m"):
        SensorConfig(baro=BaroParams(home_alt_amsl_m=0.0))
    config = SensorConfig(baro=BaroParams(home_alt_amsl_m=0.0),
                          gps=replace(GpsParams(), home_alt_amsl_m=0.0))
    assert config.baro.home_alt_amsl_m == config.gps.home_alt_amsl_m == 0.0


@pytest.mark.parametrize("change", [{"mag_rate_hz": 0.0}, {"baro_rate_hz": -5.0},
                                    {"imu": "not params"}])
def test_config_rejects_invalid_values(change):
    with pytest.raises(ValueError, match=next(iter(change))):
        SensorConfig(**change)


def test_suite_rejects_a_non_integer_seed():
    with pytest.raises(ValueError, match="seed"):
        SensorSuite(seed=1.5)
