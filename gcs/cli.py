"""``quad-gcs`` / ``python -m gcs``: the ground station's command line (shell).

Common options (before the subcommand): ``--url`` (pymavlink connection string, default
``udpin:127.0.0.1:14550``), ``--sysid``/``--compid`` (this GCS, 255/190), ``--target``
(the vehicle's sysid; default: the first heard), ``--timeout`` (seconds to wait for the
vehicle's heartbeat, 10), ``--tlog FILE`` (append the session's messages).

Subcommands: ``status``, ``watch``, ``arm``, ``disarm``, ``takeoff``, ``land``, ``mode``,
``wait``, ``param list|get|set|save|load``; ``stick``, ``fly`` and ``plot`` come from
:mod:`gcs.sticks_cmd`, :mod:`gcs.fly` and :mod:`gcs.plot`, each registered by its
``register(subparsers)``, which adds a subparser with ``func=run``, ``run(args) -> int``
(the common options are on ``args``; :func:`gcs.link.open_link` opens the link).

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
import signal
import sys
from collections.abc import Callable
from typing import Any

from .commands import ParamFileError, ParamValueError, UnknownModeError
from .link import DEFAULT_URL, CommandError, LinkError, ParamError

__all__ = ["EXIT_FAILED", "EXIT_NO_VEHICLE", "EXIT_OK", "EXIT_TIMEOUT", "EXIT_USAGE",
           "build_parser", "main"]

PROG = "quad-gcs"
EXIT_OK, EXIT_FAILED, EXIT_USAGE, EXIT_NO_VEHICLE, EXIT_TIMEOUT = 0, 1, 2, 3, 4
EXIT_INTERRUPTED = 130
PLUGINS = ("gcs.sticks_cmd", "gcs.fly", "gcs.plot")
"""Modules that add subcommands with ``register(subparsers)`` (skipped while missing)."""


class TerminatedError(Exception):
    """SIGTERM arrived (raised from the signal handler, like KeyboardInterrupt)."""


class CliError(Exception):
    """A command that did not do what was asked: ``code`` and one-line message."""

    def __init__(self, message: str, code: int = EXIT_FAILED) -> None:
        super().__init__(message)
        self.code = code


# ------------------------------------------------------------------ argument types
def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not (value > 0 and value != float("inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be a finite number > 0")
    return value


def _finite(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"{text!r}: must be finite")
    return value


def _count(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r}: must be >= 1")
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
def _add_common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--url", default=DEFAULT_URL,
                   help="pymavlink connection string: udpin:HOST:PORT (listen), "
                        "udpout:HOST:PORT, tcp:HOST:PORT (default %(default)s)")
    p.add_argument("--sysid", type=_mav_id, default=255, help="this GCS's system id")
    p.add_argument("--compid", type=_mav_id, default=190, help="this GCS's component id")
    p.add_argument("--target", type=_mav_id, default=None,
                   help="the vehicle's system id (default: the first vehicle heard)")
    p.add_argument("--timeout", type=_positive, default=10.0, metavar="S",
                   help="seconds to wait for the vehicle's heartbeat (default %(default)s)")
    p.add_argument("--tlog", default=None, metavar="FILE",
                   help="append every message received and sent to this tlog")


def _add_core_commands(sub: Any) -> None:
    from . import cli_run as r

    p = sub.add_parser("status", help="one snapshot of the vehicle's state")
    p.add_argument("--wait", type=_positive, default=1.5, metavar="S",
                   help="seconds of telemetry to gather first (default %(default)s)")
    p.set_defaults(func=r.status)

    p = sub.add_parser("watch", help="live state, refreshing (Ctrl-C stops)")
    p.add_argument("--csv", action="store_true", help="machine-readable rows instead")
    p.add_argument("--rate", type=_positive, default=2.0, metavar="HZ",
                   help="refreshes per second (default %(default)s)")
    p.add_argument("--count", type=_count, default=None, metavar="N", help="stop after N")
    p.add_argument("--for", dest="duration", type=_positive, default=None, metavar="S",
                   help="stop after S seconds")
    p.set_defaults(func=r.watch)

    for name, doc in (("arm", "arm the motors"), ("disarm", "disarm the motors")):
        p = sub.add_parser(name, help=doc)
        p.add_argument("--force", action="store_true",
                       help="bypass the vehicle's checks (disarm: even in flight)")
        p.set_defaults(func=r.arm if name == "arm" else r.disarm)

    p = sub.add_parser("takeoff", help="take off to ALT metres above home (armed first)")
    p.add_argument("alt", type=_finite, metavar="ALT")
    p.set_defaults(func=r.takeoff)

    p = sub.add_parser("land", help="land where the vehicle is")
    p.set_defaults(func=r.land)

    p = sub.add_parser("mode", help="change flight mode (STABILIZE, ALT_HOLD, GUIDED, LAND)")
    p.add_argument("name", metavar="NAME")
    p.set_defaults(func=r.mode)

    p = sub.add_parser("wait", help="wait until a condition holds (bounded)")
    p.add_argument("--alt", type=_finite, default=None, metavar="M", help="altitude [m]")
    p.add_argument("--within", type=_positive, default=0.5, metavar="M",
                   help="altitude tolerance [m] (default %(default)s)")
    p.add_argument("--landed", action="store_true", help="on the ground")
    armed = p.add_mutually_exclusive_group()
    armed.add_argument("--armed", dest="armed", action="store_const", const=True)
    armed.add_argument("--disarmed", dest="armed", action="store_const", const=False)
    p.add_argument("--mode", default=None, metavar="NAME", help="in this flight mode")
    p.add_argument("--hold", type=_finite, default=0.0, metavar="S",
                   help="the condition must hold this long [s] (default 0)")
    p.add_argument("--max", dest="max_s", type=_positive, default=60.0, metavar="S",
                   help="give up after S seconds (default %(default)s)")
    p.set_defaults(func=r.wait)

    p = sub.add_parser("param", help="vehicle parameters")
    psub = p.add_subparsers(dest="param_command", metavar="ACTION", required=True)
    q = psub.add_parser("list", help="list parameters")
    q.add_argument("--pattern", default=None, help="glob on the name, e.g. 'ATT_*'")
    q.set_defaults(func=r.param_list)
    q = psub.add_parser("get", help="read one parameter")
    q.add_argument("name", metavar="NAME")
    q.set_defaults(func=r.param_get)
    q = psub.add_parser("set", help="set one parameter (verified)")
    q.add_argument("name", metavar="NAME")
    q.add_argument("value", metavar="VALUE")
    q.set_defaults(func=r.param_set)
    q = psub.add_parser("save", help="write all (or --pattern) parameters to FILE")
    q.add_argument("file", metavar="FILE")
    q.add_argument("--pattern", default=None)
    q.set_defaults(func=r.param_save)
    q = psub.add_parser("load", help="set the parameters in FILE (NAME VALUE lines)")
    q.add_argument("file", metavar="FILE")
    q.set_defaults(func=r.param_load)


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
                               "any ArduCopter-like vehicle).")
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


def _run(func: Callable[[argparse.Namespace], int], args: argparse.Namespace) -> int:
    try:
        return int(func(args))
    except CliError as exc:
        _error(str(exc))
        return exc.code
    except LinkError as exc:
        _error(f"no vehicle: {exc}")
        return EXIT_NO_VEHICLE
    except CommandError as exc:
        _error(str(exc))
        return EXIT_TIMEOUT if exc.outcome.timed_out else EXIT_FAILED
    except ParamError as exc:
        _error(str(exc))
        return EXIT_TIMEOUT if "no answer" in str(exc) else EXIT_FAILED
    except (UnknownModeError, ParamValueError, ParamFileError) as exc:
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
