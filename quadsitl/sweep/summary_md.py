"""``summary.md``: the summary dict of :func:`quadsitl.sweep.summary.build_summary` as text.

Markdown tables a user reads on GitHub or in a terminal: the success rate, the failures,
and per scenario the metric table (mean with its confidence interval, spread,
percentiles), the sensitivity of each key metric to each swept parameter, and the worst
cases with the command that re-flies each one.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from .rows import NOT_REACHED_NAMES, SCENARIO_CONSTANTS, metric_label

__all__ = ["MD_FAILED", "SIGNIFICANCE", "summary_markdown"]

SIGNIFICANCE = 0.05
"""Family-wise level of the sensitivity table's marks (Bonferroni over its tests)."""

MD_FAILED = 50
"""Failed cases listed with their command (``summary.json`` lists all)."""


def _num(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def _pct(value: float | None) -> str:
    return "-" if value is None else f"{100.0 * value:.1f} %"


def _success_line(success: dict[str, Any]) -> str:
    if not success["cases"]:
        return "no cases"
    ci = success["ci"]
    return (f"{success['count']} / {success['cases']} = {_pct(success['rate'])} "
            f"(95 % Wilson interval {_pct(ci[0])} to {_pct(ci[1])})")


def _table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return out + ["| " + " | ".join(r) + " |" for r in rows]


def _metric_rows(metrics: dict[str, dict[str, Any]], keys: Sequence[str]) -> list[list[str]]:
    order = list(keys) + [m for m in metrics if m not in keys]
    rows = []
    for m in order:
        s = metrics[m]
        if not s["count"] or m.rsplit(".", 1)[-1] in SCENARIO_CONSTANTS:
            continue
        ci = s["ci"]
        mean = _num(s["mean"]) + (f" [{_num(ci[0])}, {_num(ci[1])}]" if ci else "")
        none = "not reached" if m.rsplit(".", 1)[-1] in NOT_REACHED_NAMES else "none"
        count = f"{s['count']}" + (f" ({s['missing']} {none})" if s["missing"] else "")
        rows.append([metric_label(m), count,
                     mean, _num(s["std"]), _num(s["min"]), _num(s["p5"]), _num(s["p50"]),
                     _num(s["p95"]), _num(s["max"])])
    return rows


def _effect(result: dict[str, Any] | None, threshold: float) -> str:
    if result is None:
        return "-"
    mark = "*" if result["p"] is not None and result["p"] < threshold else ""
    if result["method"] == "spearman":
        return f"rho {result['rho']:+.2f}{mark}"
    return f"eps2 {result['epsilon2']:.2f}{mark}"


def _strength(result: dict[str, Any] | None) -> float:
    if result is None:
        return 0.0
    return abs(result["rho"]) if result["method"] == "spearman" else result["epsilon2"] ** 0.5


def _sensitivity_lines(sens: dict[str, dict[str, Any]], keys: Sequence[str]) -> list[str]:
    params = list(dict.fromkeys(p for m in keys for p in sens.get(m, {})))
    if not params:
        return []
    tests = sum(sens[m][p] is not None for m in keys for p in params)
    threshold = SIGNIFICANCE / max(1, tests)
    rows = [[metric_label(m)] + [_effect(sens[m].get(p), threshold) for p in params]
            for m in keys]
    lines = ["Spearman rank correlation (rho) of each key metric with each numeric swept",
             "parameter; epsilon squared (eps2, Kruskal-Wallis) for a parameter with named",
             f"levels. `*`: significant at {SIGNIFICANCE:g} after Bonferroni over the "
             f"table's {tests} tests.", ""]
    lines += _table(["metric"] + params, rows)
    strongest = max(((m, p) for m in keys for p in params),
                    key=lambda mp: _strength(sens[mp[0]].get(mp[1])))
    best = sens[strongest[0]].get(strongest[1])
    if best is not None:
        lines += ["", f"Strongest dependence: `{metric_label(strongest[0])}` on `{strongest[1]}` "
                      f"({_effect(best, threshold).replace('*', '')})."]
    return lines


def _worst_lines(worst: dict[str, list[dict[str, Any]]]) -> list[str]:
    lines = []
    for m, cases in worst.items():
        if not cases:
            continue
        lines += [f"`{metric_label(m)}`:", ""]
        for c in cases:
            value = "not reached" if c["value"] is None else _num(c["value"])
            lines.append(f"- {value} (case {c['index']}, `{c['case_id']}`): `{c['command']}`")
        lines.append("")
    return lines


def _title(group: dict[str, Any]) -> str:
    title = group["scenario"] or "all cases"
    return title + (f" ({group['configuration']})" if group["configuration"] else "")


def _group_lines(group: dict[str, Any], several: bool) -> list[str]:
    lines = [f"## {_title(group)}" if several else "## Metrics", ""]
    if several:
        lines += [f"Cases: {group['cases']}; succeeded {_success_line(group['success'])}.", ""]
    rows = _metric_rows(group["metrics"], group["key_metrics"])
    if rows:
        missed = group["flown"] - group["success"]["count"]
        lines += [f"Over the {group['success']['count']} cases that succeeded"
                  + (f" (not the {missed} flown that missed their acceptance: see the "
                     "failed cases)" if missed else "")
                  + "; the mean's interval is Student's t at 95 %; `(k none)`: cases without "
                  "a value (`not reached`: the step never got there within the scenario).", ""]
        lines += _table(["metric", "n", "mean [95 % CI]", "std", "min", "p5", "p50", "p95",
                         "max"], rows)
        lines.append("")
    else:
        lines += ["No metric values (no case succeeded).", ""]
    sens = _sensitivity_lines(group["sensitivity"], group["key_metrics"])
    if sens:
        lines += ["### Sensitivity", ""] + sens + [""]
    worst = _worst_lines(group["worst"])
    if worst:
        lines += ["### Worst cases", ""] + worst
    return lines


def _overview_lines(groups: Sequence[dict[str, Any]]) -> list[str]:
    """One line per group: its success rate and its first key metric."""
    rows = []
    for g in groups:
        key = g["key_metrics"][0] if g["key_metrics"] else None
        s = g["metrics"].get(key) if key else None
        ci = s["ci"] if s else None
        mean = "-" if not s or s["mean"] is None else _num(s["mean"]) + (
            f" [{_num(ci[0])}, {_num(ci[1])}]" if ci else "")
        success = g["success"]
        rows.append([_title(g), str(g["cases"]),
                     f"{_pct(success['rate'])} [{_pct(success['ci'][0])}, "
                     f"{_pct(success['ci'][1])}]",
                     metric_label(key) if key else "-", mean,
                     _num(s["p95"]) if s else "-"])
    return (["## Overview", ""]
            + _table(["group", "cases", "succeeded [95 % CI]", "key metric",
                      "mean [95 % CI]", "p95"], rows) + [""])


def _failure_lines(summary: dict[str, Any]) -> list[str]:
    if not summary["failures"]:
        return []
    rows = [[str(f["count"]), f["status"], f["error"].replace("|", "\\|") or "-"]
            for f in summary["failures"]]
    lines = ["## Failures", ""] + _table(["cases", "status", "error"], rows) + [""]
    sens = {p: r for p, r in summary["success_sensitivity"].items() if r is not None}
    if sens:
        lines += ["Success against each swept parameter (rho: Spearman rank correlation of "
                  "success 1 / failure 0; eps2: Kruskal-Wallis; `*`: significant at "
                  f"{SIGNIFICANCE:g} after Bonferroni): "
                  + ", ".join(f"{p} {_effect(r, SIGNIFICANCE / len(sens))}"
                              for p, r in sens.items()) + ".", ""]
    return lines


def _failed_case_lines(failed: Sequence[dict[str, Any]]) -> list[str]:
    if not failed:
        return []
    lines = ["## Failed cases", "", "Each with the command that flies it again:", ""]
    for c in failed[:MD_FAILED]:
        lines.append(f"- case {c['index']} (`{c['case_id']}`, {c['status']}): `{c['command']}`")
    if len(failed) > MD_FAILED:
        lines.append(f"- ... {len(failed) - MD_FAILED} more in summary.json")
    return lines + [""]


def summary_markdown(summary: dict[str, Any]) -> str:
    """The text of ``summary.md`` for a summary dict."""
    spec = summary["spec"]
    name = spec["name"] if spec else "sweep"
    lines = [f"# Sweep `{name}`", ""]
    if spec:
        lines += [f"Spec hash `{spec['spec_hash']}`.", ""]
    status = ", ".join(f"{k} {v}" for k, v in sorted(summary["status"].items()))
    lines += [f"Cases: {summary['cases']} ({status or 'none'}); swept: "
              f"{', '.join(summary['swept']) or 'nothing'}.", "",
              "Succeeded (flew to its end and met its scenario's acceptance): "
              f"{_success_line(summary['success'])}.", ""]
    lines += _failure_lines(summary)
    groups = summary["groups"]
    if len(groups) > 1:
        lines += _overview_lines(groups)
    for g in groups:
        lines += _group_lines(g, len(groups) > 1)
    lines += _failed_case_lines(summary["failed_cases"])
    if summary.get("plots"):
        lines += ["## Plots", ""] + [f"- [{p}]({p})" for p in summary["plots"]] + [""]
    return "\n".join(lines).rstrip() + "\n"
