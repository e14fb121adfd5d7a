"""Offline autotune: the PID cascade tuned for an airframe model in the in-process loop.

``quadsitl autotune AIRFRAME`` (a preset or an airframe TOML, e.g. what ``quadsitl
identify`` writes) tunes the gain set's cascade axis by axis, in two stages:

1. Pole placement (`firmware_py.autotune_design`): each axis is modelled from the
   airframe (motor time constant plus the control cycle's delay; the acceleration per
   commanded acceleration from the inertia and mass the flight controller is told over
   the true ones) and given the closed-loop poles the gain set has on the airframe it
   was tuned for, so that it answers a step as the reference does. Yaw (whose
   reaction torque acts without the lag) and the collective (no rate D) get the
   reference's loop gain back instead, the collective an integrator limit that holds a
   weight the controller is not told of, as the AUTOTUNE mode does.
2. Nelder-Mead on the step metrics measured in the closed loop: each evaluation flies
   the axis's report scenario in process (`quadsitl.runner.run_scenario`, the flight
   controller told ``AIRFRAME``, default sensor noise) and scores rise time, overshoot
   and settling time (`quadbase.metrics`, from the estimate as ``metrics.json``'s
   ``channels``) against :data:`TARGETS`, the default gains' figures on the ``report``
   airframe (README, "Gain sets"). The search moves the gains in log space within a
   factor :data:`SEARCH_FACTOR` of the better start; a flight that leaves its safety
   band (:data:`BAND`) is refused and counted.

Pitch starts from the roll result (the same normalised axis on a symmetric frame) and
is searched only where that misses its targets. The result is every gain-set parameter
(the whole ``gains`` block, so the file gives the same gains whatever set it is loaded
on) in ``NAME VALUE`` lines that ``quad-gcs param load`` and ``quadsitl fly --params``
read, and a before/after table.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
from scipy.optimize import minimize

from firmware_py.autotune_design import (
    SAMPLE_DELAY_CYCLES,
    AxisPlant,
    PlacementError,
    place_cascade,
    reference_poles,
)
from firmware_py.control import GAIN_SETS, GainSet
from firmware_py.params import ParamTable
from quadbase.metrics import channel_metrics
from simulator.airframe import Airframe, get_airframe

from .runner import RunConfig, run_scenario
from .vehicles import vehicle_config_for

__all__ = ["AXES", "BAND", "TARGETS", "AutotuneResult", "AxisResult", "StepTarget",
           "autotune", "axis_names", "axis_plant", "format_table", "gain_values", "meets",
           "min_settling_time_s", "placed_values", "score", "step_figures", "tuned_gains"]

AXES = ("roll", "pitch", "yaw", "altitude")
TOLERANCE = 1.2
"""A figure meets its target within 20 %: at most 1.2 times the reference."""
SEARCH_FACTOR = 3.0
"""The search keeps each gain within this factor of its start."""


@dataclass(frozen=True)
class StepTarget:
    """The reference step response of one axis (the README's default-gain figures on
    the ``report`` airframe) and the scenario that measures it."""

    scenario: str
    channel: str
    rise_time_s: float
    overshoot_pct: float
    settling_time_s: float

    def bounds(self) -> dict[str, float]:
        """Each figure's bound: :data:`TOLERANCE` times the reference."""
        return {k: TOLERANCE * getattr(self, k) for k in FIGURES}


FIGURES = ("rise_time_s", "overshoot_pct", "settling_time_s")
TARGETS = {
    "altitude": StepTarget("report-altitude-step", "altitude", 0.94, 0.9, 1.58),
    "roll": StepTarget("report-roll-step", "roll", 0.145, 2.23, 0.505),
    "pitch": StepTarget("report-pitch-step", "pitch", 0.144, 2.52, 0.515),
    "yaw": StepTarget("report-yaw-step", "yaw", 0.485, 1.4, 0.712),
}

BAND = {"max_tilt_deg": 25.0, "max_overshoot_pct": 50.0}
"""A tuning flight's safety band: roll and pitch within 25 degrees of level through the
flight, and the tuned channel's overshoot within 50 % of its step."""


