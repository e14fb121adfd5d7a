"""The control laws compared: every law on the report's flights and a robustness set.

    python bench/controllers.py [--laws pid,pid-report,lqr,lqg,mpc,smc]
                                [--cases report-altitude-step,...,motor-50pct]
                                [--out runs/controllers] [--jobs N] [--seed 1]

Each law (``pid``: the PID with the ``default`` gains; ``pid-report``: the report's gain
set, a reference row; ``lqr``, ``lqg``, ``mpc``, ``smc``: `firmware_py.laws`) flies each
case in process (`quadsitl.runner.run_scenario`, on the ``report`` airframe unless the
case says otherwise), the runs spread over ``--jobs`` processes. A law the flight
controller cannot fly yet is skipped and the table says so.

The cases: the report's seven set-point scenarios, and the robustness set, each the
report's trajectory (altitude, roll, pitch and yaw together, from the ground) flown with
one thing changed: the plant's mass +30 %, its inertia +30 % and -30 % (the flight
controller still believes the nominal airframe), a 5 m/s wind with moderate turbulence,
the ``quad250`` and ``iris`` presets, every sensor's white noise x3 (noise bursts from
t = 0 on, `quadbase.faults.NoiseBurst`); and a hover at 10 m in which motor 1 drops to
50 % efficiency at 3 s (the first fault of ``motor-failure``).

Written into ``--out``: ``controllers.md`` and ``controllers.csv`` (one row per case and
law, columns below) and ``<case>.png`` per case (the set-point and every law's true
response of the case's channels, like the report's Fig. 26-29).

Columns (the step metrics of `quadbase.metrics.run_metrics` of the case's channel on the
flight controller's estimate, what the law regulates, as the README's results table
gives them: rise, overshoot, settling, steady-state error, tracking RMS; the figures
show the true state):

``att_rms_deg``
    Tracking RMS of roll, pitch and yaw together [deg, estimate].
``torque_ise``
    Control effort: the integral of the squared body torques the mixer delivered,
    ``int (U2^2 + U3^2 + U4^2) dt`` [N^2 m^2 s].
``thrust_rms_n``
    Control effort in thrust: RMS of the delivered collective thrust U1 about its median
    over the run [N].
``saturated_pct``
    Share of the scenario's control cycles in which the mixer reduced any demand (any
    flag of its `firmware_py.mixer.SaturationFlags`) [%].
``cycle_med_us``, ``cycle_max_us``
    Median and worst wall time of one control cycle (``FlightController.handle_sensor``)
    in the run [us]; a shared machine only adds to them.
``stable``
    ``yes`` when the true roll and pitch stay within 60 deg, every motor command is
    finite, the law never failed (the flight controller's selector hands over to the
    PID when a law raises or outputs a non-finite value), the failure detector reports
    no impact and no loss of control, the vehicle
    arms and is not disarmed but by a landing (LAND), and over the
    last second the estimated altitude is within 1 m of the flight controller's own
    set-point (or, while it flies a climb rate, as in a failsafe's landing, its climb
    rate within 1 m/s of the commanded one); else ``no`` and ``why``.
``detections``
    What the failure detector reported (e.g. ``motor failure``: the flight controller
    then lands, its failure action).
"""

from __future__ import annotations

import argparse
import csv
import math
import multiprocessing
import os
import sys
import time
from collections.abc import Callable, Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from scenarios import SCENARIOS  # noqa: E402  (bench/scenarios.py)

from firmware_py.failure_detector import FailureKind  # noqa: E402
from firmware_py.mixer import NO_SATURATION  # noqa: E402
from quadbase.metrics import run_metrics  # noqa: E402
from quadbase.scenario import Event, Scenario, load_scenario  # noqa: E402
from simulator.environment import WindParams  # noqa: E402

ATTITUDE = ("roll", "pitch", "yaw")
TILT_LIMIT_DEG = 60.0
"""A law whose vehicle tilts further than this [deg] is not stable."""
END_ALTITUDE_BOUND_M = 1.0
"""Largest altitude error [m] over the run's last second of a stable law."""
UNSTABLE_DETECTIONS = (FailureKind.IMPACT, FailureKind.LOSS_OF_CONTROL)

