"""A sweep's summary: success rate, every metric's statistics, worst cases, sensitivity.

:func:`summarize` takes the sweep's rows (one flat dict per case, as
:func:`quadsitl.sweep.case.fly_case` returns them and the engine completes them) and
writes ``summary.json``, ``summary.md`` and ``plots/*.png`` into the sweep's folder.

What counts
    A case *succeeded* if its flight ran to its end (``status == "ok"``) and did not
    fail its scenario's acceptance (``passed`` is not False). Metric statistics and
    sensitivities are over
    the cases that succeeded: the performance of the flights that flew (a vehicle whose
    arming was refused sits on the ground, and its "step response" says nothing of the
    controller). The worst cases are the worst of those too (every case that did not
    succeed is listed as a failure, with its command); the scatter plots show every
    case, failures marked. A metric a case lacks (None or NaN: a
    step never reached, a channel the scenario does not command) is *missing*.
Per scenario and configuration
    The statistics, worst cases and sensitivities are per *group*: the cases of one
    scenario flown with one configuration (the values of :data:`CONFIGURATION_INPUTS`,
    where the sweep varies them). One scenario's settling time says nothing about
    another's, and the mean of two gain sets' overshoots describes neither. The success
    rate and failures are also given over all cases, with the sensitivity of success to
    each swept parameter.
Inputs of a row
    Its keys that are neither metrics (``metric.<channel>.<name>``) nor bookkeeping
    (:data:`BOOKKEEPING`): they define the flight, and the command that re-flies a case
    is :func:`quadsitl.sweep.case.reproduce_command` of them.
Statistics: :mod:`quadsitl.sweep.stats` (Wilson interval of the success rate, Student t
interval of each mean, Spearman / Kruskal-Wallis sensitivities).
"""

from __future__ import annotations

import json
import math
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from .stats import (
    CONFIDENCE,
    finite_number,
    level_effect,
    metric_stats,
    rank_correlation,
    wilson_interval,
)

if TYPE_CHECKING:
    from .spec import SweepSpec

__all__ = ["BOOKKEEPING", "CIRCULAR_SUFFIX", "CONFIGURATION_INPUTS", "KEY_METRIC_NAMES",
           "METRIC_PREFIX", "NOT_REACHED_NAMES", "SCENARIO_CONSTANTS", "TRUE_SUFFIX",
           "WORST_COUNT", "build_summary", "case_groups", "case_inputs", "commanded_channels",
           "configuration_label", "key_metrics", "metric_label", "metric_names",
           "metric_unit", "scenario_groups", "succeeded", "summarize", "swept_parameters",
           "varying_configuration", "worst_cases"]

METRIC_PREFIX = "metric."
"""Prefix of a row's metric keys: ``metric.<channel>.<name>``."""

BOOKKEEPING = frozenset({"case_id", "index", "status", "error", "passed", "sim_time_s",
                         "wall_time_s", "worker"})
"""Row keys that are neither inputs nor metrics."""

KEY_METRIC_NAMES = ("rise_time_s", "overshoot_pct", "settling_time_s", "steady_state_error")
"""The step metrics of a commanded channel that the worst cases and plots show."""

NOT_REACHED_NAMES = frozenset({"rise_time_s", "settling_time_s"})
"""Metrics whose missing value means "not reached within the window": the worst value."""

TRUE_SUFFIX = "_true"
"""Suffix of a channel whose metrics are of the true state (``metric.altitude_true.*``);
key metrics are the estimate's, what the flight controller regulates."""

SCENARIO_CONSTANTS = frozenset({"t_step_s", "step_size"})
"""Metric names that describe the scenario's step, not the response (left out of
``summary.md``'s tables; ``summary.json`` has them)."""

TRACKING_NAME = "tracking_rms"
"""A channel's tracking metric: the key metric of a channel without a step."""

CONFIGURATION_INPUTS = ("gains", "controller", "airframe")
"""Inputs that choose the vehicle and its controller (not a perturbation of them): the
summary's groups split by them."""

NOT_PERTURBATIONS = frozenset({"seed", "scenario", *CONFIGURATION_INPUTS})
"""Inputs that vary without an order a metric could follow: no sensitivity, no scatter."""

CIRCULAR_SUFFIX = "_dir_deg"
"""Inputs that are directions (0 and 360 deg are the same): a rank correlation with them
means nothing, so they get no sensitivity (their scatter plots stay)."""

WORST_COUNT = 5
"""Worst cases listed per key metric."""

MAX_KEY_METRICS = 4
"""Most key metrics chosen per scenario."""

_SUFFIX_UNITS = (("_m_s", "m/s"), ("_pct", "%"), ("_deg", "deg"), ("_s", "s"), ("_m", "m"))


