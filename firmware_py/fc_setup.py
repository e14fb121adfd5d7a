"""What ``quad-fc``'s options make at start: sockets, the vehicle, signing, the onboard
scenario and the tlog.

Each turns a bad option into ``SystemExit("quad-fc: error: ...")`` (one line, which
`firmware_py.__main__.main` prints before exiting with status 2), never a traceback.
"""

from __future__ import annotations

import logging
import os
import socket
from collections.abc import Callable
from pathlib import Path
from typing import Any

from quadbase.process_args import reach_note

log = logging.getLogger("quad-fc")


def bind_udp(what: str, addr: tuple[str, int]) -> socket.socket:
    """A non-blocking UDP socket bound to ``addr`` (logged, with whether it is loopback
    only); ``what`` names it in the log and in the error."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    try:
        sock.bind(addr)
    except OSError as exc:
        sock.close()
        raise SystemExit(f"quad-fc: error: cannot bind {what} socket to "
                         f"{addr[0]}:{addr[1]}: {exc.strerror or exc}") from None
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
