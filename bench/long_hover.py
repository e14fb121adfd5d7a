"""Long-run lockstep check: a long hover through the three-process stack.

    python bench/long_hover.py [--hover-s 3600] [--window-s 300] [--airframe report]

Flies a hover of ``--hover-s`` simulated seconds through the plant and flight-controller
processes in lockstep (250 Hz HIL, default physics rate; the FC flies it on board, logs
one row in 2500 and asks for ground truth every sample, as ``quadsitl fly`` does) and
prints:

- the real-time factor per window of ``--window-s`` simulated seconds (from the plant's
  progress records: simulated and wall time every window) and the last window's factor
  over the first one's: the issue's floor is that it stays within 10 % (no decay over
  the run). Other jobs on the machine move it too, so each window also shows the
  plant's own work per cycle (physics, sensors, encoding and decoding), which a real
  decay would raise and a busy machine raises much less;
- the samples sent, handled and answered (equal: every sample handled exactly once),
  resends, late and stale replies;
- the resident memory (VmRSS) of both processes a little after the start and at the
  end, sampled once a second: it must not grow.

The battery model stays on: the pack empties after some 15 simulated minutes of hover
and then holds its empty voltage (the model does not cut off), which still hovers.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from firmware_py.scenario_driver import ProcedureParams, procedure_samples  # noqa: E402
from quadbase.scenario import load_scenario  # noqa: E402
from quadsitl.stack import Stack, StackConfig, free_udp_port  # noqa: E402
from quadsitl.stack_runner import FC_STATS, SIM_STATS  # noqa: E402

RATE_HZ = 250.0


def hover_scenario(path: Path, hover_s: float) -> Path:
    """The shipped ``hover`` scenario (start hovering at 2 m, hold it) for ``hover_s``."""
    text = (ROOT / "quadbase" / "scenarios" / "hover.toml").read_text()
    text = re.sub(r"(?m)^duration_s = .*$", f"duration_s = {hover_s!r}", text, count=1)
    text = re.sub(r'(?m)^name = .*$', 'name = "long-hover"', text, count=1)
    path.write_text(text)
    return path


def rss_kib(pid: int) -> int | None:
    """Resident set size of a process [KiB] (Linux /proc), None once it has gone."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    except OSError:
        return None
    return None


def run(hover_s: float, window_s: float, airframe: str, work: Path) -> dict:
    """Fly the hover; the processes' stats and the RSS samples ``[(t, sim, fc)]``."""
    scenario_file = hover_scenario(work / "long-hover.toml", hover_s)
    scenario = load_scenario(str(scenario_file))
    duration_s = procedure_samples(scenario, ProcedureParams(), 1.0 / RATE_HZ) / RATE_HZ
    cfg = StackConfig(
        airframe=airframe, realtime=False, sim_port=free_udp_port(),
        gcs_bind_port=free_udp_port(), gcs_port=free_udp_port(),
        api_bind_port=free_udp_port(), api_port=free_udp_port(), stats_dir=work,
        sim_args=["--rate", repr(RATE_HZ), "--duration", repr(duration_s),
                  "--progress", repr(window_s)],
        fc_args=["--scenario", str(scenario_file), "--log-csv", str(work / "fc_log.csv"),
                 "--log-every", "2500"])
    stack = Stack(cfg)
    samples = []
    timeout_s = 120.0 + duration_s / 2.0  # at least 2x real time
    t0 = time.monotonic()
    with (work / "stack.log").open("w") as log_fh:
        try:
            stack.start(stdout=subprocess.DEVNULL, stderr=log_fh)
            pids = {name: p.pid for name, p in stack.procs.items()}
            while any(stack.alive().values()) and time.monotonic() - t0 < timeout_s:
                samples.append((time.monotonic() - t0, rss_kib(pids["sim"]),
                                rss_kib(pids["fc"])))
                time.sleep(1.0)
        finally:
            codes = stack.stop()
    if any(codes.values()):
        tail = (work / "stack.log").read_text(errors="replace").splitlines()[-10:]
        raise SystemExit(f"the stack failed (exit codes {codes}):\n" + "\n".join(tail))
    return {"sim": json.loads((work / SIM_STATS).read_text()),
            "fc": json.loads((work / FC_STATS).read_text()), "rss": samples,
            "duration_s": duration_s}


