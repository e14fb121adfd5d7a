"""Sweep throughput: the same cases serially in one process and on the embedded cluster.

    python bench/sweep.py [--cases 100] [--workers 2] [--scenario report-roll-step]

Flies ``--cases`` seeds of one short report scenario (each case a whole in-process
flight, `quadsitl.sweep.case.fly_case`) twice with `quadsitl.sweep.engine.run_sweep`:
serially in this process (``workers=0``), then on the embedded Dask cluster of
``--workers`` single-threaded worker processes, and prints:

* both wall times, and the cluster's start-up (spawning the workers and importing the
  project in them) apart: it is paid once per sweep, not per case;
* the speed-up: the serial sweep's flying time (first case started to last row written)
  over the cluster's (and the ratio of the whole wall times, start-up included, in
  brackets); the floor on 2 cores is 1.8x;
* the engine's overhead per case on the cluster: worker time not spent in a case
  (``workers`` x the flying time minus the sum of the cases' own wall times, over the
  cases: scheduling, transfer of inputs and rows, the journal, and the idle tail of the
  last cases), as a fraction of a case's mean flight time (the floor is 5 %), and the
  same per case serially (the journal and the row's bookkeeping);
* how busy the workers were (the sum of the cases' times over ``workers`` x the flying
  time), how much longer a case took on the cluster than serially (on a shared machine
  the workers share the cores with the other jobs: the serial run had one core to itself
  more often), and the speed-up the cluster would have at the serial case time
  (``workers`` x busy): what the engine gives where nothing else runs.

Then the cases that did not end "ok" (a seed whose estimator does not converge in the
warm-up is refused arming: a result of the flight, the same in both runs), and whether
the two runs' rows are equal case by case (wall time and worker aside; exit 1 if not).
Both runs write into a temporary folder (deleted after). The machine's load (one-minute
average) is printed before and after: on a shared machine the other jobs take cores
from the cluster, which lowers the speed-up; run it on a quiet machine.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadsitl.sweep.engine import SweepResult, run_sweep  # noqa: E402
from quadsitl.sweep.spec import parse_spec  # noqa: E402

SPEEDUP_FLOOR = 1.8
OVERHEAD_FLOOR = 0.05


def bench_spec(scenario: str, cases: int) -> Any:
    """``cases`` seeds of ``scenario`` (its own gain set), nothing else varied."""
    text = (f'name = "bench-{scenario}"\nsampling = "grid"\n\n[fixed]\n'
            f'scenario = "{scenario}"\n\n[parameters]\nseed = {{ start = 1, count = {cases} }}\n')
    return parse_spec(text, source="bench/sweep.py")


def case_time_s(result: SweepResult) -> float:
    """The sum of the cases' own wall times [s]."""
    return sum(float(r["wall_time_s"]) for r in result.rows)


def _load() -> str:
    try:
        return f"{os.getloadavg()[0]:.2f}"
    except OSError:
        return "?"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=100)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--scenario", default="report-roll-step")
    args = parser.parse_args(argv)
    spec = bench_spec(args.scenario, args.cases)
    print(f"{args.cases} cases of {args.scenario} (seeds 1..{args.cases}); "
          f"{os.cpu_count()} cores, load {_load()}")
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        serial = run_sweep(spec, Path(tmp) / "serial", workers=0, progress=False)
        serial_s = time.perf_counter() - t0
        print(f"serial:  {serial_s:7.1f} s wall, of which flying {serial.flying_s:.1f} s; "
              f"the cases' own {case_time_s(serial):.1f} s; load {_load()}")
        t0 = time.perf_counter()
        dask = run_sweep(spec, Path(tmp) / "dask", workers=args.workers, progress=False)
        dask_s = time.perf_counter() - t0
    print(f"cluster: {dask_s:7.1f} s wall ({args.workers} workers), of which start-up "
          f"{dask.startup_s:.1f} s, flying {dask.flying_s:.1f} s; the cases' own "
          f"{case_time_s(dask):.1f} s; load {_load()}")
    speedup = serial.flying_s / dask.flying_s
    mean_case_s = case_time_s(dask) / args.cases
    overhead_s = (args.workers * dask.flying_s - case_time_s(dask)) / args.cases
    serial_overhead_s = (serial.flying_s - case_time_s(serial)) / args.cases
    print(f"speed-up: {speedup:.2f}x flying ({serial_s / dask_s:.2f}x wall, start-up "
          f"included); floor {SPEEDUP_FLOOR}x: {'met' if speedup >= SPEEDUP_FLOOR else 'MISSED'}")
    busy = case_time_s(dask) / (args.workers * dask.flying_s)
    slower = mean_case_s / (case_time_s(serial) / args.cases) - 1.0
    print(f"workers busy {busy:.1%} of the flying time; a case took {slower:+.0%} longer on "
          f"the cluster than serially (the cores shared with the machine's other load): at "
          f"the serial case time the speed-up would be "
          f"{args.workers * busy * case_time_s(serial) / serial.flying_s:.2f}x")
    met = overhead_s < OVERHEAD_FLOOR * mean_case_s
    print(f"engine overhead per case: {overhead_s * 1e3:.1f} ms on the cluster "
          f"({overhead_s / mean_case_s:.1%} of a case's {mean_case_s:.2f} s; floor "
          f"{OVERHEAD_FLOOR:.0%}: {'met' if met else 'MISSED'}), "
          f"{serial_overhead_s * 1e3:.1f} ms serially")
    for name, result in (("serial", serial), ("cluster", dask)):
        bad = [r for r in result.rows if r["status"] != "ok"]
        if bad:
            print(f"{name}: {len(bad)} cases did not end ok (seeds "
                  f"{', '.join(str(r['seed']) for r in bad)}): {bad[0]['error']}")
    same = [_comparable(r) for r in serial.rows] == [_comparable(r) for r in dask.rows]
    print(f"rows equal case by case (wall time and worker aside): {'yes' if same else 'NO'}")
    return 0 if same else 1


def _comparable(row: dict[str, Any]) -> dict[str, Any]:
    return {k: ("nan" if v != v else v) for k, v in row.items()
            if k not in ("wall_time_s", "worker")}


if __name__ == "__main__":
    sys.exit(main())
