"""``quad-sim`` / ``python -m simulator``: the plant process (MAVLink HIL over UDP).

Serves the plant to a flight controller as PX4's simulators do (see
`simulator.hil_server`): UDP 127.0.0.1:4560, lockstep by default. Exit status 0 after
``--duration`` or SIGINT/SIGTERM, 2 for a bad option or an address that cannot be bound
(one line, e.g. "UDP port 4560 on 127.0.0.1 is in use"), 1 for an unexpected error, 130
for a SIGINT while it starts (before it handles the signal; it prints one line).
"""

from __future__ import annotations

import sys
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the rest is imported where used, inside `main`: a Ctrl-C while the
    # process starts is then one line, not a traceback from whatever was being imported
    import argparse
    import logging
    import socket
    from collections.abc import Callable
    from types import FrameType

    from .hil_server import HilServer
    from .plant import Plant

PROG = "quad-sim"
TURBULENCE_LEVELS = ("none", "light", "moderate", "severe")


def build_parser() -> argparse.ArgumentParser:
    from quadbase.instances import InstanceParser, add_instance, instance_ports
    from quadbase.parent_watch import add_parent_pid, add_ready_fd
    from quadbase.process_args import (
        add_airframe,
        add_busy_poll,
        add_home,
        add_stats,
        add_verbose,
        non_negative,
        port,
        positive,
        seed,
        triple,
    )

    from .cli_args import drop_rate, fault_spec

    p = InstanceParser(
        prog=PROG, description="Quadrotor plant process: serves HIL_SENSOR/HIL_GPS to a "
        "flight controller and flies its HIL_ACTUATOR_CONTROLS (PX4 simulator conventions, "
        "MAVLink 2 over UDP).")
    add_airframe(p, "airframe preset (report, report-plus, quad250, iris) or TOML file "
                    "(default: report)")
    p.add_argument("--rate", type=positive, default=250.0, metavar="HZ",
                   help="HIL_SENSOR rate [Hz] (default 250)")
    p.add_argument("--gps-rate", type=positive, default=10.0, metavar="HZ",
                   help="HIL_GPS rate [Hz] (default 10)")
    p.add_argument("--physics-rate", type=positive, default=250.0, metavar="HZ",
                   help="physics rate [Hz], a whole multiple of --rate (default 250)")
    add_instance(p, "vehicle instance I of several on one machine (PX4's multi-instance "
                    "SITL): UDP port 4560 + I and seed 1 + I unless --port / --seed say "
                    "otherwise (default 0)")
    p.add_per_instance("--seed", type=seed, per_instance=lambda i: instance_ports(i).seed,
                       help="sensor-noise and turbulence seed (default 1 + instance)")
    p.add_argument("--noise-free", action="store_true", help="ideal sensors (no noise, no bias)")
    p.add_argument("--wind", type=triple, default=None, metavar="N,E,D",
                   help="mean wind NED [m/s] (where the air goes)")
    p.add_argument("--turbulence", choices=TURBULENCE_LEVELS, default="none",
                   help="Dryden turbulence level (default none)")
    p.add_argument("--ground-effect", action="store_true", help="thrust gain near the ground")
    p.add_argument("--aero", action="store_true",
                   help="rotor aerodynamics beyond hover: hub forces, blade flapping, "
                        "translational lift, with the airframe's coefficients")
    p.add_argument("--gps-realistic", action="store_true",
                   help="a GPS whose position wanders (time-correlated error, 0.5 m "
                        "horizontal std, 60 s correlation; default: white noise only)")
    add_home(p, "home point: latitude, longitude [deg], altitude AMSL [m] (default PX4's: "
                "47.397742,8.545594,488; the magnetic field stays that site's)")
    p.add_argument("--bind", default="127.0.0.1", metavar="HOST",
                   help="address to bind (default 127.0.0.1, loopback only; 0.0.0.0 makes "
                        "the plant reachable from the network)")
    p.add_per_instance("--port", type=port, per_instance=lambda i: instance_ports(i).sim_port,
                       help="UDP port (default 4560 + instance)")
    p.add_argument("--realtime", action="store_true",
                   help="pace with the wall clock instead of lockstep")
    p.add_argument("--follow-any-fc", action="store_true",
                   help="talk to the latest sender of valid MAVLink (Gazebo's rule) instead of "
                        "locking onto the flight controller until it is silent for 2 s")
    p.add_argument("--drop-rate", type=drop_rate, default=0.0, metavar="P",
                   help="test aid: lose this fraction of sensor datagrams sent and actuator "
                        "messages received, at random (real time; default 0)")
    p.add_argument("--drop-seed", type=seed, default=0, help="seed of --drop-rate (default 0)")
    p.add_argument("--fault", type=fault_spec, action="append", default=[], metavar="T=JSON",
                   help="inject a fault (a scenario's fault table as JSON) at simulated time "
                        "T [s]; repeatable")
    p.add_argument("--fc-timeout", type=positive, default=0.5, metavar="S",
                   help="real time: motors off after this long without actuator messages "
                        "[s wall] (default 0.5)")
    add_busy_poll(p, "lockstep: longest non-blocking poll for a reply before a blocking "
                     "wait, adapted to the FC's reply time; 0: off (default 300)")
    p.add_argument("--battery-rate", type=non_negative, default=5.0, metavar="HZ",
                   help="BATTERY_STATUS rate [Hz of simulated time]; 0: none, as PX4's "
                        "Gazebo (default 5)")
    p.add_argument("--progress", type=non_negative, default=60.0, metavar="S",
                   help="record simulated and wall time in the stats every S of simulated "
                        "time (the real-time factor per window; 0: off; default 60)")
    p.add_argument("--duration", type=positive, default=None, metavar="S",
                   help="stop after this much simulated time [s]")
    p.add_argument("--epoch-time", action="store_true",
                   help="time_usec from the Unix time at start instead of 0")
    add_stats(p)
    add_parent_pid(p)
    add_ready_fd(p)
    p.add_argument("--stats-every", type=positive, default=None, metavar="S",
                   help="also rewrite --stats every S of wall time while running, with the "
                        "vehicle's position (a live view)")
    add_verbose(p)
    return p


