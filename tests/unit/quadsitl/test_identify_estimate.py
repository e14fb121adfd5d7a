"""The estimator on synthetic logs of known airframes: the plant library flown open loop
(a rate-damping feedback on the true state keeps it near level) with doublet commands,
ideal or noisy sensors, and the analytic pieces of the model."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from quadsitl.identify.estimate import identify
from quadsitl.identify.fit import (
    _interval_mean_sq,
    battery_voltage_ratio,
    motor_speed_fractions,
)
from quadsitl.identify.record import FlightRecord, IdentificationError, Reference
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS
from simulator.plant import Plant, PlantConfig

DT_S = 0.004
G = 9.80665


def _supplied(name: str):
    """A preset on an ideal supply (the synthetic logs carry no battery voltage)."""
    return PRESETS[name].with_changes(battery=None)


def _doublets(t: np.ndarray, period_s: float, start_s: float, amplitude: float) -> np.ndarray:
    """Square doublets: +a then -a for period/2 each, one every 4 periods from start."""
    phase = (t - start_s) % (4.0 * period_s)
    out = np.where(phase < 0.5 * period_s, amplitude, 0.0)
    out = np.where((phase >= 0.5 * period_s) & (phase < period_s), -amplitude, out)
    return np.where(t >= start_s, out, 0.0)


def _flight(airframe, duration_s=40.0, gyro_noise=0.0, accel_noise=0.0, excite=True,
            seed=3, rest_s=2.0, gyro_bias=(0.01, -0.02, 0.005), hub=0.0, drift=0.0):
    """A synthetic log of ``airframe``: ``rest_s`` disarmed at rest, then a flight.

    ``hub`` adds a hub force ``-hub w_i v_inplane`` per rotor to the accelerometer's
    reading (not to the motion: the equation-error fit sees only the reading);
    ``drift`` tilts the attitude hold by that many radians on a slow sine (air speed)."""
    plant = Plant(airframe, PlantConfig(physics_rate_hz=1.0 / DT_S, ground=False))
    plant.hover(100.0)
    rng = np.random.default_rng(seed)
    n = int(round(duration_s / DT_S))
    t = np.arange(n) * DT_S
    k = 1.0 if excite else 0.0
    roll = _doublets(t, 0.6, 1.0, 0.06 * k)
    pitch = _doublets(t, 0.5, 2.2, 0.06 * k)
    yaw = _doublets(t, 0.8, 3.1, 0.08 * k)
    col = _doublets(t, 1.5, 0.5, 0.08 * k)
    rotors = airframe.rotors
    arm = max(abs(c) for r in rotors for c in r.position_frd_m[:2])
    hover_c = airframe.hover_rotor_speed_rad_s / airframe.rotor_speed_max_rad_s
    rows = []
    for j in range(n):
        p, q, r = plant.body_rates_frd_rad_s
        phi, theta, _ = plant.euler_rad
        vd = plant.velocity_ned_m_s[2]
        tilt = drift * math.sin(2.0 * math.pi * t[j] / 10.0)
        u_roll = roll[j] - 0.02 * p - 0.05 * (phi - tilt)
        u_pitch = pitch[j] - 0.02 * q - 0.05 * (theta + tilt)
        u_yaw = yaw[j] - 0.05 * r
        c = [hover_c + col[j] + 0.05 * vd + u_roll * (-rot.position_frd_m[1] / arm)
             + u_pitch * (rot.position_frd_m[0] / arm) + u_yaw * rot.spin for rot in rotors]
        c = [min(1.0, max(0.05, v)) for v in c]
        f = np.array(plant.specific_force_frd_m_s2())
        if hub:
            rot = np.array(plant.state[6:10])
            v_body = _body(rot, plant.velocity_ned_m_s)
            f[:2] -= hub * plant.rotor_speeds_rad_s.sum() * v_body[:2] / airframe.mass_kg
        rows.append((plant.body_rates_frd_rad_s.copy(), f,
                     c, plant.velocity_ned_m_s.copy(), plant.euler_rad.copy()))
        plant.step(DT_S, esc_commands=c)
    gyro = np.array([r[0] for r in rows]) + np.array(gyro_bias)
    accel = np.array([r[1] for r in rows])
    n_rest = int(round(rest_s / DT_S))
    gyro = np.vstack([np.tile(gyro_bias, (n_rest, 1)), gyro])
    accel = np.vstack([np.tile((0.0, 0.0, -G), (n_rest, 1)), accel])
    gyro = gyro + gyro_noise * rng.standard_normal(gyro.shape)
    accel = accel + accel_noise * rng.standard_normal(accel.shape)
    commands = np.vstack([np.zeros((n_rest, len(rotors))), np.array([r[2] for r in rows])])
    velocity = np.vstack([np.zeros((n_rest, 3)), np.array([r[3] for r in rows])])
    attitude = np.vstack([np.zeros((n_rest, 3)), np.array([r[4] for r in rows])])
    altitude = np.concatenate([np.zeros(n_rest), np.full(n, 100.0)])
    armed = np.concatenate([np.zeros(n_rest, bool), np.ones(n, bool)])
    time_s = np.arange(n_rest + n) * DT_S
    return FlightRecord(time_s, gyro, accel, commands, armed, "synthetic",
                        velocity_ned_m_s=velocity, attitude_rad=attitude, altitude_m=altitude)


def _body(q_wxyz: np.ndarray, v_ned: np.ndarray) -> np.ndarray:
    from quadbase.rotations import quat_to_rotmat

    return np.array(quat_to_rotmat(tuple(q_wxyz))).T @ v_ned


def _reference(airframe, **kw) -> Reference:
    return Reference(vehicle_config_for(airframe), **kw)


def _thrust(airframe) -> float:
    return airframe.thrust_coeff_n_s2 * airframe.rotor_speed_max_rad_s**2


@pytest.fixture(scope="module")
def report_ideal():
    return _flight(_supplied("report"))


def test_motor_lag_follows_a_step_as_the_exponential_of_its_time_constant():
    c = np.zeros((200, 1))
    c[50:] = 0.64
    sigma, u = motor_speed_fractions(c, np.ones(200), DT_S, 0.05, 1.0)
    t = (np.arange(200) - 50) * DT_S
    expected = np.where(t >= 0, 0.64 * (1.0 - np.exp(-np.maximum(t, 0) / 0.05)), 0.0)
    assert np.allclose(sigma[:, 0], expected, atol=1e-12)


def test_a_steady_command_gives_the_thrust_model_of_thr_mdl_fac():
    for f in (0.0, 0.4, 1.0):
        c = np.full((10, 1), 0.7)
        sigma, _ = motor_speed_fractions(c, np.ones(10), DT_S, 0.03, f)
        assert sigma[-1, 0] ** 2 == pytest.approx(f * 0.49 + (1 - f) * 0.7, rel=1e-12)


def test_interval_mean_of_the_squared_speed_is_the_exact_integral():
    tau = 0.03
    sigma0, u = 0.2, 0.9
    s = np.linspace(0.0, DT_S, 20001)
    path = u + (sigma0 - u) * np.exp(-s / tau)
    numeric = np.trapezoid(path**2, s) / DT_S
    exact = _interval_mean_sq(np.array([[sigma0], [0.0]]), np.array([[u], [u]]), DT_S, tau)
    assert exact[0, 0] == pytest.approx(numeric, rel=1e-9)


@pytest.mark.parametrize("given", ["thrust", "mass"])
def test_ideal_sensors_recover_the_airframe_to_a_fraction_of_a_percent(report_ideal, given):
    af = _supplied("report")
    ref = (_reference(af, max_thrust_per_rotor_n=_thrust(af)) if given == "thrust"
           else _reference(af, mass_kg=af.mass_kg))
    ident = identify(report_ideal, ref, base_airframe=af)
    assert ident.mass_kg.value == pytest.approx(af.mass_kg, rel=2e-3)
    assert ident.max_thrust_per_rotor_n.value == pytest.approx(_thrust(af), rel=2e-3)
    assert ident.thrust_model_factor.value == pytest.approx(1.0, abs=0.01)
    for k in range(3):
        assert ident.inertia_kg_m2[k].value == pytest.approx(af.inertia_kg_m2[k][k], rel=5e-3)
        assert ident.drag_1_s[k].value == pytest.approx(
            af.drag_linear_n_s_m[k] / af.mass_kg, rel=0.02)
        assert ident.gyro_bias_rad_s[k].value == pytest.approx((0.01, -0.02, 0.005)[k],
                                                              abs=1e-9)
    assert ident.motor_time_constant_s.value == pytest.approx(af.motor_time_constant_s,
                                                              rel=0.01)
    assert ident.thrust_coeff_n_s2 == pytest.approx(af.thrust_coeff_n_s2, rel=2e-3)
    assert ident.torque_coeff_n_m_s2 == pytest.approx(af.torque_coeff_n_m_s2, rel=2e-3)


def test_a_thrust_linear_esc_is_identified_as_thr_mdl_fac_zero():
    af = _supplied("quad250").with_changes(thrust_linear_esc=True)
    record = _flight(af, duration_s=30.0)
    ref = Reference(dataclasses.replace(vehicle_config_for(af), thrust_model_factor=0.0),
                    max_thrust_per_rotor_n=_thrust(af))
    ident = identify(record, ref, base_airframe=af)
    assert ident.thrust_model_factor.value == pytest.approx(0.0, abs=0.02)
    assert ident.mass_kg.value == pytest.approx(af.mass_kg, rel=5e-3)
    assert ident.airframe().thrust_linear_esc
    assert ident.vehicle().thrust_model_factor == pytest.approx(0.0, abs=0.02)


def test_noisy_sensors_give_errors_the_standard_errors_account_for():
    af = _supplied("report")
    record = _flight(af, gyro_noise=5.4e-3, accel_noise=0.03, seed=7)
    ident = identify(record, _reference(af, max_thrust_per_rotor_n=_thrust(af)),
                     base_airframe=af)
    checks = [(ident.mass_kg, af.mass_kg), (ident.motor_time_constant_s,
                                             af.motor_time_constant_s)]
    checks += [(ident.inertia_kg_m2[k], af.inertia_kg_m2[k][k]) for k in range(3)]
    for est, truth in checks:
        assert 0.0 < est.std_error < 0.01 * truth
        assert abs(est.value - truth) < 5.0 * est.std_error + 2e-3 * truth
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= 1.5


def test_the_identified_airframe_and_vehicle_carry_the_estimates(report_ideal):
    af = _supplied("report")
    ident = identify(report_ideal, _reference(af, mass_kg=af.mass_kg), base_airframe=af)
    out = ident.airframe("fitted")
    assert out.name == "fitted"
    assert out.mass_kg == ident.mass_kg.value
    assert out.thrust_coeff_n_s2 * out.rotor_speed_max_rad_s**2 == pytest.approx(
        ident.max_thrust_per_rotor_n.value)
    assert out.inertia_kg_m2[2][2] == ident.inertia_kg_m2[2].value
    assert out.motor_time_constant_s == ident.motor_time_constant_s.value
    assert out.rotors == af.rotors and out.battery == af.battery
    veh = ident.vehicle()
    assert veh.max_thrust_per_rotor_n == ident.max_thrust_per_rotor_n.value
    assert veh.inertia_diag_kg_m2 == tuple(e.value for e in ident.inertia_kg_m2)
    assert veh.rotors == vehicle_config_for(af).rotors


def test_a_hover_only_log_is_refused_naming_what_is_not_excited():
    af = _supplied("report")
    record = _flight(af, duration_s=20.0, excite=False, gyro_noise=5e-3, accel_noise=0.03)
    with pytest.raises(IdentificationError, match="not excited") as err:
        identify(record, _reference(af, mass_kg=af.mass_kg), base_airframe=af)
    assert "sysid" in str(err.value)


def _cut(record: FlightRecord, rows) -> FlightRecord:
    fields = {}
    for f in dataclasses.fields(record):
        v = getattr(record, f.name)
        fields[f.name] = v[rows] if isinstance(v, np.ndarray) else v
    return FlightRecord(**fields)


def test_a_short_log_is_refused_with_the_length_it_needs(report_ideal):
    af = _supplied("report")
    short = _cut(report_ideal, slice(0, int(8.0 / DT_S)))
    with pytest.raises(IdentificationError, match="at least 10 s"):
        identify(short, _reference(af, mass_kg=af.mass_kg), base_airframe=af)


def test_a_gap_in_the_samples_is_refused_with_its_time(report_ideal):
    af = _supplied("report")
    rows = np.r_[0:5000, 5500:len(report_ideal)]
    with pytest.raises(IdentificationError, match="gap"):
        identify(_cut(report_ideal, rows), _reference(af, mass_kg=af.mass_kg),
                 base_airframe=af)


def test_another_airframes_rotor_count_is_refused(report_ideal):
    af = _supplied("report")
    three = dataclasses.replace(report_ideal,
                                motor_commands=report_ideal.motor_commands[:, :3])
    with pytest.raises(IdentificationError, match="3 motor outputs"):
        identify(three, _reference(af, mass_kg=af.mass_kg), base_airframe=af)


def test_a_log_that_never_arms_is_refused(report_ideal):
    af = _supplied("report")
    idle = dataclasses.replace(report_ideal, armed=np.zeros(len(report_ideal), bool))
    with pytest.raises(IdentificationError, match="no armed flight"):
        identify(idle, _reference(af, mass_kg=af.mass_kg), base_airframe=af)


def test_nan_motor_commands_are_refused(report_ideal):
    af = _supplied("report")
    cmds = report_ideal.motor_commands.copy()
    cmds[3000:3010, 1] = math.nan
    bad = dataclasses.replace(report_ideal, motor_commands=cmds)
    with pytest.raises(IdentificationError, match="NaN motor commands"):
        identify(bad, _reference(af, mass_kg=af.mass_kg), base_airframe=af)


def test_a_hub_force_is_told_from_the_linear_drag_when_the_thrust_varies_in_flight():
    af = _supplied("report")
    record = _flight(af, hub=1.3e-4, drift=0.15)
    ident = identify(record, _reference(af, max_thrust_per_rotor_n=_thrust(af)),
                     base_airframe=af)
    assert ident.hub_force_coeff_n_s2_m.value == pytest.approx(1.3e-4, rel=0.1)
    for k in range(2):
        assert ident.drag_linear_n_s_m[k] == pytest.approx(af.drag_linear_n_s_m[k], rel=0.1)


def test_without_a_hub_force_none_is_found(report_ideal):
    af = _supplied("report")
    ident = identify(report_ideal, _reference(af, mass_kg=af.mass_kg), base_airframe=af)
    assert abs(ident.hub_force_coeff_n_s2_m.value) < 1e-3 * 1.3e-4  # the report rotor's


def test_without_an_at_rest_part_the_gyro_bias_and_noise_come_from_the_flight():
    af = _supplied("report")
    record = _flight(af, duration_s=30.0, rest_s=0.0, gyro_noise=5e-3, seed=5)
    ident = identify(record, _reference(af, mass_kg=af.mass_kg), base_airframe=af)
    for k, truth in enumerate((0.01, -0.02, 0.005)):
        est = ident.gyro_bias_rad_s[k]
        assert est.value == pytest.approx(truth, abs=1e-3)
        assert 0.0 < est.std_error < 1e-3
        # the floor: the gyro's white noise, twice over (sample and starting value)
        assert ident.validation.rate_floor_rad_s[k] == pytest.approx(5e-3 * math.sqrt(2.0),
                                                                     rel=0.1)


def test_the_modelled_battery_sag_is_the_plants():
    af = PRESETS["quad250"]
    plant = Plant(af, PlantConfig(physics_rate_hz=1.0 / DT_S, ground=False))
    plant.hover(100.0)
    t = np.arange(2500) * DT_S
    commands = np.column_stack([0.5 + 0.3 * _doublets(t, 1.0, 0.5, 1.0)] * 4)
    measured = []
    for c in commands:
        plant.step(DT_S, esc_commands=tuple(c))
        measured.append(plant.battery.voltage_ratio)
    model = battery_voltage_ratio(commands, DT_S, af.motor_time_constant_s, 1.0, af,
                                  af.thrust_coeff_n_s2)
    assert measured[-1] < 0.99  # it sags
    assert np.allclose(model[200:], measured[200:], atol=2e-4)


def test_a_log_sampled_below_the_control_rate_is_fitted_with_its_command_timing(report_ideal):
    af = _supplied("report")
    slow = _cut(report_ideal, slice(0, None, 3))  # every third cycle: 83 Hz snapshots
    ident = identify(slow, _reference(af, max_thrust_per_rotor_n=_thrust(af)),
                     base_airframe=af)
    assert ident.mass_kg.value == pytest.approx(af.mass_kg, rel=5e-3)
    for k in range(3):
        assert ident.inertia_kg_m2[k].value == pytest.approx(af.inertia_kg_m2[k][k], rel=0.03)
    assert ident.motor_time_constant_s.value == pytest.approx(af.motor_time_constant_s,
                                                              rel=0.05)


def test_an_unexcited_drag_keeps_the_base_value_and_says_which_manoeuvre_excites_it():
    """A log whose vehicle held its horizontal position (its velocity estimate reads 0
    north and east): the rigid body is identified, the horizontal drags (secondary
    parameters) are not, and are the base airframe's."""
    af = _supplied("report")
    record = _flight(af, duration_s=30.0, gyro_noise=5e-3, accel_noise=0.03)
    velocity = record.velocity_ned_m_s.copy()
    velocity[:, :2] = 0.0
    record = dataclasses.replace(record, velocity_ned_m_s=velocity)
    ident = identify(record, _reference(af, mass_kg=af.mass_kg), base_airframe=af)
    for k in range(3):
        assert ident.inertia_kg_m2[k].value == pytest.approx(af.inertia_kg_m2[k][k], rel=0.1)
    for k in (0, 1):
        assert math.isnan(ident.drag_1_s[k].std_error)
        assert ident.drag_linear_n_s_m[k] == pytest.approx(af.drag_linear_n_s_m[k])
    notes = " ".join(ident.notes)
    assert "forward drag not identified (not excited" in notes and "pitch tilts" in notes
    assert "sideways drag not identified (not excited" in notes and "roll tilts" in notes
