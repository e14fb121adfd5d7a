"""A sweep's plots: histograms of the key metrics, and each against each swept parameter.

Two PNG files per scenario of the sweep (figures on matplotlib's Agg canvas: no
display, no global pyplot state), one colour per configuration (gain set, control law,
airframe: the summary's groups) where the sweep varies it:

``<scenario>-hist.png``
    A histogram of each key metric (:func:`quadsitl.sweep.summary.key_metrics`) over
    the cases that succeeded (as the summary's statistics), with each configuration's
    mean (line) and its 95 % interval (band); cases without a value (a step never
    reached) are counted in the panel's title.
``<scenario>-vs-params.png``
    Each key metric (rows) against each swept perturbation (columns; not the seed): a
    scatter for a numeric parameter, the levels side by side (jittered) for a named one.
    Cases that failed their acceptance are hollow; cases whose flight did not run to its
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

from .rows import (
    NOT_PERTURBATIONS,
    NOT_REACHED_NAMES,
    commanded_channels,
    configuration_label,
    key_metrics,
    metric_label,
    scenario_groups,
    succeeded,
)
from .stats import finite_number

__all__ = ["PANEL_SIZE_IN", "SCATTER_PANEL_SIZE_IN", "plot_histograms", "plot_versus_parameters",
           "write_plots"]

PANEL_SIZE_IN = (3.2, 2.4)
"""Width and height of one panel [in]."""

SCATTER_PANEL_SIZE_IN = (2.6, 2.0)
"""Width and height of one panel of a metric-against-parameter figure [in]."""

_DPI = 80
_LEGEND_ENTRY_IN = 1.9  # width of one legend entry [in], for the entries per row
_MAX_COLUMNS = 4
_MAX_BINS = 60
_JITTER = 0.15  # half-width of the jitter of a named level [level spacing]
_COLOURS = ("tab:blue", "tab:green", "tab:purple", "tab:brown", "tab:olive", "tab:cyan")


def _slug(name: str | None) -> str:
    return re.sub(r"[^a-z0-9]+", "-", (name or "").lower()).strip("-")


def _figure(rows: int, cols: int, title: str,
            panel_in: tuple[float, float] = PANEL_SIZE_IN) -> tuple[Figure, np.ndarray]:
    w, h = panel_in
    fig = Figure(figsize=(w * cols, h * rows + 0.5), layout="constrained")
    FigureCanvasAgg(fig)
    axes = np.atleast_2d(np.asarray(fig.subplots(rows, cols, squeeze=False)))
    fig.suptitle(title, fontsize=10)
    return fig, axes


def _configurations(group_stats: Sequence[dict[str, Any]],
                    rows: Sequence[dict[str, Any]], inputs: Sequence[str]
                    ) -> list[tuple[dict[str, Any], list[dict[str, Any]], str]]:
    """Each configuration of one scenario: its group statistics, its rows, its colour."""
    out = []
    for k, g in enumerate(group_stats):
        mine = [r for r in rows if configuration_label(r, inputs) == g["configuration"]]
        out.append((g, mine, _COLOURS[k % len(_COLOURS)]))
    return out


def plot_histograms(configs: Sequence[tuple[dict[str, Any], list[dict[str, Any]], str]],
                    keys: Sequence[str], title: str) -> Figure | None:
    """Histograms of one scenario's key metrics, one colour per configuration, with each
    configuration's mean and its 95 % interval (None: no key metric has a value)."""
    keys = [m for m in keys if any(g["metrics"].get(m, {}).get("count") for g, _, _ in configs)]
    if not keys:
        return None
    cols = min(_MAX_COLUMNS, len(keys))
    fig, axes = _figure(math.ceil(len(keys) / cols), cols, title)
    for ax, m in zip(axes.flat, keys):
        values = [np.array([float(r[m]) for r in rs if succeeded(r)
                            and finite_number(r.get(m))]) for _, rs, _ in configs]
        edges = _bin_edges(np.concatenate(values))
        missing = 0
        for (g, _, colour), x in zip(configs, values):
            stats = g["metrics"].get(m)
            if not stats or not stats["count"]:
                continue
            missing += stats["missing"]
            ax.hist(x, bins=edges, color=colour, alpha=0.5, label=g["configuration"] or "cases")
            ax.axvline(stats["mean"], color=colour, lw=1.5)
            if stats["ci"]:
                ax.axvspan(*stats["ci"], color=colour, alpha=0.25)
        none = "not reached" if m.rsplit(".", 1)[-1] in NOT_REACHED_NAMES else "no value"
        ax.set_title(metric_label(m) + (f" ({missing} {none})" if missing else ""), fontsize=9)
        ax.set_ylabel("cases")
        ax.tick_params(labelsize=8)
    for ax in list(axes.flat)[len(keys):]:
        ax.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels) or 1, fontsize=8,
               title="line: mean; band: its 95 % confidence interval", title_fontsize=8)
    return fig


