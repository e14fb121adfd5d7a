"""Identification from the shipped ``sysid`` scenario (the flight controller's SYSTEMID
mode: chirps and doublets on every axis and the collective around a hover, one 60 s
record), for every preset and for an airframe the flight controller is not told about
(mass +40 %, inertia x1.5, a motor 1.6x slower): the issue's floors with either
reference, and the held-out validation within 1.5x the log's noise floor.

With the rotor-thrust reference the mass, inertia, motor time constant and drag are
checked; with the mass reference the thrust and torque coefficients, from the same log
without its battery voltage (as the flight controller's own log has it).
"""

from __future__ import annotations

import dataclasses
import math

import pytest
from helpers.sysid_flights import CASES, FLOORS, fly_case, identify_with_thrust
from helpers.sysid_flights import rel_error as _rel

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.runner import vehicle_config_for


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("airframes"))


@pytest.mark.parametrize("case", CASES)
def test_sysid_flight_with_the_thrust_reference_meets_the_floors(case, folder):
    record, truth, base = fly_case(case, folder, "sysid")
    ident = identify_with_thrust(record, truth, base)
    assert _rel(ident.mass_kg.value, truth.mass_kg) <= FLOORS["mass"]
    for k in range(3):
        assert _rel(ident.inertia_kg_m2[k].value, truth.inertia_kg_m2[k][k]) <= FLOORS["inertia"]
        # identified from the flight, not kept from the base airframe
        assert math.isfinite(ident.drag_1_s[k].std_error)
        assert _rel(ident.drag_linear_n_s_m[k], truth.drag_linear_n_s_m[k]) <= FLOORS["drag"]
    assert _rel(ident.motor_time_constant_s.value, truth.motor_time_constant_s) <= FLOORS["tau"]
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= FLOORS["validation"]


@pytest.mark.parametrize("case", CASES)
def test_sysid_flight_with_the_mass_reference_meets_the_floors(case, folder):
    record, truth, base = fly_case(case, folder, "sysid")
    record = dataclasses.replace(record, battery_v=None)
    ident = identify(record, Reference(vehicle_config_for(base), mass_kg=truth.mass_kg),
                     base_airframe=base)
    assert _rel(ident.thrust_coeff_n_s2, truth.thrust_coeff_n_s2) <= FLOORS["thrust"]
    assert _rel(ident.torque_coeff_n_m_s2, truth.torque_coeff_n_m_s2) <= FLOORS["thrust"]
    for k in range(3):
        assert _rel(ident.inertia_kg_m2[k].value, truth.inertia_kg_m2[k][k]) <= FLOORS["inertia"]
    assert _rel(ident.motor_time_constant_s.value, truth.motor_time_constant_s) <= FLOORS["tau"]
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= FLOORS["validation"]
