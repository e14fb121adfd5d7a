"""The plant's aerodynamics option against analytic cases: zero air speed is exactly the
hover model, forward flight feels the hub force and the flapping tilt the formulas give,
translational lift is the momentum / blade-element solution, and with the option off (or
its coefficients 0) nothing changes."""

from __future__ import annotations

import math
import random

import pytest
from helpers.airframes import CUSTOM_AIRFRAME_TOML
from scipy.optimize import brentq

from quadbase.faults import MotorFault
from simulator.aerodynamics import (
    AIR_DENSITY_KG_M3,
    MAX_ADVANCE_RATIO,
    RotorAerodynamics,
    thrust_ratio,
)
from simulator.airframe import PRESETS, airframe_from_dict, load_airframe
from simulator.build import build_plant
from simulator.environment import WindParams
from simulator.plant import Plant, PlantConfig
from simulator.rotors import rotor_wrench

FREE = PlantConfig(battery=False, ground=False)
AERO = PlantConfig(battery=False, ground=False, aerodynamics=True)
ZERO_COEFFS = dict(hub_force_coeff_n_s2_m=0.0, flapping_coeff_rad=0.0,
                   blade_lift_slope_solidity=0.0, hub_height_m=0.0)


def _only(frame, **coeffs):
    """The airframe with every aerodynamic coefficient 0 but those given."""
    return frame.with_changes(**{**ZERO_COEFFS, **coeffs})


def _level_flight(frame, config, speed_m_s, w):
    """A plant in level flight north at ``speed_m_s`` with every rotor at ``w``."""
    plant = Plant(frame, config)
    plant.reset(position_ned_m=(0.0, 0.0, -50.0), velocity_ned_m_s=(speed_m_s, 0.0, 0.0),
                rotor_speeds_rad_s=[w] * len(frame.rotors))
    return plant


# Zero air speed: the hover model to the last bit ------------------------------------

@pytest.mark.parametrize("name", sorted(PRESETS))
def test_zero_air_speed_adds_exactly_nothing(name):
    frame = PRESETS[name]
    aero = RotorAerodynamics(frame)
    rng = random.Random(3)
    for _ in range(50):
        speeds = [rng.uniform(0.0, frame.rotor_speed_max_rad_s) for _ in frame.rotors]
        eff = [rng.choice((1.0, 0.5, 0.0)) for _ in frame.rotors]
        for e in (None, eff):
            inc = aero.increments((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), speeds, e)
            assert all(v == 0.0 for v in inc), inc
            plain = rotor_wrench(speeds, frame, efficiency=e)
            assert plain.thrust_n + inc.thrust_n == plain.thrust_n
            assert plain.roll_torque_n_m + inc.roll_torque_n_m == plain.roll_torque_n_m


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_at_rest_in_the_air_the_accelerometer_reads_the_hover_model_bit_for_bit(name):
    frame = PRESETS[name]
    rng = random.Random(5)
    speeds = [rng.uniform(0.3, 0.9) * frame.rotor_speed_max_rad_s for _ in frame.rotors]
    readings = []
    for config in (FREE, AERO):
        plant = Plant(frame, config)
        plant.reset(position_ned_m=(0.0, 0.0, -20.0), attitude=(0.1, -0.2, 0.7),
                    rotor_speeds_rad_s=speeds)
        readings.append(plant.specific_force_frd_m_s2())
    assert readings[0] == readings[1]


def test_with_its_coefficients_zero_the_option_changes_no_bit_of_a_windy_flight():
    frame = _only(PRESETS["report"])
    wind = WindParams(mean_wind_ned_m_s=(4.0, -2.0, 0.0), turbulence="moderate")
    runs = []
    for aero in (False, True):
        plant = build_plant(frame, wind=wind, aerodynamics=aero)
        plant.hover(altitude_m=10.0)
        for k in range(500):
            plant.step(plant.dt_s, esc_commands=[0.70, 0.72 + 0.02 * math.sin(k / 20),
                                                 0.71, 0.72])
        runs.append((plant.state, tuple(plant.rotor_speeds_rad_s),
                     plant.specific_force_frd_m_s2()))
    assert runs[0] == runs[1]


