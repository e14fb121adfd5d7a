"""Fault commands against the real stack, as a pymavlink ground station sees them.

The plant and the flight controller run in real time on free 127.0.0.1 ports (the
``stack`` fixture of ``conftest.py``); a pymavlink connection sends MAV_CMD_INJECT_FAILURE
and the project's fault extension (MAV_CMD_USER_1, 31010) as any MAVLink tool would and
records every COMMAND_ACK and STATUSTEXT: a forwarded command is answered IN_PROGRESS,
then, after the plant's text, with the plant's result; what the vehicle refuses is
answered once.
"""

from __future__ import annotations

import time

import pytest
from pymavlink import mavutil

INJECT, EXTENSION = 420, mavutil.mavlink.MAV_CMD_USER_1  # 31010
OLD_EXTENSION = 31000  # MAV_CMD_WAYPOINT_USER_1: a mission-item command, not the extension
ANSWER_S = 5.0  # the final answer comes within the FC's 1 s plant timeout; margin for load


def _connect(port: int):
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255,
                                      source_component=190)
    hb = conn.wait_heartbeat(timeout=30)
    assert hb is not None, "no heartbeat from the flight controller"
    return conn


def _set_param(conn, name: str, value: float) -> None:
    end = time.monotonic() + ANSWER_S
    while time.monotonic() < end:
        conn.mav.param_set_send(conn.target_system, 1, name.encode(), value,
                                mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        msg = conn.recv_match(type="PARAM_VALUE", blocking=True, timeout=1.0)
        if msg is not None and msg.param_id == name and msg.param_value == value:
            return
    raise AssertionError(f"{name} not set to {value}")


def _command(conn, command: int, *params: float, final_within_s: float = ANSWER_S):
    """Send one COMMAND_LONG; the (result, progress) of its acks and the texts that came,
    until a final ack (anything but IN_PROGRESS) has arrived and 0.5 s more has passed."""
    p = list(params) + [0.0] * (7 - len(params))
    conn.mav.command_long_send(conn.target_system, 1, command, 0, *p)
    acks, texts = [], []
    end = time.monotonic() + final_within_s
    while time.monotonic() < end:
        msg = conn.recv_match(type=["COMMAND_ACK", "STATUSTEXT"], blocking=True, timeout=0.1)
        if msg is None:
            continue
        if msg.get_type() == "STATUSTEXT":
            texts.append(msg.text)
        elif msg.command == command:
            assert (msg.target_system, msg.target_component) == (255, 190)
            acks.append((msg.result, msg.progress))
            if msg.result != mavutil.mavlink.MAV_RESULT_IN_PROGRESS:
                end = min(end, time.monotonic() + 0.5)  # a second final ack would show
    return acks, texts


@pytest.mark.slow
def test_fault_commands_are_in_progress_then_finally_answered_by_the_plant(stack):
    m = mavutil.mavlink
    conn = _connect(stack.cfg.gcs_port)
    try:
        acks, _ = _command(conn, INJECT, m.FAILURE_UNIT_SENSOR_BARO, m.FAILURE_TYPE_STUCK)
        assert acks == [(m.MAV_RESULT_DENIED, 0)]  # SYS_FAILURE_EN 0: refused at once
        _set_param(conn, "SYS_FAILURE_EN", 1)

        acks, texts = _command(conn, INJECT, m.FAILURE_UNIT_SENSOR_BARO, m.FAILURE_TYPE_STUCK)
        assert acks == [(m.MAV_RESULT_IN_PROGRESS, 0), (m.MAV_RESULT_ACCEPTED, 0)]
        assert any(t.startswith("Fault injected: ") and "baro" in t for t in texts), texts

        acks, texts = _command(conn, EXTENSION, 1, 6.0, 90.0, 2.0)  # a 6 m/s gust, 2 s
        assert acks == [(m.MAV_RESULT_IN_PROGRESS, 0), (m.MAV_RESULT_ACCEPTED, 0)]
        assert any(t.startswith("Fault injected: ") for t in texts), texts

        acks, _ = _command(conn, EXTENSION, 2, 0)  # clear every fault
        assert acks == [(m.MAV_RESULT_IN_PROGRESS, 0), (m.MAV_RESULT_ACCEPTED, 0)]

        acks, _ = _command(conn, OLD_EXTENSION, 1, 6.0, 90.0, 2.0)
        assert acks == [(m.MAV_RESULT_UNSUPPORTED, 0)]  # not a command of this vehicle

        acks, texts = _command(conn, INJECT, m.FAILURE_UNIT_SYSTEM_MOTOR, m.FAILURE_TYPE_SLOW,
                               1)
        assert acks == [(m.MAV_RESULT_UNSUPPORTED, 0)]  # not simulated: refused at once
        assert any(t.startswith("Fault refused: ") for t in texts), texts
    finally:
        conn.close()


@pytest.mark.slow
def test_mavproxy_sends_a_gust_by_name_long_user_1(stack, tmp_path):
    """MAVProxy resolves ``long USER_1 ...`` through pymavlink's enum to 31010: the FC
    forwards the gust and MAVProxy prints IN_PROGRESS, the plant's text, ACCEPTED; the
    old number is no command of this vehicle."""
    pytest.importorskip("MAVProxy.mavproxy", reason="MAVProxy is not installed (pip install "
                        "--no-deps 'mavproxy==1.8.*' pyserial defusedxml pynmeagps)")
    from helpers.mavproxy import MavProxy

    mp = MavProxy(stack.cfg.gcs_port, tmp_path)
    try:
        mp.expect(r"Received \d+ parameters", 30.0)
        mp.send("param set SYS_FAILURE_EN 1")
        time.sleep(1.0)  # the FC's echo updates MAVProxy's copy
        mp.command("param show SYS_FAILURE_EN", r"SYS_FAILURE_EN\s+1(\.0)?\s", 5.0)
        start = mp.send("long USER_1 1 8 270 4")
        mp.expect(r"COMMAND_ACK: USER_1: IN_PROGRESS", 10.0, start)
        mp.expect(r"Fault injected: gust amplitude_m_s=8\.0 from_direction_deg=270\.0", 10.0,
                  start)
        mp.expect(r"COMMAND_ACK: USER_1: ACCEPTED", 10.0, start)
        mp.command("long 31000 1 8 270 4", r"COMMAND_ACK: WAYPOINT_USER_1: UNSUPPORTED", 10.0)
    finally:
        mp.close()
