"""A sweep's plots: histograms of the key metrics, and each against each swept parameter.

Two PNG files per scenario of the sweep (figures on matplotlib's Agg canvas: no
display, no global pyplot state):

``<scenario>-hist.png``
    A histogram of each key metric (:func:`quadsitl.sweep.summary.key_metrics`) over
    the cases flown to their end, with the mean and its 95 % interval; cases without a
    value (a step never reached) are counted in the panel's title.
``<scenario>-vs-params.png``
    Each key metric (rows) against each swept parameter (columns) but the seed: a
    scatter for a numeric parameter, the levels side by side (jittered) for a named one.
    Cases that failed their acceptance are orange; cases whose flight did not run to its
    end are red crosses on the panel's bottom edge; cases without a value (not reached)
    are triangles on its top edge.

With no scenario input the names are ``hist.png`` and ``vs-params.png``.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from .stats import finite_number
from .summary import NOT_PERTURBATIONS, NOT_REACHED_NAMES, metric_label, scenario_groups

__all__ = ["PANEL_SIZE_IN", "SCATTER_PANEL_SIZE_IN", "plot_histograms", "plot_versus_parameters",
           "write_plots"]

PANEL_SIZE_IN = (3.2, 2.4)
"""Width and height of one panel [in]."""

SCATTER_PANEL_SIZE_IN = (2.6, 2.0)
"""Width and height of one panel of a metric-against-parameter figure [in]."""

_DPI = 80
_MAX_COLUMNS = 4
_JITTER = 0.15  # half-width of the jitter of a named level [level spacing]


def _slug(name: str | None) -> str:
    return re.sub(r"[^a-z0-9]+", "-", (name or "").lower()).strip("-")


def _figure(rows: int, cols: int, title: str,
            panel_in: tuple[float, float] = PANEL_SIZE_IN) -> tuple[Figure, np.ndarray]:
    w, h = panel_in
    fig = Figure(figsize=(w * cols, h * rows + 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_2d(np.asarray(fig.subplots(rows, cols, squeeze=False)))
    fig.suptitle(title)
    return fig, axes


def plot_histograms(group: dict[str, Any], rows: Sequence[dict[str, Any]],
                    title: str) -> Figure | None:
    """Histograms of the group's key metrics (None: no key metric has a value)."""
    flown = [r for r in rows if r.get("status") == "ok"]
    keys = [m for m in group["key_metrics"] if group["metrics"].get(m, {}).get("count")]
    if not keys:
        return None
    cols = min(_MAX_COLUMNS, len(keys))
    fig, axes = _figure(math.ceil(len(keys) / cols), cols, title)
    for ax, m in zip(axes.flat, keys):
        x = np.array([float(r[m]) for r in flown if finite_number(r.get(m))])
        stats = group["metrics"][m]
        ax.hist(x, bins=min(30, max(5, int(math.sqrt(x.size)) + 1)), color="tab:blue",
                alpha=0.8)
        ax.axvline(stats["mean"], color="black", lw=1.2, label="mean")
        if stats["ci"]:
            ax.axvspan(*stats["ci"], color="black", alpha=0.15, label="95 % CI of the mean")
        for q in ("p5", "p95"):
            ax.axvline(stats[q], color="tab:gray", lw=1.0, ls="--",
                       label="p5 / p95" if q == "p5" else None)
        none = "not reached" if m.rsplit(".", 1)[-1] in NOT_REACHED_NAMES else "no value"
        missing = f", {stats['missing']} {none}" if stats["missing"] else ""
        ax.set_title(f"{metric_label(m)} (n={stats['count']}{missing})", fontsize=9)
        ax.set_ylabel("cases")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    return fig


