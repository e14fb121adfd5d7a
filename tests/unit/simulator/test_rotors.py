"""The rotors' wrench against the report's equations (Tables 4.2, 4.3, Eq. 4-15) and
physical signs, and the plant's optimised rotor terms against that plain form."""

from __future__ import annotations

import math
import random

import pytest

from quadbase.faults import MotorFault
from simulator.airframe import PRESETS
from simulator.plant import Plant, PlantConfig
from simulator.rigid_body import RigidBody
from simulator.rotors import (
    net_rotor_speed_rad_s,
    rotor_angular_momentum_n_m_s,
    rotor_gyroscopic_torque_n_m,
    rotor_wrench,
)

ARM_M = 0.23  # the report presets' arm length
FREE = PlantConfig(battery=False, ground=False)


def _random_speeds(rng: random.Random, frame) -> list[float]:
    return [rng.uniform(0.2, 1.0) * frame.rotor_speed_max_rad_s for _ in frame.rotors]


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_equal_speeds_give_four_b_w_squared_and_no_torque(name):
    frame = PRESETS[name]
    w = frame.hover_rotor_speed_rad_s
    thrust, roll, pitch, yaw = rotor_wrench([w] * 4, frame)
    assert thrust == pytest.approx(4 * frame.thrust_coeff_n_s2 * w * w, rel=1e-15)
    assert thrust == pytest.approx(frame.weight_n, rel=1e-12)
    scale = thrust * ARM_M
    assert max(abs(roll), abs(pitch), abs(yaw)) <= 1e-15 * scale


def test_plus_frame_is_the_report_table_4_2():
    """l U2 = l b (w4^2 - w2^2), l U3 = l b (w1^2 - w3^2), U4 = d (w1^2 - w2^2 + w3^2 -
    w4^2), rotors numbered 1 front, 2 right, 3 rear, 4 left."""
    frame = PRESETS["report-plus"]
    b, d = frame.thrust_coeff_n_s2, frame.torque_coeff_n_m_s2
    rng = random.Random(1)
    for _ in range(20):
        w1, w2, w3, w4 = _random_speeds(rng, frame)
        thrust, roll, pitch, yaw = rotor_wrench([w1, w2, w3, w4], frame)
        assert thrust == pytest.approx(b * (w1**2 + w2**2 + w3**2 + w4**2), rel=1e-14)
        assert roll == pytest.approx(ARM_M * b * (w4**2 - w2**2), rel=1e-12, abs=1e-15)
        assert pitch == pytest.approx(ARM_M * b * (w1**2 - w3**2), rel=1e-12, abs=1e-15)
        assert yaw == pytest.approx(d * (w1**2 - w2**2 + w3**2 - w4**2), rel=1e-12, abs=1e-18)


def test_x_frame_arms_act_with_sin_45_as_table_4_3():
    """PX4 quad-X order (1 front-right, 2 rear-left, 3 front-left, 4 rear-right): every
    rotor acts on roll and pitch with lever l sin(pi/4)."""
    frame = PRESETS["report"]
    b, d = frame.thrust_coeff_n_s2, frame.torque_coeff_n_m_s2
    lever = ARM_M * math.sin(math.pi / 4)
    rng = random.Random(2)
    for _ in range(20):
        w1, w2, w3, w4 = _random_speeds(rng, frame)
        _, roll, pitch, yaw = rotor_wrench([w1, w2, w3, w4], frame)
        left_minus_right = w2**2 + w3**2 - w1**2 - w4**2
        front_minus_rear = w1**2 + w3**2 - w2**2 - w4**2
        assert roll == pytest.approx(lever * b * left_minus_right, rel=1e-12, abs=1e-15)
        assert pitch == pytest.approx(lever * b * front_minus_rear, rel=1e-12, abs=1e-15)
        assert yaw == pytest.approx(d * (w1**2 + w2**2 - w3**2 - w4**2), rel=1e-12, abs=1e-18)


