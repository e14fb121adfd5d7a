"""Fuzz every UDP port of a hovering real-time stack and report what it survived.

    python bench/fuzz.py                       # 100,000 datagrams per port
    python bench/fuzz.py --count 5000 --seed 3 --port fc-gcs

The stack (plant + flight controller, real time) is started on free 127.0.0.1 ports and
put in a 2 m hover; then each port in turn (the plant's HIL port, the FC's HIL socket,
its ground-station and API links) gets ``--count`` hostile datagrams from
``quadsitl.fuzz.DatagramFuzzer`` as fast as one sender can make them. Printed per
port: datagrams sent and the rate, the largest altitude deviation from the hover during
the attack (floor 0.3 m), the longest gap in the FC's position telemetry, whether both
processes are alive, and tracebacks in their output (must be 0). The control loop during
the attack, from the plant's live latency and pacing histograms (``quad-sim --stats
--stats-every``): the slowest sensor-to-actuator reply, the number of sensor periods whose
sample got no reply within one period (4 ms), and the plant's worst pacing lateness.
Exit status 1 when a floor is missed.

The sender runs at ``--sender-nice`` (default 10) once the stack is up: an attacker sends
from another machine, while here it shares the two cores with the plant and the FC, and at
equal priority the figures would measure the scheduler's sharing rather than the stack.
``--sender-nice 0`` gives the figures of an attacker on the same cores.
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

from quadsitl.fuzz import KINDS, DatagramFuzzer, flood  # noqa: E402
from quadsitl.hover_check import HoveringStack, loop_figures  # noqa: E402

PORTS = ("plant", "fc-hil", "fc-gcs", "fc-api")
MAX_DEVIATION_M = 0.3
QUIET_S = 5.0  # the loop's figures without an attack first, for comparison


def attack(hs: HoveringStack, port: str, count: int, seed: int,
           kinds: tuple[str, ...] | None) -> dict[str, Any]:
    """Fuzz one port of the hovering stack; the figures of that attack."""
    fuzzer = DatagramFuzzer(seed, kinds=kinds)
    batch = (fuzzer.next()[1] for _ in range(count))
    before = hs.fresh_plant_stats()
    with hs.watch() as w:
        t0 = time.perf_counter()
        sent = flood(("127.0.0.1", hs.ports[port]), batch)
        wall = time.perf_counter() - t0
    alive = all(hs.stack.alive().values())
    loop = loop_figures(before, hs.fresh_plant_stats()) if alive else {}
    return {"port": port, "sent": sent, "rate": sent / wall if wall > 0 else 0.0,
            "max_dev_m": w.max_deviation_m, "gap_s": w.longest_gap_s,
            "alive": alive, "counts": dict(fuzzer.counts), "loop": loop}


def _ms(us: float | None) -> str:
    return "-" if us is None else f"{us / 1000:.2f} ms"


def _loop_line(lp: dict[str, Any]) -> str:
    return (f"{lp['samples']} samples, {lp['answered']} answered, {lp['late']} not answered "
            f"within 4 ms; slowest reply {_ms(lp['max_latency_us'])} (10 ms = the "
            f"histogram's top), worst pacing lateness {_ms(lp['max_pacing_late_us'])}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=100_000, help="datagrams per port")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--port", choices=PORTS, action="append",
                    help="fuzz only this port (repeatable; default: all)")
    ap.add_argument("--kinds", help=f"comma-separated subset of {','.join(KINDS)}")
    ap.add_argument("--sender-nice", type=int, default=10,
                    help="niceness of this sending process once the stack runs (0-19)")
    args = ap.parse_args(argv)
    if args.count <= 0:
        ap.error("--count must be > 0")
    if not 0 <= args.sender_nice <= 19:
        ap.error("--sender-nice must be in 0..19")
    kinds = tuple(args.kinds.split(",")) if args.kinds else None
    results = []
    with tempfile.TemporaryDirectory() as tmp, HoveringStack(Path(tmp)) as hs:
        alt = hs.hover(2.0)
        if args.sender_nice:  # the stack's processes keep their own priority
            os.nice(args.sender_nice)
        before = hs.fresh_plant_stats()
        time.sleep(QUIET_S)
        quiet = loop_figures(before, hs.fresh_plant_stats())
        print(f"hovering at {alt:.2f} m; no attack for {QUIET_S:g} s:", _loop_line(quiet))
        print(f"fuzzing {args.count} datagrams per port (sender at nice "
              f"{args.sender_nice})")
        for i, port in enumerate(args.port or PORTS):
            r = attack(hs, port, args.count, args.seed + i, kinds)
            results.append(r)
            print(f"  {port:7s} sent {r['sent']:7d} ({r['rate']:7.0f}/s)  max deviation "
                  f"{r['max_dev_m']:.3f} m  telemetry gap {r['gap_s']:.2f} s  "
                  f"alive {r['alive']}", flush=True)
            if r["loop"]:
                print("          loop:", _loop_line(r["loop"]), flush=True)
            if not r["alive"]:
                break
        tracebacks = hs.log_text().count("Traceback")
    kinds_sent: dict[str, int] = {}
    for r in results:
        for kind, n in r["counts"].items():
            kinds_sent[kind] = kinds_sent.get(kind, 0) + n
    print("by kind:", ", ".join(f"{k} {n}" for k, n in sorted(kinds_sent.items())))
    worst = max(r["max_dev_m"] for r in results)
    ok = (all(r["alive"] for r in results) and tracebacks == 0 and worst < MAX_DEVIATION_M)
    print(f"total sent {sum(r['sent'] for r in results)}; tracebacks {tracebacks}; "
          f"worst deviation {worst:.3f} m (floor {MAX_DEVIATION_M} m): "
          f"{'ok' if ok else 'FAILED'}")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