LAWS: dict[str, tuple[str, str]] = {
    "pid": ("pid", "default"),
    "pid-report": ("pid", "report"),
    "lqr": ("lqr", "default"),
    "lqg": ("lqg", "default"),
    "mpc": ("mpc", "default"),
    "smc": ("smc", "default"),
}
"""Row name -> (control law, gain set). The gain set of a law other than the PID is the
one of the PID it falls back to."""


@dataclass(frozen=True)
class Case:
    """One flight of the study: a scenario, the channel measured and what is changed.

    Attributes
    ----------
    name : str
    scenario : str
        Shipped scenario name.
    channel : str
        The channel the table's step metrics measure.
    config : dict
        `quadsitl.runner.RunConfig` fields set for this case.
    first_events : int or None
        Keep only the scenario's first this many events (None: all).
    extra_events : tuple of Event
        Events added to the scenario's.
    what : str
        What is changed, for the figure's title ("" for a report scenario).
    description : str or None
        The scenario's description in its place (None: the scenario's).
    degraded : bool
        The vehicle may be unable to hold its altitude (a rotor that cannot give its
        share of the hover thrust): the end of the flight counts as stable if it holds
        the altitude or descends under control (at most
        :data:`CONTROLLED_DESCENT_M_S`, true), level and not spinning (no
        loss-of-control detection).
    """

    name: str
    scenario: str
    channel: str
    config: dict[str, Any] = field(default_factory=dict)
    first_events: int | None = None
    extra_events: tuple[Event, ...] = ()
    what: str = ""
    description: str | None = None
    degraded: bool = False


CONTROLLED_DESCENT_M_S = 2.0
"""The fastest true descent counted as controlled in a degraded case [m/s] (the failure
detector's impact descent rate near the ground)."""

WIND = WindParams(mean_wind_ned_m_s=(5.0, 0.0, 0.0), turbulence="moderate")
NOISE_X3 = tuple(Event(0.0, "fault", fault={"kind": "noise_burst", "sensor": sensor,
                                             "sigma_scale": 3.0, "duration_s": math.inf})
                 for sensor in ("accel", "gyro", "mag", "baro", "gps"))
"""Every sensor's white noise x3 from the scenario's start on (after the warm-up: with
twice the noise from power-on the attitude filter does not converge and the flight
controller refuses to arm)."""
REPORT_CASES = tuple(Case(name, name, channel) for name, channel in SCENARIOS
                     if name.startswith("report-"))
"""The report's scenarios of the README's results table (`bench/scenarios.py`)."""
ROBUSTNESS_CASES = tuple(Case(name, "report-trajectory", "altitude", config, what=what)
                         for name, config, what in (
    ("mass+30%", {"plant_mass_scale": 1.3}, "plant mass +30 %"),
    ("inertia+30%", {"plant_inertia_scale": 1.3}, "plant inertia +30 %"),
    ("inertia-30%", {"plant_inertia_scale": 0.7}, "plant inertia -30 %"),
    ("wind-5m/s", {"wind": WIND}, "5 m/s wind, moderate turbulence"),
    ("quad250", {"airframe": "quad250"}, "quad250 preset"),
    ("iris", {"airframe": "iris"}, "iris preset"),
)) + (
    Case("noise-x3", "report-trajectory", "altitude", extra_events=NOISE_X3,
         what="sensor white noise x3"),
    Case("motor-50pct", "motor-failure", "altitude", first_events=2, degraded=True,
         description="Hover at 10 m; motor 1 to 50 % efficiency at 3 s"),
)
CASES: dict[str, Case] = {c.name: c for c in REPORT_CASES + ROBUSTNESS_CASES}

COLUMNS = ("case", "law", "channel", "rise_s", "overshoot_pct", "settling_s", "sse",
           "tracking_rms", "att_rms_deg", "torque_ise", "thrust_rms_n", "saturated_pct",
           "cycle_med_us", "cycle_max_us", "stable", "why", "detections")
"""The table's columns (see the module docstring)."""


def case_scenario(case: Case) -> Scenario:
    """The case's scenario (with only its first events where the case says so)."""
    scenario = load_scenario(case.scenario)
    if case.first_events is None and not case.extra_events:
        return scenario
    events = scenario.events[:case.first_events] + case.extra_events
    return replace(scenario, name=case.name, events=events,
                   description=case.description or scenario.description)


