"""The command line of ``quad-fc``: its options and the checks of socket addresses.

`build_parser` is the whole ``quad-fc --help``; `resolve_address` turns a HOST:PORT
option into the numeric address the loop compares datagrams against.
"""

from __future__ import annotations

import argparse
import socket
from pathlib import Path

from firmware_py.laws import LAW_NAMES
from quadbase.geo import PX4_HOME_DECLINATION_DEG
from quadbase.instances import InstanceParser, add_instance, instance_ports
from quadbase.parent_watch import add_parent_pid, add_ready_fd
from quadbase.process_args import (
    add_airframe,
    add_busy_poll,
    add_home,
    add_stats,
    add_verbose,
    count,
    host_port,
    non_negative,
    positive,
)

DESCRIPTION = "``quad-fc`` / ``python -m firmware_py``: the flight-controller process."
"""The first line of ``quad-fc --help`` (and of `firmware_py.__main__`'s docstring)."""


def build_parser() -> argparse.ArgumentParser:
    """The ``quad-fc`` argument parser (errors in one line, exit status 2)."""
    from firmware_py.scenario_driver import ProcedureParams

    procedure = ProcedureParams()
    p = InstanceParser(prog="quad-fc", description=DESCRIPTION)
    add_instance(p, "vehicle instance I of several on one machine (PX4's multi-instance "
                    "SITL): system id I + 1, simulator on 4560 + I, sockets 18570 + I and "
                    "14580 + I, API telemetry to 14540 + I, GCS telemetry to 14550 for "
                    "all; an option given explicitly wins (default 0)")

    def loopback(port_of):
        return lambda i: ("127.0.0.1", port_of(instance_ports(i)))

    p.add_per_instance("--sim", type=host_port, per_instance=loopback(lambda q: q.sim_port),
                       help="simulator HOST:PORT (default 127.0.0.1:4560 + instance)")
    p.add_argument("--hil-bind", type=host_port, default=("127.0.0.1", 0),
                   help="local HOST:PORT of the HIL socket (default 127.0.0.1, any port)")
    p.add_per_instance("--gcs-bind", type=host_port,
                       per_instance=loopback(lambda q: q.gcs_bind_port),
                       help="local HOST:PORT of the ground-station link (default "
                            ":18570 + instance)")
    p.add_argument("--gcs", type=host_port, default=("127.0.0.1", 14550),
                   help="where telemetry goes first (QGroundControl/MAVProxy, default "
                        ":14550, for every instance)")
    p.add_per_instance("--api-bind", type=host_port,
                       per_instance=loopback(lambda q: q.api_bind_port),
                       help="local HOST:PORT of the API link (default :14580 + instance)")
    p.add_per_instance("--api", type=host_port, per_instance=loopback(lambda q: q.api_port),
                       help="where API telemetry goes first (MAVSDK, default :14540 + "
                            "instance)")
    p.add_argument("--no-api", action="store_true", help="no second (MAVSDK) link")
    add_airframe(p, "vehicle preset the controller is configured for (its own vehicle file "
                    "in firmware_py/vehicles: report, report-plus, quad250, iris)")
    p.add_argument("--vehicle", type=Path, default=None,
                   help="flight-controller vehicle config TOML (overrides --airframe)")
    p.add_argument("--gains", choices=["default", "report"], default="default")
    p.add_argument("--controller", choices=sorted(LAW_NAMES, key=LAW_NAMES.__getitem__),
                   default="pid", help="control law that flies (CTRL_LAW; pid uses --gains)")
    p.add_per_instance("--sysid", type=int, per_instance=lambda i: instance_ports(i).sysid,
                       help="MAVLink system id (1-255; default instance + 1)")
    p.add_argument("--autopilot", choices=["ardupilot", "px4", "generic"], default="ardupilot",
                   help="personality on the ground-station links: HEARTBEAT autopilot type, "
                        "mode numbers, parameter encoding, mission item 0 (ardupilot: "
                        "ArduCopter's; px4: PX4's; see firmware_py/autopilot_identity.py)")
    p.add_argument("--params", type=Path, default=None,
                   help="parameter file loaded at start and saved at exit (.params)")
    p.add_argument("--declination", type=float, default=PX4_HOME_DECLINATION_DEG,
                   help="magnetic declination at the site [deg, east positive]")
    add_stats(p)
    add_parent_pid(p)
    add_ready_fd(p)
    p.add_argument("--tlog", type=Path, default=None,
                   help="record telemetry (paced on sensor time) and ground-station "
                        "traffic to this .tlog (see firmware_py/tlog_recorder.py)")
    p.add_argument("--scenario", default=None, metavar="NAME|FILE",
                   help="fly this scenario on board on sensor time, then exit")
    p.add_argument("--warmup", type=non_negative, default=procedure.warmup_s, metavar="S",
                   help="scenario: sensor time on the ground first [s] (default "
                        f"{procedure.warmup_s:g}, as the in-process runner)")
    p.add_argument("--hover-settle", type=non_negative, default=procedure.hover_settle_s,
                   metavar="S", help="scenario starting in the air: take-off and settle "
                   f"time [s] (default {procedure.hover_settle_s:g})")
    p.add_argument("--log-csv", type=Path, default=None, metavar="FILE",
                   help="write truth, estimate, set-points and ESC commands per sample")
    p.add_argument("--log-every", type=count, default=1, metavar="N",
                   help="log one sample in N (default 1)")
    p.add_argument("--log-sensors", action="store_true",
                   help="the log adds the raw IMU samples, battery voltage and true body "
                        "rates (for parameter estimation; on for a scenario with "
                        "log_sensors = true)")
    add_home(p, "the simulator's home point, origin of the logged NED position (default "
                "PX4's: 47.397742,8.545594,488)")
    p.add_argument("--sim-timeout", type=positive, default=0.5, metavar="S",
                   help="report the simulator lost after this long without HIL_SENSOR "
                        "[s wall] (default 0.5)")
    p.add_argument("--sim-cut", type=positive, default=2.0, metavar="S",
                   help="disarm (motors cut) after this long without HIL_SENSOR [s wall] "
                        "(default 2)")
    add_busy_poll(p, "lockstep: poll for the next sample this long before blocking [us] "
                     "(0: off)")
    p.add_argument("--signing-key-file", type=Path, default=None, metavar="FILE",
                   help="MAVLink 2 signing on with the key in FILE (first line: a "
                        "passphrase, as MAVProxy's 'signing key PASSPHRASE', or 64 hex "
                        "digits); default: $QUADSITL_SIGNING_KEY if set, else signing off")
    p.add_argument("--unsigned-peers", choices=["read-only", "none"], default="read-only",
                   help="with signing on, what unsigned peers get: read-only service "
                        "(telemetry, parameter and mission reads; the default) or none "
                        "(only the telemetry sent to --gcs and --api anyway)")
    add_verbose(p)
    return p


def lookup_ipv4(host: str, port: int) -> tuple[str, int]:
    """The numeric IPv4 (host, port) of ``host:port``; ``OSError`` (``socket.gaierror``)
    when the name does not resolve. Blocks for as long as the name service takes."""
    infos = socket.getaddrinfo(host, port, socket.AF_INET, socket.SOCK_DGRAM)
    sockaddr = infos[0][4]  # AF_INET: (host, port)
    return str(sockaddr[0]), int(sockaddr[1])


def resolve_address(what: str, addr: tuple[str, int]) -> tuple[str, int]:
    """A numeric (host, port), resolved once: replies come from numeric addresses, and a
    name looked up per datagram would cost a DNS query at 250 Hz. ``SystemExit`` (one
    line) when it does not resolve."""
    host, port = addr
    try:
        return lookup_ipv4(host, port)
    except OSError as exc:
        raise SystemExit(f"quad-fc: error: cannot resolve {what} address {host}:{port}: "
                         f"{exc.strerror or exc}") from None