def _positions(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """x positions of a parameter's values and, for named levels, the level names."""
    if all(finite_number(v) for v in values):
        return np.array([float(v) for v in values]), None
    levels = sorted({str(v) for v in values})
    index = np.array([levels.index(str(v)) for v in values], dtype=float)
    jitter = np.random.default_rng(0).uniform(-_JITTER, _JITTER, len(values))
    return index + jitter, levels


def _panel(ax: Any, rows: Sequence[dict[str, Any]], metric: str, param: str) -> None:
    x, levels = _positions([r.get(param) for r in rows])
    ok = np.array([r.get("status") == "ok" for r in rows], dtype=bool)
    has = np.array([finite_number(r.get(metric)) for r in rows], dtype=bool)
    y = np.array([float(r[metric]) if h else np.nan for r, h in zip(rows, has)])
    missed = np.array([r.get("passed") is False for r in rows], dtype=bool)
    edge = ax.get_xaxis_transform()
    ax.scatter(x[ok & has & ~missed], y[ok & has & ~missed], s=8, color="tab:blue",
               label="flown")
    ax.scatter(x[ok & has & missed], y[ok & has & missed], s=10, color="tab:orange",
               label="acceptance failed")
    ax.scatter(x[ok & ~has], np.full(int(np.sum(ok & ~has)), 0.97), s=14, marker="^",
               color="tab:purple", transform=edge, label="no value")
    ax.scatter(x[~ok], np.full(int(np.sum(~ok)), 0.03), s=18, marker="x", color="tab:red",
               transform=edge, label="flight failed")
    # the edge markers are drawn in axes coordinates, which do not autoscale x
    if levels is not None:
        ax.set_xticks(range(len(levels)), levels, fontsize=8)
        ax.set_xlim(-0.5, len(levels) - 0.5)
    elif x.size:
        lo, hi = float(np.min(x)), float(np.max(x))
        pad = 0.05 * (hi - lo) if hi > lo else 0.5
        ax.set_xlim(lo - pad, hi + pad)
    if not np.any(ok & has):
        ax.set_yticks([])
        ax.text(0.5, 0.5, "no value", transform=ax.transAxes, ha="center", va="center",
                color="tab:gray", fontsize=8)
    ax.tick_params(labelsize=8)


def plot_versus_parameters(group: dict[str, Any], rows: Sequence[dict[str, Any]],
                           swept: Sequence[str], title: str) -> Figure | None:
    """Key metrics (rows) against swept parameters (columns); None if either is empty."""
    params = [p for p in swept if p not in NOT_PERTURBATIONS
              and len({repr(r.get(p)) for r in rows}) > 1]
    keys = group["key_metrics"]
    if not params or not keys:
        return None
    fig, axes = _figure(len(keys), len(params), title, SCATTER_PANEL_SIZE_IN)
    for i, m in enumerate(keys):
        for j, p in enumerate(params):
            ax = axes[i, j]
            _panel(ax, rows, m, p)
            if i == len(keys) - 1:
                ax.set_xlabel(p, fontsize=9)
            if j == 0:
                ax.set_ylabel(metric_label(m), fontsize=8)
    handles, labels = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize=8)
    return fig


def write_plots(rows: Sequence[dict[str, Any]], summary: dict[str, Any],
                plots_dir: Path) -> list[Path]:
    """Write each scenario's two plots into ``plots_dir``; return the files written.

    Parameters
    ----------
    rows : sequence of dict
        The sweep's rows.
    summary : dict
        :func:`quadsitl.sweep.summary.build_summary`'s dict of the same rows.
    plots_dir : Path
        Created if missing.
    """
    by_scenario = scenario_groups(rows)
    written: list[Path] = []
    for group in summary["scenarios"]:
        name = group["scenario"]
        group_rows = by_scenario.get(name, [])
        prefix = _slug(name) + "-" if name else ""
        figures = {
            f"{prefix}hist.png": plot_histograms(group, group_rows, f"{name or 'sweep'}: "
                                                 f"{group['flown']} of {group['cases']} "
                                                 "cases flown"),
            f"{prefix}vs-params.png": plot_versus_parameters(
                group, group_rows, summary["swept"], f"{name or 'sweep'}: key metrics "
                "against the swept parameters"),
        }
        for file_name, fig in figures.items():
            if fig is None:
                continue
            plots_dir.mkdir(parents=True, exist_ok=True)
            fig.savefig(plots_dir / file_name, dpi=_DPI)
            written.append(plots_dir / file_name)
    return written