def metric_unit(metric: str) -> str:
    """The unit of a metric key: from its name's suffix, else its channel's unit ("" if none).

    ``metric.altitude.settling_time_s`` -> "s"; ``metric.roll.steady_state_error`` and
    ``metric.roll_true.steady_state_error`` -> "deg" (the roll channel's unit,
    :data:`quadbase.metrics.METRIC_CHANNELS`).
    """
    from quadbase.metrics import METRIC_CHANNELS

    parts = metric.split(".")
    for suffix, unit in _SUFFIX_UNITS:
        if parts[-1].endswith(suffix):
            return unit
    return METRIC_CHANNELS.get(parts[1].removesuffix(TRUE_SUFFIX), "") if len(parts) >= 3 else ""


def metric_label(metric: str) -> str:
    """A metric key for a reader: without ``metric.``, with its unit if its name lacks one.

    ``metric.altitude.steady_state_error`` -> "altitude.steady_state_error [m]".
    """
    short = metric.removeprefix(METRIC_PREFIX)
    unit = metric_unit(metric)
    if not unit or any(short.endswith(suffix) for suffix, _ in _SUFFIX_UNITS):
        return short
    return f"{short} [{unit}]"


def succeeded(row: dict[str, Any]) -> bool:
    """True if the case's flight ran to its end and did not fail its acceptance."""
    return row.get("status") == "ok" and row.get("passed") is not False


def case_inputs(row: dict[str, Any]) -> dict[str, Any]:
    """The inputs of a row: its keys that are neither metrics nor bookkeeping."""
    return {k: v for k, v in row.items()
            if k not in BOOKKEEPING and not k.startswith(METRIC_PREFIX)}


