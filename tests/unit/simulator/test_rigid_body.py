"""Rigid-body physics against analytic results: hover, free fall, thrust steps with
drag, torque-free rotation, rotor gyroscopics and the RK4 order of accuracy."""

from __future__ import annotations

import math

import numpy as np
import pytest

from quadbase.rotations import quat_to_rotmat
from simulator.airframe import PRESETS, Rotor
from simulator.plant import Plant, PlantConfig
from simulator.rigid_body import RigidBody

G = 9.80665
NO_BATTERY = PlantConfig(battery=False)
NO_GROUND = PlantConfig(battery=False, ground=False)


def _frame(name="report", **changes):
    return PRESETS[name].with_changes(**changes)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_hover_at_exact_hover_speed_does_not_drift(name):
    plant = Plant(PRESETS[name], NO_BATTERY)
    plant.hover(altitude_m=10.0)
    plant.advance(10.0)
    drift = np.linalg.norm(plant.position_ned_m - np.array([0.0, 0.0, -10.0]))
    assert drift <= 1e-9
    assert np.abs(plant.euler_rad).max() <= 1e-9


def test_free_fall_without_drag_follows_half_g_t_squared():
    plant = Plant(_frame(drag_linear_n_s_m=(0.0, 0.0, 0.0)), NO_GROUND)
    plant.reset(position_ned_m=(0.0, 0.0, -100.0))
    plant.advance(3.0)
    fallen = plant.position_ned_m[2] + 100.0
    assert fallen == pytest.approx(0.5 * G * 3.0**2, rel=1e-12)
    assert plant.velocity_ned_m_s[2] == pytest.approx(G * 3.0, rel=1e-12)


def test_free_fall_with_linear_drag_matches_closed_form():
    frame = _frame()
    k = frame.drag_linear_n_s_m[2] / frame.mass_kg
    plant = Plant(frame, NO_GROUND)
    plant.reset(position_ned_m=(0.0, 0.0, -500.0))
    t = 5.0
    plant.advance(t)
    v_exact = G / k * (1.0 - math.exp(-k * t))
    z_exact = G / k * t - G / k**2 * (1.0 - math.exp(-k * t))
    assert plant.velocity_ned_m_s[2] == pytest.approx(v_exact, rel=1e-10)
    assert plant.position_ned_m[2] + 500.0 == pytest.approx(z_exact, rel=1e-10)


def test_vertical_thrust_step_with_linear_drag_matches_closed_form():
    """Rotors held at 1.2x hover speed (thrust 1.44 W): v(t) = v_inf (1 - exp(-k t))."""
    frame = _frame()
    plant = Plant(frame, NO_BATTERY)
    w = 1.2 * frame.hover_rotor_speed_rad_s
    plant.reset(position_ned_m=(0.0, 0.0, -1.0), rotor_speeds_rad_s=[w] * 4)
    k = frame.drag_linear_n_s_m[2] / frame.mass_kg
    a0 = (4 * frame.thrust_coeff_n_s2 * w * w) / frame.mass_kg - G  # upward
    t = 2.0
    plant.advance(t)
    climb = a0 / k * (1.0 - math.exp(-k * t))
    rise = a0 / k * t - a0 / k**2 * (1.0 - math.exp(-k * t))
    assert -plant.velocity_ned_m_s[2] == pytest.approx(climb, rel=1e-10)
    assert plant.altitude_m - 1.0 == pytest.approx(rise, rel=1e-10)


def _torque_free_plant(rotor_speed=0.0, spins=(1, 1, 1, 1)):
    """An asymmetric body with no torques: rotors at equal speed, symmetric layout."""
    inertia = ((0.010, 0.0, 0.0), (0.0, 0.015, 0.0), (0.0, 0.0, 0.025))
    a = 0.2
    rotors = tuple(
        Rotor(pos, s)
        for pos, s in zip(((a, a, 0.0), (-a, -a, 0.0), (a, -a, 0.0), (-a, a, 0.0)), spins)
    )
    frame = _frame(
        inertia_kg_m2=inertia,
        rotors=rotors,
        rotor_inertia_kg_m2=2e-4,
        torque_coeff_n_m_s2=1e-30,
        drag_linear_n_s_m=(0.0, 0.0, 0.0),
    )
    plant = Plant(frame, NO_GROUND)
    plant.reset(
        position_ned_m=(0.0, 0.0, -1000.0),
        attitude=(0.3, -0.2, 1.0),
        body_rates_frd_rad_s=(0.4, -1.1, 0.7),
        rotor_speeds_rad_s=[rotor_speed] * 4,
    )
    return plant, np.array(inertia)


