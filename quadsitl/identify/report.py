"""The identification's report: the table on the terminal, ``identification.md``,
``identification.json`` and the plots of measured against predicted signals.

The table has one row per estimate (:meth:`Identification.table`): value, standard
error, unit and, for a simulated log whose airframe is known (:func:`truth_values`), the
true value and the error. Below it: each equation's fit residual RMS and the held-out
validation (RMS of the predicted minus the logged body rates and climb rate against the
noise floor, and whether it passed).

Plots (PNG, matplotlib's Agg canvas as :mod:`quadbase.plots` draws): ``rates.png`` (p, q,
r) and ``climb_rate.png``, logged and predicted over the held-out part, drawn from the
validation's prediction series (``validation.series``: ``time_s``,
``rates_measured_rad_s`` / ``rates_predicted_rad_s`` (N, 3), ``climb_measured_m_s`` /
``climb_predicted_m_s`` (N,)) when the result carries one.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from simulator.airframe import Airframe

__all__ = ["JSON_FILE", "REPORT_FILE", "plot_validation", "report_markdown",
           "summary", "truth_values", "write_report"]

REPORT_FILE = "identification.md"
JSON_FILE = "identification.json"
RATE_PLOT = "rates.png"
CLIMB_PLOT = "climb_rate.png"


def truth_values(airframe: Airframe, truth: Mapping[str, np.ndarray] | None = None,
                 gyro_frd_rad_s: np.ndarray | None = None) -> dict[str, float]:
    """The true value of each estimate (by :meth:`Identification.table`'s names) for a
    simulated log flown by ``airframe``; with the plant's body rates (``truth``'s
    ``true_p_rad_s`` ..) and the gyro samples, the gyro bias too (their mean
    difference)."""
    b, w_max = airframe.thrust_coeff_n_s2, airframe.rotor_speed_max_rad_s
    inertia = airframe.inertia_kg_m2
    out = {
        "mass_kg": airframe.mass_kg,
        "max_thrust_per_rotor_n": b * w_max**2,
        "thrust_model_factor": 0.0 if airframe.thrust_linear_esc else 1.0,
        "yaw_moment_per_thrust_m": airframe.torque_coeff_n_m_s2 / b,
        "motor_time_constant_s": airframe.motor_time_constant_s,
    }
    for k, axis in enumerate(("xx", "yy", "zz")):
        out[f"inertia_{axis}_kg_m2"] = inertia[k][k]
    for k, axis in enumerate("xyz"):
        out[f"drag_{axis}_1_s"] = airframe.drag_linear_n_s_m[k] / airframe.mass_kg
    names = ("true_p_rad_s", "true_q_rad_s", "true_r_rad_s")
    if truth and gyro_frd_rad_s is not None and all(n in truth for n in names):
        true_rates = np.column_stack([truth[n] for n in names])
        diff = gyro_frd_rad_s - true_rates
        for k, axis in enumerate("xyz"):
            ok = np.isfinite(diff[:, k])
            if ok.any():
                out[f"gyro_bias_{axis}_rad_s"] = float(np.mean(diff[ok, k]))
    return out


def _rows(ident: Any, truth: Mapping[str, float]) -> list[dict[str, Any]]:
    rows = []
    for name, value, std, unit in ident.table():
        true = truth.get(name)
        # a value not identified from this log (NaN standard error) is no estimate to
        # grade: it is the base airframe's
        graded = true not in (None, 0.0) and math.isfinite(value) and not math.isnan(std)
        err = 100.0 * (value - true) / true if graded else None
        rows.append({"parameter": name, "estimate": value, "std_error": std, "unit": unit,
                     "truth": true, "error_pct": err})
    return rows


def _finite(v: object) -> bool:
    return isinstance(v, (int, float)) and math.isfinite(v)


def _num(v: float | None, spec: str = ".4g") -> str:
    if v is None:
        return "-"
    if isinstance(v, float) and math.isnan(v):
        return "n/a"
    return format(v, spec)


def _table_lines(rows: Sequence[Mapping[str, Any]], markdown: bool) -> list[str]:
    has_truth = any(r["truth"] is not None for r in rows)
    head = ["parameter", "estimate", "std error", "unit"] + (["truth", "error %"]
                                                             if has_truth else [])
    body = []
    for r in rows:
        std = r["std_error"]
        unfitted = isinstance(std, float) and math.isnan(std) and _finite(r["estimate"])
        # a value kept from the base airframe (the log did not excite it: see the notes)
        cells = [r["parameter"], _num(r["estimate"]),
                 "not identified" if unfitted else _num(std, ".2g"), r["unit"]]
        if has_truth:
            cells += [_num(r["truth"]), _num(r["error_pct"], "+.2f")]
        body.append(cells)
    if markdown:
        return (["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
                + ["| " + " | ".join(c) + " |" for c in body])
    widths = [max(len(str(x)) for x in col) for col in zip(head, *body)]
    fmt = "  ".join(f"{{:<{w}}}" if k in (0, 3) else f"{{:>{w}}}"
                    for k, w in enumerate(widths))
    return [fmt.format(*head)] + [fmt.format(*c) for c in body]


def _validation_lines(val: Any, markdown: bool) -> list[str]:
    names = ("p [rad/s]", "q [rad/s]", "r [rad/s]", "climb rate [m/s]")
    rms = list(val.rate_rms_rad_s) + [val.climb_rate_rms_m_s]
    floor = list(val.rate_floor_rad_s) + [val.climb_rate_floor_m_s]
    lines = []
    if markdown:
        lines += ["| signal | RMS error | noise floor | ratio |", "|---|---|---|---|"]
    for name, r, f in zip(names, rms, floor):
        ratio = r / f if f and math.isfinite(f) and math.isfinite(r) else math.nan
        cells = (name, _num(r, ".3g"), _num(f, ".3g"), _num(ratio, ".2f"))
        lines.append("| " + " | ".join(cells) + " |" if markdown
                     else f"  {cells[0]:<17} RMS {cells[1]:>9}  floor {cells[2]:>9}  "
                          f"ratio {cells[3]:>5}")
    return lines


def summary(ident: Any, truth: Mapping[str, float] | None = None) -> str:
    """The terminal's text: the table, the residuals and the validation verdict."""
    rows = _rows(ident, truth or {})
    val = ident.validation
    lines = _table_lines(rows, markdown=False)
    lines.append("fit residual RMS: " + ", ".join(
        f"{k} {v:.3g}" for k, v in ident.residual_rms.items()))
    lines.append(f"validation on t = {val.window_s[0]:.1f} .. {val.window_s[1]:.1f} s "
                 f"({val.horizon_s:g} s predictions):")
    lines += _validation_lines(val, markdown=False)
    lines.append(f"  {'passed' if val.passed else 'FAILED'}: {val.message}")
    return "\n".join(lines)


