"""Tests of firmware_py.online_estimation: the hover-thrust filter and the thrust/mass
least squares on synthetic data, their gates, their parameters, and the bumpless mass
change of the altitude loop."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_py.control import GAIN_SETS, AltitudeController, Setpoint
from firmware_py.loop import FlightController
from firmware_py.online_estimation import (
    HoverLearn,
    HoverThrustEstimator,
    OnlineEstimationParams,
    OnlineEstimator,
    RlsHold,
    ThrustMassRls,
)
from firmware_py.params import ParamTable
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

G = 9.80665
DT = 0.004


def _vehicle():
    return vehicle_config_for(PRESETS["report"])


def _learning(vehicle, **params):
    """An estimator that learns (MOT_HOVER_LEARN 1 unless given)."""
    return OnlineEstimator(vehicle, OnlineEstimationParams(
        **{"hover_learn": HoverLearn.LEARN, **params}))


def _fly_filter(est, h_true, seconds, rng, sigma=0.3, t0=0.0):
    """Synthetic hover: thrust wandering around the true hover thrust, the acceleration
    it gives plus white noise of ``sigma`` [m/s^2]."""
    for k in range(round(seconds / DT)):
        t = t0 + k * DT
        thrust = h_true * (1.0 + 0.1 * math.sin(2.0 * math.pi * 0.5 * t))
        accel = G * thrust / h_true - G + rng.normal(0.0, sigma)
        est.update(accel, thrust, DT)


# Hover-thrust filter ------------------------------------------------------------------
def test_the_filter_converges_on_the_true_hover_thrust_through_noise():
    est = HoverThrustEstimator(OnlineEstimationParams(hover_thrust_norm=0.5), G)
    _fly_filter(est, 0.62, 10.0, np.random.default_rng(1))
    assert est.hover_thrust == pytest.approx(0.62, rel=0.01)
    assert est.variance < 1e-4


def test_the_filter_follows_a_step_in_the_hover_thrust_within_seconds():
    """A battery that sags: the same acceleration now takes more thrust."""
    est = HoverThrustEstimator(OnlineEstimationParams(hover_thrust_norm=0.5), G)
    rng = np.random.default_rng(2)
    _fly_filter(est, 0.5, 10.0, rng)
    _fly_filter(est, 0.56, 3.0, rng, t0=10.0)
    assert est.hover_thrust == pytest.approx(0.56, rel=0.01)


def test_the_gate_rejects_an_outlier_and_keeps_the_estimate():
    est = HoverThrustEstimator(OnlineEstimationParams(hover_thrust_norm=0.5), G)
    _fly_filter(est, 0.55, 10.0, np.random.default_rng(3))
    before = est.hover_thrust
    assert est.update(25.0, 0.55, DT) is False  # a 2.5 g spike: a knock, not thrust
    assert est.hover_thrust == before
    assert est.test_ratio > 1.0


def test_scattered_outliers_do_not_move_the_estimate():
    est = HoverThrustEstimator(OnlineEstimationParams(hover_thrust_norm=0.5), G)
    rng = np.random.default_rng(4)
    for k in range(round(10.0 / DT)):
        accel = rng.normal(0.0, 0.3)
        if k % 50 == 0:
            accel += 30.0 * (1 if k % 100 else -1)
        est.update(accel, 0.55, DT)
    assert est.hover_thrust == pytest.approx(0.55, rel=0.01)


@pytest.mark.parametrize("bad", [
    (math.nan, 0.5, DT), (0.0, math.nan, DT), (0.0, 0.5, math.nan), (math.inf, 0.5, DT),
    (0.0, 0.0, DT), (0.0, 0.5, 0.0), (0.0, 0.5, -DT)])
def test_a_non_finite_or_meaningless_sample_is_ignored(bad):
    est = HoverThrustEstimator(OnlineEstimationParams(hover_thrust_norm=0.5), G)
    state = (est.hover_thrust, est.variance, est.accel_var)
    assert est.update(*bad) is False
    assert (est.hover_thrust, est.variance, est.accel_var) == state


# The estimator in the cycle -----------------------------------------------------------
def _cycle(online, *, flying=True, height=5.0, climb=0.0, speed_xy=0.0, accel=None,
           command=None, n=1):
    """``n`` cycles of a hover at the configured vehicle's hover command."""
    c = online.hover_command if command is None else command
    f = accel if accel is not None else (0.0, 0.0, -G)
    for _ in range(n):
        online.update(True, flying, height, climb, speed_xy, f, 0.0, 0.0, (c,) * 4, DT)