def _plant_for(args: argparse.Namespace) -> Plant:
    """The plant for the parsed options (ValueError / OSError for bad values)."""
    from .airframe import get_airframe
    from .build import build_plant
    from .environment import WindParams

    airframe = get_airframe(args.airframe)
    wind = None
    if args.wind is not None or args.turbulence != "none":
        wind = WindParams(mean_wind_ned_m_s=args.wind or (0.0, 0.0, 0.0),
                          turbulence=args.turbulence)
    return build_plant(airframe, physics_rate_hz=args.physics_rate, seed=args.seed,
                       noise_free=args.noise_free, wind=wind,
                       ground_effect=args.ground_effect, home=args.home,
                       gps_rate_hz=args.gps_rate, gps_realistic=args.gps_realistic,
                       aerodynamics=args.aero)


def _check_rates(args: argparse.Namespace) -> None:
    ratio = args.physics_rate / args.rate
    if round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9 * ratio:
        raise ValueError(f"--physics-rate {args.physics_rate:g} must be a whole multiple of "
                         f"--rate {args.rate:g}")
    if args.gps_rate > args.rate:
        raise ValueError(f"--gps-rate {args.gps_rate:g} must not exceed --rate {args.rate:g}")
    if args.battery_rate > args.rate:
        raise ValueError(f"--battery-rate {args.battery_rate:g} must not exceed --rate "
                         f"{args.rate:g}")


def _setup_logging(verbose: bool) -> None:
    import logging

    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(logging.Formatter(f"{PROG}: %(levelname)s: %(message)s"))
    logger = logging.getLogger(PROG)
    logger.handlers[:] = [handler]
    logger.setLevel(logging.DEBUG if verbose else logging.INFO)
    logger.propagate = False


def _parent_check(parent_pid: int | None) -> Callable[[float], bool] | None:
    """The server's ``stop_check`` for ``--parent-pid`` (None without it): True, logged
    once, when the parent has died (`quadbase.parent_watch`)."""
    import logging

    from quadbase.parent_watch import ParentWatch

    if parent_pid is None:
        return None
    watch = ParentWatch(parent_pid)

    def check(now_s: float) -> bool:
        if watch.new_parent_pid is None and watch.gone(now_s):
            logging.getLogger(PROG).warning("%s", watch.message)
        return watch.new_parent_pid is not None

    return check


def _fail(message: str) -> int:
    print(f"{PROG}: error: {message}", file=sys.stderr, flush=True)
    return 2


def main(argv: list[str] | None = None) -> int:
    """Run the plant until ``--duration``, SIGINT or SIGTERM; the exit status (see the
    module's docstring; 130 when SIGINT comes before the stop signals are handled)."""
    try:
        return _main(argv)
    except KeyboardInterrupt:  # while starting (importing, building the plant)
        print(f"{PROG}: interrupted (SIGINT) while starting", file=sys.stderr, flush=True)
        return 130