def run_config(case: Case, law: str, seed: int = 1) -> Any:
    """The `quadsitl.runner.RunConfig` of one law on one case."""
    from quadsitl.runner import RunConfig

    controller, gains = LAWS[law]
    return RunConfig(gains=gains, controller=controller, seed=seed, **case.config)


class CycleTimer:
    """The wall time [us] of every scenario cycle's ``FlightController.handle_sensor``:
    pass :meth:`built` and :meth:`observe` to `quadsitl.runner.run_scenario`."""

    def __init__(self) -> None:
        self.cycle_us: list[float] = []
        self.fc: Any = None
        self._last_s = 0.0

    def built(self, plant: Any, fc: Any) -> None:
        self.fc = fc
        handle = fc.handle_sensor

        def timed(msg: Any) -> Any:
            t0 = time.perf_counter()
            out = handle(msg)
            self._last_s = time.perf_counter() - t0
            return out

        fc.handle_sensor = timed  # this flight controller only (an instance attribute)

    def observe(self, plant: Any, fc: Any, sample: Any) -> None:
        self.cycle_us.append(self._last_s * 1e6)


class _CycleWatch(CycleTimer):
    """Per scenario cycle: the controller cycle's wall time, the flight controller's
    own altitude (or climb-rate) set-point, the mixer's delivered U1..U4 and whether it
    saturated; what the failure detector reported; arming and disarming."""

    def __init__(self) -> None:
        super().__init__()
        self.u: list[tuple[float, float, float, float]] = []
        self.saturated = 0
        self.fc_setpoint: list[tuple[float, float]] = []  # altitude [m] or climb [m/s]
        self.armed_cycles = 0
        self.detected: dict[FailureKind, None] = {}  # (the detector forgets at disarm)
        self._detections: tuple = ()
        self.disarmed_in: list[str] = []  # the mode of each disarm in the scenario
        self._mode = ""
        self.own_estimate: list[tuple[float, ...] | None] = []
        """Per cycle, the estimate of a law that flies on its own (LQG's Kalman
        filter): euler [rad], altitude [m], climb rate [m/s]; None otherwise."""

    def observe(self, plant: Any, fc: Any, sample: Any) -> None:
        super().observe(plant, fc, sample)
        detections = fc.failures.detections
        if detections is not self._detections:
            self._detections = detections
            self.detected.update(dict.fromkeys(d.kind for d in detections))
        if fc.output.armed:
            self.armed_cycles += 1
        elif self._mode:
            self.disarmed_in.append(self._mode)
        self._mode = fc.status.mode.name if fc.output.armed else ""
        estimate = getattr(fc.laws.law, "estimate", None)
        if estimate is not None and getattr(fc.laws.law, "initialised", True):
            euler, _, alt, climb = estimate()
            self.own_estimate.append((*euler, alt, climb))
        else:
            self.own_estimate.append(None)
        sp = fc.setpoint
        holding = sp is not None and sp.altitude_m is not None
        self.fc_setpoint.append((sp.altitude_m if holding else math.nan,
                                 sp.climb_rate_m_s if sp is not None and not holding
                                 else math.nan))
        mix = fc.output.mixer
        if mix is None:
            self.u.append((0.0, 0.0, 0.0, 0.0))
            return
        self.u.append(mix.allocated)
        if mix.limits is not NO_SATURATION and mix.limits != NO_SATURATION:
            self.saturated += 1


def fly(job: tuple[Case, str, int]) -> dict[str, Any]:
    """One law on one case: its table row and the series its figure draws."""
    from quadsitl.runner import run_scenario

    case, law, seed = job
    scenario = case_scenario(case)
    cfg = run_config(case, law, seed)
    watch = _CycleWatch()
    try:
        result = run_scenario(scenario, cfg, observe=watch.observe, built=watch.built)
    except (RuntimeError, ValueError) as exc:  # a run that could not be flown
        return {"row": {"case": case.name, "law": law, "channel": case.channel,
                        "stable": "no", "why": f"not flown: {exc}"}, "series": None}
    cols = _regulated_estimate(result.columns, watch)
    metrics = run_metrics(cols, scenario.channels, sim_time_s=result.sim_time_s,
                          wall_time_s=result.wall_time_s, measure_at_s=scenario.measure_at_s)
    row = {"case": case.name, "law": law, "channel": case.channel,
           **_step_cells(metrics["channels"].get(case.channel) or {}),
           "att_rms_deg": _attitude_rms(metrics["channels"]),
           **_effort(watch, 1.0 / cfg.control_rate_hz),
           **_stability(cols, watch, case.degraded)}
    return {"row": row, "series": _series(cols, scenario, case)}


