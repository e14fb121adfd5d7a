"""CPU per vehicle of ``quadsitl up --vehicles N`` in real time, hovering.

    python bench/multi_vehicle.py [--vehicles 1,3] [--window-s 20] [--airframe report]

For each N (default 1, then 3, in the same run) it starts N plant + flight-controller
pairs as ``quadsitl up --vehicles N`` does (`quadsitl.fleet`, real time, free base
ports), arms each vehicle and takes it off to 2 m over its own API port (one ground
station link per vehicle, as one MAVSDK program per vehicle would), waits until all
hover, then measures over a fixed window of wall time:

- the CPU time of each vehicle's two processes (user + system, from
  ``/proc/PID/stat``) over the window, as a share of one core;
- the real-time factor each plant kept (simulated over wall time in the window, from
  its live stats) and its late samples (sent but not answered within one 4 ms sensor
  period, `quadsitl.hover_check.loop_figures`).

The N = 1 figure is the reference: the table gives each N's CPU per vehicle and its
ratio to it. Other jobs on the machine move every figure; the ratio, measured minutes
apart in one run, is the comparable one.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from gcs.link import VehicleLink  # noqa: E402
from quadsitl.fleet import Fleet, fleet_configs, spawn_grid  # noqa: E402
from quadsitl.hover_check import loop_figures  # noqa: E402
from quadsitl.stack import StackConfig, free_udp_port_runs  # noqa: E402

TAKEOFF_ALT_M = 2.0
SETTLE_S = 3.0  # [s, wall] after every vehicle is up, before the window
ARM_WITHIN_S = 40.0  # [s, wall] each vehicle arms within this (its estimator converges)
TICKS_S = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    """User + system CPU time of process ``pid`` so far [s] (Linux /proc)."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS_S


def _configs(n: int, airframe: str, work: Path) -> list[StackConfig]:
    sim, gcs_bind, api_bind, api, gcs = free_udp_port_runs(5, n)
    base = StackConfig(airframe=airframe, realtime=True, sim_port=sim, gcs_bind_port=gcs_bind,
                       gcs_port=gcs, api_bind_port=api_bind, api_port=api)
    configs = fleet_configs(base, spawn_grid(n, 3.0))
    for c in configs:
        c.stats_dir = work / f"vehicle-{c.sysid}"
        c.stats_dir.mkdir(parents=True, exist_ok=True)
        c.sim_args = ["--stats-every", "0.5"]
    return configs


def _live(c: StackConfig) -> dict:
    """The plant's latest live stats (written every 0.5 s)."""
    assert c.stats_dir is not None
    for _ in range(40):
        try:
            return json.loads((Path(c.stats_dir) / "sim_stats.json").read_text())
        except (OSError, ValueError):
            time.sleep(0.05)
    raise RuntimeError(f"vehicle {c.sysid}: no live stats")


def _take_off(links: list[VehicleLink]) -> None:
    """Arm each vehicle (retrying while its estimator converges), take it off, and wait
    until every one is above ``TAKEOFF_ALT_M`` - 0.3 m."""
    for link in links:
        end = time.monotonic() + ARM_WITHIN_S
        while True:
            try:
                link.arm()
                break
            except Exception:  # noqa: BLE001 - refused until ready: retry, bounded
                if time.monotonic() > end:
                    raise
                _poll_all(links, 1.0)
        link.takeoff(TAKEOFF_ALT_M)
    end = time.monotonic() + 60.0
    while not all((lk.state.altitude_m or 0.0) > TAKEOFF_ALT_M - 0.3 for lk in links):
        if time.monotonic() > end:
            raise RuntimeError("not every vehicle reached the take-off altitude")
        _poll_all(links, 0.2)


def _poll_all(links: list[VehicleLink], seconds: float) -> None:
    """Keep every link read and its ground-station heartbeat going for ``seconds``."""
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        for link in links:
            link.poll(0.0)
        time.sleep(0.02)


def measure(n: int, window_s: float, airframe: str, work: Path) -> list[dict]:
    """N vehicles hovering: per vehicle, CPU share of one core over ``window_s`` of wall
    time, the plant's real-time factor and late samples in the window."""
    configs = _configs(n, airframe, work)
    fleet = Fleet(configs)
    links: list[VehicleLink] = []
    with open(work / f"fleet-{n}.log", "w") as log:
        try:
            fleet.start(stdout=log, stderr=log)
            links = [VehicleLink.connect(f"udpin:127.0.0.1:{c.api_port}", target=c.sysid,
                                         timeout_s=20.0) for c in configs]
            _take_off(links)
            _poll_all(links, SETTLE_S)
            pids = [(s.procs["sim"].pid, s.procs["fc"].pid) for s in fleet.stacks]
            before = [(_live(c), sum(cpu_s(p) for p in pp)) for c, pp in zip(configs, pids)]
            t0 = time.monotonic()
            _poll_all(links, window_s)
            wall = time.monotonic() - t0
            after = [(_live(c), sum(cpu_s(p) for p in pp)) for c, pp in zip(configs, pids)]
            alts = [lk.state.altitude_m for lk in links]
        finally:
            for link in links:
                link.close()
            fleet.stop()
    rows = []
    for c, (s0, cpu0), (s1, cpu1), alt in zip(configs, before, after, alts):
        loop = loop_figures(s0, s1)
        rtf = (s1["sim_time_s"] - s0["sim_time_s"]) / (s1["wall_time_s"] - s0["wall_time_s"])
        rows.append({"sysid": c.sysid, "cpu_pct": 100.0 * (cpu1 - cpu0) / wall,
                     "rtf": rtf, "samples": loop["samples"], "late": loop["late"],
                     "altitude_m": alt})
    return rows


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--vehicles", default="1,3", help="fleet sizes, comma separated "
                   "(the first is the reference; default 1,3)")
    p.add_argument("--window-s", type=float, default=20.0,
                   help="measuring window [s, wall] (default 20)")
    p.add_argument("--airframe", default="report")
    args = p.parse_args(argv)
    sizes = [int(v) for v in args.vehicles.split(",")]
    results: dict[int, list[dict]] = {}
    with tempfile.TemporaryDirectory(prefix="bench-multi-") as tmp:
        for n in sizes:
            results[n] = measure(n, args.window_s, args.airframe, Path(tmp) / f"n{n}")
            for r in results[n]:
                print(f"N={n} vehicle {r['sysid']}: CPU {r['cpu_pct']:5.1f} % of a core "
                      f"(plant + FC), real-time factor {r['rtf']:.3f}, {r['late']} late of "
                      f"{r['samples']} samples, altitude {r['altitude_m']:.2f} m", flush=True)
    ref = statistics.mean(r["cpu_pct"] for r in results[sizes[0]])
    print(f"\nCPU per vehicle in real time, hovering, {args.window_s:g} s window "
          f"(reference N={sizes[0]}):")
    print("   N  CPU/vehicle [% core]  ratio to ref  real-time factor (min)  late samples")
    for n in sizes:
        rows = results[n]
        cpu = statistics.mean(r["cpu_pct"] for r in rows)
        print(f"{n:4d}  {cpu:20.1f}  {cpu / ref:12.2f}  {min(r['rtf'] for r in rows):22.3f}"
              f"  {sum(r['late'] for r in rows):5d} of {sum(r['samples'] for r in rows)}")
    print(f"(machine: {os.cpu_count()} cores; other jobs move every figure, the ratio least)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
