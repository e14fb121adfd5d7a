"""What ``quad-fc``'s options make at start: sockets, the vehicle, signing, the onboard
scenario and the tlog, and the ground stations' addresses.

Each turns a bad option into ``SystemExit("quad-fc: error: ...")`` (one line, which
`firmware_py.__main__.main` prints before exiting with status 2), never a traceback.
The exception is a ground-station address whose name does not resolve (`PeerAddress`):
a ground station that is not there yet is normal, so the flight controller runs on and
looks the name up again.
"""

from __future__ import annotations

import logging
import os
import socket
import threading
from collections.abc import Callable
from pathlib import Path
from typing import Any

from firmware_py.fc_args import lookup_ipv4
from quadbase.process_args import bind_error, reach_note

log = logging.getLogger("quad-fc")

RESOLVE_RETRY_S = 5.0
"""How often a ground-station name that did not resolve is looked up again [s, wall]."""


def run_in_thread(work: Callable[[], None]) -> None:
    """Run ``work()`` in a daemon thread (a name lookup, off the control thread)."""
    threading.Thread(target=work, name="quad-fc resolver", daemon=True).start()


class PeerAddress:
    """A ground-station destination (``--gcs``, ``--api``) whose name may not resolve yet.

    Looked up once at start, blocking, as before: :attr:`address` is then the numeric
    address, or None when the name does not resolve (a ground-station container not
    created yet, a host not on the network). Then :meth:`poll` looks it up again every
    ``retry_s`` off the control thread (a name service that does not answer must not stall
    the control loop), until it resolves. Each is logged once: that it does not resolve
    (and that the flight controller runs on), and to what it resolved.

    Parameters
    ----------
    what : str
        The option, for the log (``"--gcs"``).
    addr : (str, int)
        Host name or address, and port.
    lookup : callable, optional
        ``lookup(host, port) -> (numeric host, port)``, raising ``OSError`` when the name
        does not resolve (default: this module's ``lookup_ipv4``, from
        `firmware_py.fc_args`).
    retry_s : float, optional
        Time between lookups [s, wall clock of :meth:`poll`'s ``now``]; default
        :data:`RESOLVE_RETRY_S`.
    start : callable, optional
        ``start(work)`` runs ``work()`` off the caller's thread (default:
        :func:`run_in_thread`); tests pass one that runs it at once.
    now : float
        Wall time of the first lookup [s], on :meth:`poll`'s clock.
    """

    def __init__(self, what: str, addr: tuple[str, int],
                 lookup: Callable[[str, int], tuple[str, int]] | None = None,
                 retry_s: float | None = None,
                 start: Callable[[Callable[[], None]], None] | None = None,
                 now: float = 0.0) -> None:
        self.what, self.host, self.port = what, addr[0], int(addr[1])
        self._lookup = lookup or lookup_ipv4
        self._start = start or run_in_thread
        self.retry_s = RESOLVE_RETRY_S if retry_s is None else retry_s
        self.address: tuple[str, int] | None = None
        self._busy = False
        self._found: tuple[str, int] | None = None
        self._next_s = now + self.retry_s
        try:
            self.address = self._lookup(self.host, self.port)
        except OSError as exc:
            log.warning("cannot resolve %s address %s:%d (%s): running on without it, "
                        "looking it up again every %g s (peers that talk first are "
                        "answered)", what, self.host, self.port, exc.strerror or exc,
                        self.retry_s)

    def poll(self, now: float) -> tuple[str, int] | None:
        """The numeric address, once, the first time it is known after a failed start;
        else None. Starts a lookup when one is due; never blocks.

        Parameters
        ----------
        now : float
            Wall time [s] (``time.monotonic()``).
        """
        if self.address is not None:
            return None
        if not self._busy and self._found is None and now >= self._next_s:
            self._busy = True
            self._next_s = now + self.retry_s
            self._start(self._look_up)
        found = self._found
        if found is None:
            return None
        self.address = found
        log.info("%s address %s:%d resolved to %s:%d: sending there", self.what,
                 self.host, self.port, *found)
        return found

    def _look_up(self) -> None:
        try:
            self._found = self._lookup(self.host, self.port)
        except OSError:
            pass  # said once at start; the next poll tries again
        finally:
            self._busy = False


def bind_udp(what: str, addr: tuple[str, int]) -> socket.socket:
    """A non-blocking UDP socket bound to ``addr`` (logged, with whether it is loopback
    only); ``what`` names it in the log and in the error."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        raise SystemExit(f"quad-fc: error: {what} link: "
                         f"{bind_error(addr[0], addr[1], exc)}") from None
    sock.setblocking(False)
    host, port = sock.getsockname()
    log.info("%s link bound to %s:%d (%s)", what, host, port, reach_note(host))
    return sock


def udp_sender(sock: socket.socket) -> Callable[[bytes, Any], None]:
    """``send(data, address)`` on ``sock`` that ignores a send error (a peer that went
    away: UDP, nothing to do)."""
    def send(data: bytes, address) -> None:
        try:
            sock.sendto(data, address)
        except OSError:
            pass  # a peer that went away: UDP, nothing to do
    return send


def vehicle_config(args):
    """The controller's `VehicleConfig`: from ``--vehicle`` TOML, else the shipped vehicle
    file of the ``--airframe`` preset (`firmware_py.vehicle_presets`)."""
    from firmware_py.config import VehicleConfig

    if args.vehicle is not None:
        try:
            return VehicleConfig.from_toml(args.vehicle.read_text())
        except (OSError, ValueError) as exc:
            raise SystemExit(f"quad-fc: error: vehicle config {args.vehicle}: {exc}") from None
    from firmware_py.vehicle_presets import load_vehicle

    try:
        return load_vehicle(args.airframe)
    except ValueError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None


def signing_from_args(args):
    """The signing state of ``--signing-key-file`` / $QUADSITL_SIGNING_KEY (logged: on,
    with where the key came from, or off)."""
    from quadbase.signing import Signing, SigningKeyError, load_key

    try:
        loaded = load_key(args.signing_key_file, os.environ)
    except SigningKeyError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None
    if loaded is None:
        log.info("MAVLink signing off: any peer may command the vehicle "
                 "(--signing-key-file turns it on)")
        return Signing()
    read_only = args.unsigned_peers == "read-only"
    log.info("MAVLink signing on (key from %s): commands only from signed peers; "
             "unsigned peers get %s", loaded[1],
             "read-only service" if read_only else "nothing but telemetry")
    return Signing(loaded[0], unsigned_read_only=read_only)


def onboard_from_args(args, fc, forward):
    """The ``--scenario`` flown on board (`firmware_py.onboard_scenario.OnboardScenario`),
    or None."""
    from firmware_py.onboard_scenario import OnboardScenario

    try:
        return OnboardScenario.from_args(args, fc, forward=forward)
    except ValueError as exc:
        raise SystemExit(f"quad-fc: error: {exc}") from None


def tlog_recorder(path: Path | None, links):
    """The ``--tlog`` recorder (None without it), tapping every GCS link's traffic."""
    if path is None:
        return None
    from firmware_py.tlog_recorder import TlogRecorder

    try:
        recorder = TlogRecorder(path, links["gcs"])
    except OSError as exc:
        raise SystemExit(f"quad-fc: error: cannot open --tlog {path}: "
                         f"{exc.strerror or exc}") from None
    for link in links.values():
        link.tap = recorder.record
    return recorder