def axis_names(axis: str, cascade: bool = True) -> tuple[str, ...]:
    """The parameters tuned for ``axis`` (rate PID, then the outer P)."""
    if axis == "altitude":
        return ("ALT_P", "ALT_I", "CTL_ALT_P", "ALT_IMAX") if cascade else (
            "ALT_P", "ALT_I", "ALT_D")
    up = axis.upper()
    names = (f"{up}_P", f"{up}_I", f"{up}_D")
    return (*names, f"{up}_ANG_P") if cascade else names


def axis_plant(airframe: Airframe, axis: str, *, control_rate_hz: float = 250.0,
               plant_mass_scale: float = 1.0, plant_inertia_scale: float = 1.0
               ) -> AxisPlant:
    """The pole-placement model of ``axis`` for a flight controller told ``airframe``
    flying it with its mass and inertia scaled as given (1: told the truth)."""
    tau = airframe.motor_time_constant_s + SAMPLE_DELAY_CYCLES / control_rate_hz
    scale = plant_mass_scale if axis == "altitude" else plant_inertia_scale
    return AxisPlant(gain=1.0 / scale, tau_s=tau)


def placed_values(gains: GainSet, axis: str, plant: AxisPlant,
                  control_rate_hz: float = 250.0) -> dict[str, float]:
    """Pole-placed values of :func:`axis_names` (the reference poles of ``gains``);
    the gain set's own values where it is no cascade or the placement fails."""
    own = dict(zip(axis_names(axis, gains.cascade), _current(gains, axis)))
    if not gains.cascade:
        return own
    if axis in ("yaw", "altitude"):
        return _loop_gain_values(axis, own, plant)
    try:
        g = place_cascade(plant, reference_poles(GAIN_SETS["default"], axis,
                                                 1.0 / control_rate_hz),
                          use_d=axis != "altitude")
    except PlacementError:
        return own
    return dict(zip(axis_names(axis), (g.kp, g.ki, g.kd, g.ka)))


def _loop_gain_values(axis: str, own: dict[str, float], plant: AxisPlant
                      ) -> dict[str, float]:
    """Yaw and the collective as the AUTOTUNE mode sets them (`firmware_py.autotune`):
    the rate P, I (and D) over the model's gain, the reference's loop gain back, with
    the outer P kept (the collective has no rate D to place the lag with; yaw's
    reaction torque acts without it); the collective's integrator limit holds the
    weight the controller is not told of, with room."""
    values = {n: (v if n.endswith(("ANG_P", "CTL_ALT_P", "IMAX")) else v / plant.gain)
              for n, v in own.items()}
    if axis == "altitude":
        weight_error = 9.80665 * (1.0 / plant.gain - 1.0)  # the accel that holds it
        values["ALT_IMAX"] = max(own["ALT_IMAX"], 1.5 * abs(weight_error) + 1.0)
    return values


def _current(gains: GainSet, axis: str) -> tuple[float, ...]:
    table = ParamTable({"gains": gains})
    return tuple(float(table.get(n)) for n in axis_names(axis, gains.cascade))


def score(figures: dict[str, float | None], target: StepTarget) -> float:
    """The cost of a step response: the sum of squared figure-to-reference ratios, plus
    a steep penalty beyond the reference (missing figure: ratio 5)."""
    cost = 0.0
    for k in FIGURES:
        m, ref = figures.get(k), getattr(target, k)
        if m is None or not math.isfinite(m):
            r = 5.0
        elif k == "overshoot_pct":
            r = (m + 0.5) / (ref + 0.5)
        else:
            r = m / ref
        cost += r * r + 20.0 * max(0.0, r - 1.0) ** 2
    return cost


@dataclass
class AxisResult:
    """One axis: its figures before and after, and what the search did."""

    axis: str
    before: dict[str, float | None]
    after: dict[str, float | None] = field(default_factory=dict)
    placed: dict[str, float] = field(default_factory=dict)
    tuned: dict[str, float] = field(default_factory=dict)
    evaluations: int = 0
    band_violations: int = 0


