"""Closed-loop benchmark: real-time factor of the in-process runner, cost split.

    python bench/closed_loop.py [--scenario report-trajectory] [--gains default]
                                [--repeats 3] [--no-detail]

Flies the scenario in process (plant + sensors + flight-controller core in lockstep at
250 Hz control) at the default physics rate and at 1 kHz, and prints the real-time
factor and the cost per control cycle split into physics, sensors (sampling and
HIL_SENSOR conversion) and the flight controller's cycle
(``FlightController.handle_sensor``). Each figure is the best of ``--repeats`` runs
(timing on a shared machine only ever adds noise). The detail line splits the
controller's cycle into its stages (one more run per repeat, with a timer on every
stage; the timers add a few tenths of a microsecond per stage, so the stages sum to a
little more than the controller figure above): sensor intake, estimator, commander
(its inputs and its update; it runs every 5th cycle, the figure is per cycle), control
(set-points and the altitude/attitude controllers), mixer, failure detector, online
estimation (hover thrust and thrust/mass, `firmware_py.online_estimation`), and the
rest of the cycle's own code. The replay line times the controller alone: every input
the flight controller got in one run (sensor and GPS samples, set-points, commands) is
recorded and fed again, in order, to a copy of it as it was built, so it computes
exactly the same cycles (checked: the same last output); the figure is the thread's CPU
time per ``handle_sensor`` call (best of ``--repeats``, at least 5). Time spent waiting
for the CPU does not count there, but other jobs still slow it through the shared
caches, and the cycles run back to back with warm caches (no plant step in between), so
it is lower than the controller figure of the flight. The control-law lines (after
the others, in flights of their own, so the figures above are measured as before) time
every ``handle_sensor`` call of one flight per law (``pid``, with ``--gains``, and each
law of `firmware_py.laws` the flight controller can fly; the others say why not) and
give the median, the 99th percentile and the worst call [us, wall time] of the
scenario's cycles (the worst is where a loaded machine shows first), each the
best of ``--repeats`` flights. Run it on a quiet machine (``uptime`` shows the load).
"""

from __future__ import annotations

import argparse
import copy
import math
import statistics
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from firmware_py import commander, control, estimation, intake, loop, mixer  # noqa: E402
from firmware_py.laws import LAW_NAMES  # noqa: E402
from quadsitl.runner import RunConfig, run_scenario  # noqa: E402


class _Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn: Callable[..., Any]) -> None:
        self.fn, self.total_s, self.calls = fn, 0.0, 0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total_s += time.perf_counter() - t0
            self.calls += 1


STAGES: dict[str, tuple[tuple[type, str], ...]] = {
    "intake": ((intake.SensorIntake, "update"),),
    "estimator": ((estimation.Estimator, "update"),),
    "commander": ((loop.FlightController, "_commander_inputs"),
                  (commander.Commander, "update")),
    "control": ((loop.FlightController, "_setpoint"),
                (loop.FlightController, "_failsafe_setpoint"),
                (control.Controller, "update")),
    "mixer": ((mixer.Mixer, "update"),),
    "failure detector": ((loop.FlightController, "_watch_failures"),),
    "online estimation": ((loop.FlightController, "_estimate_online"),),
}
"""The controller's stages: the methods whose time each one adds up."""


@contextmanager
def _stage_timers() -> Iterator[dict[str, list[_Timed]]]:
    """Time every stage's methods (on their classes, restored on exit)."""
    timers: dict[str, list[_Timed]] = {}
    saved = []
    try:
        for stage, methods in STAGES.items():
            for cls, name in methods:
                original = cls.__dict__.get(name)
                if original is None:  # not in this version of the code
                    continue
                timed = _Timed(original)

                def method(self: Any, *args: Any, _t: _Timed = timed, **kwargs: Any) -> Any:
                    return _t(self, *args, **kwargs)

                saved.append((cls, name, original))
                setattr(cls, name, method)
                timers.setdefault(stage, []).append(timed)
        yield timers
    finally:
        for cls, name, original in reversed(saved):
            setattr(cls, name, original)


