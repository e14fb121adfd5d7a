"""A run folder: fly a scenario and write timeseries.csv, metrics.json and the plots.

Two ways to fly, one result. ``fly_to_folder(..., stack=True)`` flies through the
plant and flight-controller processes in lockstep (`quadsitl.stack_runner`) and adds
``flight.tlog`` (all MAVLink traffic of the FC's ground-station links, readable by
pymavlink's tools), a ``stack/`` folder (the FC's full-precision log, both processes'
counters and their log) and, in ``metrics.json``, ``samples`` (HIL_SENSOR samples sent
by the plant, handled and answered by the FC: equal in lockstep) and ``stack`` (the
plant's figures for the whole run, warm-up included). ``stack=False`` flies in process
(`quadsitl.runner`): no ``.tlog``, as there is no MAVLink link to record.

A run cut short (SIGINT or SIGTERM, a process of the stack that died or failed, a
timeout) still gets its folder, from what was flown so far: ``timeseries.csv`` and the
plots of the scenario's rows up to the stop (through the stack: the flight controller's
CSV, which it streams, so a killed FC leaves its rows up to at most 0.5 s before its
death; `quadbase.recording`), the ``flight.tlog`` as its writer left it, and
``metrics.json`` with ``complete`` false, ``error`` saying why and ``interrupted`` the
signal's name (None for a failure). :func:`fly_to_folder` then raises the
:class:`~quadsitl.runner.RunStoppedError` with the folder's metrics attached. A
complete run's ``metrics.json`` says ``complete`` true.

Two simulated times: ``sim_time_s`` is the scenario's (from its t = 0 to its end, the
time axis of ``timeseries.csv``); ``warmup_sim_s`` is the procedure before it (the
estimator's warm-up on the ground, and for a hovering start the climb and settle).
Through the stack, ``stack.sim_time_s`` is the plant's whole run: their sum, e.g. 8 +
42 = 50 s for ``demo-mission``.
"""

from __future__ import annotations

import json
from pathlib import Path

from quadbase.geo import PX4_HOME, LocalProjection
from quadbase.metrics import run_metrics
from quadbase.nav_plan import NavPlan
from quadbase.plots import make_plots, write_timeseries_csv
from quadbase.scenario import Scenario, load_scenario

from .runner import RunConfig, RunResult, RunStoppedError, run_scenario

__all__ = ["TLOG_NAME", "fly_to_folder", "nav_plan_for", "write_run", "write_stopped_run"]

TLOG_NAME = "flight.tlog"


def nav_plan_for(scenario: Scenario) -> NavPlan | None:
    """The navigation plan a run of ``scenario`` is measured against (None: not a
    navigation scenario); WGS-84 go-tos are projected around the plant's home."""
    if not scenario.navigation:
        return None
    home = LocalProjection(*PX4_HOME)

    def to_local(lat_deg: float, lon_deg: float) -> tuple[float, float]:
        north, east, _ = home.to_ned(lat_deg, lon_deg, PX4_HOME[2])
        return north, east

    return scenario.nav_plan(to_local=to_local)


def write_run(result: RunResult, out_dir: Path, extra: dict | None = None) -> dict:
    """Write a finished run's files into ``out_dir``; return the metrics (with a
    ``position`` section and the track plot for a navigation scenario)."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    plan = nav_plan_for(result.scenario)
    metrics = run_metrics(
        result.columns,
        result.scenario.channels,
        sim_time_s=result.sim_time_s,
        wall_time_s=result.wall_time_s,
        measure_at_s=result.scenario.measure_at_s,
        plan=plan,
    )
    metrics["warmup_sim_s"] = result.warmup_sim_s
    metrics["cycles"] = result.cycles
    metrics["events"] = [{"t_s": t, "event": text} for t, text in result.events]
    if extra:
        metrics.update(extra)
    write_timeseries_csv(out_dir / "timeseries.csv", result.columns)
    (out_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, allow_nan=False) + "\n")
    make_plots(result.columns, result.scenario, out_dir, metrics, plan=plan)
    return metrics


def write_stopped_run(stopped: RunStoppedError, out_dir: Path, extra: dict) -> dict:
    """The folder of a run cut short (see the module docstring); its metrics.

    With fewer than two scenario rows there is nothing to measure or plot: only
    ``metrics.json`` (``rows`` 0) and a ``timeseries.csv`` of the header are written;
    so too, with the rows in the CSV, when the rows cannot be measured (``metrics_error``
    says why).
    """
    info = {**extra, **stopped.extra, "complete": False, "error": stopped.reason,
            "interrupted": stopped.interrupted}
    result = stopped.partial
    out_dir = Path(out_dir)
    rows = 0 if result is None else len(result.columns.get("time_s", ()))
    if result is not None and rows >= 2:
        try:
            return write_run(result, out_dir, info)
        except ValueError as exc:  # e.g. a metric that JSON cannot carry
            info["metrics_error"] = str(exc)
    out_dir.mkdir(parents=True, exist_ok=True)
    if result is not None and rows:
        write_timeseries_csv(out_dir / "timeseries.csv", result.columns)
    else:
        names = list(result.columns) if result is not None else ["time_s"]
        (out_dir / "timeseries.csv").write_text(",".join(names) + "\n")
    info["rows"] = rows
    (out_dir / "metrics.json").write_text(json.dumps(info, indent=2, default=str) + "\n")
    return info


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

    Raises
    ------
    quadsitl.runner.RunStoppedError
        The run was cut short (interrupted, a process died or failed, a timeout); the
        partial folder is written first and its metrics are the error's ``metrics``.
    """
    name = scenario
    if isinstance(scenario, str):
        scenario = load_scenario(scenario)
    extra = {
        "scenario": scenario.name,
        "gains": cfg.gains,
        "controller": cfg.controller,
        "airframe": cfg.airframe or scenario.airframe or "report",
        "seed": cfg.seed,
        "control_rate_hz": cfg.control_rate_hz,
        "physics_rate_hz": cfg.physics_rate_hz,
    }
    out_dir = Path(out_dir)
    try:
        if not stack:
            return write_run(run_scenario(scenario, cfg), out_dir,
                             {**extra, "complete": True})
        from .stack_runner import run_scenario_stack

        run = run_scenario_stack(name, cfg, out_dir / "stack", tlog=out_dir / TLOG_NAME,
                                 timeout_s=timeout_s)
    except RunStoppedError as exc:
        exc.metrics = write_stopped_run(exc, out_dir, extra)
        raise
    extra["complete"] = True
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
