"""Tests of firmware_py.tlog_recorder: the .tlog is paced on sensor time, once, readable."""

from __future__ import annotations

import pytest
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.gcs_link import GcsLink
from firmware_py.loop import FlightController
from firmware_py.tlog_recorder import TlogRecorder
from quadbase.hil_messages import HilSensor
from quadbase.recording import FLUSH_INTERVAL_S
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

M = mavlink
G = 9.80665
WALL_S = 1_700_000_000.0  # the wall clock stands still: only sensor time moves
GCS = ("127.0.0.1", 45000)


def sample(t_us: int) -> HilSensor:
    """A vehicle at rest, level."""
    return HilSensor(t_us, 0.0, 0.0, -G, 0.0, 0.0, 0.0, 0.216, 0.0, 0.429, 954.6, 0.0, 500.0,
                     15.0, 0x1FFF)


class Rig:
    """A flight controller with its two links and the recorder, fed 250 Hz samples."""

    def __init__(self, path, flush_clock=None) -> None:
        self.fc = FlightController(vehicle_config_for(PRESETS["report"]))
        gcs = GcsLink(self.fc, clock=lambda: 0.0)
        api = GcsLink(self.fc, params=gcs.params, clock=lambda: 0.0,
                      destinations=(("127.0.0.1", 14540),))
        self.links = (gcs, api)
        self.tlog = TlogRecorder(path, gcs, wall_clock=lambda: WALL_S, flush_clock=flush_clock)
        for link in self.links:
            link.tap = self.tlog.record
        self.t_us = 5_000_000

    def fly(self, seconds: float) -> None:
        for _ in range(round(seconds * 250)):
            self.fc.handle_sensor(sample(self.t_us))
            for link in self.links:
                link.after_cycle()
            self.tlog.after_cycle(self.t_us)
            self.t_us += 4000


def read(path) -> list:
    log = mavutil.mavlink_connection(str(path), dialect="common")
    msgs = []
    while (m := log.recv_match()) is not None:
        msgs.append(m)
    return msgs


def test_streams_follow_sensor_time_with_monotonic_stamps(tmp_path):
    rig = Rig(tmp_path / "flight.tlog")
    rig.fly(6.0)
    rig.tlog.close()
    msgs = read(tmp_path / "flight.tlog")
    attitude = [m for m in msgs if m.get_type() == "ATTITUDE"]
    assert len(attitude) == pytest.approx(20 * 6, abs=1)  # 20 Hz over 6 s of sensor time
    assert len([m for m in msgs if m.get_type() == "HEARTBEAT"]) == pytest.approx(6, abs=1)
    stamps = [m._timestamp for m in msgs]
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] == pytest.approx(6.0, abs=0.06)  # sensor time, not wall
    assert stamps[0] == pytest.approx(WALL_S)
    gaps = [b._timestamp - a._timestamp for a, b in zip(attitude, attitude[1:])]
    assert sum(gaps) / len(gaps) == pytest.approx(0.05, abs=1e-4)
    assert all(abs(gap - 0.05) <= 0.004 + 1e-6 for gap in gaps)  # on the 4 ms cycle grid


def test_commander_texts_are_logged_once_and_peer_traffic_both_ways(tmp_path):
    rig = Rig(tmp_path / "flight.tlog")
    rig.fly(0.1)
    gcs_mav = mavlink.MAVLink(None, srcSystem=255, srcComponent=190)
    arm = gcs_mav.command_long_encode(1, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 21196,
                                      0, 0, 0, 0, 0)
    rig.links[0].handle_datagram(arm.pack(gcs_mav), GCS)
    rig.fly(0.1)
    for link in rig.links:
        link.periodic(0.0)  # the links broadcast the commander's texts to their peers
    rig.tlog.close()
    msgs = read(tmp_path / "flight.tlog")
    types = [m.get_type() for m in msgs]
    assert types.count("COMMAND_LONG") == 1 and types.count("COMMAND_ACK") == 1
    texts = [m.text for m in msgs if m.get_type() == "STATUSTEXT"]
    assert texts.count("Armed: checks bypassed") == 1


def test_a_sample_from_the_past_does_not_turn_the_log_back(tmp_path):
    rig = Rig(tmp_path / "flight.tlog")
    rig.fly(1.0)
    rig.tlog.after_cycle(rig.t_us - 500_000)
    rig.fly(1.0)
    rig.tlog.close()
    stamps = [m._timestamp for m in read(tmp_path / "flight.tlog")]
    assert stamps == sorted(stamps)


def test_a_killed_recorder_leaves_the_log_up_to_one_flush_interval_before(tmp_path):
    """What is on disk while the recorder is open is what SIGKILL would leave."""
    path = tmp_path / "flight.tlog"
    wall = [50.0]
    rig = Rig(path, flush_clock=lambda: wall[0])
    worst_s = 0.0
    for _ in range(80):
        rig.fly(0.1)  # real time: the flush clock moves with sensor time
        wall[0] += 0.1
        on_disk = read(path)
        flown_s = (rig.t_us - 5_000_000) * 1e-6
        last_s = on_disk[-1]._timestamp - WALL_S if on_disk else 0.0
        worst_s = max(worst_s, flown_s - last_s)
    assert worst_s <= FLUSH_INTERVAL_S + 0.1  # + the 0.1 s between looks
    assert worst_s > FLUSH_INTERVAL_S - 0.15  # it is buffered, not written per record
    rig.tlog.close()
    assert read(path)[-1]._timestamp - WALL_S == pytest.approx(8.0, abs=0.06)