def metric_names(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Every metric key the rows have (``metric.<channel>.<name>``), in first-seen order."""
    seen: dict[str, None] = {}
    for row in rows:
        for k in row:
            if k.startswith(METRIC_PREFIX):
                seen.setdefault(k, None)
    return list(seen)


def swept_parameters(rows: Sequence[dict[str, Any]],
                     spec: SweepSpec | None = None) -> tuple[str, ...]:
    """The parameters that vary: the spec's ``swept``, else the inputs taking >1 value."""
    if spec is not None:
        return tuple(spec.swept)
    values: dict[str, set[str]] = {}
    for row in rows:
        for k, v in case_inputs(row).items():
            values.setdefault(k, set()).add(repr(v))
    return tuple(k for k, v in values.items() if len(v) > 1)


def scenario_groups(rows: Sequence[dict[str, Any]]) -> dict[str | None, list[dict[str, Any]]]:
    """Rows by their ``scenario`` input, in first-seen order (None: rows without one)."""
    groups: dict[str | None, list[dict[str, Any]]] = {}
    for row in rows:
        scenario = row.get("scenario")
        groups.setdefault(None if scenario is None else str(scenario), []).append(row)
    return groups


def varying_configuration(rows: Sequence[dict[str, Any]]) -> tuple[str, ...]:
    """The :data:`CONFIGURATION_INPUTS` that take more than one value over ``rows``."""
    return tuple(k for k in CONFIGURATION_INPUTS
                 if len({repr(r.get(k)) for r in rows}) > 1)


def configuration_label(row: dict[str, Any], inputs: Sequence[str]) -> str:
    """``"gains report"`` (or ``"gains default, controller lqr"``); "" for no inputs."""
    return ", ".join(f"{k} {row.get(k)}" for k in inputs)


def case_groups(rows: Sequence[dict[str, Any]]
                ) -> dict[tuple[str | None, str], list[dict[str, Any]]]:
    """Rows by (scenario, configuration label), in row order within a group; scenarios
    in first-seen order, each one's configurations sorted by label."""
    inputs = varying_configuration(rows)
    groups: dict[tuple[str | None, str], list[dict[str, Any]]] = {}
    for scenario, scenario_rows in scenario_groups(rows).items():
        mine: dict[str, list[dict[str, Any]]] = {}
        for row in scenario_rows:
            mine.setdefault(configuration_label(row, inputs), []).append(row)
        groups.update({(scenario, label): mine[label] for label in sorted(mine)})
    return groups


def _values(rows: Sequence[dict[str, Any]], key: str) -> list[Any]:
    return [row.get(key) for row in rows]


def _has_value(rows: Sequence[dict[str, Any]], key: str) -> bool:
    return any(finite_number(row.get(key)) for row in rows)


def commanded_channels(scenario: str | None) -> tuple[str, ...] | None:
    """The channels whose set-point the scenario changes (a step, a ramp, a take-off
    from the ground to an altitude set-point); None if the scenario cannot be read."""
    from quadbase.scenario import load_scenario

    if scenario is None:
        return None
    try:
        sc = load_scenario(scenario)
    except (OSError, ValueError):
        return None
    out = []
    for track in sc.tracks:
        start = 0.0
        if track.name == "altitude" and sc.start != "ground":
            start = sc.initial_altitude_m
        if len({start, *track.values}) > 1:
            out.append(track.name)
    return tuple(out)


def key_metrics(rows: Sequence[dict[str, Any]],
                commanded: Sequence[str] | None = None) -> list[str]:
    """The metrics worth a worst-case list and a plot for these rows (one scenario).

    The channels are the estimate's (``metric.<channel>.*``, what the flight controller
    regulates; the true state's ``*_true`` only if there is nothing else). A channel has
    a step if it is among ``commanded`` (:func:`commanded_channels`), or, with
    ``commanded`` None, if some case has its rise time or overshoot. One channel with a
    step: its
    :data:`KEY_METRIC_NAMES`. Several (a trajectory): each one's tracking RMS. None (a
    hold): each channel's tracking RMS and steady-state error. Else the first metrics
    that have values. At most :data:`MAX_KEY_METRICS`.
    """
    names = metric_names(rows)
    channels = list(dict.fromkeys(k.split(".")[1] for k in names if k.count(".") >= 2))
    measured = [c for c in channels if not c.endswith(TRUE_SUFFIX)]
    channels = measured or channels
    if commanded is not None:
        stepped = [c for c in channels if c in commanded]
    else:
        stepped = [c for c in channels
                   if any(_has_value(rows, f"{METRIC_PREFIX}{c}.{n}")
                          for n in ("rise_time_s", "overshoot_pct"))]
    if len(stepped) == 1:
        prefix = f"{METRIC_PREFIX}{stepped[0]}."
        chosen = [prefix + n for n in KEY_METRIC_NAMES if prefix + n in names
                  and (_has_value(rows, prefix + n) or n in NOT_REACHED_NAMES)]
    else:
        wanted = (TRACKING_NAME,) if stepped else (TRACKING_NAME, "steady_state_error")
        chosen = [f"{METRIC_PREFIX}{c}.{n}" for c in (stepped or channels) for n in wanted
                  if _has_value(rows, f"{METRIC_PREFIX}{c}.{n}")]
    chosen = chosen or [k for k in names if _has_value(rows, k)]
    return chosen[:MAX_KEY_METRICS]


def _command(inputs: dict[str, Any]) -> str:
    from .case import reproduce_command

    return reproduce_command(inputs)


def _case_ref(row: dict[str, Any]) -> dict[str, Any]:
    return {"case_id": row.get("case_id"), "index": row.get("index"),
            "command": _command(case_inputs(row))}


def worst_cases(rows: Sequence[dict[str, Any]], metric: str,
                count: int = WORST_COUNT) -> list[dict[str, Any]]:
    """The ``count`` cases of ``rows`` flown to their end with the largest value of
    ``metric`` (larger is worse).

    For :data:`NOT_REACHED_NAMES` a missing value (never reached) ranks worst of all,
    listed with value None; other metrics leave missing values out. Ties keep row order.

    Returns
    -------
    list of dict
        ``case_id``, ``index``, ``value``, ``command`` (re-flies the case exactly).
    """
    flown = [r for r in rows if r.get("status") == "ok"]
    name = metric.rsplit(".", 1)[-1]
    ranked = [(math.inf, r) for r in flown
              if not finite_number(r.get(metric)) and name in NOT_REACHED_NAMES]
    ranked += sorted(((float(r[metric]), r) for r in flown if finite_number(r.get(metric))),
                     key=lambda vr: -vr[0])
    return [{**_case_ref(r), "value": None if v == math.inf else v} for v, r in ranked[:count]]


def _success(rows: Sequence[dict[str, Any]]) -> dict[str, Any]:
    n = len(rows)
    k = sum(succeeded(r) for r in rows)
    ci = wilson_interval(k, n)
    return {"count": k, "cases": n, "rate": k / n if n else None,
            "ci": list(ci) if ci else None, "method": "wilson"}


def _failures(rows: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """Failed cases grouped by (status, error), most frequent first."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        if not succeeded(r):
            status = str(r.get("status"))
            error = str(r.get("error") or "") or ("acceptance not met" if status == "ok" else "")
            groups.setdefault((status, error), []).append(r)
    out = [{"status": s, "error": e, "count": len(g),
            "case_ids": [r.get("case_id") for r in g]} for (s, e), g in groups.items()]
    return sorted(out, key=lambda f: -f["count"])


def _perturbations(rows: Sequence[dict[str, Any]], candidates: Sequence[str],
                   exclude: frozenset[str] = NOT_PERTURBATIONS) -> list[str]:
    """The candidates that vary over ``rows`` and have an order or levels to test."""
    return [p for p in dict.fromkeys(candidates) if p not in exclude
            and not p.endswith(CIRCULAR_SUFFIX) and len({repr(r.get(p)) for r in rows}) > 1]


def _sensitivity(rows: Sequence[dict[str, Any]], outcomes: dict[str, list[Any]],
                 params: Sequence[str]) -> dict[str, dict[str, Any]]:
    """``{outcome: {parameter: result or None}}``: each outcome (one value per row)
    against each parameter (Spearman if all its values are numbers, else
    Kruskal-Wallis across its levels)."""
    out: dict[str, dict[str, Any]] = {}
    for name, y in outcomes.items():
        out[name] = {}
        for p in params:
            x = _values(rows, p)
            numeric = all(finite_number(v) for v in x)
            out[name][p] = rank_correlation(x, y) if numeric else level_effect(x, y)
    return out


def _group_summary(rows: Sequence[dict[str, Any]], swept: Sequence[str],
                   scenario: str | None) -> dict[str, Any]:
    """One group's statistics, sensitivities and worst cases (over its cases that
    succeeded) and key metrics (chosen from every case flown to its end)."""
    flown = [r for r in rows if r.get("status") == "ok"]
    good = [r for r in flown if succeeded(r)]
    names = metric_names(flown)
    keys = key_metrics(flown, commanded_channels(scenario))
    return {"cases": len(rows), "flown": len(flown), "success": _success(rows),
            "metrics": {m: metric_stats(_values(good, m)) for m in names},
            "key_metrics": keys,
            "worst": {m: worst_cases(good, m) for m in keys},
            "sensitivity": _sensitivity(good, {m: _values(good, m) for m in names},
                                        _perturbations(good, swept))}


def build_summary(rows: Sequence[dict[str, Any]],
                  spec: SweepSpec | None = None) -> dict[str, Any]:
    """The summary dict :func:`summarize` writes (no files)."""
    swept = swept_parameters(rows, spec)
    groups = case_groups(rows)
    return {
        "spec": None if spec is None else {"name": spec.name, "spec_hash": spec.spec_hash,
                                           "swept": list(spec.swept)},
        "swept": list(swept), "cases": len(rows),
        "status": dict(Counter(str(r.get("status")) for r in rows)),
        "success": _success(rows), "failures": _failures(rows),
        "success_sensitivity": _sensitivity(
            rows, {"succeeded": [float(succeeded(r)) for r in rows]},
            _perturbations(rows, [*varying_configuration(rows), *swept],
                           exclude=frozenset({"seed", "scenario"})))["succeeded"],
        "failed_cases": [{**_case_ref(r), "status": r.get("status"), "error": r.get("error")}
                         for r in rows if not succeeded(r)],
        "confidence": CONFIDENCE,
        "methods": {"success": "Wilson score interval", "mean": "Student t interval",
                    "numeric sensitivity": "Spearman rank correlation",
                    "level sensitivity": "Kruskal-Wallis epsilon squared"},
        "configuration_inputs": list(varying_configuration(rows)),
        "groups": [{"scenario": s, "configuration": c, **_group_summary(g, swept, s)}
                   for (s, c), g in groups.items()],
    }


def summarize(rows: list[dict], spec: SweepSpec | None, out_dir: Path) -> dict:
    """Write ``summary.json``, ``summary.md`` and ``plots/*.png`` of a sweep's rows.

    Parameters
    ----------
    rows : list of dict
        One row per case (see the module docstring); any number, all failed included.
    spec : SweepSpec or None
        The sweep's spec (its name, hash and swept parameters); None: the swept
        parameters are the inputs that take more than one value.
    out_dir : Path
        The sweep's folder (created if missing).

    Returns
    -------
    dict
        The summary as written to ``summary.json`` (strict JSON: no value is NaN;
        an undefined statistic is None); ``plots`` lists the
        plot files relative to ``out_dir``.
    """
    from .plots import write_plots
    from .summary_md import summary_markdown

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = build_summary(rows, spec)  # finite numbers or None by construction
    summary["plots"] = [p.relative_to(out_dir).as_posix()
                        for p in write_plots(rows, summary, out_dir / "plots")]
    (out_dir / "summary.json").write_text(json.dumps(summary, indent=1, allow_nan=False) + "\n",
                                          encoding="utf-8")
    (out_dir / "summary.md").write_text(summary_markdown(summary), encoding="utf-8")
    return summary
