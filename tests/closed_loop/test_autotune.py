"""Autotune on an airframe the default gains were not tuned for: offline (pole placement
and a closed-loop search) and in flight (the AUTOTUNE mode), against the default gains'
figures on the report airframe (README, "Gain sets") within 20 %."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firmware_py.commander_types import FlightMode
from firmware_py.control import GAIN_SETS
from quadbase.metrics import channel_metrics
from quadsitl.autotune import (
    FIGURES,
    TARGETS,
    _Flights,
    _search,
    autotune,
    gain_values,
    min_settling_time_s,
    score,
)
from quadsitl.runner import RunConfig, run_scenario
from simulator.airframe import get_airframe
from tests.helpers.airframes import AUTOTUNE_SCENARIO_TOML, HEAVY_SLOW_TOML

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    path = tmp_path_factory.mktemp("airframe") / "heavy-slow.toml"
    path.write_text(HEAVY_SLOW_TOML)
    return str(path)


def _figures(cfg: RunConfig, axis: str) -> dict:
    target = TARGETS[axis]
    r = run_scenario(target.scenario, cfg)
    m = channel_metrics(r.columns, [target.channel], "est",
                        measure_at_s=r.scenario.measure_at_s)[target.channel]
    return {k: m[k] for k in FIGURES}


def _meets(figures: dict, axis: str) -> bool:
    bounds = TARGETS[axis].bounds()
    return all(figures[k] is not None and figures[k] <= bounds[k] for k in FIGURES)


def test_offline_autotune_meets_the_default_figures_where_the_default_gains_miss(heavy):
    result = autotune(heavy, axes=("roll", "pitch", "yaw"), evaluations_per_axis=8)
    for axis in ("roll", "pitch"):
        assert not _meets(result.axes[axis].before, axis), result.axes[axis].before
    for axis, res in result.axes.items():
        assert _meets(res.after, axis), (axis, res.after)
    assert result.band_violations == 0
    # what it wrote flies the same through RunConfig.params (as fly --params does)
    cfg = RunConfig(airframe=heavy, params=tuple(result.values()))
    assert _meets(_figures(cfg, "roll"), "roll")


def test_the_altitude_settling_target_is_beyond_the_heavy_airframes_thrust(heavy):
    """No controller settles the 5 m step in 1.2 x 1.58 s with thrust-to-weight 1.43:
    full thrust then none enters the 2 % band only after this bound."""
    bound = min_settling_time_s(get_airframe(heavy))
    assert bound > TARGETS["altitude"].bounds()["settling_time_s"]
    # the same bound on the report airframe is below what its default gains reach
    assert min_settling_time_s(get_airframe("report")) < TARGETS["altitude"].settling_time_s


def test_the_search_improves_a_detuned_gain_set():
    detuned = {"ROLL_P": 10.0, "ROLL_I": 3.0, "ROLL_D": 0.05, "ROLL_ANG_P": 3.0}
    flights = _Flights(RunConfig(), GAIN_SETS["default"])
    start_cost = flights.cost("roll", detuned)
    best, cost = _search(flights, "roll", detuned, max_evaluations=12)
    assert cost < 0.5 * start_cost
    assert flights.figures("roll", best)[0]["rise_time_s"] < flights.figures(
        "roll", detuned)[0]["rise_time_s"]


def _fly_autotune(tmp_path, cfg: RunConfig):
    scenario = tmp_path / "autotune.toml"
    scenario.write_text(AUTOTUNE_SCENARIO_TOML)
    box = {}
    result = run_scenario(str(scenario), cfg, built=lambda plant, fc: box.update(fc=fc))
    return result, box["fc"]


def test_the_autotune_mode_retunes_in_its_band_and_meets_the_figures(tmp_path, heavy):
    cfg = RunConfig(airframe=heavy)
    result, fc = _fly_autotune(tmp_path, cfg)
    cols = result.columns
    tilt = max(np.max(np.abs(cols["true_roll_deg"])), np.max(np.abs(cols["true_pitch_deg"])))
    alt = cols["true_altitude_m"]
    assert tilt < math.degrees(fc.autotune.params.tilt_rad)
    assert np.max(np.abs(alt - 5.0)) < fc.autotune.params.height_m
    assert fc.autotune.core.done and fc.commander.mode is FlightMode.AUTOTUNE
    gains = fc.controller.gains
    assert gains.roll != GAIN_SETS["default"].roll
    tuned = replace(cfg, params=tuple(gain_values(gains)))
    for axis in ("roll", "pitch", "yaw"):
        figures = _figures(tuned, axis)
        assert _meets(figures, axis), (axis, figures)
        assert score(figures, TARGETS[axis]) < score(_figures(cfg, axis), TARGETS[axis])


def test_leaving_the_band_aborts_to_alt_hold_with_the_gains_restored(tmp_path, heavy):
    band = ("AUTOTUNE_TILT", math.radians(6.0))  # below the 10 degree twitch
    result, fc = _fly_autotune(tmp_path, RunConfig(airframe=heavy, params=(band,)))
    assert fc.commander.mode is FlightMode.ALT_HOLD
    assert fc.controller.gains == GAIN_SETS["default"]
    assert not fc.autotune.core.done