def windows(progress: list) -> list[tuple[float, float, float, float]]:
    """Per window: (end [s sim], wall time [s], real-time factor, the plant's own work
    per cycle [us]) from the plant's ``[sim_s, wall_s, work_s]`` progress records."""
    out, prev = [], (0.0, 0.0, 0.0)
    for sim_s, wall_s, work_s in progress:
        cycles = (sim_s - prev[0]) * RATE_HZ
        out.append((sim_s, wall_s - prev[1], (sim_s - prev[0]) / (wall_s - prev[1]),
                    1e6 * (work_s - prev[2]) / cycles))
        prev = (sim_s, wall_s, work_s)
    return out


def report(r: dict, window_s: float) -> None:
    sim, fc = r["sim"], r["fc"]
    rows = windows(sim["progress"])
    print(f"\n{r['duration_s']:.0f} s simulated (hover and its take-off) in "
          f"{sim['wall_time_s']:.1f} s wall -> real-time factor "
          f"{sim['realtime_factor']:.2f} overall")
    print(f"  real-time factor per {window_s:g} s window of simulated time:")
    start_s = 0.0
    for end_s, wall_s, factor, work_us in rows:
        print(f"    {start_s:7.0f} - {end_s:7.0f} s   wall {wall_s:7.2f} s   "
              f"factor {factor:6.2f}   plant's own work {work_us:6.1f} us/cycle")
        start_s = end_s
    if len(rows) >= 2:
        first, last = rows[0][2], rows[-1][2]
        spread = max(x[2] for x in rows) / min(x[2] for x in rows)
        print(f"  last / first window: {last / first:.3f} ({100 * (last / first - 1):+.1f} %);"
              f" fastest / slowest window: {spread:.3f}")
    print(f"  samples sent/handled/answered: {sim['samples_sent']}/{fc['sensor_handled']}/"
          f"{fc['actuator_sent']}; replies {sim['replies']}, resends {sim['resends']}, "
          f"late {sim['late_samples']}, stale {sim['stale_replies']}, unmatched "
          f"{sim['unmatched_replies']}; FC malformed {fc['malformed']}; battery messages "
          f"{sim['battery_sent']} sent, {fc.get('battery_received')} received")
    print(f"  busy-poll epochs: plant {sim.get('poll_epochs')}, FC {fc.get('poll_epochs')}")
    rss = [s for s in r["rss"] if s[1] is not None and s[2] is not None]
    if len(rss) >= 2:
        start = next((s for s in rss if s[0] >= 10.0), rss[len(rss) // 4])
        end = rss[-1]
        print(f"  resident memory [MiB] at {start[0]:.0f} s / {end[0]:.0f} s wall: plant "
              f"{start[1] / 1024:.1f} -> {end[1] / 1024:.1f} ({(end[1] - start[1]) / 1024:+.2f})"
              f", FC {start[2] / 1024:.1f} -> {end[2] / 1024:.1f} "
              f"({(end[2] - start[2]) / 1024:+.2f})")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--hover-s", type=float, default=3600.0, help="hover length [s sim]")
    p.add_argument("--window-s", type=float, default=300.0,
                   help="real-time factor window [s sim]")
    p.add_argument("--airframe", default="report")
    a = p.parse_args(argv)
    if not (a.hover_s > 0 and a.window_s > 0):
        p.error("--hover-s and --window-s must be > 0")
    print(f"Long hover: {a.hover_s:g} s through the lockstep stack ({a.airframe}, "
          f"{RATE_HZ:g} Hz HIL), windows of {a.window_s:g} s")
    with tempfile.TemporaryDirectory(prefix="long-hover-") as tmp:
        report(run(a.hover_s, a.window_s, a.airframe, Path(tmp)), a.window_s)
    return 0


if __name__ == "__main__":
    sys.exit(main())