def _regulated_estimate(cols: dict[str, Any], watch: _CycleWatch) -> dict[str, Any]:
    """The log with its ``est_*`` columns replaced, where the law flew on an estimate of
    its own (LQG), by that estimate: the step metrics are on what each law regulates."""
    own = watch.own_estimate
    if len(own) != len(cols["est_roll_deg"]) or all(e is None for e in own):
        return cols
    cols = dict(cols)
    names = ("est_roll_deg", "est_pitch_deg", "est_yaw_deg", "est_altitude_m",
             "est_climb_m_s")
    for i, name in enumerate(names):
        column = np.array(cols[name], dtype=float)
        for k, e in enumerate(own):
            if e is not None:
                column[k] = math.degrees(math.remainder(e[i], math.tau)) if i < 3 else e[i]
        cols[name] = column
    return cols


def _step_cells(m: dict[str, Any]) -> dict[str, Any]:
    keys = {"rise_s": "rise_time_s", "overshoot_pct": "overshoot_pct",
            "settling_s": "settling_time_s", "sse": "steady_state_error",
            "tracking_rms": "tracking_rms"}
    return {cell: m.get(key) for cell, key in keys.items()}


def _attitude_rms(channels: dict[str, Any]) -> float | None:
    """RMS of the roll, pitch and yaw tracking RMS values of the commanded angles."""
    values = [channels[a]["tracking_rms"] for a in ATTITUDE
              if a in channels and channels[a].get("tracking_rms") is not None]
    return math.sqrt(sum(v * v for v in values) / len(values)) if values else None


def _effort(watch: _CycleWatch, dt_s: float) -> dict[str, Any]:
    """Control effort, saturation and cycle cost of the watched scenario cycles (each
    ``dt_s`` [s] long)."""
    n = len(watch.u)
    if n == 0:
        return {}
    u = np.asarray(watch.u)
    cycle_us = np.asarray(watch.cycle_us)
    return {"torque_ise": float(np.sum(u[:, 1:] ** 2) * dt_s),
            "thrust_rms_n": float(np.sqrt(np.mean((u[:, 0] - np.median(u[:, 0])) ** 2))),
            "saturated_pct": 100.0 * watch.saturated / n,
            "cycle_med_us": float(np.median(cycle_us)),
            "cycle_max_us": float(np.max(cycle_us))}


def _stability(cols: dict[str, np.ndarray], watch: _CycleWatch,
               degraded: bool = False) -> dict[str, str]:
    """``stable`` yes/no, ``why`` not, and the failure detector's ``detections``."""
    why = []
    tilt = max(float(np.max(np.abs(cols[f"true_{a}_deg"]))) for a in ("roll", "pitch"))
    if not tilt <= TILT_LIMIT_DEG:
        why.append(f"tilt {tilt:.0f} deg")
    esc = np.column_stack([v for k, v in cols.items() if k.startswith("esc_")])
    if not np.all(np.isfinite(esc)):
        why.append("non-finite motor command")
    kinds = list(watch.detected)
    why += [k.value for k in UNSTABLE_DETECTIONS if k in kinds]
    if watch.armed_cycles == 0:
        why.append("never armed")
    why += [f"disarmed in {mode}" for mode in watch.disarmed_in if mode != "LAND"]
    fallbacks = getattr(getattr(watch.fc, "laws", None), "fallbacks", 0)
    if fallbacks:
        why.append(f"the law failed: the PID took over ({fallbacks} time(s))")
    error = _end_error(cols, watch)
    if error is not None and degraded:
        error = _uncontrolled_descent(cols)
    if error is not None:
        why.append(error)
    return {"stable": "no" if why else "yes", "why": "; ".join(why),
            "detections": ", ".join(k.value for k in kinds)}


def _uncontrolled_descent(cols: dict[str, np.ndarray]) -> str | None:
    """A degraded case's end: None while the true descent in the last second (while
    airborne) is at most :data:`CONTROLLED_DESCENT_M_S`, else what was seen."""
    t, alt = cols["time_s"], cols["true_altitude_m"]
    sink = -np.gradient(alt, t)
    window = (t >= t[-1] - 1.0) & (alt > 0.3)
    if np.any(window) and not float(np.max(sink[window])) <= CONTROLLED_DESCENT_M_S:
        return f"descending at {float(np.max(sink[window])):.1f} m/s at the end"
    return None


