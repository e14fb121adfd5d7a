"""Argument types and option shapes shared by the process shells (``quad-sim``,
``quad-fc``).

Each type turns a bad value into argparse's one-line error instead of a traceback; each
``add_*`` function declares one option that both processes take (its flag, type, default
and metavar live here once, so the two cannot drift apart; the help text, which says
what the option means for that process, is the caller's). `OneLineErrorParser` reports
a bad option as one line, ``PROG: error: ...``, exit status 2.

Only the standard library is imported: the flight controller's shell uses this module
without loading any of the plant's code (it must not depend on `simulator`), and the
plant's shell without loading the flight controller's.
"""

from __future__ import annotations

import argparse
import errno
import math
import os
from pathlib import Path
from typing import NoReturn

__all__ = [
    "bind_error", "is_loopback", "reach_note",
    "DEFAULT_AIRFRAME",
    "DEFAULT_BUSY_POLL_US",
    "OneLineErrorParser",
    "add_airframe",
    "add_busy_poll",
    "add_home",
    "add_stats",
    "add_verbose",
    "count",
    "finite",
    "host_port",
    "non_negative",
    "port",
    "positive",
    "seed",
    "triple",
]

DEFAULT_AIRFRAME = "report"
DEFAULT_BUSY_POLL_US = 300.0  # [us]; why: `simulator.hil_config.ServerConfig.busy_poll_s`


class OneLineErrorParser(argparse.ArgumentParser):
    """argparse with one-line errors (``PROG: error: ...``, exit 2), as the processes
    report every other bad start-up value."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message}\n")


# Types -----------------------------------------------------------------------------------
def is_loopback(host: str) -> bool:
    """Whether a socket bound to ``host`` is reachable from this machine only (127.x,
    ::1, localhost)."""
    return host.startswith("127.") or host in ("::1", "localhost")


def reach_note(host: str) -> str:
    """Who can reach a socket bound to ``host``: "loopback only", or a reminder that it
    is "reachable from the network"."""
    return "loopback only" if is_loopback(host) else "reachable from the network"


def bind_error(host: str, port: int, exc: OSError) -> str:
    """What to say when a UDP socket cannot be bound to ``host``:``port``: the port in
    use (most often by another stack), or the system's reason in lower case ("cannot
    assign requested address", a name that does not resolve)."""
    if exc.errno == errno.EADDRINUSE:
        return f"UDP port {port} on {host} is in use (another stack running?)"
    reason = exc.strerror or (os.strerror(exc.errno) if exc.errno else str(exc))
    return f"cannot bind UDP {host}:{port}: {reason[:1].lower() + reason[1:]}"


def _number(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(v):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return v


def finite(text: str) -> float:
    """Any finite number (negative too)."""
    return _number(text)


def positive(text: str) -> float:
    """A finite number > 0."""
    v = _number(text)
    if v <= 0.0:
        raise argparse.ArgumentTypeError(f"must be a positive number, got {text!r}")
    return v


def non_negative(text: str) -> float:
    """A finite number >= 0."""
    v = _number(text)
    if v < 0.0:
        raise argparse.ArgumentTypeError(f"must be a number >= 0, got {text!r}")
    return v


def count(text: str) -> int:
    """A whole number >= 1."""
    try:
        v = int(text)
    except ValueError:
        v = 0
    if v < 1:
        raise argparse.ArgumentTypeError(f"must be an integer >= 1, got {text!r}")
    return v


def seed(text: str) -> int:
    """A random seed: a whole number >= 0 (numpy's seeds cannot be negative)."""
    try:
        v = int(text)
    except ValueError:
        v = -1
    if v < 0:
        raise argparse.ArgumentTypeError(f"expected a non-negative integer, got {text!r}")
    return v


def port(text: str) -> int:
    """A UDP port number, 0..65535 (0: any free port)."""
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a port number: {text!r}") from None
    if not 0 <= v <= 65535:
        raise argparse.ArgumentTypeError(f"port must be in 0..65535, got {v}")
    return v


def host_port(text: str) -> tuple[str, int]:
    """``HOST:PORT`` as (host, port); an empty host (``:18570``) is 127.0.0.1."""
    host, _, port_text = text.rpartition(":")
    try:
        p = int(port_text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected HOST:PORT, got {text!r}") from None
    if not 0 <= p <= 65535:
        raise argparse.ArgumentTypeError(f"port out of range in {text!r}")
    return (host or "127.0.0.1", p)


def triple(text: str) -> tuple[float, float, float]:
    """Three finite numbers separated by commas (N,E,D or LAT,LON,ALT)."""
    try:
        values = tuple(float(p) for p in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 3 or not all(math.isfinite(v) for v in values):
        raise argparse.ArgumentTypeError(f"needs three numbers separated by commas, got {text!r}")
    return values


# Options both processes take -------------------------------------------------------------
def add_airframe(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--airframe NAME|FILE``: a preset name or a TOML file (default report)."""
    p.add_argument("--airframe", default=DEFAULT_AIRFRAME, help=help_text)


def add_home(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--home LAT,LON,ALT``: latitude, longitude [deg], altitude AMSL [m]; default None
    (PX4's home)."""
    p.add_argument("--home", type=triple, default=None, metavar="LAT,LON,ALT", help=help_text)


def add_busy_poll(p: argparse.ArgumentParser, help_text: str) -> None:
    """``--busy-poll-us US``: lockstep, the longest non-blocking poll before a blocking
    wait [us]; 0 turns it off."""
    p.add_argument("--busy-poll-us", type=non_negative, default=DEFAULT_BUSY_POLL_US,
                   metavar="US", help=help_text)


def add_stats(p: argparse.ArgumentParser) -> None:
    """``--stats FILE``: the process's counters as JSON at exit (a `Path`; default None)."""
    p.add_argument("--stats", type=Path, default=None, metavar="FILE",
                   help="write counters as JSON at exit")


def add_verbose(p: argparse.ArgumentParser) -> None:
    """``-v``/``--verbose``: debug logging."""
    p.add_argument("-v", "--verbose", action="store_true", help="debug logging")
