"""``quadsitl``: the product's command line (run, fly and demo the SITL stack)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import closed_loop_demo, open_loop_demo

    out = Path(args.out)
    if args.open_loop:
        open_loop_demo(out, airframe=args.airframe)
        print(f"open-loop demo written to {out}")
        return 0
    try:
        for line in closed_loop_demo(out, airframe=args.airframe, stack=not args.in_process):
            print(line, flush=True)
    except RuntimeError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 1
    return 0


def _cmd_fly(args: argparse.Namespace) -> int:
    from .flight import fly_to_folder
    from .runner import RunConfig
    from .scenario import load_scenario

    scenario = load_scenario(args.scenario)
    gains = args.gains or scenario.gains or "default"
    cfg = RunConfig(
        gains=gains,
        airframe=args.airframe,
        seed=args.seed,
        physics_rate_hz=args.physics_rate,
        noise_free=args.noise_free,
    )
    out = Path(args.out) if args.out else Path("runs") / f"{scenario.name}-{gains}"
    try:
        metrics = fly_to_folder(args.scenario, cfg, out, stack=not args.in_process,
                                timeout_s=args.timeout)
    except RuntimeError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 1
    how = "in process" if args.in_process else "through the stack (lockstep)"
    print(f"{scenario.name} ({gains} gains, {how}): {metrics['sim_time_s']:.1f} s simulated "
          f"in {metrics['wall_time_s']:.2f} s ({metrics['realtime_factor']:.1f}x real time)")
    if "samples" in metrics:
        n, st = metrics["samples"], metrics["stack"]
        print(f"  samples: {n['sent']} sent, {n['handled']} handled, {n['answered']} answered;"
              f" whole run {st['sim_time_s']:.1f} s in {st['wall_time_s']:.2f} s "
              f"({st['realtime_factor']:.1f}x real time)")
    for channel, m in metrics["channels"].items():
        print("  " + channel + ": " + ", ".join(
            f"{k}={m[k]:.3g}" for k in ("rise_time_s", "overshoot_pct", "settling_time_s",
                                         "steady_state_error", "tracking_rms")
            if m.get(k) is not None))
    est = metrics["estimator"]
    print(f"  estimator: attitude RMS {est['attitude_rms_deg']:.2f} deg, "
          f"altitude RMS {est['altitude_rms_m']:.3f} m")
    print(f"run folder: {out}")
    return 0


def _cmd_up(args: argparse.Namespace) -> int:
    import signal

    from .stack import Stack, StackConfig, connection_help

    cfg = StackConfig(airframe=args.airframe, gains=args.gains, realtime=not args.lockstep,
                      seed=args.seed, sysid=args.sysid, sim_port=args.sim_port,
                      gcs_port=args.gcs_port, api_port=args.api_port,
                      bind_host=args.bind, gcs_host=args.gcs_host,
                      tlog=Path(args.tlog) if args.tlog else None)
    stack = Stack(cfg)
    stopping = []

    def on_signal(signum, frame):
        stopping.append(signum)

    signal.signal(signal.SIGINT, on_signal)
    signal.signal(signal.SIGTERM, on_signal)
    try:
        stack.start()
    except RuntimeError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        stack.stop()
        return 1
    mode = "lockstep" if args.lockstep else "real time"
    print(f"quadsitl: stack up ({mode}, airframe {cfg.airframe}, {cfg.gains} gains, "
          f"bound to {cfg.bind_host}); connect with:")
    print(connection_help(cfg))
    print("Ctrl-C stops both processes.", flush=True)
    dead = None
    while not stopping and dead is None:
        dead = stack.wait_any(timeout_s=0.5)
    codes = stack.stop()
    if dead is not None:
        print(f"quadsitl: the {dead} process exited ({codes[dead]}); stopped the stack",
              file=sys.stderr)
        return 1
    print("quadsitl: stopped")
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="quadsitl", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="fly the report's scenarios and plot them")
    demo.add_argument("--out", default="runs/demo", help="output folder (default: runs/demo)")
    demo.add_argument("--airframe", default="report", help="preset name or TOML file")
    demo.add_argument("--open-loop", action="store_true",
                      help="only the plant, rotor speeds scheduled by hand")
    demo.add_argument("--in-process", action="store_true",
                      help="fly in this process instead of through the plant and FC "
                           "processes in lockstep")
    demo.set_defaults(func=_cmd_demo)
    fly = sub.add_parser("fly", help="fly a scenario through the stack (or in process) and "
                         "write a run folder")
    fly.add_argument("scenario", help="scenario name (e.g. report-altitude-step) or file")
    fly.add_argument("--gains", choices=["report", "default"], default=None,
                     help="gain set (default: the scenario's suggestion, else default)")
    fly.add_argument("--airframe", default=None, help="preset name or TOML file")
    fly.add_argument("--out", default=None, help="run folder (default: runs/SCENARIO-GAINS)")
    fly.add_argument("--seed", type=int, default=1, help="sensor-noise seed")
    fly.add_argument("--physics-rate", type=float, default=250.0,
                     help="plant integration rate [Hz] (default 250)")
    fly.add_argument("--noise-free", action="store_true", help="ideal sensors")
    fly.add_argument("--in-process", action="store_true",
                     help="plant and flight controller in this process (fast; no .tlog) "
                          "instead of the plant and FC processes in lockstep")
    fly.add_argument("--timeout", type=float, default=None, metavar="S",
                     help="stack: wall-clock bound of the run [s] (default 30 + simulated "
                          "time)")
    fly.set_defaults(func=_cmd_fly)
    up = sub.add_parser("up", help="start the plant and flight-controller processes")
    up.add_argument("--airframe", default="report", help="preset name or TOML file")
    up.add_argument("--gains", choices=["report", "default"], default="default")
    up.add_argument("--seed", type=int, default=1)
    up.add_argument("--sysid", type=int, default=1)
    up.add_argument("--lockstep", action="store_true",
                    help="lockstep instead of real time (as fast as the CPUs allow)")
    up.add_argument("--sim-port", type=int, default=4560)
    up.add_argument("--gcs-port", type=int, default=14550)
    up.add_argument("--api-port", type=int, default=14540)
    up.add_argument("--bind", default="127.0.0.1", help="address the processes bind to")
    up.add_argument("--gcs-host", default="127.0.0.1",
                    help="host that telemetry is sent to (default 127.0.0.1)")
    up.add_argument("--tlog", default=None, help="record the GCS traffic to this .tlog")
    up.set_defaults(func=_cmd_up)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except ValueError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
