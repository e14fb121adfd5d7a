"""PNG plots of a run, like the report's Fig. 26-32, and the run's time-series CSV.

Plots are drawn on :class:`matplotlib.figure.Figure` objects with the Agg canvas: no
display, no pyplot, no change to matplotlib's global backend.

Columns used (all optional except ``time_s``; a plot or line whose columns are missing
is left out):

``time_s``
    Time [s].
``true_altitude_m``, ``est_altitude_m``, ``sp_altitude_m``
    Altitude above the start [m, up]: truth, estimate, set-point.
``true_<a>_deg``, ``est_<a>_deg``, ``sp_<a>_deg`` for ``a`` in roll, pitch, yaw
    Euler angles [deg] (Z-Y-X): truth, estimate, set-point.
``esc_0`` .. ``esc_3``
    Motor commands [0, 1] (PX4 quad-X order).
``north_m``, ``east_m`` and ``down_m`` (or ``true_altitude_m``)
    Position in NED [m] (the true one in a simulated run; ``trajectory_label`` of
    :func:`make_plots` says which it is); the 3D plot shows east, north, up
    (right-handed).

A set-point column that is missing is drawn from the scenario instead when its input is
``"setpoint"``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

ANGLES = ("roll", "pitch", "yaw")
ESC_COLUMNS = ("esc_0", "esc_1", "esc_2", "esc_3")
_DPI = 100


def as_columns(data: Any) -> dict[str, np.ndarray]:
    """A dict of 1-D float arrays from a mapping of columns or a structured array."""
    names = getattr(getattr(data, "dtype", None), "names", None)
    if names is not None:
        data = {name: data[name] for name in names}
    if not isinstance(data, Mapping):
        raise ValueError("columns: must be a mapping of name -> array or a structured array")
    out: dict[str, np.ndarray] = {}
    length = None
    for name, values in data.items():
        a = np.asarray(values, dtype=float)
        if a.ndim != 1:
            raise ValueError(f"columns[{name!r}]: must be one-dimensional, got {a.shape}")
        if length is not None and len(a) != length:
            raise ValueError(f"columns[{name!r}]: length {len(a)}, others have {length}")
        length = len(a)
        out[str(name)] = a
    return out


def make_plots(columns: Any, scenario: Any | None, out_dir: str | Path,
               metrics: Mapping[str, Any] | None = None, *,
               trajectory_label: str = "true") -> list[Path]:
    """Write the run's PNG plots into ``out_dir``; return the written paths.

    Parameters
    ----------
    columns : mapping of str to array_like, or structured array
        Time series (see the module docstring for the column names).
    scenario : Scenario or None
        Gives titles, and set-points where the ``sp_`` columns are missing.
    out_dir : path
        Folder, created if needed.
    metrics : mapping, optional
        The :func:`quadbase.metrics.run_metrics` result; its per-channel numbers are
        printed on the response plots.
    trajectory_label : str
        What the position columns are, for the 3D plot's title: ``"true"`` (a simulated
        run's truth) or e.g. ``"vehicle estimate"`` (a telemetry log's position).

    Returns
    -------
    list of Path
        ``altitude.png``, ``attitude.png``, ``motors.png``, ``trajectory_3d.png``, each
        only if its columns are present; each PNG's ``Title`` text chunk holds its title.
    """
    cols = as_columns(columns)
    if "time_s" not in cols:
        raise ValueError("columns: missing column 'time_s'")
    if len(cols["time_s"]) < 2:
        raise ValueError("columns: need at least 2 samples to plot")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    _add_scenario_setpoints(cols, scenario)
    title = _title(scenario)
    channel_metrics = (metrics or {}).get("channels", {})
    written = []
    if not str(trajectory_label).strip():
        raise ValueError("trajectory_label: must not be empty")
    figures = (("altitude.png", _plot_altitude(cols, title, channel_metrics)),
               ("attitude.png", _plot_attitude(cols, title, channel_metrics)),
               ("motors.png", _plot_motors(cols, title, channel_metrics)),
               ("trajectory_3d.png", _plot_3d(cols, title, trajectory_label)))
    for name, fig in figures:
        if fig is not None:
            FigureCanvasAgg(fig)
            fig.savefig(out / name, dpi=_DPI, metadata={"Title": _figure_title(fig)})
            written.append(out / name)
    return written


def _figure_title(fig: Figure) -> str:
    """The figure's title on one line (the PNG's ``Title`` text chunk)."""
    text = fig.get_suptitle() or (fig.axes[0].get_title() if fig.axes else "")
    return " ".join(text.split())


def _title(scenario: Any | None) -> str:
    if scenario is None:
        return "run"
    description = getattr(scenario, "description", "")
    return f"{scenario.name}: {description}" if description else scenario.name


def _add_scenario_setpoints(cols: dict[str, np.ndarray], scenario: Any | None) -> None:
    if scenario is None or getattr(scenario, "input", None) != "setpoint":
        return
    for key, values in scenario.setpoint_columns(cols["time_s"]).items():
        cols.setdefault(key, values)


def _response_axes(ax, t, cols, channel: str, unit: str, metrics: Mapping[str, Any]):
    """Draw set-point, truth and estimate of one channel; False if nothing to draw."""
    styles = (("sp", "set-point", {"color": "k", "linestyle": "--"}),
              ("true", "true", {"color": "tab:blue"}),
              ("est", "estimated", {"color": "tab:orange", "alpha": 0.8}))
    drawn = False
    for prefix, label, style in styles:
        key = f"{prefix}_{channel}_{unit}"
        if key in cols:
            values = cols[key]
            if channel == "yaw" and prefix != "sp":
                values = np.degrees(np.unwrap(np.radians(values)))
            ax.plot(t, values, label=label, linewidth=1.2, **style)
            drawn = True
    ax.set_ylabel(f"{channel} [{unit}]")
    ax.grid(True, alpha=0.3)
    if drawn:
        ax.legend(loc="best", fontsize="small")
    if channel in metrics:
        ax.text(0.01, 0.03, _metrics_text(metrics[channel]), transform=ax.transAxes,
                fontsize="x-small", family="monospace", va="bottom",
                bbox={"facecolor": "white", "alpha": 0.7, "edgecolor": "none"})
    return drawn


def _metrics_text(m: Mapping[str, Any]) -> str:
    parts = []
    for key, label in (("rise_time_s", "rise"), ("overshoot_pct", "overshoot"),
                       ("settling_time_s", "settling"), ("steady_state_error", "sse"),
                       ("tracking_rms", "rms")):
        value = m.get(key)
        parts.append(f"{label} {'-' if value is None else format(value, '.3g')}")
    return "  ".join(parts)


def _plot_altitude(cols, title, metrics) -> Figure | None:
    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    if not _response_axes(ax, cols["time_s"], cols, "altitude", "m", metrics):
        return None
    ax.set_xlabel("time [s]")
    ax.set_title(f"altitude response - {title}", fontsize="medium")
    fig.tight_layout()
    return fig


def _plot_attitude(cols, title, metrics) -> Figure | None:
    if not any(f"{p}_{a}_deg" in cols for a in ANGLES for p in ("sp", "true", "est")):
        return None
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
    for ax, angle in zip(axes, ANGLES):
        _response_axes(ax, cols["time_s"], cols, angle, "deg", metrics)
    axes[-1].set_xlabel("time [s]")
    fig.suptitle(f"attitude responses - {title}", fontsize="medium")
    fig.tight_layout()
    return fig


def _plot_motors(cols, title, metrics) -> Figure | None:
    present = [name for name in ESC_COLUMNS if name in cols]
    if not present:
        return None
    fig = Figure(figsize=(8, 4.5))
    ax = fig.add_subplot()
    for name in present:
        ax.plot(cols["time_s"], cols[name], label=f"motor {int(name[-1]) + 1}", linewidth=1.0)
    ax.set_ylim(-0.05, 1.05)
    ax.set_xlabel("time [s]")
    ax.set_ylabel("motor command [0..1]")
    ax.grid(True, alpha=0.3)
    ax.legend(loc="best", fontsize="small")
    ax.set_title(f"motor commands - {title}", fontsize="medium")
    fig.tight_layout()
    return fig


def _plot_3d(cols, title, label: str) -> Figure | None:
    if "north_m" not in cols or "east_m" not in cols:
        return None
    if "down_m" in cols:
        up = -cols["down_m"]
    elif "true_altitude_m" in cols:
        up = cols["true_altitude_m"]
    else:
        return None
    north, east = cols["north_m"], cols["east_m"]
    fig = Figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    ax.plot(east, north, up, color="tab:blue", linewidth=1.2, label="trajectory")
    ax.scatter([east[0]], [north[0]], [up[0]], color="tab:green", label="start")
    ax.scatter([east[-1]], [north[-1]], [up[-1]], color="tab:red", label="end")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_zlabel("up [m]")
    ax.legend(loc="upper left", fontsize="small")
    ax.set_title(f"3D trajectory ({label})\n{title}", fontsize="medium")
    return fig


# CSV ---------------------------------------------------------------------------------

def write_timeseries_csv(path: str | Path, columns: Any,
                         order: Sequence[str] | None = None) -> Path:
    """Write columns as CSV (header row of names, ``%.10g`` numbers); return the path.

    ``order`` fixes the column order; default ``time_s`` first, then the given order.
    """
    cols = as_columns(columns)
    names = list(order) if order is not None else sorted(cols, key=lambda n: n != "time_s")
    missing = [n for n in names if n not in cols]
    if missing:
        raise ValueError(f"order: unknown column(s) {missing}")
    for name in names:
        if "," in name:
            raise ValueError(f"columns: name {name!r} contains a comma")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    table = np.column_stack([cols[n] for n in names]) if names else np.empty((0, 0))
    with path.open("w", newline="") as fh:
        fh.write(",".join(names) + "\n")
        if table.size:
            np.savetxt(fh, table, fmt="%.10g", delimiter=",")
    return path


def read_timeseries_csv(path: str | Path) -> dict[str, np.ndarray]:
    """Read a CSV written by :func:`write_timeseries_csv` into a dict of float arrays."""
    path = Path(path)
    try:
        with path.open() as fh:
            names = fh.readline().strip().split(",")
            rows = [line for line in fh if line.strip()]
    except FileNotFoundError:
        raise ValueError(f"time-series file {str(path)!r} not found") from None
    if names == [""]:
        raise ValueError(f"{path}: no header row")
    if not rows:
        return {name: np.empty(0) for name in names}
    try:
        table = np.loadtxt(rows, delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ValueError(f"{path}: not a numeric table: {exc}") from None
    if table.shape[1] != len(names):
        raise ValueError(f"{path}: {table.shape[1]} values per row, {len(names)} names")
    return {name: table[:, k].copy() for k, name in enumerate(names)}
