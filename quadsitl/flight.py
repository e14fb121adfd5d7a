"""A run folder: fly a scenario and write timeseries.csv, metrics.json and the plots.

Two ways to fly, one result. ``fly_to_folder(..., stack=True)`` flies through the
plant and flight-controller processes in lockstep (`quadsitl.stack_runner`) and adds
``flight.tlog`` (all MAVLink traffic of the FC's ground-station links, readable by
pymavlink's tools), a ``stack/`` folder (the FC's full-precision log, both processes'
counters and their log) and, in ``metrics.json``, ``samples`` (HIL_SENSOR samples sent
by the plant, handled and answered by the FC: equal in lockstep) and ``stack`` (the
plant's figures for the whole run, warm-up included). ``stack=False`` flies in process
(`quadsitl.runner`): no ``.tlog``, as there is no MAVLink link to record.
"""

from __future__ import annotations

import json
from pathlib import Path

from .metrics import run_metrics
from .plots import make_plots, write_timeseries_csv
from .runner import RunConfig, RunResult, run_scenario
from .scenario import Scenario, load_scenario

__all__ = ["TLOG_NAME", "fly_to_folder", "write_run"]

TLOG_NAME = "flight.tlog"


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


def fly_to_folder(scenario: Scenario | str, cfg: RunConfig, out_dir: Path, *,
                  stack: bool = False, timeout_s: float | None = None) -> dict:
    """Fly ``scenario`` with ``cfg`` and write its run folder; return the metrics.

    Parameters
    ----------
    stack : bool
        Through the plant and flight-controller processes in lockstep (else in process).
    timeout_s : float or None
        Stack only: wall-clock bound of the run [s] (see
        :func:`quadsitl.stack_runner.run_scenario_stack`).
    """
    name = scenario
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    extra = {
        "scenario": scenario.name,
        "gains": cfg.gains,
        "airframe": cfg.airframe or scenario.airframe or "report",
        "seed": cfg.seed,
        "control_rate_hz": cfg.control_rate_hz,
        "physics_rate_hz": cfg.physics_rate_hz,
    }
    if not stack:
        return write_run(run_scenario(scenario, cfg), out_dir, extra)
    from .stack_runner import run_scenario_stack

    out_dir = Path(out_dir)
    run = run_scenario_stack(name, cfg, out_dir / "stack", tlog=out_dir / TLOG_NAME,
                             timeout_s=timeout_s)
    s = run.sim_stats
    extra["samples"] = run.samples
    extra["stack"] = {
        "mode": s.get("mode"),
        "sim_time_s": s.get("sim_time_s"),
        "wall_time_s": s.get("wall_time_s"),
        "realtime_factor": s.get("realtime_factor"),
        "late_samples": s.get("late_samples"),
        "resends": s.get("resends"),
        "stale_replies": s.get("stale_replies"),
        "ground_truth": run.fc_stats["onboard"]["ground_truth"],
    }
    return write_run(run.result, out_dir, extra)
