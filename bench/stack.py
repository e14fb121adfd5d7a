"""Stack benchmark: the plant and flight-controller processes, lockstep and real time.

    python bench/stack.py [--step report-altitude-step] [--realtime-s 10] [--repeat 5]

1. Lockstep: flies ``hover`` and a step scenario through the stack exactly as
   ``quadsitl fly`` does (:func:`quadsitl.stack_runner.run_scenario_stack`: free UDP
   ports, the FC flies the scenario on board, the plant stops after the procedure) and
   prints, from the processes' ``--stats`` files, the real-time factor (the plant's
   simulated time over its wall time from the first sample, i.e. without the wait for
   the FC process to start) and the cost per control cycle: the plant's physics,
   sensors, encoding (HIL_SENSOR and what goes with it) + decoding
   (HIL_ACTUATOR_CONTROLS), the send call, and the wait from the send of a sample to its
   reply, split into the FC's own time (receipt of the sample to the send of its reply,
   measured by the FC) and the rest (UDP both ways and the wake-ups). ``--repeat N``
   flies each scenario N times and ends with the median, min and max real-time factor
   (the machine is shared: single runs move by 2x).
2. Real time: starts the stack with ``realtime=True`` on free ports for a few seconds of
   wall time (the FC idles on the ground and answers every sample), stops it with
   SIGINT and prints the plant's wall-clock pacing figures: how late each period's
   wake-up was after its deadline (the control-period error) and the sensor-to-actuator
   latency (send of each HIL_SENSOR to the receipt of the HIL_ACTUATOR_CONTROLS with its
   ``time_usec``), each as mean, p50, p99 and max, with overruns and the loop's counters.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from quadsitl.runner import RunConfig  # noqa: E402
from quadsitl.stack import Stack, StackConfig, free_udp_port  # noqa: E402
from quadsitl.stack_runner import FC_STATS, SIM_STATS, run_scenario_stack  # noqa: E402


def _fmt(v, unit: str = "", digits: int = 1) -> str:
    return "n/a" if v is None else f"{v:.{digits}f}{unit}"


def lockstep(scenario: str, work: Path, timeout_s: float) -> dict:
    """Fly ``scenario`` in lockstep through the stack; the plant's and FC's stats."""
    run = run_scenario_stack(scenario, RunConfig(), work / scenario, timeout_s=timeout_s)
    return {"sim": run.sim_stats, "fc": run.fc_stats, "samples": run.samples,
            "scenario_wall_s": run.result.wall_time_s, "scenario_sim_s": run.result.sim_time_s}


def print_lockstep(scenario: str, r: dict) -> None:
    sim, fc = r["sim"], r["fc"]
    c = sim["cycle_us"]
    codec = c["encode"] + c["decode"]
    plant_side = c["physics"] + c["sensors"] + codec + c["send"]
    n_fc = max(1, fc.get("sensor_received", 0))
    fc_reply = 1e6 * fc.get("reply_s", 0.0) / n_fc
    fc_cycle = 1e6 * fc.get("cycle_s", 0.0) / n_fc
    print(f"\n[lockstep] {scenario}: sim {sim['sim_time_s']:.2f} s in wall "
          f"{sim['wall_time_s']:.2f} s -> real-time factor {sim['realtime_factor']:.2f} "
          f"(plant, from its first sample, warm-up included; "
          f"{sim['wall_time_s'] + sim['startup_wait_s']:.2f} s with the FC's start); "
          f"scenario part (FC): "
          f"{r['scenario_sim_s'] / max(r['scenario_wall_s'], 1e-9):.2f}")
    print(f"  samples sent/handled/answered: {r['samples']['sent']}/"
          f"{r['samples']['handled']}/{r['samples']['answered']}; plant replies "
          f"{sim['replies']}, resends {sim['resends']}, late {sim['late_samples']}, "
          f"stale {sim['stale_replies']}; FC malformed {fc.get('malformed')}, "
          f"bad_sensor {fc.get('bad_sensor')}")
    print("  cost per control cycle [us] (plant's perf_counter sums / count):")
    print(f"    physics            {c['physics']:8.1f}")
    print(f"    sensors            {c['sensors']:8.1f}")
    print(f"    encode + decode    {codec:8.1f}   (encode {c['encode']:.1f}, "
          f"decode {c['decode']:.1f})")
    print(f"    sendto             {c['send']:8.1f}")
    print(f"    UDP round trip+FC  {c['wait']:8.1f}   (send of HIL_SENSOR -> its "
          "HIL_ACTUATOR_CONTROLS received)")
    print(f"      of which FC      {fc_reply:8.1f}   (FC: sample received -> reply sent; "
          f"its whole sample {fc_cycle:.1f} with the GCS and scenario hooks)")
    print(f"      UDP + wake-ups   {c['wait'] - fc_reply:8.1f}")
    total = plant_side + c["wait"]
    print(f"    sum                {total:8.1f}   -> {1e6 / total:.0f} cycles/s, "
          f"{1e6 / total / 250.0:.2f}x real time at 250 Hz; rest of the wall time: "
          "loop overhead, heartbeats, GPS")


def realtime(work: Path, seconds: float) -> tuple[dict, dict, dict]:
    """Run the stack paced by the wall clock for ``seconds``; stats and exit codes."""
    work.mkdir(parents=True, exist_ok=True)
    cfg = StackConfig(realtime=True, sim_port=free_udp_port(), gcs_bind_port=free_udp_port(),
                      gcs_port=free_udp_port(), api_bind_port=free_udp_port(),
                      api_port=free_udp_port(), stats_dir=work)
    stack = Stack(cfg)
    with (work / "stack.log").open("w") as log_fh:
        try:
            stack.start(stdout=subprocess.DEVNULL, stderr=log_fh)
            died = stack.wait_any(timeout_s=seconds)
        finally:
            codes = stack.stop(timeout_s=5.0)
    if died is not None:
        tail = (work / "stack.log").read_text(errors="replace").splitlines()[-8:]
        print(f"  warning: {died} exited early (exit codes {codes}); its log ends:")
        print("\n".join("    | " + line for line in tail))
    deadline = time.monotonic() + 3.0
    while time.monotonic() < deadline and not (work / SIM_STATS).is_file():
        time.sleep(0.05)
    sim = json.loads((work / SIM_STATS).read_text())
    fc_path = work / FC_STATS
    fc = json.loads(fc_path.read_text()) if fc_path.is_file() else {}
    return sim, fc, codes


def print_realtime(seconds: float, sim: dict, fc: dict, codes: dict) -> None:
    j = sim["jitter_us"]
    period_us = 1e6 / 250.0
    print(f"\n[real time] {seconds:g} s wall, mode {sim['mode']}, exit codes {codes}")
    print(f"  sim {sim['sim_time_s']:.2f} s in wall {sim['wall_time_s']:.2f} s "
          f"(from the first sample) -> factor "
          f"{_fmt(sim['realtime_factor'], digits=3)}")
    print(f"  samples sent {sim['samples_sent']}, FC handled {fc.get('sensor_handled')}, "
          f"FC answered {fc.get('actuator_sent')}, plant got {sim['actuator_messages']} "
          f"actuator messages; overruns (resync) {sim['overruns']}, motor time-outs "
          f"{sim['fc_timeouts']}")
    print(f"  control-period wake-up lateness (now - deadline when the paced loop steps, "
          f"period {period_us:.0f} us) over {j['samples']} periods:")
    print(f"    mean {_fmt(j['mean'], ' us')}, max {_fmt(j['max'], ' us')}"
          + (f" ({100 * j['max'] / period_us:.0f}% of the period)" if j["max"] else ""))
    print(f"    p50 {_fmt(j.get('p50'), ' us')}, p99 {_fmt(j.get('p99'), ' us')} "
          "(10 us histogram bins; the issue's floor: p99 < 1 ms)")
    lat = sim["latency_us"]
    print(f"  sensor-to-actuator latency (send of HIL_SENSOR -> receipt of the "
          f"HIL_ACTUATOR_CONTROLS with its time_usec) over {lat['samples']} replies "
          f"({sim['unmatched_replies']} unmatched):")
    print(f"    mean {_fmt(lat['mean'], ' us')}, max {_fmt(lat['max'], ' us')}")
    print(f"    p50 {_fmt(lat['p50'], ' us')}, p99 {_fmt(lat['p99'], ' us')}")


def print_summary(factors: dict) -> None:
    print("\n[lockstep summary] real-time factor per scenario (plant, from its first sample):")
    for scenario, values in factors.items():
        v = sorted(values)
        print(f"  {scenario:24s} median {statistics.median(v):6.2f}  min {v[0]:6.2f}  "
              f"max {v[-1]:6.2f}  over {len(v)} runs: " + " ".join(f"{x:.1f}" for x in values))


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--step", default="report-altitude-step", help="step scenario to fly")
    p.add_argument("--realtime-s", type=float, default=10.0, help="real-time run [s wall]")
    p.add_argument("--timeout", type=float, default=120.0, help="per lockstep run [s wall]")
    p.add_argument("--repeat", type=int, default=1, help="lockstep runs per scenario")
    a = p.parse_args(argv)
    if a.repeat < 1:
        p.error("--repeat must be >= 1")
    print("Stack benchmark: plant (python -m simulator) + FC (python -m firmware_py), "
          "UDP on 127.0.0.1, 250 Hz control; figures from the processes' --stats JSON")
    with tempfile.TemporaryDirectory(prefix="stack-bench-") as tmp:
        work = Path(tmp)
        factors: dict[str, list[float]] = {"hover": [], a.step: []}
        for _ in range(a.repeat):
            for scenario in factors:
                r = lockstep(scenario, work, a.timeout)
                print_lockstep(scenario, r)
                factors[scenario].append(r["sim"]["realtime_factor"])
        if a.repeat > 1:
            print_summary(factors)
        for attempt in range(2):  # once more on fresh ports if a process died at start
            sim, fc, codes = realtime(work / f"realtime{attempt}", a.realtime_s)
            if not any(codes.values()):
                break
        print_realtime(a.realtime_s, sim, fc, codes)
    return 0


if __name__ == "__main__":
    sys.exit(main())
