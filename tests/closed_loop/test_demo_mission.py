"""The demo mission's run folder: its altitude metrics measure the 5 m step, not the
take-off, and its two simulated times add up to the plant's."""

from __future__ import annotations

import json

import pytest

from quadbase.scenario import load_scenario
from quadsitl.flight import fly_to_folder
from quadsitl.runner import RunConfig


@pytest.fixture(scope="module")
def mission(tmp_path_factory):
    out = tmp_path_factory.mktemp("demo-mission")
    fly_to_folder("demo-mission", RunConfig(gains="default"), out)
    return out, json.loads((out / "metrics.json").read_text())


def test_altitude_metrics_measure_the_step_to_5_m(mission):
    _, m = mission
    for channels in ("channels", "channels_true"):
        alt = m[channels]["altitude"]
        assert alt["t_step_s"] == pytest.approx(8.0)
        assert alt["step_size"] == pytest.approx(2.5, abs=0.05)  # 2.5 -> 5 m
        assert alt["settling_time_s"] < 10.0  # the report's bound for its 5 m step


def test_scenario_time_and_warm_up_are_both_in_metrics(mission):
    _, m = mission
    assert m["sim_time_s"] == pytest.approx(load_scenario("demo-mission").duration_s)
    assert m["warmup_sim_s"] == pytest.approx(RunConfig().warmup_s)


def test_every_plot_is_written(mission):
    out, _ = mission
    for name in ("altitude.png", "attitude.png", "motors.png", "trajectory_3d.png"):
        assert (out / name).stat().st_size > 1000