def _world_angular_momentum(plant, inertia, rotor_h_z=0.0):
    r = np.array(quat_to_rotmat(plant.quaternion_wxyz))
    h_body = inertia @ plant.body_rates_frd_rad_s + np.array([0.0, 0.0, rotor_h_z])
    return r @ h_body


def test_torque_free_rotation_conserves_angular_momentum_and_energy():
    plant, inertia = _torque_free_plant()
    l0 = _world_angular_momentum(plant, inertia)
    w0 = plant.body_rates_frd_rad_s
    e0 = 0.5 * w0 @ inertia @ w0
    plant.advance(10.0)
    l1 = _world_angular_momentum(plant, inertia)
    w1 = plant.body_rates_frd_rad_s
    e1 = 0.5 * w1 @ inertia @ w1
    assert np.linalg.norm(l1 - l0) / np.linalg.norm(l0) <= 1e-9
    assert abs(e1 - e0) / e0 <= 1e-9
    # The motion is not trivial: the rates changed a lot (intermediate-axis tumbling).
    assert np.linalg.norm(w1 - w0) > 0.1


def test_spinning_rotors_precess_the_body_and_conserve_total_angular_momentum():
    """With net rotor momentum h, total H = R (I w + h) is conserved (gyroscopics)."""
    speed = 400.0
    plant, inertia = _torque_free_plant(rotor_speed=speed, spins=(1, 1, 1, 1))
    h_z = -plant.airframe.rotor_inertia_kg_m2 * 4 * speed  # CCW rotors: momentum up (-z)
    l0 = _world_angular_momentum(plant, inertia, h_z)
    plant.advance(5.0)
    l1 = _world_angular_momentum(plant, inertia, h_z)
    assert np.linalg.norm(l1 - l0) / np.linalg.norm(l0) <= 1e-9


def test_gyroscopic_torque_sign_pitch_up_with_ccw_rotors_rolls_right():
    """Rotor momentum up (CCW); pitching nose-up tilts it back, the reaction rolls right."""
    plant, _ = _torque_free_plant(rotor_speed=400.0, spins=(1, 1, 1, 1))
    plant.reset(
        position_ned_m=(0.0, 0.0, -1000.0),
        body_rates_frd_rad_s=(0.0, 0.5, 0.0),
        rotor_speeds_rad_s=[400.0] * 4,
    )
    plant.advance(0.01)
    assert plant.body_rates_frd_rad_s[0] > 0.0
    # Reversed rotors reverse the effect.
    plant, _ = _torque_free_plant(rotor_speed=400.0, spins=(-1, -1, -1, -1))
    plant.reset(
        position_ned_m=(0.0, 0.0, -1000.0),
        body_rates_frd_rad_s=(0.0, 0.5, 0.0),
        rotor_speeds_rad_s=[400.0] * 4,
    )
    plant.advance(0.01)
    assert plant.body_rates_frd_rad_s[0] < 0.0


def _final_state(dt: float) -> np.ndarray:
    """A demanding 1 s flight: tumbling, motor set-point changes, drag; fixed dt."""
    frame = _frame()
    plant = Plant(frame, PlantConfig(battery=False, ground=False, physics_rate_hz=1.0 / dt))
    w = frame.hover_rotor_speed_rad_s
    plant.reset(
        position_ned_m=(0.0, 0.0, -50.0),
        velocity_ned_m_s=(2.0, -1.0, 0.5),
        attitude=(0.2, -0.1, 0.5),
        body_rates_frd_rad_s=(1.0, -0.5, 0.8),
        rotor_speeds_rad_s=[w] * 4,
    )
    plant.advance(0.5, rotor_speed_commands=[1.2 * w, 0.9 * w, 1.1 * w, 0.8 * w])
    plant.advance(0.5, rotor_speed_commands=[0.9 * w, 1.1 * w, 1.0 * w, 1.2 * w])
    return np.concatenate([plant.state, plant.rotor_speeds_rad_s])


def test_rk4_error_drops_sixteen_fold_when_dt_halves():
    reference = _final_state(1.0 / 16000)
    err_coarse = np.abs(_final_state(1.0 / 250) - reference).max()
    err_fine = np.abs(_final_state(1.0 / 500) - reference).max()
    ratio = err_coarse / err_fine
    assert 12.0 <= ratio <= 20.0, ratio


# The specialised derivatives against the general one ----------------------------------


def _random_unit_quaternion(rng: np.random.Generator) -> tuple[float, ...]:
    q = rng.normal(size=4)
    return tuple(float(v) for v in q / np.linalg.norm(q))


