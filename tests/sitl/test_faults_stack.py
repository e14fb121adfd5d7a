"""Faults end to end: the FC process's forwarding to the plant, and a ground station's
``quad-gcs failure`` against the real-time stack.

The first tests check the commands the FC process sends its simulator for a scenario's
faults (`quadbase.fault_wire.fault_command`); the slow one runs the plant and the
flight controller in real time on free 127.0.0.1 ports (the ``stack`` fixture of
``conftest.py``) and flies as a user would with ``python -m gcs``: hover, enable
SYS_FAILURE_EN, ``failure motor off --instance 1``; the vehicle's failure detector names
the motor and it comes down. The fixture stops exactly the two processes it started.
"""

from __future__ import annotations

import math
import subprocess
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from quadbase.fault_wire import fault_command, fault_extension_params, fault_from_extension
from quadbase.faults import ClearFaults, GpsLoss, MotorFault, SensorBias, WindGust
from quadbase.mav_commands import FAULT_EXTENSION_CMD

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


@pytest.mark.slow
def test_a_ground_station_fails_a_motor_in_hover_and_the_vehicle_comes_down(stack,
                                                                           tmp_path):
    gcs = stack.gcs
    denied = gcs("failure", "motor", "off", "--instance", "1")
    assert denied.returncode == 1
    assert "DENIED" in denied.stderr and "quad-gcs param set SYS_FAILURE_EN 1" in denied.stderr
    gcs.arm_when_ready(READY_S)  # the estimator converges first (~6-8 s)
    assert gcs("takeoff", "5").returncode == 0
    assert gcs("wait", "--alt", "5", "--within", "0.5", "--hold", "1",
               "--max", "40").returncode == 0
    assert gcs("param", "set", "SYS_FAILURE_EN", "1").returncode == 0
    tlog = tmp_path / "after.tlog"
    watcher = subprocess.Popen(gcs.argv("wait", "--disarmed", "--max", "45", tlog=tlog),
                               stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        time.sleep(1.5)  # the watcher has connected and records
        injected = gcs("failure", "motor", "off", "--instance", "1")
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
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()


def _acks(path: Path, command: int) -> list[int]:
    """The results of the COMMAND_ACKs for ``command`` a session's tlog holds, in order."""
    conn = mavutil.mavlink_connection(str(path))
    out = []
    while (msg := conn.recv_match(type="COMMAND_ACK")) is not None:
        if msg.command == command:
            out.append(msg.result)
    conn.close()
    return out


@pytest.mark.slow
def test_gust_and_clear_from_the_terminal_are_in_progress_then_accepted(stack, tmp_path):
    """``quad-gcs gust`` and ``failure clear`` on MAV_CMD_USER_1: refused while
    SYS_FAILURE_EN is 0 (exit 1, the hint); then forwarded to the plant, IN_PROGRESS
    first and the plant's ACCEPTED last (exit 0, printing what the plant did)."""
    m = mavutil.mavlink
    gcs = stack.gcs
    denied = gcs("gust", "--speed", "6", "--from", "90", "--duration", "2",
                 tlog=tmp_path / "denied.tlog")
    assert denied.returncode == 1
    assert "DENIED" in denied.stderr and "quad-gcs param set SYS_FAILURE_EN 1" in denied.stderr
    assert _acks(tmp_path / "denied.tlog", m.MAV_CMD_USER_1) == [m.MAV_RESULT_DENIED]
    refused = gcs("failure", "clear")
    assert refused.returncode == 1 and "DENIED" in refused.stderr
    assert gcs("param", "set", "SYS_FAILURE_EN", "1").returncode == 0

    gust = gcs("gust", "--north", "0", "--east", "-6", "--duration", "2",
               tlog=tmp_path / "gust.tlog")
    assert gust.returncode == 0, gust.stderr
    assert gust.stdout.strip() == (
        "gust 6 m/s from 90 deg, 2 s (1-cos): Fault injected: gust amplitude_m_s=6.0 "
        "from_direction_deg=90.0 duration_s=2.0 down_m_s=0.0 shape=1-cos")
    assert _acks(tmp_path / "gust.tlog", m.MAV_CMD_USER_1) == [m.MAV_RESULT_IN_PROGRESS,
                                                              m.MAV_RESULT_ACCEPTED]
    again = gcs("gust", "--speed", "6", "--from", "90", "--duration", "2")  # a second one
    assert again.returncode == 0 and again.stdout == gust.stdout  # blown, not deduplicated
    clear = gcs("failure", "clear", tlog=tmp_path / "clear.tlog")
    assert clear.returncode == 0, clear.stderr
    assert clear.stdout.strip() == ("failure clear all: Fault injected: clear target=all "
                                    "index=None")
    assert _acks(tmp_path / "clear.tlog", m.MAV_CMD_USER_1) == [m.MAV_RESULT_IN_PROGRESS,
                                                               m.MAV_RESULT_ACCEPTED]
    bad = gcs("failure", "clear", "motor", "-i", "6")  # the FC checks it against the vehicle
    assert bad.returncode == 1
    assert "UNSUPPORTED" in bad.stderr and "this vehicle has 4 motors" in bad.stderr
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()


@pytest.mark.slow
def test_quad_gcs_fly_gust_delivers_the_gust_and_the_vehicle_drifts_east(stack, tmp_path):
    """The shipped ``gust`` scenario flown by the ground station in real time: its gust
    event goes out as MAV_CMD_USER_1, the plant applies it, and the vehicle drifts east
    as far as in the in-process run (no horizontal position control: about 14 m by the
    end), holding its altitude and level attitude. The stack's figures are the flight
    controller's estimate (GPS), the in-process ones the true state."""
    import json

    import numpy as np

    from quadsitl.runner import RunConfig, run_scenario

    local = run_scenario("gust", RunConfig()).columns
    local_east = local["east_m"][-1] - local["east_m"][0]
    gcs = stack.gcs
    assert gcs("param", "set", "SYS_FAILURE_EN", "1").returncode == 0
    run = tmp_path / "run"
    fly = gcs("fly", "gust", "--out", str(run), "--settle", "6", timeout_s=150.0)
    assert fly.returncode == 0, fly.stderr
    metrics = json.loads((run / "metrics.json").read_text())
    events = [e["event"] for e in metrics["events"]]
    assert "fault gust amplitude_m_s=8.0 from_direction_deg=270.0 duration_s=4.0 " \
           "down_m_s=0.0 shape=1-cos: ACCEPTED" in events, events
    assert any(e.startswith("Fault injected: gust amplitude_m_s=8.0") for e in events), events
    assert not any("skipped" in e for e in events), events
    cols = np.genfromtxt(run / "timeseries.csv", delimiter=",", names=True)
    t = cols["time_s"]
    before = (t > 0.0) & (t < 2.0)
    east0, north0 = np.median(cols["east_m"][before]), np.median(cols["north_m"][before])
    after = t > 2.0
    east, north = cols["east_m"][after] - east0, cols["north_m"][after] - north0
    print(f"drift after the gust: east {east[-1]:.2f} m at the end (in process "
          f"{local_east:.2f} m), |north| max {np.abs(north).max():.2f} m; roll max "
          f"{np.abs(cols['est_roll_deg']).max():.2f} deg; altitude "
          f"{cols['est_altitude_m'][after].min():.2f}..{cols['est_altitude_m'][after].max():.2f} m")
    assert local_east > 10.0  # the in-process reference drifted as the scenario says
    assert east[-1] == pytest.approx(local_east, rel=0.2)
    assert np.abs(east[t[after] < 2.5]).max() < 1.0  # nothing before the gust came
    assert np.abs(north).max() < 1.5  # GPS noise and the tilt error of a hover
    assert np.abs(cols["est_roll_deg"]).max() < 5.0
    assert np.abs(cols["est_altitude_m"][after] - 3.0).max() < 0.3
    texts, _ = _tlog(run / "flight.tlog")
    assert any(t.startswith("Fault injected: gust") for t in texts), texts
    assert stack.alive() == {"sim": True, "fc": True}, stack.log_tail()
