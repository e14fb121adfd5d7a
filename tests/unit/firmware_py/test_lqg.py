"""LQG: the steady-state Kalman filter against analytic results, its estimate from
synthetic sensors of a vehicle at rest, its start in flight, and bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.control import Setpoint
from firmware_py.laws import LawDesignError
from firmware_py.laws.lqg import LqgLaw, LqgParams, kalman_gain
from firmware_py.messages import ImuSample, IntakeResult, MagSample, SensorHealth
from firmware_py.vehicle_presets import load_vehicle
from quadbase.rotations import euler_to_quat, quat_to_rotmat

VEHICLE = load_vehicle("report")
G = VEHICLE.gravity_m_s2
DT_S = 0.004
FIELD_NED_GAUSS = (0.21, 0.0, 0.43)
"""A northern-hemisphere field (inclination 64 deg) in a frame whose north is magnetic
north: true heading = the attitude's yaw + the declination."""
LEVEL = (0.0, 0.0, 0.0)


def test_the_scalar_random_walk_gain_is_the_closed_form_one():
    # x+ = x + w (var q), z = x + v (var r): P = (q + sqrt(q^2 + 4 q r)) / 2, L = P/(P+r)
    q, r = 0.3, 2.0
    p, gain = kalman_gain(np.eye(1), np.eye(1), np.array([[q]]), np.array([[r]]))
    p_exact = (q + math.sqrt(q * q + 4 * q * r)) / 2
    assert p[0, 0] == pytest.approx(p_exact, rel=1e-9)
    assert gain[0, 0] == pytest.approx(p_exact / (p_exact + r), rel=1e-9)


def test_an_unstable_mode_no_sensor_sees_raises_a_design_error():
    ad = np.diag([1.01, 0.5])
    c = np.array([[0.0, 1.0]])
    with pytest.raises(LawDesignError):
        kalman_gain(ad, c, np.eye(2) * 1e-3, np.eye(1))


@pytest.mark.parametrize("preset", ["report", "report-plus", "quad250", "iris"])
@pytest.mark.parametrize("rate_hz", [250.0, 1000.0])
def test_the_law_designs_for_every_preset_and_control_rate(preset, rate_hz):
    law = LqgLaw(load_vehicle(preset), rate_hz=rate_hz)
    assert law.ready and not law.initialised


@pytest.mark.parametrize("name", ["gyro_noise", "acc_noise", "head_noise"])
@pytest.mark.parametrize("value", [math.nan, -1.0, 0.0, math.inf])
def test_a_bad_noise_intensity_is_refused_naming_the_field(name, value):
    with pytest.raises(ValueError, match=name):
        LqgParams(**{name: value})


def _at_rest(time_us: int, roll: float, pitch: float, yaw: float,
             gyro_bias: tuple[float, float, float], baro_alt_m: float | None = 0.0,
             accel=None, mag=True) -> IntakeResult:
    """What the sensors of a vehicle at rest at that attitude read (noise-free)."""
    dcm = quat_to_rotmat(euler_to_quat(roll, pitch, yaw))  # body -> NED
    to_body = np.asarray(dcm).T
    f = tuple(float(v) for v in to_body @ np.array([0.0, 0.0, -G]))
    b = tuple(float(v) for v in to_body @ np.array(FIELD_NED_GAUSS))
    imu = ImuSample(time_us, f if accel is None else accel, gyro_bias)
    return IntakeResult(time_us, DT_S, imu, MagSample(time_us, b) if mag else None, None,
                        baro_alt_m, SensorHealth())


def test_at_rest_the_filter_aligns_to_the_tilt_heading_and_gyro_bias():
    decl = 0.05
    law = LqgLaw(VEHICLE, declination_rad=decl)
    roll, pitch, yaw, bias = 0.05, -0.03, 1.0, (0.01, -0.004, 0.006)
    magnetic_yaw = yaw - decl
    for k in range(int(3.0 / DT_S)):
        law.reset()  # the flight controller resets its law on the ground every cycle
        law.observe(_at_rest(1000 + 4000 * k, roll, pitch, magnetic_yaw, bias, 1.5))
    assert law.initialised
    (r, p, y), rates, alt, climb = law.estimate()
    assert (r, p, y) == pytest.approx((roll, pitch, yaw), abs=1e-6)
    assert alt == pytest.approx(1.5) and rates == pytest.approx(LEVEL, abs=1e-12)
    assert law.gyro_bias_rad_s == pytest.approx(bias, abs=1e-9)


