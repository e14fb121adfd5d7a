"""``quad-fc --gcs`` naming a host that does not resolve (a ground-station container
that is not there yet): the process keeps running, says so once, and serves both of
its ground-station ports to peers that talk first."""

from __future__ import annotations

import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.fc_setup import RESOLVE_RETRY_S
from quadsitl.hover_check import distinct_free_ports

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
UNRESOLVABLE = "nonexistent.invalid"  # RFC 6761: never resolves


def _heartbeat_answer(port: int, timeout_s: float = 5.0) -> bool:
    """Send a ground station's HEARTBEAT to 127.0.0.1:``port``; True when the flight
    controller's HEARTBEAT comes back."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.settimeout(0.2)
    mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    rx = mavlink.MAVLink(None)
    hb = mavlink.MAVLink_heartbeat_message(mavlink.MAV_TYPE_GCS, mavlink.MAV_AUTOPILOT_INVALID,
                                           0, 0, 0, 3)
    end = time.monotonic() + timeout_s
    try:
        while time.monotonic() < end:
            sock.sendto(hb.pack(mav), ("127.0.0.1", port))
            try:
                data = sock.recv(65536)
            except TimeoutError:
                continue
            if any(m.get_type() == "HEARTBEAT" for m in rx.parse_buffer(data) or []):
                return True
        return False
    finally:
        sock.close()


def test_fc_with_an_unresolvable_gcs_host_keeps_running_and_serves_its_ports():
    sim, gcs_bind, api_bind, api = distinct_free_ports(4)
    proc = subprocess.Popen(
        [sys.executable, "-m", "firmware_py", "--sim", f"127.0.0.1:{sim}",
         "--gcs-bind", f"127.0.0.1:{gcs_bind}", "--gcs", f"{UNRESOLVABLE}:14550",
         "--api-bind", f"127.0.0.1:{api_bind}", "--api", f"127.0.0.1:{api}"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(RESOLVE_RETRY_S + 1.0)  # past the start and one more lookup
        assert proc.poll() is None, proc.communicate(timeout=10)[1]
        assert _heartbeat_answer(api_bind), "no answer on the API port"
        assert _heartbeat_answer(gcs_bind), "no answer on the GCS port"
        proc.send_signal(signal.SIGTERM)
        stderr = proc.communicate(timeout=10)[1]
        assert proc.returncode == 0, stderr
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate(timeout=10)
    said = [line for line in stderr.splitlines()
            if f"cannot resolve --gcs address {UNRESOLVABLE}:14550" in line]
    assert len(said) == 1, stderr
    assert "Traceback" not in stderr