def test_the_option_is_off_by_default():
    assert PlantConfig().aerodynamics is False
    frame = PRESETS["iris"]
    plant = _level_flight(frame, FREE, 10.0, frame.hover_rotor_speed_rad_s)
    lin = frame.drag_linear_n_s_m[0]
    assert plant.specific_force_frd_m_s2()[0] == -lin * 10.0 / frame.mass_kg


# (a) hub force -----------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(PRESETS))
def test_steady_forward_flight_feels_the_hub_force_of_every_rotor(name):
    """F_x = -(drag_linear + c_h sum(w_i)) v, read by the accelerometer and felt by the
    integrated velocity."""
    frame = _only(PRESETS[name], hub_force_coeff_n_s2_m=PRESETS[name].hub_force_coeff_n_s2_m)
    c_h, v, m = frame.hub_force_coeff_n_s2_m, 8.0, frame.mass_kg
    w = frame.hover_rotor_speed_rad_s
    expected_n = -(frame.drag_linear_n_s_m[0] + c_h * 4 * w) * v
    plant = _level_flight(frame, AERO, v, w)
    ax, ay, az = plant.specific_force_frd_m_s2()
    assert ax * m == pytest.approx(expected_n, rel=1e-12)
    assert ay == 0.0
    assert az * m == pytest.approx(-4 * frame.thrust_coeff_n_s2 * w * w, rel=1e-12)
    dt = 1e-4
    plant.step(dt, rotor_speed_commands=[w] * 4)
    assert (plant.velocity_ned_m_s[0] - v) / dt * m == pytest.approx(expected_n, rel=1e-3)
    assert c_h * 4 * w > 0.25 * frame.drag_linear_n_s_m[0]  # not a negligible term


def test_the_hub_force_follows_the_air_not_the_ground_and_the_rotor_speed():
    frame = _only(PRESETS["iris"], hub_force_coeff_n_s2_m=8e-5)
    aero = RotorAerodynamics(frame)
    w = [600.0, 700.0, 800.0, 900.0]
    inc = aero.increments((3.0, -2.0, 0.0), (0.0, 0.0, 0.0), w)
    assert inc.force_x_n == pytest.approx(-8e-5 * sum(w) * 3.0, rel=1e-14)
    assert inc.force_y_n == pytest.approx(8e-5 * sum(w) * 2.0, rel=1e-14)
    # a tail wind at the vehicle's ground speed: no air speed, no hub force
    plant = Plant(frame, AERO, wind=_SteadyWind((5.0, 0.0, 0.0)))
    plant.reset(position_ned_m=(0, 0, -30.0), velocity_ned_m_s=(5.0, 0.0, 0.0),
                rotor_speeds_rad_s=[700.0] * 4)
    plant.step(plant.dt_s, rotor_speed_commands=[700.0] * 4)
    ax, ay, _ = plant.specific_force_frd_m_s2()
    assert abs(ax) < 1e-9 and abs(ay) < 1e-9


def test_a_yawing_vehicle_feels_hub_forces_that_damp_the_yaw_rate():
    """omega x r: each hub moves at r |r_i| tangentially; the hub forces' moment is
    -c_h sum(w_i |r_i|^2) r about z."""
    frame = _only(PRESETS["report"], hub_force_coeff_n_s2_m=1.3e-4)
    aero = RotorAerodynamics(frame)
    w, r = 250.0, 2.0
    inc = aero.increments((0.0, 0.0, 0.0), (0.0, 0.0, r), [w] * 4)
    arm_sq = sum(x * x + y * y for x, y, _ in aero.hubs_frd_m)
    assert inc.yaw_torque_n_m == pytest.approx(-1.3e-4 * w * arm_sq * r, rel=1e-12)
    assert abs(inc.force_x_n) < 1e-15 and abs(inc.force_y_n) < 1e-15


# (b) blade flapping ------------------------------------------------------------------