@dataclass
class AutotuneResult:
    """The tuned gain set, every gains-block parameter of it, and the axes' results."""

    airframe: str
    start: str
    gains: GainSet
    axes: dict[str, AxisResult]

    def values(self) -> list[tuple[str, float]]:
        """Every parameter of the tuned gain set (MAVLink names, wire values)."""
        return gain_values(self.gains)

    @property
    def band_violations(self) -> int:
        return sum(a.band_violations for a in self.axes.values())


def gain_values(gains: GainSet) -> list[tuple[str, float]]:
    """Every parameter of a gain set's block, in the table's order."""
    return [(n, float(v)) for n, v in ParamTable({"gains": gains}).items()]


def tuned_gains(start: GainSet, values: dict[str, float]) -> GainSet:
    """``start`` with ``values`` (MAVLink names) set."""
    table = ParamTable({"gains": start})
    for name, value in values.items():
        ok, reason = table.set(name, value)
        if not ok:
            raise ValueError(reason)
    return replace(table.block("gains"), name=f"{start.name}-tuned")


class _Flights:
    """Flies one axis's scenario with candidate gains and scores it."""

    def __init__(self, base: RunConfig, start: GainSet) -> None:
        self.base, self.start = base, start
        self.count = 0
        self.violations = 0
        self._seen: dict[tuple, tuple[dict, bool]] = {}

    def figures(self, axis: str, values: dict[str, float]) -> tuple[dict, bool]:
        """The axis's step figures with ``values`` set, and whether the flight stayed
        within :data:`BAND`."""
        key = (axis, *sorted(values.items()))
        if key not in self._seen:
            self._seen[key] = self._fly(axis, values)
        return self._seen[key]

    def _fly(self, axis: str, values: dict[str, float]) -> tuple[dict, bool]:
        target = TARGETS[axis]
        cfg = replace(self.base, params=tuple(gain_values(tuned_gains(self.start, values))))
        self.count += 1
        try:
            result = run_scenario(target.scenario, cfg)
        except (RuntimeError, ValueError):
            self.violations += 1
            return {}, False
        cols = result.columns
        figures = _figures_of(result, axis)
        tilt = max(float(np.max(np.abs(cols["true_roll_deg"]))),
                   float(np.max(np.abs(cols["true_pitch_deg"]))))
        os_pct = figures.get("overshoot_pct") or 0.0
        inside = tilt <= BAND["max_tilt_deg"] and os_pct <= BAND["max_overshoot_pct"]
        if not inside:
            self.violations += 1
        return figures, inside

    def cost(self, axis: str, values: dict[str, float]) -> float:
        figures, inside = self.figures(axis, values)
        return score(figures, TARGETS[axis]) if inside else 1e3


def _search(flights: _Flights, axis: str, start: dict[str, float], max_evaluations: int
            ) -> tuple[dict[str, float], float]:
    """Nelder-Mead in log space around ``start``; the best values and their cost. An
    integrator limit stays as it starts (it holds the weight error; lowered, the step
    metrics would not see the standing error it leaves)."""
    names = [n for n in start if not n.endswith("IMAX")]
    fixed = {n: v for n, v in start.items() if n not in names}
    x0 = np.log(np.maximum([start[n] for n in names], 1e-6))
    span = math.log(SEARCH_FACTOR)
    best: dict = {"cost": math.inf, "values": dict(start)}

    def values_of(x: np.ndarray) -> dict[str, float]:
        return {**{n: float(math.exp(v)) for n, v in zip(names, x)}, **fixed}

    def f(x: np.ndarray) -> float:
        v = values_of(x)
        c = flights.cost(axis, v)
        if c < best["cost"]:
            best.update(cost=c, values=v)
        return c

    simplex = [x0] + [x0 + 0.25 * np.eye(len(names))[i] for i in range(len(names))]
    minimize(f, x0, method="Nelder-Mead",
             bounds=[(v - span, v + span) for v in x0],
             options={"maxfev": max_evaluations, "initial_simplex": np.array(simplex),
                      "xatol": 0.02, "fatol": 0.01})
    return best["values"], best["cost"]