def test_nothing_is_fused_on_the_ground_or_below_one_metre():
    online = _learning(_vehicle())
    _cycle(online, flying=False, accel=(0.0, 0.0, -12.0), n=500)
    _cycle(online, height=0.5, accel=(0.0, 0.0, -12.0), n=500)
    assert online.hover.fused == 0 and online.rls.time_s == 0.0 and not online.learning


def test_nothing_is_fused_beyond_twice_the_vertical_speed_threshold():
    online = _learning(_vehicle())
    vz = 2.0 * online.params.vz_thr_m_s + 0.1
    _cycle(online, climb=vz, accel=(0.0, 0.0, -12.0), n=500)
    _cycle(online, climb=-vz, accel=(0.0, 0.0, -12.0), n=500)
    assert online.hover.fused == 0 and online.hover_thrust == online.params.hover_thrust_norm


def test_a_fast_climb_moves_the_estimate_less_than_a_hover():
    """Above HTE_VZ_THR the measurement counts for less (drag biases it)."""
    moved = []
    for climb in (0.0, 3.9):
        online = _learning(_vehicle())
        _cycle(online, flying=False, n=500)  # the motor-lag model settles on the ground
        _cycle(online, climb=climb, accel=(0.0, 0.0, -1.05 * G))
        moved.append(abs(online.hover_thrust - online.params.hover_thrust_norm))
    assert 0.0 < moved[1] < 0.6 * moved[0]


def test_a_nan_accelerometer_sample_or_attitude_is_ignored_in_the_cycle():
    online = _learning(_vehicle())
    _cycle(online, accel=(0.0, 0.0, math.nan), n=10)
    online.update(True, True, 5.0, 0.0, 0.0, (0.0, 0.0, -G), math.nan, 0.0, (0.7,) * 4, DT)
    assert online.hover.fused == 0 and math.isfinite(online.hover_thrust)
    assert math.isfinite(online.mass_kg)


def test_the_estimator_learns_a_heavier_vehicle_in_the_cycle():
    """1.2 times the configured mass hovers at 1.2 times the thrust: the cycle's
    specific force at the configured hover command is then g / 1.2."""
    vehicle = _vehicle()
    online = _learning(vehicle)
    h0 = online.configured_hover_thrust
    c = OnlineEstimator(dataclasses.replace(vehicle, mass_kg=1.2 * vehicle.mass_kg)).hover_command
    _cycle(online, command=c, n=round(10.0 / DT))  # hovering at the heavier command
    assert online.hover_thrust == pytest.approx(1.2 * h0, rel=0.005)
    assert online.mass_kg == pytest.approx(1.2 * vehicle.mass_kg, rel=0.005)
    assert online.hover_valid


# Least squares ---------------------------------------------------------------------------
def test_least_squares_recovers_thrust_over_mass_and_forgets_an_old_one():
    rng = np.random.default_rng(5)
    rls = ThrustMassRls(5.0, memory_s=2.0)
    theta = 4.0
    for k in range(round(10.0 / DT)):
        phi = 2.0 + 0.3 * math.sin(k * DT)
        rls.update(theta * phi + rng.normal(0.0, 0.3), phi, DT)
    assert rls.theta == pytest.approx(theta, rel=0.002)
    for _ in range(round(8.0 / DT)):  # 4 memory times: e^-4 of the old value is left
        rls.update(3.6 * 2.0 + rng.normal(0.0, 0.3), 2.0, DT)
    assert rls.theta == pytest.approx(3.6, rel=0.01)
    assert rls.update(math.nan, 2.0, DT) is False and rls.update(1.0, 0.0, DT) is False


