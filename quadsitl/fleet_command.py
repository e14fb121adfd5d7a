"""``quadsitl up --vehicles N`` (or ``--spawn FILE``): the options, the plan and the
serving loop of several vehicles (`quadsitl.fleet`).

One vehicle without a spawn file is ``up`` as it always was (`quadsitl.cli`); this
module takes over from two vehicles, or from any spawn file.
"""

from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path
from typing import Any

from .fleet import Fleet, fleet_configs, load_spawn_file, spawn_grid
from .stack import NAMES, StackConfig, StartError

__all__ = ["DEFAULT_SPACING_M", "add_fleet_options", "fleet_banner", "fleet_plan",
           "serve_fleet"]

DEFAULT_SPACING_M = 3.0
"""The grid's spacing [m] when ``--spacing`` is not given."""
EXIT_INTERRUPTED = 130


def add_fleet_options(up: argparse.ArgumentParser) -> None:
    """``--vehicles``, ``--spacing`` and ``--spawn`` of ``quadsitl up``."""
    from quadbase.process_args import count, positive

    up.add_argument("--vehicles", type=count, default=None, metavar="N",
                    help="run N vehicles (default 1, or one per position of --spawn): "
                         "vehicle I (0, 1, ...) has system id SYSID + I, seed SEED + I and "
                         "every port but --gcs-port offset by I, as PX4's multi-instance "
                         "SITL; all send ground-station telemetry to --gcs-port")
    up.add_argument("--spacing", type=positive, default=DEFAULT_SPACING_M, metavar="M",
                    help="distance between the vehicles on their square grid [m] (default "
                         f"{DEFAULT_SPACING_M:g}; vehicle 0 at home, columns east, rows "
                         "north)")
    up.add_argument("--spawn", type=Path, default=None, metavar="FILE",
                    help="the vehicles' start points instead of the grid: a CSV of "
                         "north_m,east_m rows, or a TOML of [[vehicle]] tables with "
                         "north_m and east_m [m from home], one per vehicle")


def fleet_plan(args: argparse.Namespace, base: StackConfig) -> list[StackConfig] | None:
    """The vehicles' configurations for ``up``'s options, or None for the single vehicle
    of plain ``up`` (no ``--vehicles`` above 1, no ``--spawn``).

    Raises
    ------
    ValueError
        A bad spawn file (`quadsitl.fleet.SpawnError`), a ``--vehicles`` that differs
        from the file's count, ports or system ids out of range.
    """
    vehicles = getattr(args, "vehicles", None)
    spawn_file = getattr(args, "spawn", None)
    if spawn_file is None:
        if vehicles is None or vehicles == 1:
            return None
        spawns = spawn_grid(vehicles, args.spacing)
    else:
        spawns = load_spawn_file(spawn_file)
        if vehicles is not None and vehicles != len(spawns):
            raise ValueError(f"--vehicles {vehicles}, but the spawn file {spawn_file} has "
                             f"{len(spawns)} position(s)")
    try:
        return fleet_configs(base, spawns)
    except ValueError as exc:
        raise ValueError(f"--vehicles {len(spawns)}: {exc}") from None


def _vehicle_lines(c: StackConfig, instance: int) -> list[str]:
    home = "home" if c.home is None else f"{c.home[0]:.7f}, {c.home[1]:.7f}"
    return [
        f"  vehicle {c.sysid} (instance {instance}, seed {c.seed}, at {home}): plant udp "
        f"{c.sim_port}; GCS socket {c.gcs_bind_port} -> {c.gcs_port}; API socket "
        f"{c.api_bind_port} -> {c.api_port}",
        f"      MAVSDK:   add_any_connection(\"udpin://0.0.0.0:{c.api_port}\")",
        f"      quad-gcs: quad-gcs --url udpin:127.0.0.1:{c.gcs_port} --sysid {c.sysid} status",
    ]


def fleet_banner(configs: list[StackConfig], mode: str, flown: str,
                 signing: str | None) -> str:
    """What ``up`` prints once every vehicle serves: one block per vehicle (system id,
    ports, how to connect), then the shared ground-station port's tools; ``mode`` and
    ``flown`` (``"default gains"``) say how they fly."""
    first = configs[0]
    gcs = first.gcs_port
    lines = [f"quadsitl: {len(configs)} vehicles up ({mode}, airframe {first.airframe}, "
             f"{flown}, bound to {first.bind_host}, signing "
             f"{'on' if signing else 'off'}):"]
    for instance, c in enumerate(configs):
        lines += _vehicle_lines(c, instance)
    lines += [
        f"every vehicle's ground-station telemetry goes to UDP {gcs}:",
        f"  QGroundControl: listens on UDP {gcs} by default: it shows all "
        f"{len(configs)} vehicles",
        f"  MAVProxy:       mavproxy.py --master=udpin:127.0.0.1:{gcs} (then 'vehicle K' "
        "selects one)",
        f"  quad-gcs:       quad-gcs --url udpin:127.0.0.1:{gcs} status --all",
    ]
    if signing is not None:
        lines.append(f"MAVLink signing is on (key from {signing}) for every vehicle.")
    return "\n".join(lines)


def serve_fleet(configs: list[StackConfig], lockstep: bool, flown: str, signing: Any,
                stopping: list[int]) -> int:
    """Run the vehicles until SIGINT or SIGTERM (``stopping`` gets their numbers; exit
    0) or until one of their processes exits on its own (exit 1, every vehicle stopped).
    A process that fails to start stops them all (exit 1); a signal while they start
    stops what was started (exit 130). Every stop is bounded (`Fleet.stop`)."""
    fleet = Fleet(configs)
    try:
        up = fleet.start(cancel=lambda: bool(stopping))
    except (StartError, OSError) as exc:
        fleet.stop()
        if not getattr(exc, "explained", False):
            print(f"quadsitl: error: vehicle {getattr(exc, 'sysid', '?')}: {exc}",
                  file=sys.stderr)
        return 1
    if not up:
        fleet.stop()
        print(f"quadsitl: interrupted ({signal.Signals(stopping[0]).name}) while the "
              "vehicles were starting; stopped them", file=sys.stderr, flush=True)
        return EXIT_INTERRUPTED
    print(fleet_banner(configs, "lockstep" if lockstep else "real time", flown,
                       None if signing is None else signing[1]))
    pids = "; ".join(f"vehicle {s.cfg.sysid}: plant {s.procs['sim'].pid}, FC "
                     f"{s.procs['fc'].pid}" for s in fleet.stacks)
    print(f"processes: {pids}.\nCtrl-C (or SIGTERM) stops them all.", flush=True)
    dead = None
    while not stopping and dead is None:
        dead = fleet.wait_any(timeout_s=0.2)
    codes = fleet.stop()
    if dead is not None:
        stack, name = dead
        k = fleet.stacks.index(stack)
        print(f"quadsitl: vehicle {stack.cfg.sysid}'s {NAMES[name]} process exited "
              f"(status {codes[k].get(name)}); stopped every vehicle", file=sys.stderr,
              flush=True)
        return 1
    summary = "; ".join(f"vehicle {s.cfg.sysid}: plant {c.get('sim')}, FC {c.get('fc')}"
                        for s, c in zip(fleet.stacks, codes))
    print(f"quadsitl: stopped ({signal.Signals(stopping[0]).name}; exit codes: {summary})",
          flush=True)
    return 0
