"""Closed-loop benchmark: real-time factor of the in-process runner, cost split.

    python bench/closed_loop.py [--scenario report-trajectory] [--gains default]

Flies the scenario in process (plant + sensors + flight-controller core in lockstep at
250 Hz control) at the default physics rate and at 1 kHz, and prints the real-time
factor and the cost per control cycle split into physics, sensors (sampling and
HIL_SENSOR conversion) and the flight controller's cycle.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadsitl import runner  # noqa: E402
from quadsitl.runner import RunConfig, run_scenario  # noqa: E402


class _Timed:
    """Wraps a callable and accumulates its wall time."""

    def __init__(self, fn) -> None:
        self.fn, self.total_s, self.calls = fn, 0.0, 0

    def __call__(self, *args, **kwargs):
        t0 = time.perf_counter()
        try:
            return self.fn(*args, **kwargs)
        finally:
            self.total_s += time.perf_counter() - t0
            self.calls += 1


def split(scenario: str, gains: str, physics_rate_hz: float) -> dict:
    """Per-cycle cost [us] of physics, sensors and controller (instrumented run)."""
    timers: dict[str, _Timed] = {}
    original_build_plant, original_build_fc = runner._build_plant, runner._build_fc

    def build_plant(airframe, cfg):
        plant = original_build_plant(airframe, cfg)
        # Instance attributes that shadow the methods: this run's plant only is timed.
        timers["physics"] = plant.step = _Timed(plant.step)  # type: ignore[method-assign]
        timers["sensors"] = plant.read_sensors = _Timed(  # type: ignore[method-assign]
            plant.read_sensors)
        return plant

    def build_fc(airframe, cfg, sensors):
        fc = original_build_fc(airframe, cfg, sensors)
        timers["controller"] = fc.handle_sensor = _Timed(  # type: ignore[method-assign]
            fc.handle_sensor)
        return fc

    runner._build_plant, runner._build_fc = build_plant, build_fc
    try:
        result = run_scenario(scenario, RunConfig(gains=gains, physics_rate_hz=physics_rate_hz))
    finally:
        runner._build_plant, runner._build_fc = original_build_plant, original_build_fc
    cycles = timers["controller"].calls
    out = {k: v.total_s / cycles * 1e6 for k, v in timers.items()}  # per control cycle
    out["cycles"] = cycles
    out["scenario_wall_s"] = result.wall_time_s
    return out


def realtime_factor(scenario: str, gains: str, physics_rate_hz: float, repeats: int) -> float:
    """Best-of-``repeats`` real-time factor, warm-up included (uninstrumented)."""
    best = 0.0
    for _ in range(repeats):
        r = run_scenario(scenario, RunConfig(gains=gains, physics_rate_hz=physics_rate_hz))
        total_sim = r.sim_time_s + r.warmup_sim_s
        best = max(best, total_sim / (r.wall_time_s + r.warmup_wall_s))
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="report-trajectory")
    parser.add_argument("--gains", default="default")
    parser.add_argument("--repeats", type=int, default=3)
    args = parser.parse_args(argv)
    print(f"scenario {args.scenario}, gains {args.gains}, control 250 Hz")
    for rate in (RunConfig().physics_rate_hz, 1000.0):
        rtf = realtime_factor(args.scenario, args.gains, rate, args.repeats)
        s = split(args.scenario, args.gains, rate)
        total = s["physics"] + s["sensors"] + s["controller"]
        print(
            f"physics {rate:6.0f} Hz: {rtf:5.1f}x real time; per 4 ms cycle "
            f"physics {s['physics']:5.1f} us, sensors {s['sensors']:5.1f} us, "
            f"controller {s['controller']:5.1f} us (sum {total:5.1f} us; "
            f"{4000 / total:4.0f}x if nothing else ran)"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