@pytest.mark.parametrize("name", ["report", "report-plus", "iris"])
def test_left_side_excess_rolls_right_and_front_excess_pitches_up(name):
    frame = PRESETS[name]
    w = frame.hover_rotor_speed_rad_s
    left = [w * 1.05 if r.position_frd_m[1] < -1e-9 else w for r in frame.rotors]
    front = [w * 1.05 if r.position_frd_m[0] > 1e-9 else w for r in frame.rotors]
    assert rotor_wrench(left, frame).roll_torque_n_m > 0.0
    assert rotor_wrench(front, frame).pitch_torque_n_m > 0.0


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_faster_ccw_rotors_yaw_nose_right_by_their_drag_torque(name):
    frame = PRESETS[name]
    w, dw = frame.hover_rotor_speed_rad_s, 50.0
    speeds = [w + dw if r.spin > 0 else w for r in frame.rotors]
    n_ccw = sum(1 for r in frame.rotors if r.spin > 0)
    yaw = rotor_wrench(speeds, frame).yaw_torque_n_m
    assert yaw > 0.0
    assert yaw == pytest.approx(
        frame.torque_coeff_n_m_s2 * n_ccw * ((w + dw) ** 2 - w**2), rel=1e-9)


def test_spinning_up_ccw_rotors_yaws_the_body_nose_right_by_jr_dw_dt():
    """Table 4.1's inertial counter torque: the motors' torque on the rotors reacts on
    the body, in the same sense as the drag torque."""
    frame = PRESETS["report"]
    w = [frame.hover_rotor_speed_rad_s] * 4
    accel = [100.0 if r.spin > 0 else 0.0 for r in frame.rotors]
    steady = rotor_wrench(w, frame).yaw_torque_n_m
    spinning_up = rotor_wrench(w, frame, rotor_accels_rad_s2=accel).yaw_torque_n_m
    assert spinning_up - steady == pytest.approx(frame.rotor_inertia_kg_m2 * 2 * 100.0,
                                                 rel=1e-9)


def test_a_failed_motor_gives_no_thrust_and_no_drag_torque():
    frame = PRESETS["report-plus"]
    w = frame.hover_rotor_speed_rad_s
    b, d = frame.thrust_coeff_n_s2, frame.torque_coeff_n_m_s2
    thrust, roll, pitch, yaw = rotor_wrench([w] * 4, frame, efficiency=[1.0, 1.0, 1.0, 0.0])
    assert thrust == pytest.approx(3 * b * w * w, rel=1e-14)
    assert roll == pytest.approx(-ARM_M * b * w * w, rel=1e-12)  # rotor 4 (left) lost
    assert pitch == pytest.approx(0.0, abs=1e-15)
    assert yaw == pytest.approx(d * w * w, rel=1e-12)  # rotor 4 (CW) no longer cancels 2


def test_net_rotor_speed_is_not_squared_and_gives_the_gyroscopic_torque():
    """Omega_r = w1 - w2 + w3 - w4 ('+' numbering), and -omega x h_r in FRD: a pitch-up
    rate with net-CCW rotors rolls right, a roll-right rate pitches down."""
    frame = PRESETS["report-plus"]
    speeds = [500.0, 300.0, 450.0, 350.0]
    omega_r = net_rotor_speed_rad_s(speeds, frame)
    assert omega_r == pytest.approx(500.0 - 300.0 + 450.0 - 350.0, rel=1e-15)
    jr = frame.rotor_inertia_kg_m2
    assert rotor_angular_momentum_n_m_s(speeds, frame) == pytest.approx(-jr * omega_r)
    tx, ty, tz = rotor_gyroscopic_torque_n_m((0.0, 0.5, 0.0), speeds, frame)
    assert tx == pytest.approx(jr * 0.5 * omega_r) and tx > 0.0
    assert ty == 0.0 and tz == 0.0
    tx, ty, tz = rotor_gyroscopic_torque_n_m((0.5, 0.0, 0.0), speeds, frame)
    assert ty == pytest.approx(-jr * 0.5 * omega_r) and ty < 0.0
    assert tx == 0.0 and tz == 0.0