@pytest.mark.parametrize("name", sorted(PRESETS))
def test_the_thrust_tilts_back_by_k_f_times_the_advance_ratio(name):
    frame = _only(PRESETS[name], flapping_coeff_rad=PRESETS[name].flapping_coeff_rad)
    aero = RotorAerodynamics(frame)
    b, radius, k_f = frame.thrust_coeff_n_s2, frame.rotor_radius_m, frame.flapping_coeff_rad
    w, v = frame.hover_rotor_speed_rad_s, 6.0
    inc = aero.increments((v, 0.0, 0.0), (0.0, 0.0, 0.0), [w] * 4)
    tilt = k_f * v / (w * radius)
    thrust = 4 * b * w * w
    assert 0.01 < tilt < 0.3
    assert inc.force_x_n == pytest.approx(-thrust * math.sin(tilt), rel=1e-12)
    assert thrust + inc.thrust_n == pytest.approx(thrust * math.cos(tilt), rel=1e-12)
    measured = math.atan2(-inc.force_x_n, thrust + inc.thrust_n)
    assert measured == pytest.approx(tilt, rel=1e-12)
    # small angles: the hub-force form, (b k_f / R) w v per rotor
    small = aero.increments((0.05, 0.0, 0.0), (0.0, 0.0, 0.0), [w] * 4)
    assert small.force_x_n == pytest.approx(-4 * b * k_f / radius * w * 0.05, rel=1e-6)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_flapping_with_the_hubs_above_the_centre_of_mass_pitches_the_nose_up(name):
    """The tilted thrust at height h: pitch moment h * sum(T_i sin a_i) (> 0, nose up),
    rolling with a sideways air speed the same way."""
    preset = PRESETS[name]
    frame = _only(preset, flapping_coeff_rad=preset.flapping_coeff_rad,
                  hub_height_m=preset.hub_height_m)
    h = frame.hub_height_m
    assert h > 0.0
    aero = RotorAerodynamics(frame)
    w, v = frame.hover_rotor_speed_rad_s, 5.0
    tilt = frame.flapping_coeff_rad * v / (w * frame.rotor_radius_m)
    lateral = 4 * frame.thrust_coeff_n_s2 * w * w * math.sin(tilt)
    fwd = aero.increments((v, 0.0, 0.0), (0.0, 0.0, 0.0), [w] * 4)
    assert fwd.pitch_torque_n_m == pytest.approx(h * lateral, rel=1e-9)
    assert abs(fwd.roll_torque_n_m) < 1e-12 * lateral
    side = aero.increments((0.0, v, 0.0), (0.0, 0.0, 0.0), [w] * 4)
    assert side.roll_torque_n_m == pytest.approx(-h * lateral, rel=1e-9)  # rolls left
    plant = _level_flight(frame, AERO, v, w)
    plant.advance(0.05, rotor_speed_commands=[w] * 4)
    assert plant.body_rates_frd_rad_s[1] > 0.0  # pitching up


# (c) induced velocity and translational lift -----------------------------------------

def _momentum_blade_element_ratio(frame, w, v_inplane, v_climb):
    """T / (b w^2) from the dimensional equations, solved by bracketing: momentum
    T = 2 rho A v_i sqrt(V^2 + (V_c + v_i)^2) and blade element
    T = K1 w^2 (1 + 3/2 mu^2) - K2 w (V_c + v_i), K2 = rho A sigma a R / 4, K1 from hover."""
    rho, radius, b = AIR_DENSITY_KG_M3, frame.rotor_radius_m, frame.thrust_coeff_n_s2
    area = math.pi * radius**2
    k2 = rho * area * frame.blade_lift_slope_solidity * radius / 4.0
    k1 = b + k2 * math.sqrt(b / (2.0 * rho * area))
    mu = v_inplane / (w * radius)

    def blade(v_i):
        return k1 * w * w * (1.0 + 1.5 * mu * mu) - k2 * w * (v_climb + v_i)

    def residual(v_i):
        return 2 * rho * area * v_i * math.hypot(v_inplane, v_climb + v_i) - blade(v_i)

    v_i = brentq(residual, 1e-9, 100.0, xtol=1e-14, rtol=1e-15)
    return blade(v_i) / (b * w * w)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("mu", [0.02, 0.05, 0.1, 0.2])