def test_in_flight_without_an_alignment_it_starts_from_the_estimate_it_is_given():
    law = LqgLaw(VEHICLE)
    law.seed((VEHICLE.hover_thrust_n, 0.0, 0.0, 0.0))
    law.observe(_at_rest(1000, 0.0, 0.0, 0.0, (0.02, 0.0, 0.0)))
    assert law.ready and not law.initialised
    euler, rates = (0.1, -0.05, 0.7), (0.01, 0.0, 0.0)
    law.update(Setpoint(altitude_m=3.0, roll_rad=0.1, pitch_rad=-0.05, yaw_rad=0.7), euler,
               rates, 3.0, 0.0, DT_S)
    assert law.initialised
    (r, p, y), (p_rate, _, _), alt, _ = law.estimate()
    assert (r, p, y, alt) == pytest.approx((*euler, 3.0)) and p_rate == pytest.approx(0.01)
    # its gyro bias is what the complementary filter's rates imply: gyro - rate
    assert law.gyro_bias_rad_s[0] == pytest.approx(0.02 - 0.01)


def test_hovering_level_at_rest_its_estimate_stays_there():
    law = LqgLaw(VEHICLE)
    bias = (0.003, -0.002, 0.001)
    for k in range(int(3.0 / DT_S)):
        law.reset()
        law.observe(_at_rest(1000 + 4000 * k, 0.0, 0.0, 0.3, bias, 2.0))
    sp = Setpoint(altitude_m=2.0, yaw_rad=0.3)
    for k in range(int(2.0 / DT_S)):
        t = 13000 + 4000 * k
        # hovering: thrust along -z equal to the weight; the specific force reads -g
        law.observe(_at_rest(t, 0.0, 0.0, 0.3, bias, 2.0, accel=(0.0, 0.0, -G)))
        u = law.update(sp, LEVEL, LEVEL, 2.0, 0.0, DT_S)
    (r, p, y), rates, alt, climb = law.estimate()
    assert (r, p, y) == pytest.approx((0.0, 0.0, 0.3), abs=1e-3)
    assert alt == pytest.approx(2.0, abs=1e-3) and climb == pytest.approx(0.0, abs=1e-3)
    assert u[0] == pytest.approx(VEHICLE.hover_thrust_n, rel=1e-3)


@pytest.mark.parametrize("bad", [math.nan, math.inf])
def test_non_finite_sensors_and_estimates_never_give_a_non_finite_output(bad):
    law = LqgLaw(VEHICLE)
    for k in range(int(2.5 / DT_S)):
        law.observe(_at_rest(1000 + 4000 * k, 0.0, 0.0, 0.0, LEVEL))
    sp = Setpoint(altitude_m=1.0)
    for k in range(50):
        t = 20000 + 4000 * k
        result = _at_rest(t, 0.0, 0.0, 0.0, LEVEL, baro_alt_m=bad, accel=(bad, 0.0, -G))
        law.observe(result)
        u = law.update(sp, (bad, 0.0, 0.0), (0.0, bad, 0.0), bad, 0.0, DT_S)
        assert all(math.isfinite(v) for v in u)
    (r, p, y), rates, alt, climb = law.estimate()
    assert all(math.isfinite(v) for v in (r, p, y, *rates, alt, climb))


def test_after_a_landing_it_aligns_again_to_where_it_stands():
    law = LqgLaw(VEHICLE)
    for k in range(int(3.0 / DT_S)):
        law.reset()
        law.observe(_at_rest(1000 + 4000 * k, 0.0, 0.0, 0.0, LEVEL))
    t = 1000 + 4000 * int(3.0 / DT_S)
    for k in range(50):
        law.observe(_at_rest(t + 4000 * k, 0.0, 0.0, 0.0, LEVEL))
        law.update(Setpoint(altitude_m=0.0), LEVEL, LEVEL, 0.0, 0.0, DT_S)
    t += 4000 * 50
    for k in range(int(3.0 / DT_S)):  # landed on a slope, facing elsewhere
        law.reset()
        law.observe(_at_rest(t + 4000 * k, 0.08, 0.0, 2.0, LEVEL))
    (roll, _, yaw), _, _, _ = law.estimate()
    assert law.initialised and (roll, yaw) == pytest.approx((0.08, 2.0), abs=1e-3)