def _end_error(cols: dict[str, np.ndarray], watch: _CycleWatch) -> str | None:
    """What is wrong with the last second's altitude, or None: the estimated altitude
    within :data:`END_ALTITUDE_BOUND_M` of the flight controller's own set-point while
    it holds one, its climb rate within 1 m/s of the commanded one while it flies a
    climb rate (a failsafe's landing)."""
    last = cols["time_s"] >= cols["time_s"][-1] - 1.0
    sp = np.asarray(watch.fc_setpoint)[last]
    holding = np.isfinite(sp[:, 0])
    alt_err = np.abs(cols["est_altitude_m"][last] - sp[:, 0])[holding]
    if len(alt_err) and not float(np.max(alt_err)) <= END_ALTITUDE_BOUND_M:
        return f"altitude error {float(np.max(alt_err)):.2f} m at the end"
    climbing = np.isfinite(sp[:, 1])
    climb_err = np.abs(cols["est_climb_m_s"][last] - sp[:, 1])[climbing]
    if len(climb_err) and not float(np.max(climb_err)) <= 1.0:
        return f"climb-rate error {float(np.max(climb_err)):.2f} m/s at the end"
    return None


def plotted_channels(scenario: Scenario, channel: str) -> list[str]:
    """The figure's channels: the measured one, then every other whose set-point moves."""
    out = [channel]
    for track in scenario.tracks:
        if track.name != channel and len(set(track.values)) > 1:
            out.append(track.name)
    return out


def _series(cols: dict[str, np.ndarray], scenario: Scenario, case: Case
            ) -> dict[str, np.ndarray]:
    """Time, and the set-point and true response of each plotted channel."""
    out = {"time_s": cols["time_s"]}
    sp = scenario.setpoint_columns(cols["time_s"])
    for ch in plotted_channels(scenario, case.channel):
        unit = "m" if ch == "altitude" else "deg"
        true = cols[f"true_{ch}_{unit}"]
        if ch == "yaw":
            true = np.degrees(np.unwrap(np.radians(true)))
        out[f"sp_{ch}"] = cols.get(f"sp_{ch}_{unit}", sp[f"sp_{ch}_{unit}"])
        out[f"true_{ch}"] = true
    return out


def law_note(law: str) -> str | None:
    """None when the flight controller can fly ``law`` (a row name of :data:`LAWS`),
    else why not (a law not built yet, a design that fails for the report airframe)."""
    from firmware_py.build import build_flight_controller
    from quadsitl.vehicles import vehicle_config_for
    from simulator.airframe import get_airframe

    controller, gains = LAWS[law]
    try:
        build_flight_controller(vehicle_config_for(get_airframe("report")), gains,
                                law=controller)
    except (ValueError, TypeError, ImportError, NotImplementedError) as exc:
        return f"{type(exc).__name__}: {exc}"
    return None


def fly_all(jobs: Sequence[tuple[Case, str, int]], n_jobs: int) -> list[dict[str, Any]]:
    """:func:`fly` of every job, ``n_jobs`` at a time in forked processes (in this
    process where fork is not available or one job at a time is asked)."""
    if n_jobs > 1 and len(jobs) > 1 and "fork" in multiprocessing.get_all_start_methods():
        ctx = multiprocessing.get_context("fork")
        with ProcessPoolExecutor(min(n_jobs, len(jobs)), mp_context=ctx) as pool:
            return list(pool.map(fly, jobs))
    return [fly(job) for job in jobs]


def _cell(value: Any) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def write_table(rows: Sequence[dict[str, Any]], out: Path, notes: Sequence[str] = ()
                ) -> tuple[Path, Path]:
    """``controllers.csv`` (full precision, empty where undefined) and
    ``controllers.md`` (3 significant digits, ``-`` where undefined, then ``notes``)."""
    csv_path, md_path = out / "controllers.csv", out / "controllers.md"
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS)
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row[k] for k in COLUMNS})
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell(row.get(k)) for k in COLUMNS) + " |" for row in rows]
    if notes:
        lines += ["", *(f"- {note}" for note in notes)]
    md_path.write_text("\n".join(lines) + "\n")
    return csv_path, md_path