def report_markdown(ident: Any, *, source: str, reference_text: str,
                    truth: Mapping[str, float] | None, notes: Sequence[str],
                    written: Sequence[Path], plots: Sequence[Path]) -> str:
    """``identification.md``'s text."""
    val = ident.validation
    verdict = ("The held-out validation passed: the model files were written."
               if val.passed else
               "**The held-out validation failed: no airframe, vehicle or parameter file "
               "was written.**")
    out = [
        "# Identification", "",
        f"- Log: `{source}`",
        f"- Base airframe: `{ident.base_airframe.name}`",
        f"- Scale: {reference_text}",
        f"- Fitted part: t = {ident.fit_window_s[0]:.2f} .. {ident.fit_window_s[1]:.2f} s; "
        f"held out: t = {val.window_s[0]:.2f} .. {val.window_s[1]:.2f} s",
        f"- Condition number of the fit: {ident.condition_number:.3g}", "",
        verdict, f"({val.message})" if val.message else "", "",
        "## Estimates", "",
        "Standard errors are 1 sigma; 0 marks a value taken as known (the scale "
        "reference, d/b), n/a one this log does not determine (taken from the base "
        "airframe).", "",
        *_table_lines(_rows(ident, truth or {}), markdown=True), "",
        "## Fit residuals (RMS per equation)", "",
        "| equation | RMS |", "|---|---|",
        *[f"| {k} | {v:.4g} |" for k, v in ident.residual_rms.items()], "",
        f"## Validation (predictions of {val.horizon_s:g} s, re-initialised from the log)",
        "", *_validation_lines(val, markdown=True), "",
    ]
    all_notes = list(notes) + list(getattr(ident, "notes", ()))
    if all_notes:
        out += ["## Notes", "", *[f"- {n}" for n in all_notes], ""]
    if plots:
        out += ["## Plots", "", *[f"![{p.stem}]({p.name})" for p in plots], ""]
    out += ["## Files", "", *[f"- `{p.name}`" for p in written], ""]
    return "\n".join(out)


