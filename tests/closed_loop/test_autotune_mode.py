"""The AUTOTUNE flight mode on an airframe the default gains were not tuned for: its
safety band, the default gains' figures on the report airframe (README, "Gain sets")
within 20 % after it, and the abort that restores the gains."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from firmware_py.commander_types import FlightMode
from firmware_py.control import GAIN_SETS
from quadsitl.autotune import (
    TARGETS,
    gain_values,
    meets,
    score,
    step_figures,
)
from quadsitl.runner import RunConfig, run_scenario
from tests.helpers.airframes import (
    AUTOTUNE_SCENARIO_TOML,
    heavy_sized_airframe,
    heavy_slow_airframe,
)

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    return heavy_slow_airframe(tmp_path_factory.mktemp("airframe"))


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
        figures = step_figures(tuned, axis)
        assert meets(figures, axis), (axis, figures)
        assert score(figures, TARGETS[axis]) < score(step_figures(cfg, axis), TARGETS[axis])


def test_autotune_in_flight_meets_every_figure_when_the_thrust_allows(tmp_path):
    """Mass +40 %, inertia x1.5, 80 ms motors sized for the weight (thrust-to-weight 2):
    after the mode, the 5 m step and the three attitude steps are within 20 % of the
    default gains' figures on report; the default gains miss the altitude overshoot."""
    cfg = RunConfig(airframe=heavy_sized_airframe(tmp_path))
    result, fc = _fly_autotune(tmp_path, cfg)
    assert fc.autotune.core.done and fc.commander.mode is FlightMode.AUTOTUNE
    assert np.max(np.abs(result.columns["true_altitude_m"] - 5.0)) < fc.autotune.params.height_m
    assert not meets(step_figures(cfg, "altitude"), "altitude")
    tuned = replace(cfg, params=tuple(gain_values(fc.controller.gains)))
    for axis in ("roll", "pitch", "yaw", "altitude"):
        figures = step_figures(tuned, axis)
        assert meets(figures, axis), (axis, figures)


def test_leaving_the_band_aborts_to_alt_hold_with_the_gains_restored(tmp_path, heavy):
    band = ("AUTOTUNE_TILT", math.radians(6.0))  # below the 10 degree twitch
    result, fc = _fly_autotune(tmp_path, RunConfig(airframe=heavy, params=(band,)))
    assert fc.commander.mode is FlightMode.ALT_HOLD
    assert fc.controller.gains == GAIN_SETS["default"]
    assert not fc.autotune.core.done
