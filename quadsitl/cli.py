"""``quadsitl``: the product's command line (run, fly and demo the SITL stack)."""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from .signals import stop_signals


def _cmd_demo(args: argparse.Namespace) -> int:
    """Fly the demo; 130 when SIGINT or SIGTERM stops it (what was finished stays, the
    flight it cut gets its partial folder), 1 when a flight fails."""
    from .demo import DemoStoppedError, closed_loop_demo, open_loop_demo

    out = Path(args.out)
    done = 0
    with stop_signals():
        try:
            if args.open_loop:
                open_loop_demo(out, airframe=args.airframe)
                print(f"open-loop demo written to {out}")
                return 0
            for line in closed_loop_demo(out, airframe=args.airframe,
                                         stack=not args.in_process):
                print(line, flush=True)
                done += 1
        except DemoStoppedError as exc:
            print(f"quadsitl: {exc}" if exc.interrupted else f"quadsitl: error: {exc}",
                  file=sys.stderr)
            print(exc.summary(), flush=True)
            return EXIT_INTERRUPTED if exc.interrupted else 1
        except KeyboardInterrupt as exc:  # between two flights, or in the open-loop demo
            from .runner import interrupt_name

            what = (f"the open-loop demo in {out} is unfinished" if args.open_loop
                    else f"demo stopped after {done} flight(s), each complete in {out}")
            print(f"quadsitl: interrupted ({interrupt_name(exc)}): {what}", file=sys.stderr)
            return EXIT_INTERRUPTED
        except RuntimeError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return 1
    return 0


EXIT_INTERRUPTED = 130
"""Exit code of a run stopped by SIGINT or SIGTERM (128 + SIGINT, as shells report)."""


def _cmd_fly(args: argparse.Namespace) -> int:
    from quadbase.scenario import load_scenario

    from .runner import RunConfig, wind_from_speed

    scenario = load_scenario(args.scenario)
    gains = args.gains or scenario.gains or "default"
    cfg = RunConfig(
        wind=wind_from_speed(args.wind_speed, args.wind_dir, args.turbulence),
        plant_mass_scale=args.mass_scale,
        plant_inertia_scale=args.inertia_scale,
        motor_efficiency=args.motor_efficiency,
        thrust_scale=args.thrust_scale,
        noise_scale=args.noise_scale,
        gains=gains,
        controller=args.controller,
        airframe=args.airframe,
        seed=args.seed,
        physics_rate_hz=args.physics_rate,
        noise_free=args.noise_free,
        gps_realistic=args.gps_realistic or scenario.gps_realistic,
        params_file=args.params,
        aerodynamics=args.aero,
    )
    cfg.parameter_values()  # a bad file is refused before anything flies
    if not args.in_process:
        _refuse_in_process_only(args)
    ratio = cfg.physics_rate_hz / cfg.control_rate_hz
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(f"--physics-rate {args.physics_rate:g} must be a whole multiple of "
                         f"the control rate, {cfg.control_rate_hz:g} Hz")
    out = Path(args.out) if args.out else Path("runs") / run_folder_name(scenario.name, cfg)
    how = "in process" if args.in_process else "through the stack (lockstep)"
    return _fly_and_report(args, scenario.name, cfg, out, f"{flown_by(cfg)}, {how}")


def _cmd_autotune(args: argparse.Namespace) -> int:
    """Tune the PID cascade for an airframe, write the parameter file, print the table;
    1 when a figure misses its bound (the file is written all the same)."""
    from simulator.airframe import get_airframe

    from .autotune import autotune, format_table, min_settling_time_s
    from .param_files import write_param_file

    if args.controller != "pid":
        raise ValueError(f"--controller {args.controller}: autotune tunes the PID law's "
                         "gain set only")
    axes = [a.strip() for a in args.axes.split(",") if a.strip()]
    with stop_signals():
        result = autotune(args.airframe, gains=args.gains, axes=axes,
                          evaluations_per_axis=args.evaluations,
                          plant_mass_scale=args.plant_mass_scale,
                          plant_inertia_scale=args.plant_inertia_scale, seed=args.seed,
                          progress=lambda line: print(line, flush=True))
    out = Path(args.out) if args.out else Path(f"autotune-{Path(args.airframe).stem}.params")
    flights = sum(a.evaluations for a in result.axes.values())
    write_param_file(out, result.values(), comments=(
        f"quadsitl autotune {args.airframe} --gains {args.gains}: the {args.gains} gain "
        "set tuned for this airframe (every gain-set parameter)",
        f"load: quad-gcs param load FILE; fly: quadsitl fly SCENARIO --airframe "
        f"{args.airframe} --params FILE"))
    print(format_table(result))
    missed = [(a, k) for a, r in result.axes.items() for k, v in r.after.items()
              if v is None or v > _bound(a, k)]
    if ("altitude", "settling_time_s") in missed:
        bound = min_settling_time_s(get_airframe(args.airframe),
                                    plant_mass_scale=args.plant_mass_scale)
        print(f"altitude settling: no controller can settle this airframe's 5 m step "
              f"before {bound:.2f} s (full thrust, then none; thrust-to-weight "
              f"{_thrust_to_weight(args):.2f})")
    print(f"{flights} tuning flights, {result.band_violations} left their safety band; "
          f"parameters written to {out}")
    return 1 if missed else 0


