"""An in-process run stopped by SIGINT or SIGTERM (a KeyboardInterrupt in its loop)
hands back what was flown, and ``fly_to_folder`` writes it as a partial run folder."""

from __future__ import annotations

import json

import pytest

import quadsitl.flight as flight
from quadbase.plots import read_timeseries_csv
from quadsitl.runner import Interrupted, RunConfig, RunStoppedError, run_scenario

CFG = RunConfig()
STOP_AFTER = 500  # scenario samples (2 s at 250 Hz)


def _stopper(after: int, exc: BaseException):
    """An ``observe`` hook that raises ``exc`` at scenario sample ``after``, as a signal
    handler raises in whatever the loop runs."""
    seen = [0]

    def observe(plant, fc, sample):
        seen[0] += 1
        if seen[0] == after:
            raise exc

    return observe


@pytest.mark.parametrize(("exc", "name"), [(KeyboardInterrupt(), "SIGINT"),
                                           (Interrupted("SIGTERM"), "SIGTERM")])
def test_an_interrupt_hands_back_the_rows_flown_so_far(exc, name):
    with pytest.raises(RunStoppedError) as info:
        run_scenario("hover", CFG, observe=_stopper(STOP_AFTER, exc))
    stopped = info.value
    assert stopped.interrupted == name and stopped.reason == f"interrupted ({name})"
    assert stopped.partial is not None
    t = stopped.partial.columns["time_s"]
    assert len(t) == STOP_AFTER
    assert t[-1] == pytest.approx((STOP_AFTER - 1) * 0.004)
    assert stopped.partial.sim_time_s == pytest.approx(STOP_AFTER * 0.004)
    alt = stopped.partial.columns["true_altitude_m"]
    assert abs(alt[-1] - 2.0) < 0.2  # it was hovering at 2 m when stopped


def test_the_partial_folder_says_interrupted_and_holds_the_rows(tmp_path, monkeypatch):
    def interrupted_run(scenario, cfg):
        return run_scenario(scenario, cfg, observe=_stopper(STOP_AFTER, Interrupted("SIGTERM")))

    monkeypatch.setattr(flight, "run_scenario", interrupted_run)
    with pytest.raises(RunStoppedError) as info:
        flight.fly_to_folder("hover", CFG, tmp_path)
    metrics = json.loads((tmp_path / "metrics.json").read_text())
    assert info.value.metrics == metrics
    assert metrics["complete"] is False and metrics["interrupted"] == "SIGTERM"
    assert metrics["error"] == "interrupted (SIGTERM)"
    assert metrics["sim_time_s"] == pytest.approx(STOP_AFTER * 0.004)
    cols = read_timeseries_csv(tmp_path / "timeseries.csv")
    assert len(cols["time_s"]) == STOP_AFTER and "est_altitude_m" in cols
    assert (tmp_path / "altitude.png").stat().st_size > 1000


def test_a_complete_run_says_so(tmp_path):
    metrics = flight.fly_to_folder("hover", CFG, tmp_path)
    assert metrics["complete"] is True
    assert json.loads((tmp_path / "metrics.json").read_text())["complete"] is True