@pytest.mark.parametrize("hold", list(RlsHold))
def test_the_held_quantity_is_the_configured_one_and_the_other_is_estimated(hold):
    vehicle = _vehicle()
    online = _learning(vehicle, rls_hold=hold)
    online.rls.theta = 0.8 * vehicle.max_thrust_per_rotor_n / vehicle.mass_kg
    if hold is RlsHold.THRUST:
        assert online.max_thrust_per_rotor_n == vehicle.max_thrust_per_rotor_n
        assert online.mass_kg == pytest.approx(vehicle.mass_kg / 0.8)
    else:
        assert online.mass_kg == vehicle.mass_kg
        assert online.max_thrust_per_rotor_n == pytest.approx(
            0.8 * vehicle.max_thrust_per_rotor_n)


# Learning and saving ------------------------------------------------------------------
@pytest.mark.parametrize("learn, stored", [(HoverLearn.LEARN, False),
                                           (HoverLearn.LEARN_AND_SAVE, True),
                                           (HoverLearn.OFF, False)])
def test_only_learn_and_save_stores_the_hover_thrust_at_disarm(learn, stored):
    vehicle = _vehicle()
    online = OnlineEstimator(vehicle, OnlineEstimationParams(hover_learn=learn))
    heavy = OnlineEstimator(dataclasses.replace(vehicle, mass_kg=1.1 * vehicle.mass_kg))
    _cycle(online, command=heavy.hover_command, n=round(8.0 / DT))
    online.update(False, False, 0.0, 0.0, 0.0, (0.0, 0.0, -G), 0.0, 0.0, (0.0,) * 4, DT)
    saved = online.params.hover_thrust_norm
    assert saved == pytest.approx(heavy.configured_hover_thrust if stored else 0.5, rel=0.01)
    assert online.learning is (learn is not HoverLearn.OFF)


# Parameters ------------------------------------------------------------------------------
@pytest.mark.parametrize("field, value", [
    ("hover_thrust_norm", 0.7), ("hover_thrust_norm", 0.1), ("hover_thrust_norm", math.nan),
    ("ht_noise_1_s", -1.0), ("acc_gate", 0.5), ("vz_thr_m_s", math.inf),
    ("rls_memory_s", 0.0), ("hover_learn", 3), ("rls_hold", 2), ("use_hover_estimate", 1)])
def test_out_of_range_parameters_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        OnlineEstimationParams(**{field: value})


@pytest.fixture
def fc():
    return FlightController(_vehicle())


def test_the_parameter_table_has_the_arducopter_and_px4_names(fc):
    table = ParamTable.from_flight_controller(fc)
    assert table.get("MOT_HOVER_LEARN") == 0 and table.get("MPC_USE_HTE") == 0
    assert table.get("MOT_THST_HOVER") == pytest.approx(0.5)  # the report's T/W of 2
    assert table.get("HTE_HT_NOISE") == pytest.approx(0.0036)
    assert table.get("HTE_ACC_GATE") == 3.0 and table.get("EST_RLS_HOLD") == 0
    for name in ("HTE_HT_ERR_INIT", "HTE_VXY_THR", "HTE_VZ_THR", "EST_RLS_MEMORY"):
        assert name in table


@pytest.mark.parametrize("name, value, reason", [
    ("MOT_THST_HOVER", 0.7, "out of range [0.125, 0.6875]"),
    ("MOT_HOVER_LEARN", 3, "out of range [0, 2]"), ("EST_RLS_HOLD", 5, "out of range [0, 1]"),
    ("HTE_ACC_GATE", 20.0, "out of range")])
def test_the_table_refuses_a_bad_value_with_the_reason(fc, name, value, reason):
    ok, why = ParamTable.from_flight_controller(fc).set(name, value)
    assert not ok and reason in why