def split(scenario: str, gains: str, physics_rate_hz: float, detail: bool = False
          ) -> dict[str, float]:
    """Per-cycle cost [us] of physics, sensors and controller (instrumented run); with
    ``detail``, also of each stage of the controller and the rest of its cycle."""
    timers: dict[str, _Timed] = {}

    def built(plant: Any, fc: Any) -> None:
        # Instance attributes that shadow the methods: this run's plant and FC only are timed.
        timers["physics"] = plant.step = _Timed(plant.step)
        timers["sensors"] = plant.read_sensors = _Timed(plant.read_sensors)
        timers["controller"] = fc.handle_sensor = _Timed(fc.handle_sensor)

    with _stage_timers() if detail else _no_timers() as stage_timers:
        result = run_scenario(scenario, RunConfig(gains=gains, physics_rate_hz=physics_rate_hz),
                              built=built)
    cycles = timers["controller"].calls
    out = {k: v.total_s / cycles * 1e6 for k, v in timers.items()}  # per control cycle
    staged = 0.0
    for stage, ts in stage_timers.items():
        out[stage] = sum(t.total_s for t in ts) / cycles * 1e6
        staged += out[stage]
    if stage_timers:
        out["rest"] = out["controller"] - staged
    out["cycles"] = cycles
    out["scenario_wall_s"] = result.wall_time_s
    return out


@contextmanager
def _no_timers() -> Iterator[dict[str, list[_Timed]]]:
    yield {}


def best_split(scenario: str, gains: str, physics_rate_hz: float, repeats: int,
               detail: bool = False) -> dict[str, float]:
    """:func:`split` of ``repeats`` runs, each figure the smallest seen."""
    best: dict[str, float] = {}
    for _ in range(repeats):
        for key, value in split(scenario, gains, physics_rate_hz, detail).items():
            best[key] = min(best.get(key, value), value)
    return best


INPUTS = ("handle_sensor", "handle_gps", "set_guided", "set_sticks", "set_mode", "arm",
          "disarm", "takeoff", "land", "set_rc_lost", "set_gcs_lost")
"""The flight controller's inputs between and in its cycles."""

Call = tuple[str, tuple[Any, ...], dict[str, Any]]


def record(scenario: str, gains: str, physics_rate_hz: float) -> tuple[Any, list[Call], Any]:
    """Fly the scenario; the flight controller as built (a copy), every call to its
    :data:`INPUTS` in order, and its last output."""
    calls: list[Call] = []
    kept: dict[str, Any] = {}

    def built(plant: Any, fc: Any) -> None:
        kept["start"], kept["fc"] = copy.deepcopy(fc), fc
        for name in INPUTS:
            if hasattr(fc, name):  # (an older flight controller may lack one)
                setattr(fc, name, _recording(calls, name, getattr(fc, name)))

    run_scenario(scenario, RunConfig(gains=gains, physics_rate_hz=physics_rate_hz), built=built)
    return kept["start"], calls, kept["fc"].output


def _recording(calls: list[Call], name: str, method: Callable[..., Any]) -> Callable[..., Any]:
    def recorded(*args: Any, **kwargs: Any) -> Any:
        calls.append((name, args, kwargs))
        return method(*args, **kwargs)
    return recorded


def replay_cost(start: Any, calls: list[Call], last_output: Any, repeats: int) -> float:
    """Thread CPU time [us] per ``handle_sensor`` call of a replay of ``calls`` on copies
    of ``start`` (best of ``repeats``; the other inputs' own cost, timed without the
    cycles, is taken off). ValueError if a replay ends with another output."""
    cycles = sum(1 for name, _, _ in calls if name == "handle_sensor")
    best = math.inf
    for _ in range(repeats):
        fc, bare = copy.deepcopy(start), copy.deepcopy(start)
        bound = [(getattr(fc, name), a, k) for name, a, k in calls]
        others = [(getattr(bare, name), a, k) for name, a, k in calls if name != "handle_sensor"]
        t0 = time.thread_time()
        for fn, a, k in bound:
            fn(*a, **k)
        t1 = time.thread_time()
        for fn, a, k in others:
            fn(*a, **k)
        t2 = time.thread_time()
        if fc.output != last_output:
            raise ValueError("the replay computed other cycles than the recorded run")
        best = min(best, ((t1 - t0) - (t2 - t1)) / cycles * 1e6)
    return best