def _bin_edges(x: np.ndarray) -> np.ndarray:
    """Histogram bin edges: Freedman-Diaconis (robust to a few outliers), at most
    :data:`_MAX_BINS` bins."""
    edges = np.histogram_bin_edges(x, bins="fd")
    if len(edges) - 1 > _MAX_BINS or len(edges) < 3:
        edges = np.histogram_bin_edges(x, bins=min(_MAX_BINS, max(5, int(math.sqrt(x.size)))))
    return edges


def _positions(values: Sequence[Any]) -> tuple[np.ndarray, list[str] | None]:
    """x positions of a parameter's values and, for named levels, the level names."""
    if all(finite_number(v) for v in values):
        return np.array([float(v) for v in values]), None
    levels = sorted({str(v) for v in values})
    index = np.array([levels.index(str(v)) for v in values], dtype=float)
    jitter = np.random.default_rng(0).uniform(-_JITTER, _JITTER, len(values))
    return index + jitter, levels


def _panel(ax: Any, rows: Sequence[dict[str, Any]], colours: Sequence[str], metric: str,
           param: str) -> None:
    x, levels = _positions([r.get(param) for r in rows])
    ok = np.array([r.get("status") == "ok" for r in rows], dtype=bool)
    has = np.array([finite_number(r.get(metric)) for r in rows], dtype=bool)
    y = np.array([float(r[metric]) if h else np.nan for r, h in zip(rows, has)])
    missed = np.array([r.get("passed") is False for r in rows], dtype=bool)
    c = np.array(colours)
    edge = ax.get_xaxis_transform()
    good, bad = ok & has & ~missed, ok & has & missed
    ax.scatter(x[good], y[good], s=9, c=c[good])
    ax.scatter(x[bad], y[bad], s=14, facecolors="none", edgecolors=c[bad], linewidths=0.8)
    ax.scatter(x[ok & ~has], np.full(int(np.sum(ok & ~has)), 0.97), s=14, marker="^",
               c=c[ok & ~has], transform=edge)
    ax.scatter(x[~ok], np.full(int(np.sum(~ok)), 0.03), s=18, marker="x", color="tab:red",
               transform=edge)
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


def _legend(fig: Figure, configs: Sequence[tuple[dict[str, Any], Any, str]]) -> None:
    from matplotlib.lines import Line2D

    def mark(label: str, **kw: Any) -> Line2D:
        return Line2D([], [], ls="none", label=label, **kw)

    handles = [mark(g["configuration"] or "flown", marker="o", color=c) for g, _, c in configs]
    handles += [mark("hollow: acceptance failed", marker="o", mfc="none", color="black"),
                mark("no value (top edge)", marker="^", color="black"),
                mark("flight failed (bottom edge)", marker="x", color="tab:red")]
    per_row = max(1, int(fig.get_figwidth() / _LEGEND_ENTRY_IN))
    fig.legend(handles=handles, loc="outside lower center", ncols=min(len(handles), per_row),
               fontsize=8)


def plot_versus_parameters(configs: Sequence[tuple[dict[str, Any], list[dict[str, Any]], str]],
                           keys: Sequence[str], params: Sequence[str],
                           title: str) -> Figure | None:
    """One scenario's key metrics (rows) against its swept parameters (columns), one
    colour per configuration; None if there is no metric or parameter."""
    if not params or not keys:
        return None
    rows = [r for _, rs, _ in configs for r in rs]
    colours = [c for _, rs, c in configs for _ in rs]
    fig, axes = _figure(len(keys), len(params), title, SCATTER_PANEL_SIZE_IN)
    for i, m in enumerate(keys):
        for j, p in enumerate(params):
            _panel(axes[i, j], rows, colours, m, p)
            if i == len(keys) - 1:
                axes[i, j].set_xlabel(p, fontsize=9)
            if j == 0:
                axes[i, j].set_ylabel(metric_label(m), fontsize=8)
    _legend(fig, configs)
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
    written: list[Path] = []
    inputs = summary["configuration_inputs"]
    for name, scenario_rows in scenario_groups(rows).items():
        configs = _configurations([g for g in summary["groups"] if g["scenario"] == name],
                                  scenario_rows, inputs)
        flown = [r for r in scenario_rows if r.get("status") == "ok"]
        keys = key_metrics(flown, commanded_channels(name))
        params = [p for p in summary["swept"] if p not in NOT_PERTURBATIONS
                  and len({repr(r.get(p)) for r in scenario_rows}) > 1]
        label = name or "sweep"
        prefix = _slug(name) + "-" if name else ""
        figures = {
            f"{prefix}hist.png": plot_histograms(
                configs, keys, f"{label}: the {sum(map(succeeded, flown))} of "
                f"{len(scenario_rows)} cases that succeeded"),
            f"{prefix}vs-params.png": plot_versus_parameters(
                configs, keys, params, f"{label}: metrics vs parameters"),
        }
        for file_name, fig in figures.items():
            if fig is None:
                continue
            plots_dir.mkdir(parents=True, exist_ok=True)
            fig.savefig(plots_dir / file_name, dpi=_DPI)
            written.append(plots_dir / file_name)
    return written
