"""``quad-gcs`` / ``python -m gcs``: the ground station's command line (shell).

Common options (before the subcommand): ``--url`` (pymavlink connection string, default
``udpin:127.0.0.1:14550``), ``--sysid`` (the vehicle's system id, as ``quad-fc --sysid``;
default: the first heard; ``--target`` is the same option), ``--source-system`` /
``--compid`` (this GCS, 255/190), ``--timeout`` (seconds to wait for the vehicle's
heartbeat, 10), ``--tlog FILE`` (append the session's messages).

Subcommands: ``status``, ``watch``, ``arm``, ``disarm``, ``takeoff``, ``land``, ``mode``,
``wait``, ``param list|get|set|save|load``, ``failure``, ``gust``; ``stick``, ``fly``,
``plot`` and ``mission``/``goto``/``rtl`` come from :mod:`gcs.sticks_cmd`, :mod:`gcs.fly`,
:mod:`gcs.plot` and :mod:`gcs.mission_cmd`, each
registered by its ``register(subparsers)``, which adds a subparser with ``func=run``,
``run(args) -> int`` (the common options are on ``args``; :func:`gcs.link.open_link`
opens the link). A subparser may also set ``check(args)``, called after parsing: it
exits 2 with the subcommand's usage for arguments that do not go together.

Exit codes: 0 success; 1 the vehicle refused or did not do it (DENIED,
TEMPORARILY_REJECTED, UNSUPPORTED, FAILED, a refused parameter, a wait that ran out);
2 bad usage or a bad value (argparse, an unknown mode or parameter name, a value that
is not a number); 3 no vehicle (no heartbeat within ``--timeout``, URL cannot be
opened); 4 the vehicle stopped answering (command or parameter time-out); 130
interrupted. Each failure prints one line ``quad-gcs: <reason>`` to stderr.
"""

from __future__ import annotations

import argparse
import importlib
import math
import signal
import sys
from collections.abc import Callable
from typing import Any

from quadbase.process_args import count, non_negative, positive

from .exits import (
    DEFAULT_URL,
    EXIT_FAILED,
    EXIT_INTERRUPTED,
    EXIT_NO_VEHICLE,
    EXIT_OK,
    EXIT_TIMEOUT,
    EXIT_USAGE,
    CliError,
    TerminatedError,
)

__all__ = ["EXIT_FAILED", "EXIT_NO_VEHICLE", "EXIT_OK", "EXIT_TIMEOUT", "EXIT_USAGE",
           "build_parser", "finite_number", "main", "non_negative_number", "positive_number"]

PROG = "quad-gcs"
PLUGINS = ("gcs.sticks_cmd", "gcs.fly", "gcs.plot", "gcs.mission_cmd")
"""Modules that add subcommands with ``register(subparsers)`` (skipped while missing)."""


# ------------------------------------------------------------------ argument types
# The number types are the process shells' (`quadbase.process_args`): one wording of a
# bad value for every command of the project.
positive_number = positive
non_negative_number = non_negative
_count = count


