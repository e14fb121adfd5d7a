"""Identification from the shipped ``sysid`` scenario (the flight controller's SYSTEMID
mode: chirps and doublets on every axis and the collective around a hover), logged
without the battery voltage as the flight controller's own log is: the issue's floors
with the thrust reference, and the held-out validation."""

from __future__ import annotations

import dataclasses

import pytest
from helpers.sysid_flights import record_flight

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.runner import RunConfig, vehicle_config_for
from simulator.airframe import PRESETS


@pytest.mark.parametrize("name", ["report", "quad250"])
def test_the_sysid_scenario_identifies_the_airframe_within_the_floors(name):
    af = PRESETS[name]
    record = dataclasses.replace(record_flight("sysid", RunConfig(airframe=name)),
                                 battery_v=None)
    t_max = af.thrust_coeff_n_s2 * af.rotor_speed_max_rad_s**2
    ident = identify(record, Reference(vehicle_config_for(af), max_thrust_per_rotor_n=t_max),
                     base_airframe=af)
    assert ident.mass_kg.value == pytest.approx(af.mass_kg, rel=0.02)
    for k in range(3):
        assert ident.inertia_kg_m2[k].value == pytest.approx(af.inertia_kg_m2[k][k], rel=0.10)
        assert ident.drag_linear_n_s_m[k] == pytest.approx(af.drag_linear_n_s_m[k], rel=0.20)
    assert ident.motor_time_constant_s.value == pytest.approx(af.motor_time_constant_s,
                                                              rel=0.15)
    assert ident.validation.passed, ident.validation.message