def _random_evaluations(seed: int, n: int = 200):
    """States and inputs over a wide range: fast tumbling, strong rotor momentum (the
    gyroscopic terms), wind, any attitude."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        s = (
            tuple(rng.uniform(-100.0, 100.0, 3))
            + tuple(rng.uniform(-15.0, 15.0, 3))
            + _random_unit_quaternion(rng)
            + tuple(rng.uniform(-6.0, 6.0, 3))
        )
        thrust = rng.uniform(0.0, 30.0)
        torques = tuple(rng.uniform(-0.5, 0.5, 3))
        h_rotor = rng.uniform(-0.3, 0.3)
        wind = tuple(rng.uniform(-8.0, 8.0, 3))
        yield tuple(float(v) for v in s), (float(thrust), *map(float, torques),
                                          float(h_rotor), *map(float, wind))


def _assert_same_derivative(a, b):
    scale = 1.0 + max(abs(v) for v in b)
    assert a == pytest.approx(b, rel=1e-12, abs=1e-13 * scale)


def _bodies(frame):
    args = (frame.mass_kg, frame.inertia_kg_m2, frame.drag_linear_n_s_m,
            frame.drag_quadratic_n_s2_m2, G)
    return RigidBody(*args), RigidBody(*args, fast_path=False)


@pytest.mark.parametrize("name", ["report", "report-plus", "iris"])
def test_fast_derivative_agrees_with_the_general_one(name):
    """Diagonal inertia, isotropic linear drag: the specialised derivative (drag without
    a frame change) gives the general Newton-Euler derivative, gyroscopic terms
    (omega x (I omega + h_r)) included."""
    fast, general = _bodies(PRESETS[name])
    assert fast.stage_derivative is not None and general.stage_derivative is None
    for s, inputs in _random_evaluations(seed=len(name)):
        _assert_same_derivative(fast.derivative(s, *inputs), general.derivative(s, *inputs))


@pytest.mark.parametrize("name", ["report", "iris"])
def test_fast_stage_derivative_is_the_derivative_at_the_stage_state(name):
    """``stage_derivative(s, k, c)`` is ``derivative(s + c k)`` (an RK4 stage), for
    any slope k (the stage quaternion need not be of unit norm)."""
    fast, _ = _bodies(PRESETS[name])
    assert fast.stage_derivative is not None
    rng = np.random.default_rng(5)
    for s, inputs in _random_evaluations(seed=11):
        k = tuple(float(v) for v in rng.uniform(-2.0, 2.0, 13))
        c = float(rng.uniform(0.0, 0.01))
        stage = tuple(a + c * b for a, b in zip(s, k))
        _assert_same_derivative(fast.stage_derivative(s, k, c, *inputs),
                                fast.derivative(stage, *inputs))


def test_general_derivative_is_newton_euler_for_a_full_inertia_tensor():
    """Products of inertia and per-axis linear + quadratic drag: the general derivative
    against the equations written with matrices: v_dot = R (f_b) / m + g,
    I omega_dot = tau - omega x (I omega + h_r), q_dot = q * (0, omega) / 2."""
    inertia = np.array([[0.012, 0.001, -0.0005], [0.001, 0.015, 0.0008],
                        [-0.0005, 0.0008, 0.025]])
    lin, quad, mass = np.array([0.2, 0.3, 0.4]), np.array([0.02, 0.03, 0.05]), 0.9
    body = RigidBody(mass, inertia.tolist(), tuple(lin), tuple(quad), G)
    assert body.stage_derivative is None  # the general path
    for s, inputs in _random_evaluations(seed=3, n=50):
        thrust, tx, ty, tz, h_r, *wind = inputs
        q, omega = np.array(s[6:10]), np.array(s[10:13])
        r = np.array(quat_to_rotmat(q))
        v_body = r.T @ (np.array(s[3:6]) - np.array(wind))
        f_body = -lin * v_body - quad * v_body * np.abs(v_body) - np.array([0, 0, thrust])
        accel = r @ f_body / mass + np.array([0.0, 0.0, G])
        h = inertia @ omega + np.array([0.0, 0.0, h_r])
        omega_dot = np.linalg.solve(inertia, np.array([tx, ty, tz]) - np.cross(omega, h))
        w, x, y, z = q
        p, qq, rr = omega
        q_dot = 0.5 * np.array([-x * p - y * qq - z * rr, w * p + y * rr - z * qq,
                                w * qq + z * p - x * rr, w * rr + x * qq - y * p])
        expected = (*s[3:6], *accel, *q_dot, *omega_dot)
        _assert_same_derivative(body.derivative(s, *inputs), tuple(float(v) for v in expected))