def finite_number(text: str) -> float:
    """Any finite number (negative too)."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def _instance(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 0 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{text!r}: must be 0..255 (0: all)")
    return value


def _mav_id(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if not 1 <= value <= 255:
        raise argparse.ArgumentTypeError(f"{text!r}: must be 1..255")
    return value


# ------------------------------------------------------------------ parser
EXIT_CODES_HELP = """exit codes:
  0    done
  1    the vehicle refused or did not do it (with its reason)
  2    bad usage or a bad value
  3    no vehicle (no heartbeat within --timeout, or the URL cannot be opened)
  4    the vehicle stopped answering (a command or parameter time-out)
  130  interrupted (Ctrl-C, SIGTERM)"""
MODES_HELP = ("STABILIZE, ALT_HOLD, GUIDED, LAND, AUTO, LOITER, RTL, POSHOLD, AUTOTUNE, "
              "SYSTEMID; a PX4 "
              "vehicle: PX4's names, 'mode --list' shows them")


def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--url", default=DEFAULT_URL,
                   help="pymavlink connection string: udpin:HOST:PORT (listen), "
                        "udpout:HOST:PORT (talk first), tcp:HOST:PORT, or a serial device "
                        "(default %(default)s, where the SITL stack sends telemetry)")
    p.add_argument("--sysid", "--target", dest="sysid", type=_mav_id, default=None,
                   metavar="K",
                   help="talk to vehicle K (its system id: instance + 1 of quadsitl up "
                        "--vehicles) and to no other; default: the first autopilot heard "
                        "(a note on stderr names it when another vehicle was heard too)")
    p.add_argument("--source-system", type=_mav_id, default=255, metavar="ID",
                   help="this ground station's MAVLink system id, 1..255 (default %(default)s)")
    p.add_argument("--compid", type=_mav_id, default=190, metavar="ID",
                   help="this ground station's component id, 1..255 (default %(default)s)")
    p.add_argument("--timeout", type=positive_number, default=10.0, metavar="S",
                   help="seconds to wait for the vehicle's heartbeat (default %(default)g)")
    p.add_argument("--tlog", default=None, metavar="FILE",
                   help="append every message received and sent to this tlog "
                        "(for mavlogdump.py or 'quad-gcs plot')")
    p.add_argument("--signing-key-file", default=None, metavar="FILE",
                   help="sign every message (MAVLink 2 signing) with the key in FILE: its "
                        "first line, a passphrase (MAVProxy's 'signing key PASSPHRASE') "
                        "or 64 hex digits; default: $QUADSITL_SIGNING_KEY if set, else "
                        "unsigned. A vehicle that requires signing refuses unsigned "
                        "commands ('signing required')")


def _parser(sub: Any, name: str, summary: str, description: str = "") -> Any:
    """A subcommand whose --help starts with ``description`` (default: ``summary``)."""
    text = description or summary[0].upper() + summary[1:] + "."
    return sub.add_parser(name, help=summary, description=text)


def _add_core_commands(sub: Any) -> None:
    from . import cli_run as r

    _add_state_commands(sub, r)
    _add_flight_commands(sub, r)
    _add_wait_command(sub, r)
    _add_fault_commands(sub)
    _add_param_commands(sub, r)


def _add_state_commands(sub: Any, r: Any) -> None:
    """``status`` and ``watch``."""
    p = _parser(sub, "status", "one snapshot of the vehicle's state",
                "Print the vehicle's mode, armed state, landed state, altitude, attitude, "
                "position, battery, GPS, motors and its last messages.")
    p.add_argument("--wait", type=positive_number, default=1.5, metavar="S",
                   help="seconds of telemetry to gather first (default %(default)g)")
    p.add_argument("--all", action="store_true",
                   help="one line for every vehicle heard within --wait (system id, "
                        "autopilot, mode, armed, battery, position, altitude, GPS), "
                        "as with quadsitl up --vehicles N")
    p.set_defaults(func=r.status)

    p = _parser(sub, "watch", "live state, refreshing (Ctrl-C stops)",
                "Show the state of 'status', refreshed until Ctrl-C, --count or --for "
                "(exit 0 in each case).")
    p.add_argument("--csv", action="store_true",
                   help="print CSV rows (a header, then one row per refresh) instead")
    p.add_argument("--rate", type=positive_number, default=2.0, metavar="HZ",
                   help="refreshes per second (default %(default)g)")
    p.add_argument("--count", type=_count, default=None, metavar="N",
                   help="stop after N refreshes")
    p.add_argument("--for", dest="duration", type=positive_number, default=None, metavar="S",
                   help="stop after S seconds")
    p.set_defaults(func=r.watch)


def _add_flight_commands(sub: Any, r: Any) -> None:
    """``arm``, ``disarm``, ``takeoff``, ``land`` and ``mode``."""
    for name, doc in (("arm", "arm the motors"), ("disarm", "disarm the motors")):
        p = _parser(sub, name, doc, f"{doc[0].upper() + doc[1:]} (COMPONENT_ARM_DISARM) and "
                                    "wait for the heartbeat to show it; a refusal prints "
                                    "the vehicle's reason.")
        p.add_argument("--force", action="store_true",
                       help="bypass the vehicle's checks (arm: pre-arm checks; disarm: "
                            "even in flight)")
        p.set_defaults(func=r.arm if name == "arm" else r.disarm)

    p = _parser(sub, "takeoff", "take off to ALT metres above home (arm first)",
                "Take off (NAV_TAKEOFF) to ALT metres above home; the vehicle must be "
                "armed. It climbs in GUIDED: status shows 'GUIDED (taking off)' until it "
                "is there (the 'wait --alt ALT' command waits for that).")
    p.add_argument("alt", type=positive_number, metavar="ALT", help="altitude above home [m] (> 0)")
    p.set_defaults(func=r.takeoff)

    p = _parser(sub, "land", "land where the vehicle is",
                "Land where the vehicle is (NAV_LAND); it disarms itself after touchdown.")
    p.set_defaults(func=r.land)

    p = _parser(sub, "mode", f"change flight mode ({MODES_HELP})",
                f"Change the flight mode (DO_SET_MODE) and check that the heartbeat shows "
                f"it. Modes: {MODES_HELP}. A take-off is no mode: use the 'takeoff' command.")
    p.add_argument("name", metavar="NAME", nargs="?", default=None,
                   help="mode name, any case (or its number)")
    p.add_argument("--list", action="store_true",
                   help="list the modes the vehicle offers (PX4's names for a PX4 vehicle)")
    p.set_defaults(func=r.mode)


def _add_wait_command(sub: Any, r: Any) -> None:
    """``wait`` for a condition, bounded."""
    p = _parser(sub, "wait", "wait until a condition holds (bounded)",
                "Wait until every given condition holds (for --hold seconds), at most --max "
                "seconds; exit 1 with what is missing when it runs out.")
    p.add_argument("--alt", type=finite_number, default=None, metavar="M",
                   help="altitude above home [m], within --within")
    p.add_argument("--within", type=positive_number, default=0.5, metavar="M",
                   help="altitude tolerance [m] (default %(default)g)")
    p.add_argument("--landed", action="store_true",
                   help="on the ground (landed state ON_GROUND, or disarmed when the "
                        "vehicle does not send its landed state)")
    armed = p.add_mutually_exclusive_group()
    armed.add_argument("--armed", dest="armed", action="store_const", const=True,
                       help="armed")
    armed.add_argument("--disarmed", dest="armed", action="store_const", const=False,
                       help="disarmed")
    p.add_argument("--mode", default=None, metavar="NAME", help="in this flight mode")
    p.add_argument("--hold", type=non_negative_number, default=0.0, metavar="S",
                   help="how long the conditions must hold [s] (default %(default)g)")
    p.add_argument("--max", dest="max_s", type=positive_number, default=60.0, metavar="S",
                   help="give up after S seconds (default %(default)g)")
    p.set_defaults(func=r.wait)


def _add_param_commands(sub: Any, r: Any) -> None:
    """``param list|get|set|save|load``."""
    p = _parser(sub, "param", "vehicle parameters: list, get, set, save, load",
                "Read and write the vehicle's parameters (PARAM_* with retries; a set is "
                "verified by the vehicle's echo).")
    psub = p.add_subparsers(dest="param_command", metavar="ACTION", required=True)
    q = _parser(psub, "list", "print NAME VALUE for every parameter")
    q.add_argument("--pattern", default=None, metavar="GLOB",
                   help="only names matching this glob, any case, e.g. 'ALT_*'")
    q.set_defaults(func=r.param_list)
    q = _parser(psub, "get", "print one parameter")
    q.add_argument("name", metavar="NAME", help="parameter name, any case")
    q.set_defaults(func=r.param_get)
    q = _parser(psub, "set", "set one parameter and check the vehicle's echo")
    q.add_argument("name", metavar="NAME", help="parameter name, any case")
    q.add_argument("value", metavar="VALUE", help="the new value (a number)")
    q.set_defaults(func=r.param_set)
    q = _parser(psub, "save", "write the parameters to FILE (NAME VALUE lines)")
    q.add_argument("file", metavar="FILE", help="the file to write")
    q.add_argument("--pattern", default=None, metavar="GLOB",
                   help="only names matching this glob")
    q.set_defaults(func=r.param_save)
    q = _parser(psub, "load", "set the parameters in FILE that differ",
                "Set the parameters in FILE (NAME VALUE or NAME,VALUE lines, '#' comments; "
                "MAVProxy's format) that differ from the vehicle's; every name is checked "
                "before anything is set.")
    q.add_argument("file", metavar="FILE", help="the file to read")
    q.set_defaults(func=r.param_load)


def _add_fault_commands(sub: Any) -> None:
    from . import cli_run as r
    from .failures import CLEAR_TARGETS, ENABLE_PARAM, FAILURE_TYPES, FAILURE_UNITS, GUST_SHAPES

    enable = (f"The vehicle refuses unless its {ENABLE_PARAM} parameter is 1 ('quad-gcs "
              f"param set {ENABLE_PARAM} 1').")
    p = _parser(sub, "failure", "inject a failure (MAV_CMD_INJECT_FAILURE, as PX4's "
                "'failure'), or clear faults",
                "Inject a failure into the vehicle (MAV_CMD_INJECT_FAILURE with MAVLink's "
                "FAILURE_UNIT and FAILURE_TYPE, as PX4's 'failure' command): e.g. "
                "'failure motor off --instance 1', 'failure gps off', 'failure baro ok' "
                "(clears). 'failure clear [TARGET]' ends faults at once, every one and a "
                "gust by default ('failure clear motor -i 2': motor 2 only; this "
                f"project's fault extension MAV_CMD_USER_1, 31010). {enable} It may refuse "
                "a type it does not simulate.")
    p.add_argument("unit", metavar="UNIT", type=str.lower,
                   choices=[*FAILURE_UNITS, "clear"],
                   help="what fails: " + ", ".join(FAILURE_UNITS) + "; or clear")
    p.add_argument("type", metavar="TYPE", type=str.lower, nargs="?", default=None,
                   help="how: " + ", ".join(FAILURE_TYPES) + " (ok: back to normal); after "
                        "clear, what to clear: " + ", ".join(CLEAR_TARGETS) + " (default all)")
    p.add_argument("--instance", "-i", type=_instance, default=0, metavar="N",
                   help="which one: 0 all, 1 the first (motors 1..n in ESC order); default 0")
    p.set_defaults(func=r.failure, check=_failure_check(p))

    p = _parser(sub, "gust", "a wind gust now (the fault extension MAV_CMD_USER_1)",
                "Blow a gust at the vehicle now (this project's fault extension, "
                "MAV_CMD_USER_1 31010, param1 1; MAVProxy: 'long USER_1 1 SPEED FROM "
                "DURATION DOWN SHAPE', SHAPE 0 1-cos, 1 step): give its horizontal speed "
                "and where it comes from (--speed 8 --from 270: 8 m/s from the west) or "
                "the air velocity's "
                "components (--north 0 --east 8: the same), and --down. "
                f"1-cos: the speed peaks at half the duration; step: all along. {enable}")
    p.add_argument("--speed", type=non_negative_number, default=None, metavar="M/S",
                   help="horizontal peak air speed [m/s] (with --from)")
    p.add_argument("--from", dest="from_deg", type=finite_number, default=None, metavar="DEG",
                   help="where it comes from [deg], clockwise from north (270: from the west)")
    p.add_argument("--north", type=finite_number, default=None, metavar="M/S",
                   help="the air's peak velocity north [m/s] (negative: south)")
    p.add_argument("--east", type=finite_number, default=None, metavar="M/S",
                   help="the air's peak velocity east [m/s] (negative: west)")
    p.add_argument("--down", type=finite_number, default=None, metavar="M/S",
                   help="the air's peak velocity down [m/s] (negative: up; default 0)")
    p.add_argument("--duration", type=positive_number, default=2.0, metavar="S",
                   help="how long it blows [s] (default %(default)g)")
    p.add_argument("--shape", type=str.lower, choices=list(GUST_SHAPES), default="1-cos",
                   help="1-cos or step (default %(default)s)")
    p.set_defaults(func=r.gust)


def _failure_check(p: argparse.ArgumentParser) -> Callable[[argparse.Namespace], None]:
    """A usage error (exit 2, the subcommand's usage) for a TYPE or instance that does
    not go with UNIT, before anything connects."""
    from .failures import FailureSpecError, clear_command, failure_command

    def check(args: argparse.Namespace) -> None:
        try:
            if args.unit == "clear":
                clear_command(args.type or "all", args.instance)
            elif args.type is None:
                p.error(f"{args.unit}: a TYPE is needed (e.g. 'failure {args.unit} off'; "
                        "'ok' ends the failure)")
            else:
                failure_command(args.unit, args.type, args.instance)
        except FailureSpecError as exc:
            p.error(str(exc))
    return check


def _register_plugins(sub: Any) -> None:
    for name in PLUGINS:
        try:
            module = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name != name:  # the module exists but something it imports does not
                raise
            continue
        module.register(sub)


def build_parser() -> argparse.ArgumentParser:
    """The ``quad-gcs`` argument parser (common options, then a subcommand)."""
    p = argparse.ArgumentParser(
        prog=PROG, description="Ground station for a MAVLink quadrotor (the SITL stack or "
                               "any ArduCopter-like vehicle). The common options go before "
                               "the command; 'quad-gcs COMMAND --help' describes each.",
        epilog=EXIT_CODES_HELP, formatter_class=argparse.RawDescriptionHelpFormatter)
    _add_common(p)
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True)
    _add_core_commands(sub)
    _register_plugins(sub)
    return p


# ------------------------------------------------------------------ main
def _error(message: str) -> None:
    print(f"{PROG}: {message}", file=sys.stderr)


def _on_sigterm(signum: int, frame: Any) -> None:
    raise TerminatedError()


NO_VEHICLE_HINT = "start one with 'quadsitl up'"
"""Said after "no heartbeat ... within N s" on a loopback URL: the vehicle is local."""


def _run(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    # the link (pymavlink, numpy) is loaded once the command runs, not to parse it
    from quadbase.process_args import is_loopback
    from quadbase.signing import SigningKeyError

    from .commands import ParamFileError, ParamValueError, UnknownModeError
    from .failures import FailureSpecError
    from .link import CommandError, LinkError, NoHeartbeatError, ParamError

    try:
        return int(func(args))
    except CliError as exc:
        _error(str(exc))
        return exc.code
    except NoHeartbeatError as exc:
        host = str(getattr(args, "url", "")).partition(":")[2].rpartition(":")[0]
        _error(f"no vehicle: {exc}" + (f"; {NO_VEHICLE_HINT}" if is_loopback(host) else ""))
        return EXIT_NO_VEHICLE
    except LinkError as exc:
        _error(f"no vehicle: {exc}")
        return EXIT_NO_VEHICLE
    except CommandError as exc:
        _error(str(exc))
        return EXIT_TIMEOUT if exc.outcome.timed_out else EXIT_FAILED
    except ParamError as exc:
        _error(str(exc))
        return EXIT_TIMEOUT if "no answer" in str(exc) else EXIT_FAILED
    except (UnknownModeError, ParamValueError, ParamFileError, FailureSpecError,
            SigningKeyError) as exc:
        _error(str(exc))
        return EXIT_USAGE
    except OSError as exc:
        _error(f"{exc.filename or ''}: {exc.strerror or exc}" if exc.filename else str(exc))
        return EXIT_FAILED
    except (KeyboardInterrupt, TerminatedError):
        _error("interrupted")
        return EXIT_INTERRUPTED


def main(argv: list[str] | None = None) -> int:
    """Run ``quad-gcs`` with ``argv`` (default: the process's arguments); the exit code."""
    args = build_parser().parse_args(argv)
    check = getattr(args, "check", None)
    if check is not None:
        check(args)  # a usage error exits 2 here, as argparse does
    previous = None
    try:
        previous = signal.signal(signal.SIGTERM, _on_sigterm)
    except ValueError:  # not the main thread: leave SIGTERM alone
        previous = None
    try:
        return _run(args.func, args)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)