def plot_validation(series: Any, out_dir: Path, title: str) -> list[Path]:
    """``rates.png`` and ``climb_rate.png``: logged and predicted signals; the paths
    written (none for a result without a prediction series)."""
    if series is None:
        return []
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    t = np.asarray(series.time_s)
    meas = np.asarray(series.rates_measured_rad_s)
    pred = np.asarray(series.rates_predicted_rad_s)
    fig = Figure(figsize=(8, 7), dpi=100, layout="constrained")
    axes = fig.subplots(3, 1, sharex=True)
    for k, (ax, name) in enumerate(zip(axes, ("p (roll)", "q (pitch)", "r (yaw)"))):
        ax.plot(t, meas[:, k], color="tab:blue", linewidth=1.0, label="logged (gyro)")
        ax.plot(t, pred[:, k], color="tab:orange", linestyle="--", linewidth=1.2,
                label="predicted (identified model)")
        ax.set_ylabel(f"{name} [rad/s]")
        ax.grid(True, alpha=0.3)
    axes[0].legend(loc="best", fontsize="small")
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"{title}: body rates, held-out part")
    paths = [out_dir / RATE_PLOT]
    FigureCanvasAgg(fig).print_png(str(paths[0]))
    climb_meas = getattr(series, "climb_measured_m_s", None)
    if climb_meas is not None and np.isfinite(climb_meas).any():
        fig = Figure(figsize=(8, 3.5), dpi=100, layout="constrained")
        ax = fig.subplots()
        ax.plot(t, climb_meas, color="tab:blue", linewidth=1.0, label="logged (estimate)")
        ax.plot(t, series.climb_predicted_m_s, color="tab:orange", linestyle="--",
                linewidth=1.2, label="predicted (identified model)")
        ax.set_xlabel("time [s]")
        ax.set_ylabel("climb rate [m/s]")
        ax.grid(True, alpha=0.3)
        ax.legend(loc="best", fontsize="small")
        fig.suptitle(f"{title}: climb rate, held-out part")
        paths.append(out_dir / CLIMB_PLOT)
        FigureCanvasAgg(fig).print_png(str(paths[1]))
    return paths


def write_report(ident: Any, out_dir: Path, *, source: str, reference_text: str,
                 truth: Mapping[str, float] | None, notes: Sequence[str],
                 written: Sequence[Path]) -> list[Path]:
    """Write the plots, ``identification.md`` and ``identification.json`` into
    ``out_dir`` (created); return every path written (the model files in ``written``
    are listed in the report, not written here)."""
    out_dir.mkdir(parents=True, exist_ok=True)
    series = getattr(ident.validation, "series", None)
    plots = plot_validation(series, out_dir, Path(source.split(" (")[0]).name)
    if series is None:
        notes = [*notes, "the validation result carries no prediction series: no plots"]
    files = [*written, *plots, out_dir / REPORT_FILE, out_dir / JSON_FILE]
    (out_dir / REPORT_FILE).write_text(report_markdown(
        ident, source=source, reference_text=reference_text, truth=truth, notes=notes,
        written=files, plots=plots))
    data = _finite_or_none(_json(ident, source, truth, notes))
    (out_dir / JSON_FILE).write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    return [*plots, out_dir / REPORT_FILE, out_dir / JSON_FILE]


def _json(ident: Any, source: str, truth: Mapping[str, float] | None,
          notes: Sequence[str]) -> dict[str, Any]:
    val = ident.validation
    return {
        "log": source,
        "base_airframe": ident.base_airframe.name,
        "estimates": _rows(ident, truth or {}),
        "residual_rms": dict(ident.residual_rms),
        "validation": {
            "passed": bool(val.passed), "message": val.message,
            "window_s": list(val.window_s), "horizon_s": val.horizon_s,
            "rate_rms_rad_s": list(val.rate_rms_rad_s),
            "rate_floor_rad_s": list(val.rate_floor_rad_s),
            "climb_rate_rms_m_s": val.climb_rate_rms_m_s,
            "climb_rate_floor_m_s": val.climb_rate_floor_m_s,
        },
        "fit_window_s": list(ident.fit_window_s),
        "condition_number": ident.condition_number,
        "notes": [*notes, *getattr(ident, "notes", ())],
    }


def _finite_or_none(value: Any) -> Any:
    """Plain JSON data: numpy scalars as Python numbers, NaN and infinity as None."""
    if isinstance(value, Mapping):
        return {str(k): _finite_or_none(v) for k, v in value.items()}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_finite_or_none(v) for v in value]
    if isinstance(value, (np.floating, np.integer, np.bool_)):
        value = value.item()
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if value is None or isinstance(value, (bool, int, float, str)):
        return value
    return str(value)