def realtime_factor(scenario: str, gains: str, physics_rate_hz: float, repeats: int) -> float:
    """Best-of-``repeats`` real-time factor, warm-up included (uninstrumented)."""
    best = 0.0
    for _ in range(repeats):
        r = run_scenario(scenario, RunConfig(gains=gains, physics_rate_hz=physics_rate_hz))
        total_sim = r.sim_time_s + r.warmup_sim_s
        best = max(best, total_sim / (r.wall_time_s + r.warmup_wall_s))
    return best


def law_cycle_cost(scenario: str, gains: str, controller: str, repeats: int
                   ) -> tuple[float, float, float, int]:
    """Median, 99th percentile and worst wall time [us] of one control cycle
    (``handle_sensor``) over the scenario's cycles of a flight with ``controller``, each
    the smallest of ``repeats`` flights, and the cycles per flight."""
    from controllers import CycleTimer

    best_median = best_p99 = best_worst = math.inf
    cycles = 0
    for _ in range(repeats):
        timer = CycleTimer()
        run_scenario(scenario, RunConfig(gains=gains, controller=controller),
                     built=timer.built, observe=timer.observe)
        cycles = len(timer.cycle_us)
        best_median = min(best_median, statistics.median(timer.cycle_us))
        best_p99 = min(best_p99, statistics.quantiles(timer.cycle_us, n=100)[98])
        best_worst = min(best_worst, max(timer.cycle_us))
    return best_median, best_p99, best_worst, cycles


def print_law_costs(scenario: str, gains: str, repeats: int) -> None:
    """One line per control law: its cycle's median and worst cost, or why it was not
    flown."""
    from controllers import law_note  # the study's own check of a law

    for controller in LAW_NAMES:
        why = None if controller == "pid" else law_note(controller)
        if why is not None:
            print(f"control law {controller}: not flown ({why})")
            continue
        median, p99, worst, cycles = law_cycle_cost(scenario, gains, controller, repeats)
        print(f"control law {controller}: cycle median {median:.1f} us, 99th percentile "
              f"{p99:.1f} us, worst {worst:.1f} us ({cycles} cycles, best of {repeats})")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=(__doc__ or "").splitlines()[0])
    parser.add_argument("--scenario", default="report-trajectory")
    parser.add_argument("--gains", default="default")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--no-detail", action="store_true",
                        help="skip the split of the controller's cycle into its stages")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats: must be >= 1, got {args.repeats}")
    print(f"scenario {args.scenario}, gains {args.gains}, control 250 Hz, "
          f"best of {args.repeats}")
    for rate in (RunConfig().physics_rate_hz, 1000.0):
        rtf = realtime_factor(args.scenario, args.gains, rate, args.repeats)
        s = best_split(args.scenario, args.gains, rate, args.repeats)
        total = s["physics"] + s["sensors"] + s["controller"]
        print(
            f"physics {rate:6.0f} Hz: {rtf:5.1f}x real time; per 4 ms cycle "
            f"physics {s['physics']:5.1f} us, sensors {s['sensors']:5.1f} us, "
            f"controller {s['controller']:5.1f} us (sum {total:5.1f} us; "
            f"{4000 / total:4.0f}x if nothing else ran)"
        )
    start, calls, last = record(args.scenario, args.gains, RunConfig().physics_rate_hz)
    cost = replay_cost(start, calls, last, max(args.repeats, 5))
    print(f"controller cycle replayed: {cost:.1f} us thread CPU time per cycle "
          f"(best of {max(args.repeats, 5)})")
    if not args.no_detail:
        d = best_split(args.scenario, args.gains, RunConfig().physics_rate_hz, args.repeats,
                       detail=True)
        parts = ", ".join(f"{k} {d[k]:.1f}" for k in (*STAGES, "rest") if k in d)
        print(f"controller stages per cycle [us], timed: {parts} "
              f"(sum {d['controller']:.1f})")
    print_law_costs(args.scenario, args.gains, args.repeats)
    return 0


if __name__ == "__main__":
    sys.exit(main())
