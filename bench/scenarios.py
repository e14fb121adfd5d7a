"""Fly every report scenario with both gain sets and print the README's results table.

    python bench/scenarios.py [--seed 1] [--airframe report]

Each row: the commanded channel's step metrics on the flight controller's estimate
(what it regulates) and, in brackets, on the true state; then the estimator's accuracy
and the in-process real-time factor.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadbase.metrics import run_metrics  # noqa: E402
from quadsitl.runner import RunConfig, run_scenario  # noqa: E402

SCENARIOS = (
    ("report-altitude-step", "altitude"),
    ("report-altitude-ramp", "altitude"),
    ("report-altitude-step-30m", "altitude"),
    ("report-roll-step", "roll"),
    ("report-pitch-step", "pitch"),
    ("report-yaw-step", "yaw"),
    ("report-trajectory", "altitude"),
    ("hover", "altitude"),
)


def _fmt(v, unit: str = "") -> str:
    return "-" if v is None else f"{v:.3g}{unit}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--airframe", default="report")
    args = parser.parse_args(argv)
    print("| scenario | gains | channel | rise s | overshoot % | settling s | "
          "steady-state error | tracking RMS | estimator att. RMS deg | alt. RMS m |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for scenario, channel in SCENARIOS:
        for gains in ("report", "default"):
            r = run_scenario(scenario, RunConfig(gains=gains, airframe=args.airframe,
                                                 seed=args.seed))
            m = run_metrics(r.columns, r.scenario.channels, sim_time_s=r.sim_time_s,
                            wall_time_s=r.wall_time_s, measure_at_s=r.scenario.measure_at_s)
            est = m["channels"].get(channel)
            true = m["channels_true"].get(channel)
            if est is None:
                continue
            cells = []
            for key in ("rise_time_s", "overshoot_pct", "settling_time_s",
                        "steady_state_error", "tracking_rms"):
                cells.append(f"{_fmt(est[key])} ({_fmt(true[key])})")
            e = m["estimator"]
            print(f"| {scenario} | {gains} | {channel} | " + " | ".join(cells)
                  + f" | {_fmt(e['attitude_rms_deg'])} | {_fmt(e['altitude_rms_m'])} |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
