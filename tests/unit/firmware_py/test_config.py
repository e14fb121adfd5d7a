"""Vehicle configuration: rotor layouts, validation, loading."""

import dataclasses
import math

import pytest

from firmware_py.config import (
    STANDARD_GRAVITY_M_S2,
    RotorConfig,
    VehicleConfig,
    quad_plus,
    quad_x,
)

ARM_M = 0.25
FIELDS = {"mass_kg": 1.5, "max_thrust_per_rotor_n": 7.5, "yaw_moment_per_thrust_m": 0.016}


def _rotor_table(vehicle):
    return [(r.position_frd_m, r.spin) for r in vehicle.rotors]


def test_quad_x_follows_px4_motor_order_and_spins():
    d = ARM_M / math.sqrt(2.0)
    expected = [
        ((d, d, 0.0), 1),  # 1 front-right CCW
        ((-d, -d, 0.0), 1),  # 2 rear-left CCW
        ((d, -d, 0.0), -1),  # 3 front-left CW
        ((-d, d, 0.0), -1),  # 4 rear-right CW
    ]
    for (pos, spin), (exp_pos, exp_spin) in zip(_rotor_table(quad_x(ARM_M, **FIELDS)), expected):
        assert pos == pytest.approx(exp_pos, abs=1e-15)
        assert spin == exp_spin


def test_quad_plus_follows_report_motor_order_and_spins():
    expected = [
        ((ARM_M, 0.0, 0.0), 1),  # 1 front CCW
        ((0.0, ARM_M, 0.0), -1),  # 2 right CW
        ((-ARM_M, 0.0, 0.0), 1),  # 3 rear CCW
        ((0.0, -ARM_M, 0.0), -1),  # 4 left CW
    ]
    for (pos, spin), (exp_pos, exp_spin) in zip(
        _rotor_table(quad_plus(ARM_M, **FIELDS)), expected
    ):
        assert pos == pytest.approx(exp_pos, abs=1e-15)
        assert spin == exp_spin


@pytest.mark.parametrize("builder", [quad_x, quad_plus])
def test_rotors_lie_at_the_arm_length(builder):
    for rotor in builder(ARM_M, **FIELDS).rotors:
        assert math.hypot(*rotor.position_frd_m) == pytest.approx(ARM_M)


def test_hover_thrust_is_weight():
    vehicle = quad_x(ARM_M, **FIELDS, gravity_m_s2=9.81)
    assert vehicle.hover_thrust_n == pytest.approx(1.5 * 9.81)


def test_defaults_are_quadratic_thrust_idle_and_standard_gravity():
    vehicle = quad_x(ARM_M, **FIELDS)
    assert vehicle.thrust_model_factor == 1.0
    assert vehicle.idle_command == 0.05
    assert vehicle.gravity_m_s2 == STANDARD_GRAVITY_M_S2


@pytest.mark.parametrize(
    ("name", "value"),
    [
        ("mass_kg", math.nan),
        ("mass_kg", -1.0),
        ("mass_kg", 0.0),
        ("max_thrust_per_rotor_n", math.inf),
        ("max_thrust_per_rotor_n", 0.0),
        ("yaw_moment_per_thrust_m", -0.01),
        ("thrust_model_factor", 1.5),
        ("thrust_model_factor", -0.1),
        ("idle_command", 1.0),
        ("idle_command", math.nan),
        ("gravity_m_s2", 0.0),
        ("rotors", ()),
        ("rotors", ("not a rotor",)),
    ],
)
def test_bad_vehicle_field_raises_naming_it(name, value):
    good = quad_x(ARM_M, **FIELDS)
    with pytest.raises(ValueError, match=name):
        dataclasses.replace(good, **{name: value})


@pytest.mark.parametrize("spin", [0, 2, -2, True, 1.5])
def test_spin_other_than_plus_minus_one_raises(spin):
    with pytest.raises(ValueError, match="spin"):
        RotorConfig((0.1, 0.1, 0.0), spin)


@pytest.mark.parametrize("position", [(0.1, math.nan, 0.0), (0.1, 0.2), (0.1, "a", 0.0)])
def test_bad_rotor_position_raises(position):
    with pytest.raises(ValueError, match="position_frd_m"):
        RotorConfig(position, 1)


def test_bad_arm_length_raises():
    with pytest.raises(ValueError, match="arm_length_m"):
        quad_x(-0.2, **FIELDS)


def test_config_is_frozen():
    vehicle = quad_x(ARM_M, **FIELDS)
    with pytest.raises(dataclasses.FrozenInstanceError):
        vehicle.mass_kg = 2.0  # type: ignore[misc]


def test_every_field_declares_unit_and_doc():
    for cls in (RotorConfig, VehicleConfig):
        for f in dataclasses.fields(cls):
            assert f.metadata["unit"] and f.metadata["doc"], f.name


@pytest.mark.parametrize(("frame", "builder"), [("x", quad_x), ("+", quad_plus)])
def test_dict_with_frame_builds_the_standard_layout(frame, builder):
    data = {"frame": frame, "arm_length_m": ARM_M, **FIELDS}
    assert VehicleConfig.from_dict(data) == builder(ARM_M, **FIELDS)


def test_to_dict_round_trips():
    vehicle = quad_plus(ARM_M, **FIELDS, thrust_model_factor=0.3, idle_command=0.1)
    assert VehicleConfig.from_dict(vehicle.to_dict()) == vehicle


def test_toml_with_explicit_rotors_loads():
    text = """
    mass_kg = 1.2
    max_thrust_per_rotor_n = 6.0
    yaw_moment_per_thrust_m = 0.015
    thrust_model_factor = 0.0

    [[rotors]]
    position_frd_m = [0.2, 0.0, 0.0]
    spin = 1
    [[rotors]]
    position_frd_m = [0.0, 0.2, 0.0]
    spin = -1
    """
    vehicle = VehicleConfig.from_toml(text)
    assert vehicle.mass_kg == 1.2
    assert vehicle.thrust_model_factor == 0.0
    assert vehicle.rotors == (RotorConfig((0.2, 0.0, 0.0), 1), RotorConfig((0.0, 0.2, 0.0), -1))


@pytest.mark.parametrize(
    ("data", "name"),
    [
        ({"frame": "x", "arm_length_m": ARM_M, "mass_kgs": 1.0, **FIELDS}, "mass_kgs"),
        ({"frame": "h", "arm_length_m": ARM_M, **FIELDS}, "frame"),
        ({"frame": "x", **FIELDS}, "arm_length_m"),
        (dict(FIELDS), "rotors"),
        ({"rotors": [{"spin": 1}], **FIELDS}, r"rotors\[0\]"),
        ({"rotors": [{"position_frd_m": [0, 0, 0], "spin": 1, "kv": 2}], **FIELDS},
         r"rotors\[0\]"),
        ({"frame": "+", "arm_length_m": ARM_M, "mass_kg": 1.0}, "max_thrust_per_rotor_n"),
    ],
)
def test_bad_dict_raises_naming_the_key(data, name):
    with pytest.raises(ValueError, match=name):
        VehicleConfig.from_dict(data)
