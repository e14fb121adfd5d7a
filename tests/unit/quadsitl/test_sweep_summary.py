"""A sweep's summary: its statistics against known inputs, degenerate sweeps, the files
it writes, and the command each worst case is re-flown with."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from quadsitl.sweep.case import reproduce_command
from quadsitl.sweep.stats import level_effect, metric_stats, rank_correlation, wilson_interval
from quadsitl.sweep.summary import (
    build_summary,
    case_inputs,
    commanded_channels,
    key_metrics,
    metric_label,
    summarize,
    swept_parameters,
    worst_cases,
)

ALT = "metric.altitude."


def _row(index, *, scenario="report-altitude-step", mass_scale=1.0, seed=0, status="ok",
         error="", passed=True, **metrics):
    row = {"case_id": f"{index:016x}", "index": index, "scenario": scenario, "gains": "report",
           "seed": seed, "mass_scale": mass_scale, "status": status, "error": error,
           "passed": passed, "sim_time_s": 20.0, "wall_time_s": 1.5, "worker": "w0"}
    row.update({ALT + k: v for k, v in metrics.items()})
    return row


def _step_rows(n=40, seed=1):
    """Rows whose rise time grows with the mass scale; overshoot is noise."""
    rng = np.random.default_rng(seed)
    masses = np.linspace(0.8, 1.3, n)
    return [_row(i, mass_scale=float(m), seed=i, rise_time_s=1.2 * m,
                 overshoot_pct=float(rng.uniform(0, 5)), settling_time_s=4.0 + m,
                 steady_state_error=0.01) for i, m in enumerate(masses)]


def _strict_json(path):
    def refuse(name):
        raise ValueError(f"non-standard JSON constant {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


# --- statistics against known inputs ----------------------------------------------------

@pytest.mark.parametrize(("k", "n", "expected"), [
    (0, 10, (0.0, 0.2775)),      # z^2 / (n + z^2) with z = 1.96
    (10, 10, (0.7225, 1.0)),
    (5, 10, (0.2366, 0.7634)),
])
def test_wilson_interval_matches_the_closed_form(k, n, expected):
    lo, hi = wilson_interval(k, n)
    assert lo == pytest.approx(expected[0], abs=1e-4)
    assert hi == pytest.approx(expected[1], abs=1e-4)


def test_wilson_interval_of_no_cases_is_undefined_and_bad_counts_are_refused():
    assert wilson_interval(0, 0) is None
    with pytest.raises(ValueError, match="successes"):
        wilson_interval(11, 10)


def test_mean_interval_covers_the_true_mean_of_normal_samples_at_its_level():
    rng = np.random.default_rng(7)
    trials = 400
    covered = 0
    for _ in range(trials):
        lo, hi = metric_stats(list(rng.normal(3.0, 0.5, 20)))["ci"]
        covered += lo <= 3.0 <= hi
    # 95 % nominal; 400 trials give a binomial standard deviation of about 1.1 %
    assert 0.92 <= covered / trials <= 0.98


def test_metric_statistics_of_a_known_sample():
    s = metric_stats([float(v) for v in range(101)] + [None, math.nan])
    assert (s["count"], s["missing"]) == (101, 2)
    assert (s["min"], s["p5"], s["p50"], s["p95"], s["max"]) == (0.0, 5.0, 50.0, 95.0, 100.0)
    assert s["mean"] == pytest.approx(50.0)
    assert s["std"] == pytest.approx(np.std(np.arange(101.0), ddof=1))
    assert s["ci"][0] < 50.0 < s["ci"][1]


@pytest.mark.parametrize(("values", "count", "mean"), [
    ([2.5], 1, 2.5), ([None, math.nan, "n/a"], 0, None), ([], 0, None)])
def test_too_few_values_give_no_interval(values, count, mean):
    s = metric_stats(values)
    assert (s["count"], s["mean"], s["ci"], s["std"]) == (count, mean, None, None)


def test_a_metric_monotone_in_a_parameter_has_rank_correlation_one():
    x = list(np.linspace(0.5, 2.0, 12))
    assert rank_correlation(x, [v**3 for v in x])["rho"] == pytest.approx(1.0)
    assert rank_correlation(x, [math.exp(-v) for v in x])["rho"] == pytest.approx(-1.0)


def test_rank_correlation_is_undefined_for_constants_and_too_few_cases():
    assert rank_correlation([1.0] * 10, list(range(10))) is None
    assert rank_correlation(list(range(10)), [4.0] * 10) is None
    assert rank_correlation([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) is None


def test_named_levels_that_separate_the_cases_explain_the_between_level_rank_variance():
    levels = ["report", "default"] * 20
    metric = [10.0 + i * 0.01 if lv == "report" else 1.0 + i * 0.01
              for i, lv in enumerate(levels)]
    result = level_effect(levels, metric)
    # ranks 1..20 and 21..40: the between-level share of the rank variance is
    # 20 * 2 * 10^2 / (40 * (40^2 - 1) / 12) = 0.75
    assert result["epsilon2"] == pytest.approx(0.75, abs=1e-3) and result["p"] < 1e-6
    assert result["medians"]["report"] > result["medians"]["default"]


def test_levels_that_do_not_matter_have_no_effect():
    rng = np.random.default_rng(3)
    result = level_effect(["a", "b"] * 100, list(rng.normal(0.0, 1.0, 200)))
    assert result["epsilon2"] < 0.05 and result["p"] > 0.01


# --- rows --------------------------------------------------------------------------------

def test_inputs_of_a_row_are_its_keys_that_are_not_metrics_or_bookkeeping():
    row = _row(3, mass_scale=1.2, rise_time_s=1.0)
    assert case_inputs(row) == {"scenario": "report-altitude-step", "gains": "report",
                                "seed": 0, "mass_scale": 1.2}


def test_swept_parameters_come_from_the_spec_else_from_the_inputs_that_vary():
    rows = _step_rows(6)
    assert swept_parameters(rows) == ("seed", "mass_scale")
    spec = SimpleNamespace(name="s", spec_hash="ab", swept=("mass_scale",))
    assert swept_parameters(rows, spec) == ("mass_scale",)


def test_key_metrics_are_the_step_metrics_of_the_channel_with_a_step():
    rows = [{**r, "metric.roll.steady_state_error": 0.1, "metric.roll.rise_time_s": None}
            for r in _step_rows(6)]
    assert key_metrics(rows) == [ALT + n for n in ("rise_time_s", "overshoot_pct",
                                                   "settling_time_s", "steady_state_error")]


def test_key_metrics_of_a_trajectory_are_its_channels_tracking_and_of_a_hold_its_errors():
    both = [{"metric.altitude.overshoot_pct": 3.0, "metric.altitude.tracking_rms": 0.3,
             "metric.yaw.rise_time_s": 1.0, "metric.yaw.tracking_rms": 2.0,
             "metric.yaw_true.tracking_rms": 2.1, "status": "ok"}]
    assert key_metrics(both) == ["metric.altitude.tracking_rms", "metric.yaw.tracking_rms"]
    hold = [{"metric.altitude.rise_time_s": math.nan, "metric.altitude.tracking_rms": 0.02,
             "metric.altitude.steady_state_error": 0.01, "status": "ok"}]
    assert key_metrics(hold) == ["metric.altitude.tracking_rms",
                                 "metric.altitude.steady_state_error"]


@pytest.mark.parametrize(("scenario", "channels"), [
    ("hover", ()), ("report-altitude-step", ("altitude",)), ("report-roll-step", ("roll",)),
    ("report-trajectory", ("altitude", "roll", "pitch", "yaw")), ("no-such-scenario", None)])
def test_the_commanded_channels_are_those_whose_set_point_the_scenario_changes(scenario,
                                                                               channels):
    assert commanded_channels(scenario) == channels


def test_an_initial_offset_of_a_held_channel_is_not_its_step():
    # a heavier vehicle starting in hover sags: its altitude metrics see an initial step
    rows = [{"metric.altitude.overshoot_pct": 2.0, "metric.altitude.rise_time_s": 0.3,
             "metric.roll.overshoot_pct": 1.0, "metric.roll.rise_time_s": 0.15,
             "metric.roll.settling_time_s": 0.5, "status": "ok"}]
    assert key_metrics(rows, commanded_channels("report-roll-step")) == [
        "metric.roll.rise_time_s", "metric.roll.overshoot_pct", "metric.roll.settling_time_s"]


def test_a_direction_gets_no_rank_correlation():
    rows = [{**r, "wind_dir_deg": 10.0 * i} for i, r in enumerate(_step_rows(20))]
    sens = build_summary(rows)["groups"][0]["sensitivity"][ALT + "rise_time_s"]
    assert "wind_dir_deg" not in sens and "mass_scale" in sens


def test_units_are_shown_where_the_name_lacks_one():
    assert metric_label(ALT + "steady_state_error") == "altitude.steady_state_error [m]"
    assert metric_label("metric.roll.overshoot_pct") == "roll.overshoot_pct"


# --- worst cases -------------------------------------------------------------------------

def test_worst_cases_are_the_largest_values_with_the_command_that_refies_each():
    rows = _step_rows(10)
    worst = worst_cases(rows, ALT + "rise_time_s", count=3)
    assert [w["index"] for w in worst] == [9, 8, 7]
    for w in worst:
        assert w["command"] == reproduce_command(case_inputs(rows[w["index"]]))
        assert w["value"] == rows[w["index"]][ALT + "rise_time_s"]


def test_a_settling_time_never_reached_ranks_worst():
    rows = _step_rows(6)
    rows[2][ALT + "settling_time_s"] = None
    worst = worst_cases(rows, ALT + "settling_time_s", count=2)
    assert [(w["index"], w["value"]) for w in worst] == [(2, None), (5, 4.0 + 1.3)]


# --- summarize ---------------------------------------------------------------------------

def test_summary_files_are_written_with_statistics_sensitivity_and_plots(tmp_path):
    rows = _step_rows(40)
    rows[5].update(status="failed", error="RuntimeError: take-off refused", passed=None)
    rows[6].update({"passed": False, ALT + "rise_time_s": 9.0})
    spec = SimpleNamespace(name="demo", spec_hash="0123abcd", swept=("mass_scale", "seed"))
    summary = summarize(rows, spec, tmp_path)
    assert _strict_json(tmp_path / "summary.json") == summary
    assert summary["success"]["count"] == 38 and summary["cases"] == 40
    group = summary["groups"][0]
    # statistics and worst cases of the cases that succeeded; the one that missed its
    # acceptance is a failed case
    assert group["metrics"][ALT + "rise_time_s"]["count"] == 38
    assert group["metrics"][ALT + "rise_time_s"]["max"] < 9.0
    assert [w["index"] for w in group["worst"][ALT + "rise_time_s"]][:2] == [39, 38]
    assert [c["index"] for c in summary["failed_cases"]] == [5, 6]
    sens = group["sensitivity"]
    assert sens[ALT + "rise_time_s"]["mass_scale"]["rho"] == pytest.approx(1.0)
    assert abs(sens[ALT + "overshoot_pct"]["mass_scale"]["rho"]) < 0.5
    assert "seed" not in sens[ALT + "rise_time_s"]  # a seed has no order to follow
    text = (tmp_path / "summary.md").read_text()
    assert "38 / 40 = 95.0 %" in text
    assert reproduce_command(case_inputs(rows[5])) in text  # the failed case, re-flyable
    assert sorted(summary["plots"]) == ["plots/report-altitude-step-hist.png",
                                        "plots/report-altitude-step-vs-params.png"]
    for p in summary["plots"]:
        assert (tmp_path / p).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_metrics_are_summarized_per_scenario():
    alt = _step_rows(10)
    roll = [{k: v for k, v in _row(10 + i, scenario="report-roll-step", mass_scale=1.0).items()}
            | {"metric.roll.rise_time_s": 0.2 + 0.01 * i} for i in range(10)]
    summary = build_summary(alt + roll)
    groups = {g["scenario"]: g for g in summary["groups"]}
    assert [g["configuration"] for g in summary["groups"]] == ["", ""]
    assert set(groups) == {"report-altitude-step", "report-roll-step"}
    assert "metric.roll.rise_time_s" not in groups["report-altitude-step"]["metrics"]
    assert groups["report-roll-step"]["metrics"]["metric.roll.rise_time_s"]["mean"] == (
        pytest.approx(0.245))
    assert groups["report-roll-step"]["key_metrics"] == ["metric.roll.rise_time_s"]


def test_each_gain_set_is_summarized_apart_and_success_follows_the_gain_set(tmp_path):
    rows = _step_rows(40)
    for k, r in enumerate(rows[::2]):
        r.update(gains="default", passed=k < 4)  # 4 of the 20 succeed
        r[ALT + "overshoot_pct"] = 1.0
    summary = summarize(rows, None, tmp_path)
    groups = {g["configuration"]: g for g in summary["groups"]}
    assert set(groups) == {"gains default", "gains report"}
    assert groups["gains default"]["metrics"][ALT + "overshoot_pct"]["mean"] == 1.0
    assert groups["gains report"]["success"]["rate"] == 1.0
    assert groups["gains default"]["success"]["rate"] == 0.2
    assert summary["success_sensitivity"]["gains"]["p"] < 1e-4
    assert "gains" not in groups["gains report"]["sensitivity"][ALT + "rise_time_s"]
    text = (tmp_path / "summary.md").read_text()
    assert "## report-altitude-step (gains default)" in text and "## Overview" in text
    assert len(summary["plots"]) == 2  # per scenario, the gain sets in colours


def test_a_sweep_whose_every_case_failed_is_summarized(tmp_path):
    rows = [_row(i, seed=i, status="failed" if i % 3 else "crashed",
                 error="ValueError: bad wind" if i % 3 else "worker died", passed=None)
            for i in range(9)]
    summary = summarize(rows, None, tmp_path)
    assert summary["success"]["count"] == 0
    assert summary["success"]["ci"][0] == 0.0 and summary["success"]["ci"][1] < 0.35
    assert [(f["status"], f["error"], f["count"]) for f in summary["failures"]] == [
        ("failed", "ValueError: bad wind", 6), ("crashed", "worker died", 3)]
    assert len(summary["failed_cases"]) == 9 and summary["plots"] == []
    assert "0 / 9 = 0.0 %" in (tmp_path / "summary.md").read_text()


def test_one_case_and_nan_metrics_are_summarized(tmp_path):
    rows = [_row(0, rise_time_s=1.1, overshoot_pct=math.nan, settling_time_s=None)]
    summary = summarize(rows, None, tmp_path)
    stats = summary["groups"][0]["metrics"]
    assert stats[ALT + "rise_time_s"]["mean"] == 1.1 and stats[ALT + "rise_time_s"]["ci"] is None
    assert stats[ALT + "overshoot_pct"]["count"] == 0
    assert summary["success"]["rate"] == 1.0
    _strict_json(tmp_path / "summary.json")
    assert (tmp_path / "plots" / "report-altitude-step-hist.png").exists()


def test_an_empty_sweep_is_summarized(tmp_path):
    summary = summarize([], None, tmp_path)
    assert summary["cases"] == 0 and summary["success"]["rate"] is None
    assert "no cases" in (tmp_path / "summary.md").read_text()


def test_success_falls_with_the_parameter_that_makes_cases_fail():
    rows = _step_rows(40)
    for r in rows[30:]:  # the 10 heaviest vehicles fail their acceptance
        r["passed"] = False
    sens = build_summary(rows)["success_sensitivity"]
    assert sens["mass_scale"]["rho"] < -0.7 and sens["mass_scale"]["p"] < 1e-4
