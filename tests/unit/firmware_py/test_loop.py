"""The flight controller's cycle in closed loop: mode set-points behave as a pilot
expects (a landing keeps the heading it started with; GUIDED entered in the air holds
unless it was given somewhere to go)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firmware_py.build import build_flight_controller
from firmware_py.commander import FlightMode
from firmware_py.control import Setpoint
from quadbase.scenario import parse_scenario
from quadsitl.runner import LockstepLoop, RunConfig, run_scenario
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe
from simulator.build import build_plant

TAKEOFF_YAW_LAND = """
name = "takeoff-yaw-land"
duration_s = 20.0
input = "setpoint"
[channels.altitude]
points = [[0.0, 2.0]]
[channels.yaw]
points = [[0.0, 30.0]]
[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = 0.1
action = "takeoff"
altitude_m = 2.0
[[events]]
t_s = 5.0
action = "mode"
name = "guided"
[[events]]
t_s = 10.0
action = "land"
"""


def test_land_keeps_the_heading_it_started_with():
    """Take off (heading held at 0), turn to 30 degrees in GUIDED, land: the landing
    keeps 30 degrees, it does not swing back to the take-off heading."""
    c = run_scenario(parse_scenario(TAKEOFF_YAW_LAND), RunConfig()).columns
    turned = (c["time_s"] > 8.0) & (c["time_s"] < 10.0)
    landing = c["time_s"] > 10.0
    assert np.abs(c["true_yaw_deg"][turned] - 30.0).max() < 2.0
    assert np.abs(c["true_yaw_deg"][landing] - 30.0).max() < 2.0
    assert c["true_altitude_m"][-1] < 0.05


class _Flight:
    """The report airframe and the flight controller in closed loop, in process."""

    def __init__(self) -> None:
        cfg = RunConfig()
        airframe = get_airframe("report")
        self.plant = build_plant(airframe)
        self.fc = build_flight_controller(
            vehicle_config_for(airframe), cfg.gains,
            mag_declination_deg=self.plant.sensors.config.mag.declination_deg)
        self.loop = LockstepLoop(self.plant, self.fc, cfg)

    def run(self, seconds: float) -> list[float]:
        """Fly ``seconds``; the true altitudes [m] of every cycle."""
        out = []
        for _ in range(round(seconds * 250)):
            self.loop.cycle(self.loop.sample_time_us())
            out.append(-self.plant.position_ned_m[2])
        return out

    def take_off(self, altitude_m: float) -> None:
        self.run(8.0)  # the estimator converges
        assert self.fc.arm().accepted
        assert self.fc.takeoff(altitude_m).accepted
        self.run(6.0)


def test_guided_entered_in_the_air_holds_the_altitude_not_an_old_set_point():
    """Take off to 2 m (ALT_HOLD after it), switch to GUIDED without a set-point: the
    vehicle stays at 2 m (the initial guided set-point, 0 m, would land it)."""
    f = _Flight()
    f.take_off(2.0)
    assert f.fc.set_mode(FlightMode.GUIDED).accepted
    held = f.run(5.0)
    assert max(abs(h - 2.0) for h in held) < 0.15


def test_a_set_point_given_before_entering_guided_is_flown():
    f = _Flight()
    f.take_off(2.0)
    f.fc.set_guided(Setpoint(altitude_m=f.fc.altitude.altitude_m + 1.5))
    assert f.fc.set_mode(FlightMode.GUIDED).accepted
    assert abs(f.run(6.0)[-1] - 3.5) < 0.15


def test_guided_as_the_take_off_hold_mode_holds_the_take_off_target():
    f = _Flight()
    f.fc.commander.params = replace(f.fc.commander.params, hold_mode=FlightMode.GUIDED)
    f.take_off(2.0)
    assert f.fc.commander.mode is FlightMode.GUIDED
    assert max(abs(h - 2.0) for h in f.run(4.0)) < 0.15


@pytest.mark.parametrize("field", ["altitude_m", "roll_rad", "yaw_rad"])
def test_a_non_finite_guided_set_point_is_refused(field):
    f = _Flight()
    before = f.fc.guided
    with pytest.raises(ValueError, match=f"{field} must be finite"):
        f.fc.set_guided(replace(Setpoint(), **{field: math.nan}))
    assert f.fc.guided is before
