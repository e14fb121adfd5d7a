"""The flight-controller process's address handling."""

from __future__ import annotations

import socket
import time

import pytest

import firmware_py.__main__ as fc_main
from firmware_py import fc_setup
from firmware_py.fc_args import build_parser, resolve_address
from firmware_py.fc_process import FcProcess


def test_host_names_are_resolved_once_to_numeric_addresses():
    assert resolve_address("--gcs", ("localhost", 14550)) == ("127.0.0.1", 14550)
    assert resolve_address("--sim", ("127.0.0.1", 4560)) == ("127.0.0.1", 4560)


def test_an_unresolvable_host_is_a_one_line_error():
    with pytest.raises(SystemExit, match="cannot resolve --sim address"):
        resolve_address("--sim", ("no-such-host.invalid", 4560))


def test_the_help_starts_with_the_first_line_of_the_process_docstring():
    assert build_parser().description == fc_main.__doc__.splitlines()[0]


def _heartbeats(sock: socket.socket, parser) -> int:
    n = 0
    while True:
        try:
            data = sock.recv(65536)
        except BlockingIOError:
            return n
        n += sum(m.get_type() == "HEARTBEAT" for m in parser.parse_buffer(data) or [])


def test_telemetry_goes_to_a_gcs_name_once_it_resolves(monkeypatch):
    """``--gcs`` names a ground station the name service does not know yet: the flight
    controller starts anyway, and sends it telemetry once the name resolves."""
    from pymavlink.dialects.v20 import common as mavlink

    station = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    station.bind(("127.0.0.1", 0))
    station.setblocking(False)
    known = {"flag": False}

    def lookup(host, port):
        if host == "ground.invalid" and not known["flag"]:
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return "127.0.0.1", port

    monkeypatch.setattr(fc_setup, "lookup_ipv4", lookup)
    monkeypatch.setattr(fc_setup, "run_in_thread", lambda work: work())
    monkeypatch.setattr(fc_setup, "RESOLVE_RETRY_S", 0.2)
    args = build_parser().parse_args([
        "--sim", "127.0.0.1:9", "--hil-bind", "127.0.0.1:0", "--gcs-bind", "127.0.0.1:0",
        "--gcs", f"ground.invalid:{station.getsockname()[1]}", "--no-api"])
    proc = FcProcess(args)
    parser = mavlink.MAVLink(None)
    try:
        def run(seconds: float) -> None:
            end = time.monotonic() + seconds
            while time.monotonic() < end:
                proc.housekeeping(time.monotonic())
                time.sleep(0.01)

        run(1.5)
        assert _heartbeats(station, parser) == 0  # nowhere to send yet
        known["flag"] = True  # the ground station's container is up
        run(1.5)
        assert _heartbeats(station, parser) >= 1
    finally:
        for sock in (*proc.sockets.values(), station):
            sock.close()
