"""One case of a sweep: fly it in process and turn it into a row.

:func:`fly_case` flies a case's inputs (`quadsitl.sweep.spec.PARAMETERS`) with the
in-process runner (`quadsitl.runner.run_scenario`, as ``quadsitl fly --in-process``
does) and returns a flat row of JSON scalars: the inputs under their own names, the
outcome (``status``, ``error``, ``passed``), the metrics of
`quadbase.metrics.run_metrics` (as the run folder's ``metrics.json`` has them) as
``metric.<channel>.<name>`` and the times. It never raises for a bad flight: a flight
that raises is a row with ``status`` "failed" and the error in one line.
:func:`reproduce_command` is the ``quadsitl fly`` command that flies a case again,
exactly.

Row keys
--------
``metric.<channel>.<name>``
    Step metrics of the flight controller's estimate against the set-point (metrics.json
    ``channels``), e.g. ``metric.altitude.overshoot_pct``.
``metric.<channel>_true.<name>``
    The same of the true state (``channels_true``).
``metric.estimator.<name>``
    The estimate's RMS errors (``estimator``), e.g. ``metric.estimator.attitude_rms_deg``.
``metric.position.<name>``
    A navigation scenario's scalar position metrics (``position``; a yes/no figure as
    1.0 / 0.0).
A metric that does not apply (a channel without a step has no rise time) is NaN.

Acceptance (``passed``)
-----------------------
The scenario files state no tolerances, so a finished flight passes when it flew what
the scenario asked without coming to harm: every event the scenario sent was accepted
(an arming refused, e.g. by an estimator that has not converged, fails it); the vehicle
never tilted beyond :data:`MAX_TILT_DEG` and never met the ground descending faster
than :data:`IMPACT_SPEED_M_S`; a set-point scenario that ends in the air ends armed,
within :data:`FINAL_ALTITUDE_TOLERANCE_M` of its altitude set-point (unless an event
of :data:`ENDS_OTHERWISE` lands it, changes its mode or injects a fault: then coming to
no harm is the test); a navigation scenario reaches all its waypoints. A failed flight
does not pass.
"""

from __future__ import annotations

import math
import shlex
import time
from collections.abc import Mapping
from typing import Any

import numpy as np

from quadbase.metrics import run_metrics
from quadbase.scenario import Scenario, load_scenario

from ..flight import nav_plan_for
from ..runner import RunConfig, RunResult, RunStoppedError, run_scenario, wind_from_speed
from .spec import PARAMETERS, case_id

__all__ = ["ENDS_OTHERWISE", "FINAL_ALTITUDE_TOLERANCE_M", "IMPACT_SPEED_M_S", "MAX_TILT_DEG",
           "flight_row", "fly_case", "passed", "reproduce_command", "run_config"]

MAX_TILT_DEG = 60.0
"""Roll or pitch beyond this [deg]: the vehicle lost control."""
IMPACT_SPEED_M_S = 2.0
"""Descent speed [m/s] at the ground above which a touch-down is a crash (a landing
comes down at well under 1 m/s)."""
GROUND_BAND_M = 0.3
"""Altitude [m] below which the descent speed is checked against IMPACT_SPEED_M_S."""
FINAL_ALTITUDE_TOLERANCE_M = 0.5
"""Largest final altitude error [m] of a set-point scenario that ends in the air."""
ENDS_OTHERWISE = ("land", "disarm", "mode", "mission", "fault")
"""Event actions after which a set-point scenario need not end at its altitude
set-point (it lands, changes mode, or meets a fault the flight controller may answer by
landing)."""

_FLAGS = {  # input -> fly option, for the inputs beyond scenario, gains, controller...
    "mass_scale": "--mass-scale", "inertia_scale": "--inertia-scale",
    "motor_efficiency": "--motor-efficiency", "thrust_scale": "--thrust-scale",
    "wind_speed_m_s": "--wind-speed", "wind_dir_deg": "--wind-dir",
    "turbulence": "--turbulence", "noise_scale": "--noise-scale",
}


def _completed(inputs: Mapping[str, Any], scenario: Scenario) -> dict[str, Any]:
    """``inputs`` with every parameter, as :func:`fly_case` flies them: a missing one
    takes its default (airframe and gains: the scenario's suggestion; seed: 1, as
    ``quadsitl fly``'s)."""
    unknown = sorted(set(inputs) - set(PARAMETERS))
    if unknown:
        raise ValueError(f"unknown input {unknown[0]!r} (use {list(PARAMETERS)})")
    defaults = {"airframe": scenario.airframe or "report",
                "gains": scenario.gains or "default", "seed": 1}
    return {name: inputs.get(name, defaults.get(name, p.default))
            for name, p in PARAMETERS.items()}


def run_config(inputs: Mapping[str, Any], scenario: Scenario) -> RunConfig:
    """The runner's configuration of a case (as ``quadsitl fly``'s options make it)."""
    values = _completed(inputs, scenario)
    return RunConfig(
        gains=str(values["gains"]), controller=str(values["controller"]),
        airframe=str(values["airframe"]), seed=int(values["seed"]),
        gps_realistic=scenario.gps_realistic,
        wind=wind_from_speed(float(values["wind_speed_m_s"]),
                             float(values["wind_dir_deg"]), str(values["turbulence"])),
        plant_mass_scale=float(values["mass_scale"]),
        plant_inertia_scale=float(values["inertia_scale"]),
        motor_efficiency=float(values["motor_efficiency"]),
        thrust_scale=float(values["thrust_scale"]),
        noise_scale=float(values["noise_scale"]))


