"""The flight controller's cycle in closed loop: mode set-points behave as a pilot
expects (a landing keeps the heading it started with)."""

from __future__ import annotations

import numpy as np

from quadsitl.runner import RunConfig, run_scenario
from quadsitl.scenario import parse_scenario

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