def test_translational_lift_at_an_advance_ratio_is_the_momentum_theory_solution(name, mu):
    frame = _only(PRESETS[name],
                  blade_lift_slope_solidity=PRESETS[name].blade_lift_slope_solidity)
    aero = RotorAerodynamics(frame)
    w = frame.hover_rotor_speed_rad_s
    v = mu * w * frame.rotor_radius_m
    expected = _momentum_blade_element_ratio(frame, w, v, 0.0)
    inc = aero.increments((v, 0.0, 0.0), (0.0, 0.0, 0.0), [w] * 4)
    hover = 4 * frame.thrust_coeff_n_s2 * w * w
    assert (hover + inc.thrust_n) / hover == pytest.approx(expected, rel=1e-9)
    assert expected > 1.0  # edgewise flight lifts more
    assert inc.force_x_n == 0.0  # no hub force, no flapping in this airframe


@pytest.mark.parametrize("climb_m_s", [-1.0, 0.5, 2.0])
def test_climbing_through_the_rotor_loses_thrust_descending_gains_it(climb_m_s):
    frame = _only(PRESETS["iris"], blade_lift_slope_solidity=0.57)
    aero = RotorAerodynamics(frame)
    w = frame.hover_rotor_speed_rad_s
    hover = 4 * frame.thrust_coeff_n_s2 * w * w
    inc = aero.increments((0.0, 0.0, -climb_m_s), (0.0, 0.0, 0.0), [w] * 4)
    ratio = (hover + inc.thrust_n) / hover
    if climb_m_s > 0:
        assert ratio == pytest.approx(_momentum_blade_element_ratio(frame, w, 0.0, climb_m_s),
                                      rel=1e-9)
        assert ratio < 1.0
    else:  # descent: the climb-free momentum relation, the blade sees the extra inflow
        assert ratio > 1.0


def test_thrust_ratio_is_one_in_hover_and_zero_past_the_windmill_limit():
    assert thrust_ratio(0.0, 0.0, 1.3, 0.01) == 1.0
    assert thrust_ratio(0.0, 5.0, 1.0, 0.01) == 0.0  # 1 + kappa (1 - Z) < 0


def test_forward_flight_thrust_reads_on_the_accelerometer():
    frame = _only(PRESETS["quad250"], blade_lift_slope_solidity=1.03)
    w, v = frame.hover_rotor_speed_rad_s, 10.0
    plant = _level_flight(frame, AERO, v, w)
    ratio = _momentum_blade_element_ratio(frame, w, v, 0.0)
    az = plant.specific_force_frd_m_s2()[2]
    assert -az * frame.mass_kg == pytest.approx(4 * frame.thrust_coeff_n_s2 * w * w * ratio,
                                                rel=1e-9)


# Together, faults, the airframe file ------------------------------------------------

def test_a_failed_rotor_has_no_aerodynamic_force():
    frame = PRESETS["iris"]
    aero = RotorAerodynamics(frame)
    w = [800.0] * 4
    healthy = aero.increments((6.0, 1.0, -0.5), (0.3, -0.2, 0.1), w)
    one_out = aero.increments((6.0, 1.0, -0.5), (0.3, -0.2, 0.1), w, [1.0, 0.0, 1.0, 1.0])
    assert abs(one_out.force_x_n) == pytest.approx(0.75 * abs(healthy.force_x_n), rel=0.05)
    plant = Plant(frame, AERO)
    plant.reset(position_ned_m=(0, 0, -30.0), velocity_ned_m_s=(6.0, 0.0, 0.0),
                rotor_speeds_rad_s=w)
    plant.inject_fault(MotorFault(index=1))
    plant.advance(0.02, rotor_speed_commands=w)
    assert all(math.isfinite(v) for v in plant.state)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("w", [1e-300, 1e-6, 0.05, 3.0])
