"""Several vehicles on one listening port (``quadsitl up --vehicles N``): ``quad-gcs
--sysid K`` sends to vehicle K alone, takes its state from K's messages alone, and
``status --all`` lists every vehicle heard.

The vehicles are scripted UDP sockets on loopback (`helpers.fake_vehicle`), each sending
to the ground station's free port from its own address, as the flight controllers of a
fleet do; every wait is bounded.
"""

from __future__ import annotations

import time

import pytest
from helpers.fake_vehicle import FakeVehicle
from pymavlink.dialects.v20 import common as mavlink

from gcs.cli import main
from gcs.link import VehicleLink
from quadsitl.stack import free_udp_port

M = mavlink
ARM = M.MAV_CMD_COMPONENT_ARM_DISARM


def arming(vehicle, msg) -> list:
    """Accept an arm command addressed to this vehicle (or to everyone)."""
    if msg.get_type() != "COMMAND_LONG" or msg.command != ARM:
        return []
    if msg.target_system not in (0, vehicle.mav.srcSystem):
        return []
    vehicle.armed = msg.param1 == 1.0
    return [M.MAVLink_command_ack_message(ARM, M.MAV_RESULT_ACCEPTED, 0, 0,
                                          msg.get_srcSystem(), msg.get_srcComponent())]


@pytest.fixture
def port():
    return free_udp_port()


def _fleet(port: int, n: int = 3) -> list[FakeVehicle]:
    return [FakeVehicle(port, arming, sysid=k + 1, custom_mode=k) for k in range(n)]


def _until(what, timeout_s: float = 3.0) -> bool:
    end = time.monotonic() + timeout_s
    while not what() and time.monotonic() < end:
        time.sleep(0.05)
    return what()


def test_a_link_to_vehicle_2_sends_to_vehicle_2_alone(port):
    vehicles = _fleet(port)
    with vehicles[0], vehicles[1], vehicles[2]:
        with VehicleLink.connect(f"udpin:127.0.0.1:{port}", target=2, timeout_s=5.0) as link:
            t0 = time.monotonic()
            while time.monotonic() - t0 < 1.0:  # every vehicle heard: addresses known
                link.poll(0.1)
            link.arm()
            assert _until(lambda: vehicles[1].armed)
            link.poll(1.2)  # another GCS heartbeat
        sent_to = [[m.get_type() for m in (v.of_type("HEARTBEAT") + v.of_type("COMMAND_LONG"))]
                   for v in vehicles]
    assert sent_to[0] == [] and sent_to[2] == []  # not even the ground station's heartbeat
    assert "COMMAND_LONG" in sent_to[1] and "HEARTBEAT" in sent_to[1]
    assert not vehicles[0].armed and not vehicles[2].armed


def test_the_state_of_vehicle_k_comes_from_vehicle_k_alone(port):
    vehicles = _fleet(port)
    with (vehicles[0], vehicles[1], vehicles[2],
          VehicleLink.connect(f"udpin:127.0.0.1:{port}", target=3, timeout_s=5.0) as link):
        t0 = time.monotonic()
        while time.monotonic() - t0 < 1.0:
            link.poll(0.1)
        assert link.state.mode_name == "ALT_HOLD"  # custom mode 2: vehicle 3's
        assert link.other_vehicles == {1, 2}


def test_status_all_lists_every_vehicle_once_in_system_id_order(port, capsys):
    vehicles = _fleet(port)
    vehicles[2].armed = True
    with vehicles[0], vehicles[1], vehicles[2]:
        code = main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", "status", "--all",
                     "--wait", "1.5"])
    out, err = capsys.readouterr()
    lines = out.strip().splitlines()
    assert code == 0 and err == ""
    assert [line.split()[:3] for line in lines] == [
        ["vehicle", "1", "ArduPilot"], ["vehicle", "2", "ArduPilot"],
        ["vehicle", "3", "ArduPilot"]]
    assert ["STABILIZE" in lines[0], "ARMED" in lines[2], "disarmed" in lines[1]] == [True] * 3


def test_a_ground_station_heartbeat_is_not_listed_as_a_vehicle(port, capsys):
    with (FakeVehicle(port, arming, sysid=1),
          FakeVehicle(port, arming, sysid=200, compid=190, mav_type=M.MAV_TYPE_GCS,
                      autopilot=M.MAV_AUTOPILOT_INVALID)):
        assert main(["--url", f"udpin:127.0.0.1:{port}", "--timeout", "5", "status", "--all",
                     "--wait", "1"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert [line.split()[1] for line in lines] == ["1"]