def _main(argv: list[str] | None) -> int:
    import socket

    from quadbase.process_args import bind_error

    args = build_parser().parse_args(argv)
    _setup_logging(args.verbose)
    from .hil_server import ServerConfig, build_server

    try:
        _check_rates(args)
        plant = _plant_for(args)
        cfg = ServerConfig(host=args.bind, port=args.port, sensor_rate_hz=args.rate,
                           lockstep=not args.realtime, duration_s=args.duration,
                           epoch_time=args.epoch_time, fc_timeout_s=args.fc_timeout,
                           busy_poll_s=args.busy_poll_us * 1e-6,
                           battery_rate_hz=args.battery_rate, progress_period_s=args.progress,
                           follow_any_fc=args.follow_any_fc, drop_rate=args.drop_rate,
                           drop_seed=args.drop_seed,
                           stats_path=str(args.stats) if args.stats_every else None,
                           stats_period_s=args.stats_every or 1.0)
        if args.stats_every and not args.stats:
            raise ValueError("--stats-every needs --stats FILE")
        wake_r, wake_w = socket.socketpair()
    except (ValueError, OSError) as exc:
        return _fail(str(exc))
    for s in (wake_r, wake_w):
        s.setblocking(False)
    server = build_server(plant, cfg, wake_sock=wake_r,
                          stop_check=_parent_check(args.parent_pid))
    try:
        for at_s, fault in args.fault:
            server.schedule_fault(at_s, fault)
    except ValueError as exc:
        wake_r.close()
        wake_w.close()
        return _fail(f"--fault: {exc}")
    try:
        try:
            host, port = server.bind()
        except OSError as exc:
            return _fail(bind_error(args.bind, args.port, exc))
        return _serve(server, args, host, port, wake_w)
    finally:
        wake_r.close()
        wake_w.close()


def _serve(server: HilServer, args: argparse.Namespace, host: str, port: int,
           wake_w: socket.socket) -> int:
    """Serve with SIGINT and SIGTERM asking the server to stop (any number of times: the
    summary and the stats are written whatever comes) until it stops; the exit status."""
    import signal

    def _on_signal(signum: int, _frame: FrameType | None) -> None:
        server.request_stop()

    old = {s: signal.signal(s, _on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    old_fd = signal.set_wakeup_fd(wake_w.fileno(), warn_on_full_buffer=False)
    try:
        return _run(server, args, host, port)
    finally:
        signal.set_wakeup_fd(old_fd)
        for s, h in old.items():
            signal.signal(s, h)


def _run(server: HilServer, args: argparse.Namespace, host: str, port: int) -> int:
    """Tell the parent that the plant serves, run the server, log its summary and write
    ``--stats``; the exit status (1 for an unexpected error or an unwritable file)."""
    import gc
    import json
    import logging

    from quadbase.parent_watch import tell_ready
    from quadbase.process_args import reach_note

    log = logging.getLogger(PROG)
    mode = "real time" if args.realtime else "lockstep"
    log.info("listening on udp %s:%d, %s (%s, airframe %s, sensors %g Hz, physics %g Hz); "
             "waiting for the flight controller", host, port, reach_note(host), mode,
             server.plant.airframe.name, args.rate, args.physics_rate)
    if args.drop_rate:
        log.warning("test aid: losing %.0f %% of the HIL datagrams (seed %d)",
                    100 * args.drop_rate, args.drop_seed)
    tell_ready(args.ready_fd)  # bound, and the stop signals are ours
    status = 0
    gc.collect()
    gc.freeze()  # the modules' objects leave the collector's scans: shorter pauses
    try:
        stats = server.run()
    except Exception:  # an unexpected bug: report it, still close and write the stats
        log.exception("unexpected error")
        stats, status = server.stats, 1
    finally:
        server.close()
    summary = stats.to_dict(server.cfg.lockstep)
    summary["config"] = {"airframe": server.plant.airframe.name, "sensor_rate_hz": args.rate,
                         "physics_rate_hz": args.physics_rate, "gps_rate_hz": args.gps_rate,
                         "seed": args.seed, "noise_free": args.noise_free,
                         "gps_realistic": args.gps_realistic}
    _log_summary(log, summary)
    if args.stats:
        try:
            with open(args.stats, "w", encoding="utf-8") as f:
                json.dump(summary, f, indent=2)
                f.write("\n")
        except OSError as exc:
            log.error("cannot write %s: %s", args.stats, exc)
            status = status or 1
    return status


def _log_summary(log: logging.Logger, s: dict[str, Any]) -> None:
    rtf = s["realtime_factor"]
    c = s["cycle_us"]
    log.info("stopped: %.3f s simulated in %.3f s wall from the first sample (%s); %d "
             "samples, %d actuator messages (%d lockstep replies, %d stale), %d late samples, "
             "%d malformed datagrams",
             s["sim_time_s"], s["wall_time_s"], f"{rtf:.1f}x real time" if rtf else "-",
             s["samples_sent"], s["actuator_messages"], s["replies"], s["stale_replies"],
             s["late_samples"], s["malformed_datagrams"])
    log.info("per sample [us]: physics %.1f, sensors %.1f, encode %.1f, send %.1f; per "
             "reply: decode %.1f, wait %.1f", c["physics"], c["sensors"], c["encode"],
             c["send"], c["decode"], c["wait"])
    lat = s["latency_us"]
    if lat["samples"]:
        log.info("sensor-to-actuator latency: %d replies, p50 %.0f us, p99 %.0f us, max %.0f us",
                 lat["samples"], lat["p50"], lat["p99"], lat["max"])
    j = s["jitter_us"]
    if j["samples"]:
        log.info("wall-clock pacing: %d samples, jitter mean %.0f us, max %.0f us, %d overruns",
                 j["samples"], j["mean"], j["max"], s["overruns"])


if __name__ == "__main__":
    sys.exit(main())
