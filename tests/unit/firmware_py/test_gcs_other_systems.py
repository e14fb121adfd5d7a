"""Several vehicles on one ground-station port: a flight controller does nothing with a
message addressed to another system.

Every vehicle of ``quadsitl up --vehicles N`` sends to the same UDP 14550, and a ground
station listening there (MAVProxy, pymavlink's ``udpin``) may send what it means for
vehicle 3 to every vehicle it has heard. Vehicle 2 (``--instance 1``, system id 2) must
ignore it: no command, parameter change, mode change, stick input, mission transfer,
and no answer that the ground station could take for vehicle 3's. Broadcast (system 0)
and its own system id are served as before.
"""

from __future__ import annotations

import pytest
from helpers.gcs_station import Clock, Gcs, feed, of_type
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.commander import FlightMode
from firmware_py.gcs_link import GcsLink
from firmware_py.gcs_wire import OutgoingSigning
from firmware_py.loop import FlightController
from quadbase.signing import Signing
from quadsitl.runner import vehicle_config_for
from simulator.airframe import PRESETS

M = mavlink
OWN, OTHER = 2, 3  # this vehicle (instance 1) and another one on the same port
ANSWERED_ELSEWHERE = {"HEARTBEAT", "PING", "TIMESYNC"}
"""Handled messages without a target to check (a heartbeat has none; a PING or TIMESYNC
request is answered to its sender alone, whoever it is for)."""


@pytest.fixture
def fc():
    return FlightController(vehicle_config_for(PRESETS["report"]))


@pytest.fixture
def link(fc):
    return GcsLink(fc, sysid=OWN, clock=Clock())


def _zero_message(name: str, system: int, component: int = 1):
    """A message ``name`` with every field zero (empty for text) but its target."""
    cls = getattr(mavlink, f"MAVLink_{name.lower()}_message")
    args = []
    for fname in cls.fieldnames:
        k = cls.ordered_fieldnames.index(fname)
        length, ftype = cls.array_lengths[k], cls.fieldtypes[cls.fieldnames.index(fname)]
        if fname in ("target_system", "target"):
            args.append(system)
        elif fname == "target_component":
            args.append(component)
        elif ftype == "char":
            args.append(b"")
        elif length:
            args.append([0] * length)
        else:
            args.append(0)
    return cls(*args)


def _targeted_types(link: GcsLink) -> list[str]:
    return sorted(set(link._handlers) - ANSWERED_ELSEWHERE)


def test_every_handled_message_for_another_system_is_ignored(link):
    gcs = Gcs(link)
    names = _targeted_types(link)
    assert {"COMMAND_LONG", "COMMAND_INT", "SET_MODE", "PARAM_SET", "MISSION_COUNT",
            "MANUAL_CONTROL"} <= set(names)
    for k, name in enumerate(names):
        replies = gcs.send(_zero_message(name, OTHER))
        assert replies == [], f"{name} for system {OTHER}: answered {replies}"
        assert link.stats.not_for_us == k + 1, name


def test_an_arm_command_for_another_system_does_not_arm_this_one(fc, link):
    gcs = Gcs(link)
    feed(fc, 1)
    assert gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196, target=(OTHER, 1)) == []
    assert not fc.commander.armed
    (ack,) = of_type(gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196, target=(OWN, 1)),
                     "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED and fc.commander.armed


def test_a_takeoff_for_another_system_is_not_acknowledged(fc, link):
    gcs = Gcs(link)
    feed(fc, 1)
    gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196, target=(OWN, 1))
    takeoff = (M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 3.0)
    assert gcs.command(*takeoff, target=(OTHER, 1)) == []
    assert fc.commander.mode is not FlightMode.TAKEOFF


def test_a_mode_change_for_another_system_keeps_the_mode(fc, link):
    gcs = Gcs(link)
    before = fc.commander.mode
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    assert gcs.send(gcs.mav.set_mode_encode(OTHER, flags, int(FlightMode.GUIDED))) == []
    assert gcs.command(M.MAV_CMD_DO_SET_MODE, flags, int(FlightMode.GUIDED),
                       target=(OTHER, 1)) == []
    assert fc.commander.mode is before
    assert of_type(gcs.command(M.MAV_CMD_DO_SET_MODE, flags, int(FlightMode.GUIDED),
                               target=(OWN, 1)), "COMMAND_ACK")
    assert fc.commander.mode is FlightMode.GUIDED


def test_a_parameter_set_for_another_system_changes_nothing_and_is_not_echoed(link):
    gcs = Gcs(link)
    before = link.params.get("ALT_P")
    msg = gcs.mav.param_set_encode(OTHER, 1, b"ALT_P", before * 2.0, M.MAV_PARAM_TYPE_REAL32)
    assert gcs.sent(msg) == []  # not even the broadcast PARAM_VALUE a set sends everyone
    assert link.params.get("ALT_P") == before
    gcs.send(gcs.mav.param_set_encode(OWN, 1, b"ALT_P", before * 2.0, M.MAV_PARAM_TYPE_REAL32))
    assert link.params.get("ALT_P") == pytest.approx(before * 2.0)


def test_a_parameter_list_request_for_another_system_gets_no_values(link):
    gcs = Gcs(link)
    assert gcs.send(gcs.mav.param_request_list_encode(OTHER, 1)) == []
    assert len(of_type(gcs.send(gcs.mav.param_request_list_encode(0, 0)), "PARAM_VALUE")) \
        == len(link.params)


def test_a_mission_upload_for_another_system_is_not_started(link):
    gcs = Gcs(link)
    assert gcs.send(gcs.mav.mission_count_encode(OTHER, 1, 2, 0)) == []
    (request,) = of_type(gcs.send(gcs.mav.mission_count_encode(OWN, 1, 2, 0)),
                         "MISSION_REQUEST_INT")
    assert request.seq == 0


def test_sticks_for_another_system_are_not_taken(fc, link):
    gcs = Gcs(link)
    gcs.send(gcs.mav.manual_control_encode(OTHER, 0, 0, 900, 0, 0))
    assert fc.sticks is None
    gcs.send(gcs.mav.manual_control_encode(OWN, 0, 0, 900, 0, 0))
    assert fc.sticks is not None


def test_with_signing_an_unsigned_command_for_another_system_is_not_refused_aloud(fc):
    """Vehicle 3's business: no DENIED ack and no "signing required" text from vehicle 2
    (a ground station would take them for vehicle 3's answer)."""
    link = GcsLink(fc, sysid=OWN, clock=Clock(), destinations=(),
                   signing=OutgoingSigning(Signing(bytes(range(32))), 0,
                                           unix_clock=lambda: 1.7e9))
    gcs = Gcs(link)
    feed(fc, 1)
    frame = gcs.mav.command_long_encode(OTHER, 1, M.MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                        1, 21196, 0, 0, 0, 0, 0)
    out = link.handle_datagram(frame.pack(gcs.mav), gcs.address) + link.periodic(1000.0)
    assert [m.get_type() for m, _ in gcs.decode(out)
            if m.get_type() in ("COMMAND_ACK", "STATUSTEXT")] == []
    assert not fc.commander.armed and link.stats.unsigned_refused == 0