def fly_case(inputs: dict) -> dict:
    """Fly one case in process; its row (see the module docstring).

    Parameters
    ----------
    inputs : dict
        A case's inputs (`quadsitl.sweep.spec.Case.inputs`); a missing parameter takes
        its default.

    Returns
    -------
    dict
        The row: the inputs, ``status`` ("ok" or "failed"), ``error`` ("" or one line),
        ``passed``, the metrics, ``sim_time_s`` and ``wall_time_s``. Never raises for a
        bad flight; KeyboardInterrupt and SystemExit propagate (an interrupted flight
        raises KeyboardInterrupt).
    """
    row: dict[str, Any] = dict(inputs)
    start = time.perf_counter()
    try:
        scenario = load_scenario(str(inputs["scenario"]))
        result = run_scenario(scenario, run_config(inputs, scenario))
    except RunStoppedError as exc:
        if exc.interrupted is not None:
            raise KeyboardInterrupt(exc.interrupted) from None
        return _failed(row, exc, start)
    except Exception as exc:
        return _failed(row, exc, start)
    try:
        row.update(flight_row(result))
    except Exception as exc:  # e.g. a log that cannot be measured
        return _failed(row, exc, start)
    row["wall_time_s"] = time.perf_counter() - start
    return row


def _failed(row: dict[str, Any], exc: BaseException, start: float) -> dict[str, Any]:
    text = " ".join(str(exc).split()) or "(no message)"
    row.update(status="failed", error=f"{type(exc).__name__}: {text}", passed=False,
               sim_time_s=math.nan, wall_time_s=time.perf_counter() - start)
    return row


def flight_row(result: RunResult) -> dict[str, Any]:
    """The outcome and metric part of a finished flight's row (no wall time)."""
    metrics = run_metrics(result.columns, result.scenario.channels,
                          sim_time_s=result.sim_time_s, wall_time_s=result.wall_time_s,
                          measure_at_s=result.scenario.measure_at_s,
                          plan=nav_plan_for(result.scenario))
    row: dict[str, Any] = {"status": "ok", "error": "",
                           "passed": passed(result, metrics)}
    for section, suffix in (("channels", ""), ("channels_true", "_true")):
        for channel, values in metrics[section].items():
            row.update(_scalars(f"metric.{channel}{suffix}", values))
    row.update(_scalars("metric.estimator", metrics["estimator"]))
    if metrics.get("position") is not None:
        row.update(_scalars("metric.position", metrics["position"]))
    row["sim_time_s"] = float(result.sim_time_s)
    return row


def _scalars(prefix: str, values: Mapping[str, Any]) -> dict[str, float]:
    """The numeric entries of a metrics section as floats (None: NaN; a yes/no: 1/0);
    text and lists are left out."""
    out = {}
    for name, value in values.items():
        if value is None or isinstance(value, (bool, int, float)):
            out[f"{prefix}.{name}"] = math.nan if value is None else float(value)
    return out


def passed(result: RunResult, metrics: Mapping[str, Any]) -> bool:
    """The acceptance of a finished flight (see the module docstring)."""
    if any(": refused" in text for _, text in result.events):
        return False
    c = result.columns
    tilt_deg = np.maximum(np.abs(c["true_roll_deg"]), np.abs(c["true_pitch_deg"]))
    if tilt_deg.size and float(np.max(tilt_deg)) > MAX_TILT_DEG:
        return False
    low = c["true_altitude_m"] < GROUND_BAND_M
    if np.any(c["true_climb_m_s"][low] < -IMPACT_SPEED_M_S):
        return False
    holds = not any(ev.action in ENDS_OTHERWISE for ev in result.scenario.events)
    if holds and "sp_altitude_m" in c and len(c["sp_altitude_m"]):
        target_m = float(c["sp_altitude_m"][-1])
        if target_m > GROUND_BAND_M and (
                c["armed"][-1] < 0.5
                or abs(float(c["true_altitude_m"][-1]) - target_m)
                > FINAL_ALTITUDE_TOLERANCE_M):
            return False
    position = metrics.get("position")
    return not (position is not None and position.get("all_waypoints_reached") is False)


def reproduce_command(inputs: dict) -> str:
    """The ``quadsitl fly ... --in-process`` command that flies the case again exactly
    (its run folder ``runs/case-CASE_ID``); perturbations at their defaults are left
    out."""
    scenario = load_scenario(str(inputs["scenario"]))
    values = _completed(inputs, scenario)
    words = ["quadsitl", "fly", str(values["scenario"]), "--in-process",
             "--gains", str(values["gains"]), "--controller", str(values["controller"]),
             "--airframe", str(values["airframe"]), "--seed", str(int(values["seed"]))]
    for name, flag in _FLAGS.items():
        value = values[name]
        if value != PARAMETERS[name].default:
            words += [flag, value if isinstance(value, str) else repr(float(value))]
    words += ["--out", f"runs/case-{case_id(values)}"]
    return shlex.join(words)
