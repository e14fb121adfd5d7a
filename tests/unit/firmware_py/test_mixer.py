"""Mixer: inverse of the rotor physics, rotor signs, thrust model, desaturation, guards."""

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import linprog

from firmware_py.config import RotorConfig, VehicleConfig, quad_plus, quad_x
from firmware_py.mixer import (
    Mixer,
    command_for_relative_thrust,
    effectiveness_matrix,
    relative_thrust,
)

ARM_M = 0.25
T_MAX_N = 7.5
K_M = 0.016
IDLE = 0.05
FIELDS = {"mass_kg": 1.5, "max_thrust_per_rotor_n": T_MAX_N, "yaw_moment_per_thrust_m": K_M,
          "idle_command": IDLE}


def _hexa(**fields):
    rotors = tuple(
        RotorConfig((ARM_M * math.cos(math.radians(a)), ARM_M * math.sin(math.radians(a)), 0.0),
                    1 if i % 2 == 0 else -1)
        for i, a in enumerate(range(30, 390, 60))
    )
    return VehicleConfig(rotors=rotors, **fields)


def _offset_x(**fields):
    """Quad-X with the centre of mass 4 cm behind the rotor centre: unequal hover thrusts."""
    rotors = tuple(
        RotorConfig((r.position_frd_m[0] + 0.04, r.position_frd_m[1], 0.0), r.spin)
        for r in quad_x(ARM_M, **fields).rotors
    )
    return VehicleConfig(rotors=rotors, **fields)


FRAMES = {"x": lambda **f: quad_x(ARM_M, **f), "+": lambda **f: quad_plus(ARM_M, **f),
          "hexa": _hexa, "offset": _offset_x}


def _vehicle(frame, **overrides):
    return FRAMES[frame](**{**FIELDS, **overrides})


def _wrench(vehicle, thrusts_n):
    """(U1, U2, U3, U4) from rotor thrusts by r x F and the reaction torque."""
    total = np.zeros(4)
    for rotor, t in zip(vehicle.rotors, thrusts_n):
        force_frd = np.array([0.0, 0.0, -t])  # thrust points up, body -z
        torque = np.cross(np.array(rotor.position_frd_m), force_frd)
        total += [t, torque[0], torque[1], rotor.spin * vehicle.yaw_moment_per_thrust_m * t]
    return total


def _thrusts_from_commands(vehicle, commands):
    f = vehicle.thrust_model_factor
    return [relative_thrust(c, f) * vehicle.max_thrust_per_rotor_n for c in commands]


@pytest.mark.parametrize("f", [0.0, 0.3, 1.0])
def test_thrust_model_inverse_round_trips(f):
    for c in np.linspace(0.0, 1.0, 21):
        assert command_for_relative_thrust(relative_thrust(c, f), f) == pytest.approx(c, abs=1e-12)


def test_plus_effectiveness_matches_report_table_4_2():
    b = effectiveness_matrix(_vehicle("+"))
    l, k = ARM_M, K_M
    expected = [[1, 1, 1, 1], [0, -l, 0, l], [l, 0, -l, 0], [k, -k, k, -k]]
    np.testing.assert_allclose(b, expected, atol=1e-15)


def test_x_effectiveness_matches_report_table_4_3():
    b = effectiveness_matrix(_vehicle("x"))
    s = ARM_M * math.sin(math.pi / 4)
    # PX4 order: 1 front-right, 2 rear-left, 3 front-left, 4 rear-right.
    expected = [[1, 1, 1, 1], [-s, s, s, -s], [s, -s, s, -s], [K_M, K_M, -K_M, -K_M]]
    np.testing.assert_allclose(b, expected, atol=1e-15)


def _random_thrusts(vehicle, rng, n):
    t_idle = relative_thrust(IDLE, vehicle.thrust_model_factor) * T_MAX_N
    return rng.uniform(t_idle + 0.05, T_MAX_N - 0.05, (n, len(vehicle.rotors)))


def _assert_delivers(vehicle, mixer, demand):
    out = mixer.update(*demand)
    delivered = _wrench(vehicle, _thrusts_from_commands(vehicle, out.commands))
    np.testing.assert_allclose(delivered, demand, rtol=1e-9, atol=1e-12)
    assert _set_flags(out.limits) == []


@pytest.mark.parametrize("f", [0.0, 0.5, 1.0])
@pytest.mark.parametrize("frame", ["x", "+", "offset"])
def test_mixing_inverts_the_rotor_physics(frame, f):
    vehicle = _vehicle(frame, thrust_model_factor=f)
    mixer = Mixer(vehicle)
    for thrusts in _random_thrusts(vehicle, np.random.default_rng(1), 200):
        _assert_delivers(vehicle, mixer, _wrench(vehicle, thrusts))


