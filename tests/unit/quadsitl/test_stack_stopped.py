"""What a stopped stack run leaves is read back: the FC's streamed CSV (a torn last row
left out), the stats files as far as they were written (a killed writer's cut JSON is
no stats), and the exit codes said in words."""

from __future__ import annotations

import json

import numpy as np
import pytest

from firmware_py.flight_log import COLUMNS
from firmware_py.onboard_scenario import write_log_csv
from quadbase.scenario import load_scenario
from quadsitl import stack_runner

SCENARIO = load_scenario("hover")


def _work_dir(tmp_path, rows: int, fc_stats: str | None, torn: bool = False):
    cols = {name: np.full(rows, 1.5) for name in COLUMNS}
    cols["time_s"] = np.arange(rows) * 0.004
    write_log_csv(tmp_path / stack_runner.FC_LOG, cols)
    if torn:
        with (tmp_path / stack_runner.FC_LOG).open("a") as fh:
            fh.write("9.99,1.5,1.")
    (tmp_path / stack_runner.SIM_STATS).write_text(json.dumps(
        {"samples_sent": 4321, "sim_time_s": 30.0, "realtime_factor": 20.0, "mode": "lockstep"}))
    if fc_stats is not None:
        (tmp_path / stack_runner.FC_STATS).write_text(fc_stats)
    return tmp_path


def test_a_killed_fc_leaves_its_rows_and_no_stats(tmp_path):
    work = _work_dir(tmp_path, 250, fc_stats=None, torn=True)
    result, extra = stack_runner._stopped(SCENARIO, work, {"sim": 0, "fc": -9}, 7.5)
    assert result is not None
    assert len(result.columns["time_s"]) == 250  # the torn row is not one
    assert result.sim_time_s == pytest.approx(1.0)  # 250 samples of 4 ms
    assert result.wall_time_s == 7.5 and result.cycles is None and result.events == []
    assert extra["timing"].startswith("simulated: the last row")
    assert extra["samples"] == {"sent": 4321, "handled": None, "answered": None}
    assert extra["exit_codes"] == {"sim": 0, "fc": -9}


def test_a_stats_file_cut_by_a_kill_counts_as_none(tmp_path):
    work = _work_dir(tmp_path, 10, fc_stats='{"sensor_handled": 12, "onboard": {"sim_')
    result, extra = stack_runner._stopped(SCENARIO, work, {}, 1.0)
    assert result is not None and extra["samples"]["handled"] is None


def test_a_stopped_fc_gives_its_own_figures(tmp_path):
    onboard = {"sim_time_s": 0.04, "wall_time_s": 0.002, "cycles": 4010,
               "events": [{"t_s": 0.0, "event": "arm"}], "warmup_sim_s": 16.0,
               "warmup_wall_s": 1.0}
    work = _work_dir(tmp_path, 10, fc_stats=json.dumps({"sensor_handled": 4010,
                                                         "actuator_sent": 4010,
                                                         "onboard": onboard}))
    result, extra = stack_runner._stopped(SCENARIO, work, {"sim": 0, "fc": 0}, 99.0)
    assert result is not None
    assert (result.sim_time_s, result.wall_time_s, result.cycles) == (0.04, 0.002, 4010)
    assert result.events == [(0.0, "arm")]
    assert extra["timing"].startswith("scenario, as the flight controller")


def test_no_scenario_rows_is_no_result(tmp_path):
    work = _work_dir(tmp_path, 0, fc_stats=None)
    assert stack_runner._stopped(SCENARIO, work, {}, 1.0)[0] is None
    (work / stack_runner.FC_LOG).unlink()
    assert stack_runner._stopped(SCENARIO, work, {}, 1.0)[0] is None


@pytest.mark.parametrize(("code", "words"), [(-9, "was killed (SIGKILL)"),
                                             (-15, "was killed (SIGTERM)"),
                                             (1, "exited with status 1")])
def test_exit_codes_in_words(code, words):
    assert stack_runner._how(code) == words
