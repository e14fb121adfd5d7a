"""Identification from one 60 s excitation flight with the default sensor noise, for
every preset and for an airframe the flight controller is not told about (mass +40 %,
inertia x1.5, a motor 1.6x slower): the issue's floors.

With the rotor-thrust reference the mass, inertia, motor time constant and drag are
checked; with the mass reference the thrust and torque coefficients, from the same log
without its battery voltage (as the flight controller's own log has it: the estimator
then models the pack's sag). The held-out validation must pass within 1.5x the log's
noise floor. The report airframe's flight also writes the flight controller's own 50 Hz
tlog (RAW_IMU and SERVO_OUTPUT_RAW snapshots, no battery voltage): read by the tlog
reader, it gives the mass and the thrust coefficient within the issue's tlog floor, 5 %.
"""

from __future__ import annotations

import dataclasses

import pytest
from helpers.sysid_flights import (
    CASES,
    FLOORS,
    flown,
    fly_case,
    identify_with_thrust,
    record_flight,
)
from helpers.sysid_flights import rel_error as _rel

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.identify.tlog_reader import read_tlog
from quadsitl.runner import RunConfig, vehicle_config_for
from simulator.airframe import PRESETS
from simulator.environment import WindParams


@pytest.fixture(scope="module")
def folder(tmp_path_factory) -> str:
    return str(tmp_path_factory.mktemp("airframes"))


TLOG_CASE = "report"


def _flight(case: str, folder: str):
    """:func:`fly_case`'s flight; the report airframe's records its tlog too."""
    return fly_case(case, folder, tlog=case == TLOG_CASE)


@pytest.mark.parametrize("case", CASES)
def test_thrust_reference_gives_mass_inertia_motor_lag_and_drag_within_the_floors(
        case, folder):
    record, truth, base = _flight(case, folder)
    ident = identify_with_thrust(record, truth, base)
    assert _rel(ident.mass_kg.value, truth.mass_kg) <= FLOORS["mass"]
    for k in range(3):
        assert _rel(ident.inertia_kg_m2[k].value, truth.inertia_kg_m2[k][k]) <= FLOORS["inertia"]
        assert _rel(ident.drag_linear_n_s_m[k], truth.drag_linear_n_s_m[k]) <= FLOORS["drag"]
    assert _rel(ident.motor_time_constant_s.value, truth.motor_time_constant_s) <= FLOORS["tau"]
    assert ident.validation.passed, ident.validation.message
    assert max(ident.validation.ratios.values()) <= 1.5


@pytest.mark.parametrize("case", CASES)
def test_mass_reference_gives_thrust_and_torque_coefficients_within_the_floors(case, folder):
    record, truth, base = _flight(case, folder)
    record = dataclasses.replace(record, battery_v=None)
    ident = identify(record, Reference(vehicle_config_for(base), mass_kg=truth.mass_kg),
                     base_airframe=base)
    assert _rel(ident.thrust_coeff_n_s2, truth.thrust_coeff_n_s2) <= FLOORS["thrust"]
    assert _rel(ident.torque_coeff_n_m_s2, truth.torque_coeff_n_m_s2) <= FLOORS["thrust"]
    assert ident.validation.passed, ident.validation.message


def test_a_steady_wind_is_fitted_with_the_drag_not_mistaken_for_it():
    truth = PRESETS["report"]
    wind = WindParams(mean_wind_ned_m_s=(2.0, 2.0, 0.0))
    record = record_flight(cfg=RunConfig(airframe="report", wind=wind, seed=4))
    ident = identify(record, Reference(vehicle_config_for(truth), mass_kg=truth.mass_kg),
                     base_airframe=truth)
    for k in range(3):
        assert _rel(ident.drag_linear_n_s_m[k], truth.drag_linear_n_s_m[k]) <= FLOORS["drag"]
    assert any("wind of 2." in note or "wind of 3." in note for note in ident.notes)
    assert ident.validation.passed, ident.validation.message


def test_a_50_hz_tlog_gives_mass_and_thrust_coefficient_within_5_percent(folder):
    record = read_tlog(flown(TLOG_CASE, folder, tlog=True).tlog)
    af = PRESETS[TLOG_CASE]
    vehicle = vehicle_config_for(af)
    t_max = af.thrust_coeff_n_s2 * af.rotor_speed_max_rad_s**2
    by_thrust = identify(record, Reference(vehicle, max_thrust_per_rotor_n=t_max),
                         base_airframe=af)
    by_mass = identify(record, Reference(vehicle, mass_kg=af.mass_kg), base_airframe=af)
    assert by_thrust.mass_kg.value == pytest.approx(af.mass_kg, rel=0.05)
    assert by_mass.thrust_coeff_n_s2 == pytest.approx(af.thrust_coeff_n_s2, rel=0.05)