def test_hexa_delivers_demands_whose_minimum_norm_split_is_feasible():
    vehicle = _vehicle("hexa")
    mixer = Mixer(vehicle)
    b = effectiveness_matrix(vehicle)
    t_idle = relative_thrust(IDLE, 1.0) * T_MAX_N
    checked = 0
    for thrusts in _random_thrusts(vehicle, np.random.default_rng(2), 400):
        demand = _wrench(vehicle, thrusts)
        split = np.linalg.lstsq(b, demand, rcond=None)[0]  # minimum-norm solution
        if np.all((split > t_idle + 1e-9) & (split < T_MAX_N - 1e-9)):
            _assert_delivers(vehicle, mixer, demand)
            checked += 1
    assert checked > 100


def _set_flags(flags):
    return [f.name for f in dataclasses.fields(flags) if getattr(flags, f.name)]


def _hover_and(mixer, vehicle, axis, amount):
    demand = [vehicle.hover_thrust_n, 0.0, 0.0, 0.0]
    demand[axis] = amount
    return np.array(mixer.update(*demand).commands)


@pytest.mark.parametrize("frame", ["x", "+"])
@pytest.mark.parametrize(
    ("axis", "lever"),
    [
        (1, lambda r: -r.position_frd_m[1]),  # roll right: left rotors (y < 0) up
        (2, lambda r: r.position_frd_m[0]),  # pitch up: front rotors (x > 0) up
        (3, lambda r: r.spin),  # yaw right: CCW rotors up
    ],
)
def test_positive_torque_raises_the_expected_rotors(frame, axis, lever):
    vehicle = _vehicle(frame)
    mixer = Mixer(vehicle)
    change = _hover_and(mixer, vehicle, axis, 0.1) - _hover_and(mixer, vehicle, axis, 0.0)
    for rotor, dc in zip(vehicle.rotors, change):
        if abs(lever(rotor)) < 1e-9:
            assert abs(dc) < 1e-9
        else:
            assert math.copysign(1.0, dc) == math.copysign(1.0, lever(rotor))
            assert abs(dc) > 1e-4


def test_plus_frame_roll_uses_rotors_2_and_4_pitch_1_and_3():
    vehicle = _vehicle("+")
    mixer = Mixer(vehicle)
    hover = _hover_and(mixer, vehicle, 1, 0.0)
    roll = _hover_and(mixer, vehicle, 1, 0.1) - hover
    pitch = _hover_and(mixer, vehicle, 2, 0.1) - hover
    assert roll[3] > 0 > roll[1] and roll[0] == pytest.approx(0) == roll[2]  # U2 ~ T4 - T2
    assert pitch[0] > 0 > pitch[2] and pitch[1] == pytest.approx(0) == pitch[3]  # U3 ~ T1 - T3


@pytest.mark.parametrize(("f", "expected"), [(1.0, math.sqrt), (0.0, lambda x: x)])
@pytest.mark.parametrize("frame", ["x", "+"])
def test_hover_gives_equal_commands_from_the_thrust_model(frame, f, expected):
    vehicle = _vehicle(frame, thrust_model_factor=f)
    out = Mixer(vehicle).update(vehicle.hover_thrust_n, 0.0, 0.0, 0.0)
    share = vehicle.hover_thrust_n / (4 * T_MAX_N)
    assert out.commands == pytest.approx([expected(share)] * 4)


def test_huge_roll_at_high_collective_keeps_full_roll_differential():
    vehicle = _vehicle("x")
    out = Mixer(vehicle).update(0.95 * 4 * T_MAX_N, 1000.0, 0.0, 0.0)
    left = [out.commands[1], out.commands[2]]  # rotors 2, 3 (y < 0)
    right = [out.commands[0], out.commands[3]]
    assert left == pytest.approx([1.0, 1.0])
    assert right == pytest.approx([IDLE, IDLE])
    t_idle = relative_thrust(IDLE, 1.0) * T_MAX_N
    max_roll = 2 * (T_MAX_N - t_idle) * ARM_M * math.sin(math.pi / 4)
    assert out.allocated[1] == pytest.approx(max_roll)
    assert _wrench(vehicle, out.thrust_n)[1] == pytest.approx(max_roll)
    assert out.limits.roll_upper and out.limits.thrust_upper
    assert not (out.limits.roll_lower or out.limits.pitch_upper or out.limits.pitch_lower)


def test_saturated_roll_on_offset_frame_is_the_largest_pure_roll():
    vehicle = _vehicle("offset")
    out = Mixer(vehicle).update(vehicle.hover_thrust_n, 1000.0, 0.0, 0.0)
    # Largest roll torque with zero pitch and yaw and every rotor in [idle, max] (an LP).
    b = effectiveness_matrix(vehicle)
    t_idle = relative_thrust(IDLE, 1.0) * T_MAX_N
    best = linprog(-b[1], A_eq=b[2:], b_eq=[0.0, 0.0], bounds=[(t_idle, T_MAX_N)] * 4)
    delivered = _wrench(vehicle, out.thrust_n)
    assert delivered[1] == pytest.approx(-best.fun, rel=1e-9)
    assert delivered[2:] == pytest.approx([0.0, 0.0], abs=1e-12)
    assert out.limits.roll_upper


