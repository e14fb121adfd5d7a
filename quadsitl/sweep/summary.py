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

from .rows import (  # noqa: F401 - the row vocabulary, re-exported
    BOOKKEEPING,
    CIRCULAR_SUFFIX,
    CONFIGURATION_INPUTS,
    KEY_METRIC_NAMES,
    MAX_KEY_METRICS,
    METRIC_PREFIX,
    NOT_PERTURBATIONS,
    NOT_REACHED_NAMES,
    SCENARIO_CONSTANTS,
    TRACKING_NAME,
    TRUE_SUFFIX,
    WORST_COUNT,
    case_groups,
    case_inputs,
    column_values,
    commanded_channels,
    configuration_label,
    key_metrics,
    metric_label,
    metric_names,
    metric_unit,
    scenario_groups,
    succeeded,
    swept_parameters,
    varying_configuration,
)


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
            x = column_values(rows, p)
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
            "metrics": {m: metric_stats(column_values(good, m)) for m in names},
            "key_metrics": keys,
            "worst": {m: worst_cases(good, m) for m in keys},
            "sensitivity": _sensitivity(good, {m: column_values(good, m) for m in names},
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
