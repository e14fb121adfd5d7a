"""A run folder: fly a scenario and write timeseries.csv, metrics.json and the plots."""

from __future__ import annotations

import json
from pathlib import Path

from .metrics import run_metrics
from .plots import make_plots, write_timeseries_csv
from .runner import RunConfig, RunResult, run_scenario
from .scenario import Scenario, load_scenario

__all__ = ["fly_to_folder", "write_run"]


def write_run(result: RunResult, out_dir: Path, extra: dict | None = None) -> dict:
    """Write a finished run's files into ``out_dir``; return the metrics."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    metrics = run_metrics(
        result.columns,
        result.scenario.channels,
        sim_time_s=result.sim_time_s,
        wall_time_s=result.wall_time_s,
    )
    metrics["cycles"] = result.cycles
    metrics["events"] = [{"t_s": t, "event": text} for t, text in result.events]
    if extra:
        metrics.update(extra)
    write_timeseries_csv(out_dir / "timeseries.csv", result.columns)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    make_plots(result.columns, result.scenario, out_dir, metrics)
    return metrics


def fly_to_folder(scenario: Scenario | str, cfg: RunConfig, out_dir: Path) -> dict:
    """Fly ``scenario`` in process with ``cfg`` and write its run folder."""
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    result = run_scenario(scenario, cfg)
    extra = {
        "scenario": scenario.name,
        "gains": cfg.gains,
        "airframe": cfg.airframe or scenario.airframe or "report",
        "seed": cfg.seed,
        "control_rate_hz": cfg.control_rate_hz,
        "physics_rate_hz": cfg.physics_rate_hz,
    }
    return write_run(result, out_dir, extra)
