"""Identification from the flight controller's own 50 Hz tlog (RAW_IMU and
SERVO_OUTPUT_RAW snapshots, no battery voltage) of a 60 s excitation flight, read by
the tlog reader: the issue's tlog floor, mass and thrust coefficient within 5 %."""

from __future__ import annotations

import pytest
from helpers.sysid_flights import record_tlog_flight

from quadsitl.identify.estimate import identify
from quadsitl.identify.record import Reference
from quadsitl.identify.tlog_reader import read_tlog
from quadsitl.runner import RunConfig, vehicle_config_for
from simulator.airframe import PRESETS


@pytest.fixture(scope="module")
def record(tmp_path_factory):
    path = tmp_path_factory.mktemp("tlog") / "fc.tlog"
    return read_tlog(record_tlog_flight(path, cfg=RunConfig(airframe="report")))


def test_a_50_hz_tlog_gives_mass_and_thrust_coefficient_within_5_percent(record):
    af = PRESETS["report"]
    vehicle = vehicle_config_for(af)
    t_max = af.thrust_coeff_n_s2 * af.rotor_speed_max_rad_s**2
    by_thrust = identify(record, Reference(vehicle, max_thrust_per_rotor_n=t_max),
                         base_airframe=af)
    by_mass = identify(record, Reference(vehicle, mass_kg=af.mass_kg), base_airframe=af)
    assert by_thrust.mass_kg.value == pytest.approx(af.mass_kg, rel=0.05)
    assert by_mass.thrust_coeff_n_s2 == pytest.approx(af.thrust_coeff_n_s2, rel=0.05)