def _bound(axis: str, figure: str) -> float:
    from .autotune import TARGETS

    return TARGETS[axis].bounds()[figure]


def _thrust_to_weight(args: argparse.Namespace) -> float:
    from simulator.airframe import get_airframe

    return get_airframe(args.airframe).thrust_to_weight / args.plant_mass_scale


def run_folder_name(scenario: str, cfg: Any) -> str:
    """``quadsitl fly``'s default run folder: SCENARIO-GAINS for the PID law (the gain
    set is what differs), SCENARIO-LAW for another law."""
    return f"{scenario}-{cfg.gains if cfg.controller == 'pid' else cfg.controller}"


def flown_by(cfg: Any) -> str:
    """What flew, in the summary line: ``"default gains"`` (the PID law) or ``"lqr law"``,
    with the parameter file it was given (``"report gains, params tuned.params"``)."""
    what = f"{cfg.gains} gains" if cfg.controller == "pid" else f"{cfg.controller} law"
    params_file = getattr(cfg, "params_file", None)
    return what if params_file is None else f"{what}, params {Path(params_file).name}"


def _fly_and_report(args: argparse.Namespace, name: str, cfg: Any, out: Path,
                    how: str) -> int:
    """Fly into ``out`` and print the summary; 130 when interrupted, 1 on a failure
    (a run cut short prints what its partial folder holds, then why)."""
    from .flight import fly_to_folder
    from .runner import RunStoppedError

    with stop_signals():
        try:
            metrics = fly_to_folder(args.scenario, cfg, out, stack=not args.in_process,
                                    timeout_s=args.timeout)
        except RunStoppedError as exc:
            if exc.metrics is not None and exc.metrics.get("channels") is not None:
                _print_metrics(name, how, exc.metrics)
            print(f"quadsitl: {exc}" if exc.interrupted else f"quadsitl: error: {exc}",
                  file=sys.stderr)
            print(f"run cut short ({exc.reason}): partial run folder: {out}")
            return EXIT_INTERRUPTED if exc.interrupted else 1
        except RuntimeError as exc:
            print(f"quadsitl: error: {exc}", file=sys.stderr)
            return 1
    _print_metrics(name, how, metrics)
    print(f"run folder: {out}")
    return 0


def _print_metrics(name: str, how: str, metrics: dict) -> None:
    print(f"{name} ({how}): {metrics['sim_time_s']:.1f} s simulated "
          f"in {metrics['wall_time_s']:.2f} s ({metrics['realtime_factor']:.1f}x real time)")
    if "samples" in metrics and metrics.get("complete", True):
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
    print(f"  estimator: attitude RMS {_fmt(est['attitude_rms_deg'], '.2f')} deg, "
          f"altitude RMS {_fmt(est['altitude_rms_m'], '.3f')} m")
    if metrics.get("position") is not None:
        _print_position(metrics["position"])


def _print_position(pos: dict) -> None:
    """The navigation run's position metrics in two lines (metrics.json has them all)."""
    print(f"  position: hold error max {_fmt(pos['horizontal_error_max_m'], '.2f')} m "
          f"(estimate {_fmt(pos['horizontal_error_est_max_m'], '.2f')} m), "
          f"estimate error RMS {_fmt(pos['estimate_error_rms_m'], '.2f')} m, "
          f"top speed {_fmt(pos['max_horizontal_speed_m_s'], '.2f')} m/s")
    reached = sum(w["arrival_time_s"] is not None for w in pos["waypoints"])
    print(f"  route: {reached} of {len(pos['waypoints'])} waypoints reached, cross-track "
          f"RMS {_fmt(pos['cross_track_rms_m'], '.2f')} m, go-to overshoot "
          f"{_fmt(pos['goto_overshoot_max_m'], '.2f')} m, landed "
          f"{_fmt(pos['landing_distance_from_home_m'], '.2f')} m from home")