def test_rigid_body_applies_the_rotor_gyroscopic_torque():
    """The body's angular acceleration with the rotors' momentum minus that without it
    is I^-1 times the gyroscopic torque."""
    frame = PRESETS["report"]
    body = RigidBody(frame.mass_kg, frame.inertia_kg_m2, gravity_m_s2=9.81)
    speeds = [600.0, 620.0, 400.0, 380.0]
    rates = (0.3, -0.7, 0.2)
    s = (0.0, 0.0, -5.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0) + rates
    h_r = rotor_angular_momentum_n_m_s(speeds, frame)
    with_rotors = body.derivative(s, 5.0, 0.0, 0.0, 0.0, h_r, 0.0, 0.0, 0.0)[10:13]
    without = body.derivative(s, 5.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[10:13]
    torque = rotor_gyroscopic_torque_n_m(rates, speeds, frame)
    for axis in range(3):
        inertia = frame.inertia_kg_m2[axis][axis]
        assert (with_rotors[axis] - without[axis]) * inertia == pytest.approx(
            torque[axis], rel=1e-9, abs=1e-15)


def test_rotor_wrench_refuses_a_wrong_number_of_speeds():
    with pytest.raises(ValueError, match="rotor_speeds_rad_s needs 4"):
        rotor_wrench([1.0, 2.0, 3.0], PRESETS["report"])
    with pytest.raises(ValueError, match="efficiency needs 4"):
        rotor_wrench([1.0] * 4, PRESETS["report"], efficiency=[1.0])


# The plant's optimised rotor terms against the plain form ----------------------------


def _wrench_close(actual, expected, frame):
    """Thrust to 1e-12 of itself, torques to 1e-12 of thrust x arm."""
    thrust, *torques = expected
    arm = max(math.hypot(*r.position_frd_m[:2]) for r in frame.rotors)
    assert actual[0] == pytest.approx(thrust, rel=1e-12)
    for a, e in zip(actual[1:], torques):
        assert a == pytest.approx(e, abs=1e-12 * thrust * arm)


@pytest.mark.parametrize("name", sorted(PRESETS))
@pytest.mark.parametrize("faulty", [False, True])
def test_plant_rotor_terms_inside_a_step_match_the_plain_wrench(name, faulty):
    """Inside a step the plant evaluates thrust, torques and rotor momentum as
    polynomials of the motor lag factor e = exp(-t/tau), at w(e) = ws + (w0 - ws) e and
    dw/dt = -(w0 - ws) e / tau; they must equal the report's form at those speeds."""
    frame = PRESETS[name]
    plant = Plant(frame, FREE)
    efficiency = None
    if faulty:
        plant.inject_fault(MotorFault(index=2, efficiency=0.4))
        efficiency = [1.0, 1.0, 0.4, 1.0]
    tau = frame.motor_time_constant_s
    rng = random.Random(name)
    for _ in range(50):
        w0, ws = _random_speeds(rng, frame), _random_speeds(rng, frame)
        e = rng.uniform(0.5, 1.0)
        w = [s + (a - s) * e for a, s in zip(w0, ws)]
        w_dot = [-(a - s) * e / tau for a, s in zip(w0, ws)]
        poly = plant._polys(w0, ws)
        thrust, tx, ty, tz, h_r = plant._terms_at(poly, e, 1.0 / tau)
        expected = rotor_wrench(w, frame, rotor_accels_rad_s2=w_dot, efficiency=efficiency)
        _wrench_close((thrust, tx, ty, tz), expected, frame)
        assert h_r == pytest.approx(rotor_angular_momentum_n_m_s(w, frame), rel=1e-12)


@pytest.mark.parametrize("name", ["report", "report-plus", "iris"])
def test_a_plant_step_at_steady_rotor_speeds_applies_the_plain_wrench(name):
    """From rest, with the rotors held at random speeds, the first instants of flight
    accelerate the body by T/m (what the accelerometer reads, drag off) and turn it by
    I^-1 tau."""
    frame = PRESETS[name].with_changes(drag_linear_n_s_m=(0.0, 0.0, 0.0))
    plant = Plant(frame, FREE)
    rng = random.Random(7)
    h = 1e-5
    for _ in range(5):
        speeds = _random_speeds(rng, frame)
        plant.reset(position_ned_m=(0.0, 0.0, -50.0), rotor_speeds_rad_s=speeds)
        plant.step(h, rotor_speed_commands=speeds)
        assert list(plant.rotor_speeds_rad_s) == speeds
        thrust, *torques = rotor_wrench(speeds, frame)
        f_frd = plant.specific_force_frd_m_s2()
        assert f_frd[2] == pytest.approx(-thrust / frame.mass_kg, rel=1e-12)
        rates = plant.body_rates_frd_rad_s
        for axis in range(3):
            accel = torques[axis] / frame.inertia_kg_m2[axis][axis]
            assert rates[axis] / h == pytest.approx(accel, rel=1e-4, abs=1e-6)
