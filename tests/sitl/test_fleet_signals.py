"""``quadsitl up --vehicles 2`` stops every vehicle when one of its processes dies, and
runs in lockstep too; no process outlives it (each run on free base ports; the
children it starts are recorded from ``/proc`` and any left are killed)."""

from __future__ import annotations

import os
import signal
import socket
from pathlib import Path

import pytest
from helpers.up_process import Up, alive

from quadsitl.stack import free_udp_port_runs

pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(not Path("/proc/self/status").exists(),
                                 reason="watches the processes through /proc (Linux)")]


def _up(*extra: str, bases: list[int] | None = None) -> Up:
    """``quadsitl up --vehicles 2 EXTRA`` on the base ports ``bases`` (sim, GCS bind, API
    bind, API, GCS; default: free ones)."""
    sim, gcs_bind, api_bind, api, gcs = bases or free_udp_port_runs(5, 2)
    return Up(["--vehicles", "2", "--sim-port", str(sim), "--gcs-bind-port", str(gcs_bind),
               "--gcs-port", str(gcs), "--api-bind-port", str(api_bind), "--api-port",
               str(api), *extra])


def _serving(up: Up) -> bool:
    return "stops them all" in up.output


def _fc_of(up: Up, sysid: int) -> int:
    """The pid of vehicle ``sysid``'s flight controller (from its command line)."""
    for pid in up.children:
        try:
            argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"firmware_py" in argv and argv[argv.index(b"--sysid") + 1] == str(sysid).encode():
            return pid
    raise AssertionError(f"no flight controller of vehicle {sysid} among {up.children}")


def test_one_dead_flight_controller_stops_every_vehicle_with_a_message():
    up = _up()
    try:
        up.wait_for(lambda: _serving(up))
        os.kill(_fc_of(up, 2), signal.SIGKILL)
        assert up.finish() == 1, up.output
        assert ("quadsitl: vehicle 2's flight controller process exited (status -9); "
                "stopped every vehicle") in up.output
        assert len(up.children) == 4
        assert not [pid for pid in up.children if alive(pid)], "a child outlived up"
    finally:
        up.kill_all()


CASES = {
    # name: (up's options, when to signal, the signal, up's exit status, what it says)
    "lockstep, SIGTERM once serving": (
        ["--lockstep"], _serving, signal.SIGTERM, 0, "quadsitl: stopped (SIGTERM"),
    "SIGINT while vehicle 2 starts": (
        [], lambda up: len(up.children) >= 3, signal.SIGINT, 130,
        "interrupted (SIGINT) while the vehicles were starting"),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_a_signal_stops_every_vehicle(case):
    extra, moment, signum, status, said = CASES[case]
    up = _up(*extra)
    try:
        up.wait_for(lambda: moment(up))
        if "--lockstep" in extra:
            assert "quadsitl: 2 vehicles up (lockstep" in up.output
        up.proc.send_signal(signum)
        assert up.finish() == status, up.output
        assert said in up.output
        assert not [pid for pid in up.children if alive(pid)], "a child outlived up"
    finally:
        up.kill_all()


def test_a_taken_port_of_vehicle_2_stops_vehicle_1_with_the_plants_reason():
    bases = free_udp_port_runs(5, 2)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as taken:
        taken.bind(("127.0.0.1", bases[0] + 1))
        up = _up(bases=bases)
        try:
            assert up.finish(timeout_s=120.0) == 1, up.output
            assert f"UDP port {bases[0] + 1} on 127.0.0.1 is in use" in up.output
            assert "vehicles up" not in up.output
            assert not [pid for pid in up.children if alive(pid)], "a child outlived up"
        finally:
            up.kill_all()