def test_parameters_set_through_the_table_reach_the_flight_controller(fc):
    table = ParamTable.from_flight_controller(fc)
    for name, value in (("MPC_USE_HTE", 1), ("MOT_HOVER_LEARN", 2), ("EST_RLS_HOLD", 1),
                        ("HTE_VZ_THR", 1.5)):
        assert table.set(name, value, armed=True) == (True, "")
    assert table.apply_to(fc) == ("online",)
    p = fc.online.params
    assert (p.use_hover_estimate, p.hover_learn, p.rls_hold, p.vz_thr_m_s) == (
        True, HoverLearn.LEARN_AND_SAVE, RlsHold.MASS, 1.5)


# Bumpless mass change ------------------------------------------------------------------
@pytest.mark.parametrize("gains", ["default", "report"])
def test_a_new_mass_leaves_the_collective_of_the_last_cycle_unchanged(gains):
    vehicle = _vehicle()
    alt = AltitudeController(GAIN_SETS[gains], vehicle)
    sp = Setpoint(altitude_m=2.6)
    for _ in range(50):  # the integrator fills, well within its limit
        u1 = alt.update(sp, 2.5, 0.0, 1.0, DT)
    assert 0.0 < abs(alt.pid.integral) < 0.5 * GAIN_SETS[gains].altitude.integral_limit
    p, _, d, ff = alt.pid.terms
    alt.set_mass_kg(1.3 * vehicle.mass_kg)
    out = p + alt.pid.integral + d + ff
    if GAIN_SETS[gains].altitude_output == "force":
        after = alt.mass_kg * G + out * alt._force_scale
    else:
        after = alt.mass_kg * (G + out)
    assert alt.mass_kg == pytest.approx(1.3 * vehicle.mass_kg)
    assert after == pytest.approx(u1, rel=1e-9)



# Telemetry -------------------------------------------------------------------------------
def test_named_value_float_sends_the_estimates_in_turn_once_they_exist(fc):
    from pymavlink.dialects.v20 import common as mavlink

    from firmware_py.gcs_link import DEFAULT_RATES_HZ, GcsLink
    msg_id = mavlink.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT
    link = GcsLink(fc, clock=lambda: 0.0)
    assert link.build(msg_id) is None  # nothing learnt yet
    fc.online.params = dataclasses.replace(fc.online.params, hover_learn=HoverLearn.LEARN)
    _cycle(fc.online, n=10)
    sent = [link.build(msg_id) for _ in range(4)]
    assert [m.name for m in sent] == ["HOVER_THR", "MASS_EST", "THR_EST", "HOVER_THR"]
    assert sent[0].value == pytest.approx(fc.online.hover_thrust, rel=1e-6)
    assert sent[1].value == pytest.approx(fc.online.mass_kg, rel=1e-6)
    assert sent[2].value == pytest.approx(fc.vehicle.max_thrust_per_rotor_n, rel=1e-6)
    assert 2.0 <= DEFAULT_RATES_HZ[msg_id] / 3 <= 5.0  # each name at 2-5 Hz


def test_a_stored_hover_thrust_is_what_the_parameter_table_reads_and_saves(fc, tmp_path):
    table = ParamTable.from_flight_controller(fc)
    assert table.set("MOT_HOVER_LEARN", 2) == (True, "")
    table.apply_to(fc)
    heavy = OnlineEstimator(dataclasses.replace(fc.vehicle, mass_kg=1.1 * fc.vehicle.mass_kg))
    _cycle(fc.online, command=heavy.hover_command, n=round(8.0 / DT))
    fc.online.update(False, False, 0.0, 0.0, 0.0, (0.0, 0.0, -G), 0.0, 0.0, (0.0,) * 4, DT)
    table.refresh(fc)
    assert table.get("MOT_THST_HOVER") == pytest.approx(0.55, rel=0.01)
    table.save(tmp_path / "learnt.params")
    fresh = ParamTable.from_flight_controller(FlightController(_vehicle()))
    fresh.load(tmp_path / "learnt.params")
    assert fresh.get("MOT_THST_HOVER") == pytest.approx(0.55, rel=0.01)
