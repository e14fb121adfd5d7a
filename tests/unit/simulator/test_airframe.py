"""Airframe presets and TOML loading with clear errors."""

from __future__ import annotations

import math

import pytest
from helpers.airframes import CUSTOM_AIRFRAME_TOML as GOOD

from simulator.airframe import PRESETS, airframe_from_dict, get_airframe, load_airframe


def test_report_airframe_has_thrust_to_weight_two():
    assert PRESETS["report"].thrust_to_weight == pytest.approx(2.0, rel=1e-12)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_can_hover_and_climb(name):
    frame = PRESETS[name]
    assert 1.5 <= frame.thrust_to_weight <= 5.0
    assert frame.hover_rotor_speed_rad_s < frame.rotor_speed_max_rad_s


def test_iris_is_about_one_and_a_half_kilograms():
    assert PRESETS["iris"].mass_kg == pytest.approx(1.5)


def test_loads_a_custom_airframe_from_toml(tmp_path):
    path = tmp_path / "custom.toml"
    path.write_text(GOOD)
    frame = load_airframe(path)
    assert frame.mass_kg == 1.2
    assert frame.inertia_kg_m2[1][1] == 0.013
    assert frame.frame == "x" and len(frame.rotors) == 4
    assert frame.battery.cells == 4
    assert get_airframe(str(path)) == frame


def _data():
    from simulator.airframe import tomllib

    return tomllib.loads(GOOD)


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda d: d.pop("mass_kg"), "missing.*mass_kg"),
        (lambda d: d.update(mass_kg=-1.0), "'mass_kg' must be positive"),
        (lambda d: d.update(thrust_coeff_n_s2=math.nan), "'thrust_coeff_n_s2' must be finite"),
        (lambda d: d.update(rotor_speed_max_rad_s=math.inf), "'rotor_speed_max_rad_s'"),
        (lambda d: d.update(inertia_kg_m2=[0.01, -0.01, 0.02]), "inertia_kg_m2"),
        (lambda d: d.update(drag_linear_n_s_m=[0.1, -0.1, 0.1]), "drag_linear_n_s_m\\[1\\]"),
        (lambda d: d.update(mass=1.0), "unknown airframe field"),
        (lambda d: d.update(frame="h"), "'frame' must be 'x' or '\\+'"),
        (lambda d: d["battery"].update(cells=0), "battery.cells"),
        (lambda d: d.update(mass_kg="heavy"), "'mass_kg' must be a number"),
    ],
)
def test_bad_airframe_fields_are_named_in_the_error(change, message):
    data = _data()
    change(data)
    with pytest.raises(ValueError, match=message):
        airframe_from_dict(data)


def test_toml_error_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text(GOOD.replace("mass_kg = 1.2", "mass_kg = -3"))
    with pytest.raises(ValueError, match="broken.toml.*mass_kg"):
        load_airframe(path)


def test_unknown_airframe_name_lists_the_presets():
    with pytest.raises(ValueError, match="iris"):
        get_airframe("no-such-frame")
