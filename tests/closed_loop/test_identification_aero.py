"""Identification of the shipped ``sysid`` flight of the report airframe flown with the
plant's rotor aerodynamics on (hub force, blade flapping, translational lift:
:mod:`simulator.aerodynamics`): the estimator models the horizontal force as a linear
drag plus a hub force proportional to the summed rotor speed, so what it can recover
is the plant's effective drag in the linearised form, at the hover rotor speed::

    D_eff = D_linear + n_rotors w_hover (c_h + b k_f / R)

(the flapping's in-plane thrust tilt has the hub force's form for small angles).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from helpers.sysid_flights import record_flight

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.runner import RunConfig, vehicle_config_for
from simulator.airframe import PRESETS

AF = PRESETS["report"]
G_M_S2 = 9.80665


def _hover_speed_rad_s(mass_kg: float, b_n_s2: float, n: int) -> float:
    return math.sqrt(mass_kg * G_M_S2 / (n * b_n_s2))


def plant_effective_drag_n_s_m() -> float:
    """The aero plant's horizontal force per air speed at hover [N s/m]."""
    n = len(AF.rotors)
    w = _hover_speed_rad_s(AF.mass_kg, AF.thrust_coeff_n_s2, n)
    per_rotor = AF.hub_force_coeff_n_s2_m + AF.thrust_coeff_n_s2 * AF.flapping_coeff_rad \
        / AF.rotor_radius_m
    return AF.drag_linear_n_s_m[0] + n * w * per_rotor


def fitted_effective_drag_n_s_m(ident, axis: int) -> float:
    """The fit's linear drag plus its hub force at the same hover speed [N s/m]."""
    n = len(AF.rotors)
    w = _hover_speed_rad_s(ident.mass_kg.value, ident.thrust_coeff_n_s2, n)
    hub = ident.hub_force_coeff_n_s2_m.value
    return ident.drag_linear_n_s_m[axis] + n * w * (hub if math.isfinite(hub) else 0.0)


UNMODELLED_AERO = pytest.mark.xfail(strict=True, reason=(
    "the estimator's thrust model has no induced-velocity / translational-lift change "
    "of thrust with climb and edgewise speed: on the aero sysid flight the fit takes "
    "it up in the thrust/mass ratio, the motor lag and the vertical drag (thrust "
    "reference: mass +6.9 %, inertia +5.4 %, motor lag -20 %, vertical drag 4x; mass "
    "reference: thrust coefficient -6.5 %, motor lag -20 %) and the held-out climb "
    "rate misses by 4.6x its noise floor"))


@pytest.fixture(scope="module")
def aero_record():
    return record_flight("sysid", RunConfig(airframe="report", aerodynamics=True))


def _thrust_reference():
    t_max = AF.thrust_coeff_n_s2 * AF.rotor_speed_max_rad_s**2
    return Reference(vehicle_config_for(AF), max_thrust_per_rotor_n=t_max)


@pytest.fixture(scope="module")
def by_thrust(aero_record):
    return identify(aero_record, _thrust_reference(), base_airframe=AF)


@pytest.fixture(scope="module")
def by_mass(aero_record):
    record = dataclasses.replace(aero_record, battery_v=None)
    return identify(record, Reference(vehicle_config_for(AF), mass_kg=AF.mass_kg),
                    base_airframe=AF)


def test_aero_sysid_flight_gives_the_plants_effective_drag(by_thrust, by_mass):
    for ident in (by_thrust, by_mass):
        for k in range(2):
            assert fitted_effective_drag_n_s_m(ident, k) == pytest.approx(
                plant_effective_drag_n_s_m(), rel=0.20)


@UNMODELLED_AERO
def test_aero_sysid_flight_with_the_thrust_reference_meets_the_floors(by_thrust):
    ident = by_thrust
    assert ident.mass_kg.value == pytest.approx(AF.mass_kg, rel=0.02)
    for k in range(3):
        assert ident.inertia_kg_m2[k].value == pytest.approx(AF.inertia_kg_m2[k][k], rel=0.10)
    assert ident.motor_time_constant_s.value == pytest.approx(AF.motor_time_constant_s,
                                                              rel=0.15)
    assert ident.validation.passed, ident.validation.message


@UNMODELLED_AERO
def test_aero_sysid_flight_with_the_mass_reference_meets_the_floors(by_mass):
    ident = by_mass
    assert ident.thrust_coeff_n_s2 == pytest.approx(AF.thrust_coeff_n_s2, rel=0.03)
    assert ident.torque_coeff_n_m_s2 == pytest.approx(AF.torque_coeff_n_m_s2, rel=0.03)
    assert ident.motor_time_constant_s.value == pytest.approx(AF.motor_time_constant_s,
                                                              rel=0.15)
    assert ident.validation.passed, ident.validation.message