def autotune(airframe: str, *, gains: str = "default", evaluations_per_axis: int = 30,
             axes: Sequence[str] = AXES, plant_mass_scale: float = 1.0,
             plant_inertia_scale: float = 1.0, seed: int = 1,
             progress: Callable[[str], None] | None = None) -> AutotuneResult:
    """Tune ``gains`` for ``airframe`` (preset name or TOML path); see the module doc.

    Parameters
    ----------
    airframe : str
        The model tuned for; the flight controller is told it.
    gains : str
        The gain set to start from ("default" or "report"; pole placement needs the
        cascade of "default", "report" is searched from its own values).
    evaluations_per_axis : int
        Flights of the Nelder-Mead search per axis (about 1 s each).
    axes : sequence of str
        Some of "roll", "pitch", "yaw", "altitude".
    plant_mass_scale, plant_inertia_scale : float
        The vehicle's true mass and inertia over those of ``airframe`` (1: the model
        is the truth).
    progress : callable, optional
        Called with one line per stage.
    """
    say = progress or (lambda line: None)
    unknown = sorted(set(axes) - set(AXES))
    if unknown or not axes:
        raise ValueError(f"axes: use some of {list(AXES)}, got {list(axes)}")
    if gains not in GAIN_SETS:
        raise ValueError(f"gains: use one of {sorted(GAIN_SETS)}, got {gains!r}")
    frame = get_airframe(airframe)
    vehicle_config_for(frame)  # an airframe the flight controller cannot be told: now
    start = GAIN_SETS[gains]
    base = RunConfig(gains=gains, airframe=airframe, seed=seed,
                     plant_mass_scale=plant_mass_scale, plant_inertia_scale=plant_inertia_scale)
    flights = _Flights(base, start)
    tuned: dict[str, float] = {}
    results: dict[str, AxisResult] = {}
    for axis in [a for a in AXES if a in axes]:
        results[axis] = _tune_axis(flights, axis, frame, base, start, tuned,
                                   evaluations_per_axis, say)
        tuned.update(results[axis].tuned)
    final = tuned_gains(start, tuned)
    after = _Flights(replace(base, params=tuple(gain_values(final))), final)
    for axis, res in results.items():
        res.after, inside = after.figures(axis, {})
        res.band_violations += 0 if inside else 1
    return AutotuneResult(airframe=airframe, start=gains, gains=final, axes=results)


def _tune_axis(flights: _Flights, axis: str, frame: Airframe, base: RunConfig,
               start: GainSet, tuned: dict[str, float], max_evaluations: int,
               say: Callable[[str], None]) -> AxisResult:
    """One axis: before, pole placement, search (pitch: from roll's result first)."""
    count, violations = flights.count, flights.violations
    own = dict(zip(axis_names(axis, start.cascade), _current(start, axis)))
    before, _ = flights.figures(axis, own)
    plant = axis_plant(frame, axis, control_rate_hz=base.control_rate_hz,
                       plant_mass_scale=base.plant_mass_scale,
                       plant_inertia_scale=base.plant_inertia_scale)
    placed = placed_values(start, axis, plant, base.control_rate_hz)
    starts = [own, placed]
    if axis == "pitch" and "ROLL_P" in tuned:
        starts.append({n.replace("ROLL", "PITCH"): v for n, v in tuned.items()
                       if n.startswith("ROLL")})
    costs = [score(before, TARGETS[axis])] + [flights.cost(axis, s) for s in starts[1:]]
    best = starts[int(np.argmin(costs))]
    cost = min(costs)
    say(f"{axis}: start cost {costs[0]:.2f}, pole placement {costs[1]:.2f}"
        + (f", roll's gains {costs[2]:.2f}" if len(costs) > 2 else ""))
    if _misses(flights, axis, best) and max_evaluations > 0:
        best, cost = _search(flights, axis, best, max_evaluations)
        say(f"{axis}: searched, cost {cost:.2f}")
    return AxisResult(axis, before, placed=placed, tuned=best,
                      evaluations=flights.count - count,
                      band_violations=flights.violations - violations)


