"""The vocabulary of a sweep's rows, shared by its summary, tables and plots.

A row is one case as :func:`quadsitl.sweep.case.fly_case` returns it and the engine
completes it: its inputs under their own names, bookkeeping (:data:`BOOKKEEPING`) and
metrics ``metric.<channel>.<name>``. This module names those parts, tells a case that
succeeded, groups rows by scenario and configuration and picks each scenario's key
metrics (:mod:`quadsitl.sweep.summary` and :mod:`quadsitl.sweep.plots` read rows
through it).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from .stats import finite_number

if TYPE_CHECKING:
    from .spec import SweepSpec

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


def column_values(rows: Sequence[dict[str, Any]], key: str) -> list[Any]:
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
