"""Faults end to end: the FC process's forwarding to the plant, and a ground station's
``quad-gcs failure`` against the real-time stack.

The first tests check the commands the FC process sends its simulator for a scenario's
faults (`firmware_py.onboard.fault_command`); the slow one runs the plant and the
flight controller in real time on free 127.0.0.1 ports and flies as a user would with
``python -m gcs``: hover, enable SYS_FAILURE_EN, ``failure motor off --instance 1``;
the vehicle's failure detector names the motor and it comes down. The fixture stops
exactly the two processes it started.
"""

from __future__ import annotations

import math
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from firmware_py.onboard import fault_command
from quadsitl.stack import Stack, StackConfig, free_udp_port
from simulator.faults import ClearFaults, GpsLoss, MotorFault, SensorBias, WindGust
from simulator.faults_mavlink import (
    FAULT_EXTENSION_CMD,
    fault_extension_params,
    fault_from_extension,
)

CMD_TIMEOUT_S = 90.0
READY_S = 40.0


@pytest.mark.parametrize("fault", [
    WindGust(8.0, 270.0, 4.0), WindGust(3.5, 45.0, 1.5, down_m_s=-1.0, shape="step"),
    ClearFaults("all"), ClearFaults("gust"), ClearFaults("motor", 2),
])
def test_the_fault_extension_carries_gusts_and_clears_to_the_same_fault(fault):
    assert fault_from_extension(fault_extension_params(fault)) == fault


@pytest.mark.parametrize("fault, command, params", [
    (MotorFault(0, 0.0), 420, (101, 1, 1, 0, 0, 0, 0)),
    (MotorFault(3, 0.5, 2.0), 420, (101, 4, 4, 0.5, 0, 0, 2.0)),
    (GpsLoss("no_data", 8.0), 420, (4, 1, 1, 0, 0, 0, 8.0)),
    (ClearFaults("all"), FAULT_EXTENSION_CMD, (2, 0, 0, 0, 0, 0, 0)),
    (WindGust(8.0, 270.0, 4.0), FAULT_EXTENSION_CMD, (1, 8.0, 270.0, 4.0, 0, 0, 0)),
])
def test_each_fault_goes_to_the_simulator_as_inject_failure_or_the_extension(
        fault, command, params):
    sent = fault_command(fault, 4)
    assert sent[0] == command
    assert sent[1] == pytest.approx(params)


def test_a_fault_the_vehicle_cannot_take_is_refused_before_it_is_sent():
    with pytest.raises(ValueError, match="4 motors"):
        fault_command(MotorFault(5, 0.0), 4)
    with pytest.raises(ValueError, match="extension"):
        fault_extension_params(SensorBias("gyro", (0.1, 0.0, 0.0)))
    with pytest.raises(ValueError, match="unknown fault extension kind"):
        fault_from_extension((7, 0, 0, 0, 0, 0, 0))


# ------------------------------------------------------------------ the real stack
def _tail(path: Path, n: int = 40) -> str:
    try:
        return "\n".join(path.read_text(errors="replace").splitlines()[-n:])
    except OSError:
        return "(no log)"


@pytest.fixture(scope="module")
def stack(tmp_path_factory):
    """The plant and the FC in real time on free ports; those two stopped after."""
    ports: list[int] = []
    while len(ports) < 5:
        port = free_udp_port()
        if port not in ports:
            ports.append(port)
    cfg = StackConfig(realtime=True, sim_port=ports[0], gcs_bind_port=ports[1],
                      gcs_port=ports[2], api_bind_port=ports[3], api_port=ports[4])
    s = Stack(cfg)
    out = tmp_path_factory.mktemp("faults-stack") / "stack.log"
    with open(out, "w") as log:
        try:
            s.start(stdout=log, stderr=subprocess.STDOUT)
            yield s, out
        finally:
            codes = s.stop()
            print(f"stack exit codes {codes}; log:\n{_tail(out)}")


def _gcs_argv(stack: Stack, *argv: str, tlog: Path | None = None) -> list[str]:
    cmd = [sys.executable, "-m", "gcs", "--url", f"udpin:127.0.0.1:{stack.cfg.gcs_port}",
           "--timeout", "10"]
    return cmd + (["--tlog", str(tlog)] if tlog is not None else []) + list(argv)


def gcs(stack: Stack, *argv: str) -> subprocess.CompletedProcess:
    proc = subprocess.run(_gcs_argv(stack, *argv), capture_output=True, text=True,
                          timeout=CMD_TIMEOUT_S)
    print(f"$ quad-gcs {' '.join(argv)}  -> {proc.returncode}\n{proc.stdout}{proc.stderr}")
    return proc


def _tlog(path: Path) -> tuple[list[str], list[float]]:
    """The STATUSTEXTs and the relative altitudes [m] of a session's tlog."""
    conn = mavutil.mavlink_connection(str(path))
    texts, alts = [], []
    while True:
        msg = conn.recv_match(blocking=False)
        if msg is None:
            break
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.get_type() == "GLOBAL_POSITION_INT":
            alts.append(msg.relative_alt / 1000.0)
    conn.close()
    return texts, alts


def _arm_when_ready(stack: Stack) -> None:
    end = time.monotonic() + READY_S  # the estimator converges first (~6-8 s)
    while True:
        proc = gcs(stack, "arm")
        if proc.returncode == 0 or time.monotonic() > end:
            break
        time.sleep(1.0)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.slow
def test_a_ground_station_fails_a_motor_in_hover_and_the_vehicle_comes_down(stack,
                                                                           tmp_path):
    s, log = stack
    denied = gcs(s, "failure", "motor", "off", "--instance", "1")
    assert denied.returncode == 1
    assert "DENIED" in denied.stderr and "quad-gcs param set SYS_FAILURE_EN 1" in denied.stderr
    _arm_when_ready(s)
    assert gcs(s, "takeoff", "5").returncode == 0
    assert gcs(s, "wait", "--alt", "5", "--within", "0.5", "--hold", "1",
               "--max", "40").returncode == 0
    assert gcs(s, "param", "set", "SYS_FAILURE_EN", "1").returncode == 0
    tlog = tmp_path / "after.tlog"
    watcher = subprocess.Popen(_gcs_argv(s, "wait", "--disarmed", "--max", "45", tlog=tlog),
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(1.5)  # the watcher has connected and records
        injected = gcs(s, "failure", "motor", "off", "--instance", "1")
        out, _ = watcher.communicate(timeout=60)
    finally:
        if watcher.poll() is None:
            watcher.kill()
            watcher.wait(timeout=5)
    print(f"$ quad-gcs wait --disarmed -> {watcher.returncode}\n{out}")
    assert injected.returncode == 0, injected.stderr
    assert injected.stdout.strip() == ("failure motor off (instance 1): Fault injected: "
                                       "motor index=0 efficiency=0.0")
    texts, alts = _tlog(tlog)
    assert any(t.startswith("Motor 1 failure") for t in texts), texts
    assert watcher.returncode == 0, out  # down and disarmed within 45 s
    assert max(alts[:5]) > 4.0 and min(alts) < 0.5 and not math.isnan(min(alts))
    assert s.alive() == {"sim": True, "fc": True}, _tail(log)