def test_a_rotor_spinning_down_in_fast_flight_gives_small_finite_forces(name, w):
    """Past the advance-ratio cap the tilt and the lift stop growing: a nearly stopped
    rotor in a 20 m/s tumble pushes no more than its hub force and its capped thrust."""
    frame = PRESETS[name]
    aero = RotorAerodynamics(frame)
    for air in ((20.0, -5.0, 8.0), (20.0, 5.0, -8.0), (0.0, 0.0, -30.0)):
        inc = aero.increments(air, (8.0, -6.0, 15.0), [w, 0.0, 0.0, 0.0])
        assert all(math.isfinite(v) for v in inc), inc
        assert max(abs(inc.force_x_n), abs(inc.force_y_n), abs(inc.thrust_n)) < max(
            0.05, 100 * frame.hub_force_coeff_n_s2_m * w * 40.0)
    assert 0.0 < MAX_ADVANCE_RATIO <= 1.0


def test_a_motor_failing_in_a_fast_tumble_keeps_the_state_finite():
    frame = PRESETS["quad250"]
    plant = Plant(frame, AERO)
    w = frame.hover_rotor_speed_rad_s
    plant.reset(position_ned_m=(0, 0, -100.0), velocity_ned_m_s=(15.0, 0.0, 2.0),
                body_rates_frd_rad_s=(3.0, -2.0, 20.0), rotor_speeds_rad_s=[w] * 4)
    plant.inject_fault(MotorFault(index=2))
    for _ in range(10):
        plant.advance(0.2, rotor_speed_commands=[w * 1.2, w * 0.8, w, w * 1.2])
        assert all(math.isfinite(v) for v in plant.state)
        assert all(math.isfinite(v) for v in plant.specific_force_frd_m_s2())
    assert plant.rotor_speeds_rad_s[2] < 1e-30  # spun down far below STOPPED_RAD_S


def test_every_preset_documents_its_coefficients_and_files_can_set_them(tmp_path):
    for frame in PRESETS.values():
        assert frame.hub_force_coeff_n_s2_m > 0 and frame.flapping_coeff_rad > 0
        assert frame.blade_lift_slope_solidity > 0 and frame.hub_height_m > 0
    path = tmp_path / "custom.toml"
    path.write_text(CUSTOM_AIRFRAME_TOML.replace(
        "[battery]", "hub_force_coeff_n_s2_m = 5e-5\nflapping_coeff_rad = 0.4\n"
        "blade_lift_slope_solidity = 0.6\nhub_height_m = 0.02\n\n[battery]"))
    frame = load_airframe(path)
    assert (frame.hub_force_coeff_n_s2_m, frame.flapping_coeff_rad,
            frame.blade_lift_slope_solidity, frame.hub_height_m) == (5e-5, 0.4, 0.6, 0.02)
    plain = load_airframe(_write(tmp_path / "plain.toml", CUSTOM_AIRFRAME_TOML))
    assert (plain.hub_force_coeff_n_s2_m, plain.flapping_coeff_rad,
            plain.blade_lift_slope_solidity, plain.hub_height_m) == (0.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("field, value", [
    ("hub_force_coeff_n_s2_m", -1e-5), ("flapping_coeff_rad", -0.1),
    ("blade_lift_slope_solidity", -0.5), ("hub_height_m", float("nan")),
    ("hub_force_coeff_n_s2_m", float("inf")), ("flapping_coeff_rad", "0.3"),
])
def test_bad_coefficients_are_refused_by_name(field, value):
    with pytest.raises(ValueError, match=field):
        PRESETS["report"].with_changes(**{field: value})
    data = {"name": "x", "mass_kg": 1.0, "inertia_kg_m2": [0.01, 0.01, 0.02], "frame": "x",
            "arm_length_m": 0.2, "thrust_coeff_n_s2": 1e-5, "torque_coeff_n_m_s2": 1e-7,
            "rotor_inertia_kg_m2": 1e-5, "rotor_radius_m": 0.1,
            "motor_time_constant_s": 0.02, "rotor_speed_min_rad_s": 0.0,
            "rotor_speed_max_rad_s": 900.0, "drag_linear_n_s_m": [0.1, 0.1, 0.1],
            field: value}
    with pytest.raises(ValueError, match=field):
        airframe_from_dict(data)


def _write(path, text):
    path.write_text(text)
    return path


class _SteadyWind:
    """A steady wind (the plant's wind interface), for air-relative checks."""

    def __init__(self, ned):
        self.ned = tuple(ned)

    def update(self, dt_s, altitude_m, airspeed_m_s):
        return self.ned

    def reset(self):
        pass