_UNIT = {"altitude": "m", "roll": "deg", "pitch": "deg", "yaw": "deg"}


def plot_case(case: Case, flights: dict[str, dict[str, np.ndarray]], out: Path) -> Path:
    """``<case>.png``: the set-point and each law's true response of the case's
    channels (one axes per channel), like the report's Fig. 26-29."""
    import textwrap

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    scenario = case_scenario(case)
    channels = plotted_channels(scenario, case.channel)
    height_in = 2.0 + 2.4 * len(channels)
    fig = Figure(figsize=(8, height_in))
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(channels), 1, sharex=True, squeeze=False)[:, 0]
    for ax, ch in zip(axes, channels):
        first = next(iter(flights.values()))
        ax.plot(first["time_s"], first[f"sp_{ch}"], color="k", linestyle="--",
                linewidth=1.2, label="set-point")
        for law, series in flights.items():
            ax.plot(series["time_s"], series[f"true_{ch}"], linewidth=1.2, label=law)
        ax.set_ylabel(f"{ch} [{_UNIT[ch]}]")
        ax.grid(True, alpha=0.3)
    axes[-1].set_xlabel("time [s]")
    what = f"{case.name}: {scenario.description}" + (f" ({case.what})" if case.what else "")
    fig.suptitle("\n".join(textwrap.wrap(f"true response of every law - {what}", 80)),
                 fontsize="medium")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.tight_layout(rect=(0.0, 0.4 / height_in, 1.0, 1.0))  # 0.4 in below: the legend
    fig.legend(handles, labels, loc="lower center", ncols=min(len(labels), 7),
               fontsize="small", frameon=False)
    path = out / f"{_file_name(case.name)}.png"
    fig.savefig(path, dpi=100)
    return path


def _file_name(case: str) -> str:
    """A case name as a file name (``wind-5m/s`` -> ``wind-5m-s``, ``mass+30%`` ->
    ``mass+30pct``)."""
    return case.replace("/", "-").replace("%", "pct")


def study(laws: Sequence[str], cases: Sequence[str], out: Path, n_jobs: int, seed: int = 1,
          progress: Callable[[str], None] = lambda line: None
          ) -> tuple[list[dict[str, Any]], list[str]]:
    """Fly ``laws`` on ``cases`` and write the table and the figures into ``out``; the
    rows and the notes (laws skipped)."""
    out.mkdir(parents=True, exist_ok=True)
    notes, flown = [], []
    for law in laws:
        why = law_note(law)
        if why is None:
            flown.append(law)
        else:
            notes.append(f"{law}: skipped, the flight controller cannot fly it ({why})")
    jobs = [(CASES[c], law, seed) for c in cases for law in flown]
    t0 = time.perf_counter()
    results = fly_all(jobs, n_jobs)
    progress(f"{len(jobs)} flights in {time.perf_counter() - t0:.1f} s on {n_jobs} "
             "process(es)")
    rows = [r["row"] for r in results]
    write_table(rows, out, notes)
    for c in cases:
        flights = {job[1]: r["series"] for job, r in zip(jobs, results)
                   if job[0].name == c and r["series"] is not None}
        if flights:
            plot_case(CASES[c], flights, out)
    return rows, notes


def _names(text: str, known: Sequence[str], what: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    unknown = [n for n in names if n not in known]
    if unknown or not names:
        raise argparse.ArgumentTypeError(f"unknown {what} {unknown}: use some of {list(known)}")
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--laws", type=lambda s: _names(s, list(LAWS), "law"),
                        default=list(LAWS), help="comma-separated (default: all)")
    parser.add_argument("--cases", type=lambda s: _names(s, list(CASES), "case"),
                        default=list(CASES), help="comma-separated (default: all)")
    parser.add_argument("--out", type=Path, default=Path("runs/controllers"))
    parser.add_argument("--jobs", type=int, default=os.cpu_count() or 1,
                        help="flights at once (default: the cores)")
    parser.add_argument("--seed", type=int, default=1, help="sensor-noise seed")
    args = parser.parse_args(argv)
    if args.jobs < 1:
        parser.error(f"--jobs: must be >= 1, got {args.jobs}")
    rows, notes = study(args.laws, args.cases, args.out, args.jobs, args.seed, print)
    print((args.out / "controllers.md").read_text(), end="")
    print(f"table and figures in {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