def _misses(flights: _Flights, axis: str, values: dict[str, float]) -> bool:
    figures, inside = flights.figures(axis, values)
    return not inside or not meets(figures, axis)


def meets(figures: dict[str, float | None], axis: str) -> bool:
    """Every figure of ``axis`` at most its bound (:meth:`StepTarget.bounds`)."""
    bounds = TARGETS[axis].bounds()
    return all(figures.get(k) is not None and figures[k] <= bounds[k]  # type: ignore[operator]
               for k in FIGURES)


def step_figures(cfg: RunConfig, axis: str) -> dict[str, float | None]:
    """Rise time, overshoot and settling time of ``axis``'s report scenario flown with
    ``cfg`` (from the estimate, as ``metrics.json``'s ``channels``)."""
    return _figures_of(run_scenario(TARGETS[axis].scenario, cfg), axis)


def _figures_of(result: Any, axis: str) -> dict[str, float | None]:
    target = TARGETS[axis]
    m = channel_metrics(result.columns, [target.channel], "est",
                        measure_at_s=result.scenario.measure_at_s)[target.channel]
    return {k: m.get(k) for k in FIGURES}


def min_settling_time_s(airframe: Airframe, step_m: float = 5.0, band: float = 0.02,
                        plant_mass_scale: float = 1.0, dt_s: float = 5e-4) -> float:
    """A lower bound on any controller's settling time of an altitude step from rest
    on the ground [s]: full thrust, then none (the fastest way in), switched so that
    the coast peaks at the band's top; the time it enters the band.

    The plant: rotor thrust through the motor lag (first order), the airframe's linear
    drag in z, gravity; thrust between 0 and the rotors' full thrust.
    """
    m = airframe.mass_kg * plant_mass_scale
    full_n = airframe.max_thrust_n
    drag = airframe.drag_linear_n_s_m[2]
    tau = airframe.motor_time_constant_s
    g = 9.80665
    lo, hi = step_m * (1.0 - band), step_m * (1.0 + band)
    if full_n <= m * g:
        return math.inf
    switch_lo, switch_hi = 0.0, 60.0
    for _ in range(40):  # bisection on the switch time: the coast's peak reaches hi
        switch = 0.5 * (switch_lo + switch_hi)
        peak, entered = _coast(m, full_n, drag, tau, g, switch, lo, dt_s)
        if peak >= hi:
            switch_hi = switch
        else:
            switch_lo = switch
    return _coast(m, full_n, drag, tau, g, switch_hi, lo, dt_s)[1]


def _coast(m: float, full_n: float, drag: float, tau: float, g: float, switch_s: float,
           lo: float, dt_s: float) -> tuple[float, float]:
    """Full thrust until ``switch_s``, then none: (peak altitude, time it reached lo)."""
    z = v = f = t = 0.0
    entered = math.inf
    alpha = dt_s / tau
    while t < switch_s or v > 0.0:
        f += alpha * ((full_n if t < switch_s else 0.0) - f)
        a = (f - drag * v) / m - g
        if z <= 0.0 and a < 0.0 and v <= 0.0:
            a = v = 0.0
        v += a * dt_s
        z += v * dt_s
        t += dt_s
        if z >= lo and entered == math.inf:
            entered = t
        if t > 120.0:
            break
    return z, entered


def format_table(result: AutotuneResult) -> str:
    """The before/after step-metric table (Markdown)."""
    lines = ["| axis | figure | reference | bound (x1.2) | before | after | met |",
             "|---|---|---|---|---|---|---|"]
    for axis, res in result.axes.items():
        target = TARGETS[axis]
        bounds = target.bounds()
        for k in FIGURES:
            after = res.after.get(k)
            met = after is not None and after <= bounds[k]
            lines.append(f"| {axis} | {k} | {getattr(target, k):.3g} | {bounds[k]:.3g} | "
                         f"{_fmt(res.before.get(k))} | {_fmt(after)} | "
                         f"{'yes' if met else 'NO'} |")
    return "\n".join(lines)


def _fmt(v: float | None) -> str:
    return "-" if v is None else f"{v:.3g}"
