"""The flight-controller process forwards a ground station's fault command to its plant
and answers by the MAVLink command protocol, over real 127.0.0.1 sockets.

`FcProcess` runs in this process, driven a few milliseconds at a time as its loop would
be; a fake plant (one UDP socket) and a fake ground station (another) talk to it. The
plant answers as `simulator.hil_server` does (STATUSTEXT, then COMMAND_ACK) or not at
all; the ground station must see IN_PROGRESS at once and then the final answer.
"""

from __future__ import annotations

import select
import socket
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.fc_args import build_parser
from firmware_py.fc_process import FcProcess

M = mavlink
INJECT = 420
MOTOR_OFF = (101.0, 1.0, 1.0, 0.0, 0.0, 0.0, 0.0)


class Peer:
    """A UDP socket on a free 127.0.0.1 port that speaks MAVLink as ``sysid/compid``."""

    def __init__(self, sysid: int, compid: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.setblocking(False)
        self.port = self.sock.getsockname()[1]
        self.mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.rx = mavlink.MAVLink(None)
        self.inbox: list = []

    def send(self, msg, address) -> None:
        self.sock.sendto(msg.pack(self.mav), address)

    def read(self) -> list:
        """What arrived since the last read (kept in ``inbox`` too)."""
        got = []
        while True:
            try:
                data = self.sock.recv(65536)
            except BlockingIOError:
                break
            got.extend(self.rx.parse_buffer(data) or [])
        self.inbox.extend(got)
        return got

    def of_type(self, name: str) -> list:
        return [m for m in self.inbox if m.get_type() == name]


def pump(proc: FcProcess, seconds: float, until=None) -> None:
    """Run the process's loop for ``seconds`` (or until ``until()`` holds)."""
    socks = list(proc.sockets.values())
    names = {s: n for n, s in proc.sockets.items()}
    end = time.monotonic() + seconds
    while time.monotonic() < end and not (until is not None and until()):
        proc.housekeeping(time.monotonic())
        ready, _, _ = select.select(socks, [], [], 0.005)
        for sock in ready:
            proc.drain(sock, names[sock])


@pytest.fixture
def rig():
    plant, station = Peer(1, 200), Peer(255, 190)
    args = build_parser().parse_args([
        "--sim", f"127.0.0.1:{plant.port}", "--hil-bind", "127.0.0.1:0",
        "--gcs-bind", "127.0.0.1:0", "--gcs", f"127.0.0.1:{station.port}", "--no-api"])
    proc = FcProcess(args)
    try:
        proc.params.set("SYS_FAILURE_EN", 1)
        plant.send(M.MAVLink_heartbeat_message(0, 8, 0, 0, 0, 3), proc.hil_sock.getsockname())
        pump(proc, 2.0, until=lambda: proc.sim.heard)
        assert proc.sim.heard
        yield proc, plant, station
    finally:
        for sock in (*proc.sockets.values(), plant.sock, station.sock):
            sock.close()


def _forwarded(plant: Peer) -> list:
    return [m for m in plant.read() if m.get_type() == "COMMAND_LONG"]


def _texts(station: Peer) -> list[str]:
    """The STATUSTEXTs received, 50-byte chunks (one non-zero ``id``) joined."""
    out: list[str] = []
    last_id = 0
    for m in station.of_type("STATUSTEXT"):
        if m.id != 0 and m.id == last_id:
            out[-1] += m.text
        else:
            out.append(m.text)
        last_id = m.id
    return out


def _acks(station: Peer) -> list:
    return [(m.command, m.result, m.target_system, m.target_component)
            for m in station.of_type("COMMAND_ACK")]


def test_the_plants_answer_becomes_the_final_ack_after_in_progress(rig):
    proc, plant, station = rig
    gcs_addr = proc.sockets["gcs"].getsockname()
    station.send(M.MAVLink_command_long_message(1, 1, INJECT, 0, *MOTOR_OFF), gcs_addr)
    pump(proc, 2.0, until=lambda: station.read() and station.of_type("COMMAND_ACK"))
    assert _acks(station) == [(INJECT, M.MAV_RESULT_IN_PROGRESS, 255, 190)]
    pump(proc, 0.05)
    (cmd,) = _forwarded(plant)
    assert (cmd.command, cmd.param1, cmd.param2, cmd.param3) == (INJECT, 101, 1, 1)
    reply_to = proc.hil_sock.getsockname()
    plant.send(M.MAVLink_statustext_message(6, b"Fault injected: motor index=0 efficiency=0.0",
                                            0, 0), reply_to)
    plant.send(M.MAVLink_command_ack_message(INJECT, 0, 0, 0, 1, 1), reply_to)
    pump(proc, 2.0, until=lambda: station.read() and len(station.of_type("COMMAND_ACK")) > 1)
    assert _acks(station) == [(INJECT, M.MAV_RESULT_IN_PROGRESS, 255, 190),
                              (INJECT, M.MAV_RESULT_ACCEPTED, 255, 190)]
    assert "Fault injected: motor index=0 efficiency=0.0" in _texts(station)


def test_a_plant_that_does_not_answer_makes_the_final_ack_failed_after_1_s(rig):
    proc, plant, station = rig
    gcs_addr = proc.sockets["gcs"].getsockname()
    t0 = time.monotonic()
    station.send(M.MAVLink_command_long_message(1, 1, INJECT, 0, *MOTOR_OFF), gcs_addr)
    pump(proc, 3.0, until=lambda: station.read() and len(station.of_type("COMMAND_ACK")) > 1)
    waited = time.monotonic() - t0
    assert _acks(station) == [(INJECT, M.MAV_RESULT_IN_PROGRESS, 255, 190),
                              (INJECT, M.MAV_RESULT_FAILED, 255, 190)]
    assert 1.0 <= waited < 2.5
    assert "Fault injection failed: simulator silent for 1 s" in _texts(station)
    assert len(_forwarded(plant)) == 1


def test_a_fault_this_vehicle_cannot_take_is_refused_at_once_and_not_forwarded(rig):
    proc, plant, station = rig
    gcs_addr = proc.sockets["gcs"].getsockname()
    station.send(M.MAVLink_command_long_message(1, 1, INJECT, 0, 101, 1, 7, 0, 0, 0, 0),
                 gcs_addr)
    pump(proc, 2.0, until=lambda: station.read() and station.of_type("COMMAND_ACK"))
    pump(proc, 0.1)
    station.read()
    assert _acks(station) == [(INJECT, M.MAV_RESULT_UNSUPPORTED, 255, 190)]
    assert "Fault refused: motor instance 7: this vehicle has 4 motors" in _texts(station)
    assert _forwarded(plant) == []


def test_a_gust_goes_to_the_plant_as_the_fault_extension(rig):
    proc, plant, station = rig
    gcs_addr = proc.sockets["gcs"].getsockname()
    gust = (1.0, 8.0, 270.0, 4.0, 0.0, 0.0, 0.0)
    station.send(M.MAVLink_command_long_message(1, 1, M.MAV_CMD_USER_1, 0, *gust), gcs_addr)
    pump(proc, 2.0, until=lambda: station.read() and station.of_type("COMMAND_ACK"))
    pump(proc, 0.05)
    (cmd,) = _forwarded(plant)
    assert (cmd.command, cmd.param1, cmd.param2, cmd.param3, cmd.param4) == (31010, 1, 8,
                                                                            270, 4)
    assert _acks(station) == [(31010, M.MAV_RESULT_IN_PROGRESS, 255, 190)]
    reply_to = proc.hil_sock.getsockname()
    plant.send(M.MAVLink_statustext_message(6, b"Fault injected: gust amplitude_m_s=8.0", 0,
                                            0), reply_to)
    plant.send(M.MAVLink_command_ack_message(31010, 0, 0, 0, 1, 1), reply_to)
    pump(proc, 2.0, until=lambda: station.read() and len(station.of_type("COMMAND_ACK")) > 1)
    assert _acks(station) == [(31010, M.MAV_RESULT_IN_PROGRESS, 255, 190),
                              (31010, M.MAV_RESULT_ACCEPTED, 255, 190)]
    assert "Fault injected: gust amplitude_m_s=8.0" in _texts(station)


def test_command_31000_is_no_fault_command_and_is_not_forwarded(rig):
    proc, plant, station = rig
    gcs_addr = proc.sockets["gcs"].getsockname()
    gust = (1.0, 8.0, 270.0, 4.0, 0.0, 0.0, 0.0)  # MAV_CMD_WAYPOINT_USER_1, the old number
    station.send(M.MAVLink_command_long_message(1, 1, 31000, 0, *gust), gcs_addr)
    pump(proc, 2.0, until=lambda: station.read() and station.of_type("COMMAND_ACK"))
    pump(proc, 0.05)
    assert _acks(station) == [(31000, M.MAV_RESULT_UNSUPPORTED, 255, 190)]
    assert _forwarded(plant) == []
