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
from functools import cache
from pathlib import Path

import pytest
from helpers.sysid_flights import record_flight, unseen_airframe, unseen_run_config

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.runner import RunConfig, vehicle_config_for
from simulator.airframe import PRESETS

CASES = ["report", "report-plus", "quad250", "iris", "report-unseen"]
FLOORS = {"mass": 0.02, "thrust": 0.03, "inertia": 0.10, "tau": 0.15, "drag": 0.20,
          "validation": 1.5}


@cache
def _flown(case: str, folder: str):
    """(record, true airframe, base airframe) of one ``sysid`` flight."""
    if case.endswith("-unseen"):
        base = case.removesuffix("-unseen")
        truth = unseen_airframe(base)
        cfg = unseen_run_config(Path(folder), truth, told=base)
        return record_flight("sysid", cfg), truth, PRESETS[base]
    return record_flight("sysid", RunConfig(airframe=case)), PRESETS[case], PRESETS[case]


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("airframes"))


def _rel(value: float, truth: float) -> float:
    return abs(value / truth - 1.0)


@pytest.mark.parametrize("case", CASES)
def test_sysid_flight_with_the_thrust_reference_meets_the_floors(case, folder):
    record, truth, base = _flown(case, folder)
    t_max = truth.thrust_coeff_n_s2 * truth.rotor_speed_max_rad_s**2
    ident = identify(record, Reference(vehicle_config_for(base), max_thrust_per_rotor_n=t_max),
                     base_airframe=base)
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
    record, truth, base = _flown(case, folder)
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
