"""The report's steps flown in process with the plant's aerodynamics option on, on every
preset (default gains): the vehicle still hovers, reaches and holds the 5 m step and
follows the 12 degree steps, against the option's larger drag, the flapping moments and
the translational lift; and the option changes a forward flight (it is no no-op)."""

from __future__ import annotations

import numpy as np
import pytest
from helpers.flight_pool import fly_each

from quadsitl.runner import RunConfig, run_scenario
from simulator.airframe import PRESETS

pytestmark = pytest.mark.slow

AIRFRAMES = sorted(PRESETS)
STEPS = ("report-altitude-step", "report-roll-step", "report-pitch-step", "report-yaw-step")
ANGLE_STEP_DEG = 12.0
ANGLE_HELD = (3.5, 5.0)  # the later half of the 2-5 s angle hold [s]
ANGLE_TOL_DEG = 1.0
HOVER_ALT_M = 1.0  # the angle steps hold this altitude
HOVER_TOL_M = 0.1
ALT_STEP_M = 5.0
ALT_SETTLED_S = 15.0  # the 5 m step: judged from here to the end (20 s)
ALT_TOL_M = 0.15

_FLIGHTS: dict[tuple[str, str, bool], dict[str, np.ndarray]] = {}


def _fly_key(key: tuple[str, str, bool]) -> dict[str, np.ndarray]:
    scenario, airframe, aero = key
    cfg = RunConfig(gains="default", airframe=airframe, aerodynamics=aero)
    return run_scenario(scenario, cfg).columns


def _columns(scenario: str, airframe: str, aero: bool = True) -> dict[str, np.ndarray]:
    if not _FLIGHTS:
        keys = [(sc, af, True) for sc in STEPS for af in AIRFRAMES]
        keys.append(("report-pitch-step", "report", False))
        _FLIGHTS.update(fly_each(keys, _fly_key))
    return _FLIGHTS[scenario, airframe, aero]


def _window(c, t0_s, t1_s):
    t = c["time_s"]
    return (t >= t0_s) & (t < t1_s)


@pytest.mark.parametrize("airframe", AIRFRAMES)
def test_the_altitude_step_is_reached_and_held_with_aerodynamics(airframe):
    c = _columns("report-altitude-step", airframe)
    alt = c["true_altitude_m"][_window(c, ALT_SETTLED_S, np.inf)]
    assert np.abs(alt - ALT_STEP_M).max() <= ALT_TOL_M
    assert c["true_altitude_m"].max() <= ALT_STEP_M * 1.1  # no big overshoot


@pytest.mark.parametrize("airframe", AIRFRAMES)
@pytest.mark.parametrize("channel", ["roll", "pitch", "yaw"])
def test_the_12_degree_steps_are_followed_at_hover_with_aerodynamics(airframe, channel):
    c = _columns(f"report-{channel}-step", airframe)
    held = float(np.mean(c[f"true_{channel}_deg"][_window(c, *ANGLE_HELD)]))
    assert abs(held - ANGLE_STEP_DEG) <= ANGLE_TOL_DEG
    in_air = _window(c, 0.5, np.inf)
    assert np.abs(c["true_altitude_m"][in_air] - HOVER_ALT_M).max() <= HOVER_TOL_M
    assert c["armed"].all()


def test_the_option_changes_a_forward_flight():
    """A 12 degree pitch holds the vehicle accelerating backwards for 3 s: the hub
    forces and the flapping tilt slow it, so it travels markedly less far."""
    t_end_s = 5.0
    travelled = []
    for aero in (False, True):
        c = _columns("report-pitch-step", "report", aero)
        i = int(np.searchsorted(c["time_s"], t_end_s))
        travelled.append(abs(float(c["north_m"][i] - c["north_m"][0])))
    off, on = travelled
    assert off > 3.0
    assert on < 0.9 * off