@pytest.mark.parametrize("frame", ["x", "+"])
@pytest.mark.parametrize(("axis", "name"), [(1, "roll"), (2, "pitch"), (3, "yaw")])
@pytest.mark.parametrize(("sign", "side", "other"), [(1.0, "upper", "lower"),
                                                     (-1.0, "lower", "upper")])
def test_unreachable_torque_flags_its_direction(frame, axis, name, sign, side, other):
    vehicle = _vehicle(frame)
    demand = [vehicle.hover_thrust_n, 0.0, 0.0, 0.0]
    demand[axis] = sign * 1000.0
    out = Mixer(vehicle).update(*demand)
    assert getattr(out.limits, f"{name}_{side}")
    assert not getattr(out.limits, f"{name}_{other}")
    assert math.copysign(1.0, out.allocated[axis]) == sign
    assert math.copysign(1.0, _wrench(vehicle, out.thrust_n)[axis]) == sign


@pytest.mark.parametrize(("u1_n", "flag"), [(1000.0, "thrust_upper"), (-5.0, "thrust_lower")])
def test_unreachable_collective_flags_its_direction(u1_n, flag):
    out = Mixer(_vehicle("x")).update(u1_n, 0.0, 0.0, 0.0)
    assert _set_flags(out.limits) == [flag]


def test_collective_moves_before_roll_is_reduced():
    vehicle = _vehicle("x")
    roll = 0.5 * 2 * T_MAX_N * ARM_M * math.sin(math.pi / 4)  # half the roll authority
    out = Mixer(vehicle).update(0.9 * 4 * T_MAX_N, roll, 0.0, 0.0)
    assert _wrench(vehicle, out.thrust_n)[1] == pytest.approx(roll)
    assert out.limits.thrust_upper
    assert not (out.limits.roll_upper or out.limits.roll_lower)
    assert out.allocated[0] < 0.9 * 4 * T_MAX_N


def test_yaw_is_reduced_before_roll_and_pitch():
    vehicle = _vehicle("x")
    out = Mixer(vehicle).update(vehicle.hover_thrust_n, 0.8, 0.5, 10.0)
    delivered = _wrench(vehicle, out.thrust_n)
    assert delivered[1:3] == pytest.approx([0.8, 0.5])
    assert delivered[0] == pytest.approx(vehicle.hover_thrust_n)
    assert 0.0 < delivered[3] < 10.0
    assert delivered[3] == pytest.approx(out.allocated[3])
    limits = out.limits
    assert limits.yaw_upper and not limits.yaw_lower
    assert not (limits.roll_upper or limits.roll_lower or limits.pitch_upper
                or limits.pitch_lower or limits.thrust_upper or limits.thrust_lower)


def test_thrust_demand_below_idle_gives_idle():
    out = Mixer(_vehicle("x")).update(0.0, 0.0, 0.0, 0.0)
    assert out.commands == pytest.approx([IDLE] * 4)


@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
@pytest.mark.parametrize("index", range(4))
def test_nonfinite_demand_gives_idle_and_flags(bad, index):
    demand = [10.0, 0.1, 0.1, 0.1]
    demand[index] = bad
    out = Mixer(_vehicle("x")).update(*demand)
    assert out.commands == (IDLE,) * 4
    assert not out.input_valid
    assert len(_set_flags(out.limits)) == 8


def test_disarmed_gives_zero_commands():
    mixer = Mixer(_vehicle("x"))
    assert mixer.update(15.0, 0.1, 0.0, 0.0, armed=False).commands == (0.0,) * 4
    assert mixer.disarmed().commands == (0.0,) * 4


def test_geometry_without_yaw_authority_is_rejected():
    rotors = tuple(RotorConfig(r.position_frd_m, 1) for r in _vehicle("x").rotors)
    with pytest.raises(ValueError, match="rotors"):
        Mixer(VehicleConfig(rotors=rotors, **FIELDS))


any_float = st.floats(allow_nan=True, allow_infinity=True)


@settings(max_examples=300)
@given(st.sampled_from(["x", "+", "offset"]), st.sampled_from([0.0, 0.5, 1.0]),
       any_float, any_float, any_float, any_float)
def test_commands_are_finite_and_within_idle_and_one(frame, f, u1, u2, u3, u4):
    out = Mixer(_vehicle(frame, thrust_model_factor=f)).update(u1, u2, u3, u4)
    for c in out.commands:
        assert math.isfinite(c)
        assert IDLE - 1e-12 <= c <= 1.0
    assert all(math.isfinite(v) for v in out.allocated)