def _fmt(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def up_config(args: argparse.Namespace) -> Any:
    """The `quadsitl.stack.StackConfig` of ``quadsitl up``'s options."""
    from .stack import StackConfig

    return StackConfig(airframe=args.airframe, gains=args.gains, controller=args.controller,
                       realtime=not args.lockstep,
                       seed=args.seed, sysid=args.sysid, sim_port=args.sim_port,
                       gcs_bind_port=args.gcs_bind_port, gcs_port=args.gcs_port,
                       api_bind_port=args.api_bind_port, api_port=args.api_port,
                       bind_host=args.bind, gcs_host=args.gcs_host, autopilot=args.autopilot,
                       tlog=Path(args.tlog) if args.tlog else None,
                       signing_key_file=args.signing_key_file,
                       unsigned_peers=args.unsigned_peers, gps_realistic=args.gps_realistic,
                       aerodynamics=args.aero)


def _cmd_up(args: argparse.Namespace) -> int:
    """Run the stack until SIGINT or SIGTERM (exit 0: the normal end of ``up``) or until a
    process exits on its own (exit 1; the other is stopped). The banner comes once both
    processes serve (their sockets bound); a signal before that stops what was started
    (exit 130), and a process that fails to start (a port in use: it says so in one line)
    stops the stack (exit 1). Either way both processes are stopped with bounded waits
    and their last log lines are out before this returns; were this process killed
    instead, they stop themselves (`quadbase.parent_watch`)."""
    import os

    from quadbase.signing import SigningKeyError, load_key

    from .fleet_command import fleet_plan, serve_fleet
    from .stack import Stack

    cfg = up_config(args)
    fleet = fleet_plan(args, cfg)  # None: one vehicle, as up has always run it
    try:  # the FC reads the same sources (it inherits the environment)
        signing = load_key(cfg.signing_key_file, os.environ)
    except SigningKeyError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    stopping: list[int] = []
    previous = {s: signal.signal(s, lambda signum, frame: stopping.append(signum))
                for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        if fleet is not None:
            return serve_fleet(fleet, args.lockstep, flown_by(cfg), signing, stopping)
        return _serve_stack(Stack(cfg), args.lockstep, signing, stopping)
    finally:
        for s, handler in previous.items():
            signal.signal(s, handler)


def _serve_stack(stack: Any, lockstep: bool, signing: Any, stopping: list[int]) -> int:
    """`_cmd_up` once the signals are caught (``stopping`` gets their numbers)."""
    from .stack import NAMES, StartError, connection_help

    cfg = stack.cfg
    try:
        up = stack.start(cancel=lambda: bool(stopping))
    except (StartError, OSError) as exc:
        stack.stop()
        if not getattr(exc, "explained", False):  # else the process has said why
            print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 1
    if not up:
        stack.stop()
        print(f"quadsitl: interrupted ({signal.Signals(stopping[0]).name}) while the "
              "stack was starting; stopped it", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    mode = "lockstep" if lockstep else "real time"
    print(f"quadsitl: stack up ({mode}, airframe {cfg.airframe}, {flown_by(cfg)}, "
          f"bound to {cfg.bind_host}, signing {'on' if signing else 'off'}); connect "
          "with:")
    print(connection_help(cfg, None if signing is None else signing[1]))
    print(f"processes: plant pid {stack.procs['sim'].pid}, flight controller pid "
          f"{stack.procs['fc'].pid}; Ctrl-C (or SIGTERM) stops both.", flush=True)
    dead = None
    while not stopping and dead is None:
        dead = stack.wait_any(timeout_s=0.2)
    codes = stack.stop()
    if dead is not None:
        print(f"quadsitl: the {NAMES[dead]} process exited (status {codes[dead]}); "
              "stopped the stack", file=sys.stderr, flush=True)
        return 1
    print(f"quadsitl: stopped ({signal.Signals(stopping[0]).name}; exit codes: plant "
          f"{codes.get('sim')}, flight controller {codes.get('fc')})", flush=True)
    return 0


def _fixed_port(text: str) -> int:
    """A UDP port 1..65535 (the other process must know it: 0, any free port, cannot
    be told to it)."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 1 <= value <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 1..65535, got {value}")
    return value


def _add_controller(parser: argparse.ArgumentParser) -> None:
    """The ``--controller`` option (the flight controller's control law)."""
    from firmware_py.laws import LAW_NAMES

    parser.add_argument("--controller", choices=list(LAW_NAMES), default="pid",
                        help="control law (default pid: the gain set's cascaded PID; lqr, "
                             "lqg, mpc, smc: see firmware_py/laws)")


def _add_aero(parser: argparse.ArgumentParser) -> None:
    """The ``--aero`` option (the plant's rotor aerodynamics beyond hover)."""
    parser.add_argument("--aero", action="store_true",
                        help="the plant's rotor aerodynamics beyond hover: hub forces, blade "
                             "flapping, translational lift, with the airframe's coefficients")


def _add_perturbations(parser: argparse.ArgumentParser) -> None:
    """``fly``'s plant perturbations (robustness studies; the flight controller keeps
    its configuration of the nominal airframe)."""
    from quadbase.process_args import finite, non_negative, positive
    from simulator.environment import TURBULENCE_W20_KT

    for flag, kind, metavar, what in (
            ("--mass-scale", positive, "X", "the vehicle's true mass over the airframe's"),
            ("--inertia-scale", positive, "X",
             "the vehicle's true inertia over the airframe's"),
            ("--motor-efficiency", _efficiency, "E",
             "motor 0's thrust and torque factor from the start, in (0, 1] (a weak motor)"),
            ("--thrust-scale", positive, "X",
             "the rotors' true thrust coefficient over the airframe's"),
            ("--noise-scale", non_negative, "K", "every sensor's noise std times K")):
        parser.add_argument(flag, type=kind, default=1.0, metavar=metavar,
                            help=f"{what} (default 1; in process only: --in-process)")
    parser.add_argument("--wind-speed", type=non_negative, default=0.0, metavar="M_S",
                        help="mean wind speed [m/s] (default 0: the scenario's air)")
    parser.add_argument("--wind-dir", type=finite, default=0.0, metavar="DEG",
                        help="where the wind comes from [deg clockwise from north, as "
                             "weather reports give it] (default 0: a north wind)")
    parser.add_argument("--turbulence", choices=list(TURBULENCE_W20_KT), default="none",
                        help="Dryden turbulence level (default none)")


IN_PROCESS_ONLY = {"--mass-scale": "mass_scale", "--inertia-scale": "inertia_scale",
                   "--motor-efficiency": "motor_efficiency", "--thrust-scale": "thrust_scale",
                   "--noise-scale": "noise_scale"}
"""``fly``'s perturbations the plant process has no option for (default 1 each)."""


def _refuse_in_process_only(args: argparse.Namespace) -> None:
    """A perturbation the stack cannot fly: one line, before anything starts."""
    given = [flag for flag, name in IN_PROCESS_ONLY.items() if getattr(args, name) != 1.0]
    if given:
        raise ValueError(f"{', '.join(given)}: in process only (add --in-process): the "
                         "plant process has no such option")


def _efficiency(text: str) -> float:
    """A motor efficiency in (0, 1]."""
    from quadbase.process_args import finite

    value = finite(text)
    if not 0.0 < value <= 1.0:
        raise argparse.ArgumentTypeError(f"must be in (0, 1], got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    from quadbase.process_args import positive, seed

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
    _add_controller(fly)
    fly.add_argument("--airframe", default=None, help="preset name or TOML file")
    fly.add_argument("--out", default=None, help="run folder (default: runs/SCENARIO-GAINS, "
                     "runs/SCENARIO-LAW for a law other than pid)")
    fly.add_argument("--params", default=None, metavar="FILE",
                     help="parameter file set in the flight controller before the flight "
                          "(NAME VALUE lines, as quad-gcs param load reads, e.g. what "
                          "quadsitl autotune writes; or QGroundControl's layout)")
    fly.add_argument("--seed", type=seed, default=1, help="sensor-noise seed")
    fly.add_argument("--physics-rate", type=positive, default=250.0,
                     help="plant integration rate [Hz] (default 250)")
    fly.add_argument("--noise-free", action="store_true", help="ideal sensors")
    fly.add_argument("--gps-realistic", action="store_true",
                     help="a GPS whose position wanders (time-correlated error; also on "
                          "when the scenario sets gps_realistic)")
    _add_aero(fly)
    _add_perturbations(fly)
    fly.add_argument("--in-process", action="store_true",
                     help="plant and flight controller in this process (fast; no .tlog) "
                          "instead of the plant and FC processes in lockstep")
    fly.add_argument("--timeout", type=float, default=None, metavar="S",
                     help="stack: wall-clock bound of the run [s] (default 30 + simulated "
                          "time)")
    fly.set_defaults(func=_cmd_fly)
    tune = sub.add_parser("autotune", help="tune the PID cascade for an airframe model in "
                          "the in-process loop and write a parameter file")
    tune.add_argument("airframe", help="preset name or airframe TOML (e.g. what quadsitl "
                      "identify writes)")
    tune.add_argument("--gains", choices=["default", "report"], default="default",
                      help="gain set to start from (default: default)")
    _add_controller(tune)
    tune.add_argument("--out", default=None, metavar="FILE",
                      help="parameter file written (default: autotune-AIRFRAME.params)")
    tune.add_argument("--axes", default="roll,pitch,yaw,altitude",
                      help="axes to tune, comma separated (default: all four)")
    tune.add_argument("--evaluations", type=int, default=30, metavar="N",
                      help="closed-loop flights of the search per axis (about 1 s each; "
                           "default 30)")
    tune.add_argument("--plant-mass-scale", type=positive, default=1.0, metavar="X",
                      help="the vehicle's true mass over the airframe's (default 1)")
    tune.add_argument("--plant-inertia-scale", type=positive, default=1.0, metavar="X",
                      help="the vehicle's true inertia over the airframe's (default 1)")
    tune.add_argument("--seed", type=seed, default=1, help="sensor-noise seed")
    tune.set_defaults(func=_cmd_autotune)
    up = sub.add_parser("up", help="start the plant and flight-controller processes (of N "
                        "vehicles with --vehicles N)")
    up.add_argument("--airframe", default="report", help="preset name or TOML file")
    up.add_argument("--gains", choices=["report", "default"], default="default")
    _add_controller(up)
    up.add_argument("--seed", type=seed, default=1)
    up.add_argument("--sysid", type=int, default=1)
    up.add_argument("--gps-realistic", action="store_true",
                    help="the plant's GPS wanders (time-correlated position error)")
    _add_aero(up)
    up.add_argument("--lockstep", action="store_true",
                    help="lockstep instead of real time (as fast as the CPUs allow)")
    up.add_argument("--sim-port", type=_fixed_port, default=4560, metavar="PORT",
                    help="the plant's UDP port (default 4560)")
    up.add_argument("--gcs-port", type=_fixed_port, default=14550, metavar="PORT",
                    help="where ground-station telemetry goes (default 14550)")
    up.add_argument("--gcs-bind-port", type=_fixed_port, default=18570, metavar="PORT",
                    help="the flight controller's ground-station socket (default 18570)")
    up.add_argument("--api-port", type=_fixed_port, default=14540, metavar="PORT",
                    help="where API (MAVSDK) telemetry goes (default 14540)")
    up.add_argument("--api-bind-port", type=_fixed_port, default=14580, metavar="PORT",
                    help="the flight controller's API socket (default 14580)")
    up.add_argument("--bind", default="127.0.0.1", help="address the processes bind to")
    up.add_argument("--gcs-host", default="127.0.0.1",
                    help="host that telemetry is sent to (default 127.0.0.1)")
    up.add_argument("--autopilot", choices=["ardupilot", "px4", "generic"], default="ardupilot",
                    help="what the flight controller's heartbeat says it is, with that "
                         "autopilot's mode numbers (default ardupilot: ArduCopter's; px4: "
                         "PX4's custom modes, for PX4 ground stations and MAVSDK)")
    up.add_argument("--tlog", default=None, help="record the GCS traffic to this .tlog")
    up.add_argument("--signing-key-file", type=Path, default=None, metavar="FILE",
                    help="MAVLink 2 signing: the flight controller takes commands only "
                         "signed with the key in FILE (first line: a passphrase, as "
                         "MAVProxy's 'signing key PASSPHRASE', or 64 hex digits); default: "
                         "$QUADSITL_SIGNING_KEY if set, else signing off")
    up.add_argument("--unsigned-peers", choices=["read-only", "none"], default="read-only",
                    help="with signing on, what unsigned peers get (default read-only: "
                         "telemetry, parameter and mission reads)")
    from .fleet_command import add_fleet_options

    add_fleet_options(up)
    up.set_defaults(func=_cmd_up)
    from .identify.command import add_parser as add_identify

    add_identify(sub)
    from .sweep.command import add_parser as add_sweep

    add_sweep(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    """Run one ``quadsitl`` command: its exit status (2 for a bad option or value, 130
    when SIGINT or SIGTERM stops it where the command does not say otherwise)."""
    try:
        args = build_parser().parse_args(argv)
        return args.func(args)
    except ValueError as exc:
        print(f"quadsitl: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:  # before a command's own handling, or after it
        print(f"quadsitl: interrupted ({getattr(exc, 'signal_name', 'SIGINT')})",
              file=sys.stderr)
        return EXIT_INTERRUPTED


if __name__ == "__main__":
    sys.exit(main())
