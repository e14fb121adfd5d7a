"""The ``px4`` personality of the ground-station link: PX4's mode encoding both ways,
checked against pymavlink's own PX4 decoder (what MAVProxy shows), byte-packed integer
parameters, and the mission convention flag."""

from __future__ import annotations

import struct

import pytest
from helpers.gcs_station import Clock, Gcs, feed, of_type, report_fc
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.autopilot_identity import PX4_MODE_OF, AutopilotIdentity, px4_custom_mode
from firmware_py.commander import FlightMode
from firmware_py.fc_args import build_parser
from firmware_py.gcs_link import GcsLink

M = mavlink
PX4 = M.MAV_AUTOPILOT_PX4

EXPECTED_NAME = {  # what a PX4 ground station shows for each of our modes
    FlightMode.STABILIZE: "STABILIZED", FlightMode.ALT_HOLD: "ALTCTL",
    FlightMode.LOITER: "POSCTL", FlightMode.POSHOLD: "POSCTL", FlightMode.GUIDED: "LOITER",
    FlightMode.AUTO: "MISSION", FlightMode.RTL: "RTL", FlightMode.LAND: "LAND",
    FlightMode.TAKEOFF: "TAKEOFF", FlightMode.AUTOTUNE: "ALTCTL",
        FlightMode.SYSTEMID: "ALTCTL",
}
FROM_PX4_NAME = {  # pymavlink's PX4 mode names (MAVProxy's "mode X") -> ours
    "MANUAL": FlightMode.STABILIZE, "STABILIZED": FlightMode.STABILIZE,
    "ALTCTL": FlightMode.ALT_HOLD, "POSCTL": FlightMode.LOITER, "LOITER": FlightMode.GUIDED,
    "OFFBOARD": FlightMode.GUIDED, "MISSION": FlightMode.AUTO, "RTL": FlightMode.RTL,
    "LAND": FlightMode.LAND, "TAKEOFF": FlightMode.TAKEOFF,
    "ACRO": None, "RATTITUDE": None, "RTGS": None, "FOLLOWME": None,
}


@pytest.fixture
def fc():
    return report_fc()


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def link(fc, clock):
    return GcsLink(fc, clock=clock, autopilot=PX4)


@pytest.fixture
def gcs(link):
    return Gcs(link)


def _heartbeat(gcs, link, clock):
    clock.t += 2.0
    return of_type([m for m, _ in gcs.decode(link.periodic(clock.t))], "HEARTBEAT")[0]


# Encoding -----------------------------------------------------------------------------
@pytest.mark.parametrize("mode", sorted(PX4_MODE_OF), ids=lambda m: m.name)
def test_each_mode_is_reported_in_px4s_encoding(mode):
    custom = AutopilotIdentity(PX4).custom_mode(mode)
    assert mavutil.interpret_px4_mode(0, custom) == EXPECTED_NAME[mode]


def test_px4_custom_mode_puts_main_and_sub_mode_in_the_upper_bytes():
    assert px4_custom_mode(4, 4) == 0x04040000  # AUTO.MISSION
    assert px4_custom_mode(2) == 0x00020000  # ALTCTL


def test_the_heartbeat_says_px4_and_names_the_start_up_mode(fc, link, gcs, clock):
    hb = _heartbeat(gcs, link, clock)
    assert hb.autopilot == PX4
    assert fc.commander.mode is FlightMode.ALT_HOLD
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "ALTCTL"


# Decoding -----------------------------------------------------------------------------
@pytest.mark.parametrize("name", sorted(mavutil.px4_map))
def test_every_px4_mode_pymavlink_knows_is_understood_or_refused(name):
    base, main, sub = mavutil.px4_map[name]
    assert AutopilotIdentity(PX4).decode_mode(main, sub) is FROM_PX4_NAME[name]


@pytest.mark.parametrize("name", ["STABILIZED", "MANUAL", "ALTCTL", "OFFBOARD", "LOITER"])
def test_do_set_mode_as_mavproxy_sends_it_round_trips(fc, link, gcs, clock, name):
    """MAVProxy's ``mode NAME`` with a PX4 heartbeat: DO_SET_MODE with pymavlink's
    (base mode, main mode, sub-mode); the heartbeat then shows the name asked for
    (MANUAL shows STABILIZED, the mode it selects here)."""
    base, main, sub = mavutil.px4_map[name]
    (ack,) = of_type(gcs.command(M.MAV_CMD_DO_SET_MODE, base, main, sub), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert fc.commander.mode is FROM_PX4_NAME[name]
    hb = _heartbeat(gcs, link, clock)
    shown = mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode)
    assert shown == ("STABILIZED" if name == "MANUAL" else name)


def test_set_mode_carries_px4s_encoding_in_custom_mode(fc, link, gcs, clock):
    msg = gcs.mav.set_mode_encode(1, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, px4_custom_mode(6))
    (ack,) = of_type(gcs.send(msg), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED and fc.commander.mode is FlightMode.GUIDED
    hb = _heartbeat(gcs, link, clock)
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "OFFBOARD"


def test_offboard_is_forgotten_once_the_vehicle_leaves_guided(fc, link, gcs, clock):
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    gcs.command(M.MAV_CMD_DO_SET_MODE, flags, 6, 0)  # OFFBOARD
    gcs.command(M.MAV_CMD_DO_SET_MODE, flags, 2, 0)  # ALTCTL
    _heartbeat(gcs, link, clock)
    gcs.command(M.MAV_CMD_DO_SET_MODE, flags, 4, 3)  # AUTO.LOITER (Hold)
    hb = _heartbeat(gcs, link, clock)
    assert fc.commander.mode is FlightMode.GUIDED
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "LOITER"


@pytest.mark.parametrize(("main", "sub"), [(5, 0), (4, 1), (4, 8), (9, 0)])
def test_px4_modes_without_an_equivalent_are_unsupported(gcs, main, sub):
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    (ack,) = of_type(gcs.command(M.MAV_CMD_DO_SET_MODE, flags, main, sub), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_UNSUPPORTED


def test_arducopter_numbers_mean_px4_modes_on_a_px4_link(fc, gcs):
    """ArduCopter's 6 (RTL) is PX4's OFFBOARD: a PX4 link reads only PX4's numbers."""
    flags = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
    of_type(gcs.command(M.MAV_CMD_DO_SET_MODE, flags, 6), "COMMAND_ACK")
    assert fc.commander.mode is FlightMode.GUIDED


def test_takeoff_is_reported_as_auto_takeoff(fc, link, gcs, clock):
    feed(fc, 1)
    gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    (ack,) = of_type(gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, 3.0), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    feed(fc, 10, t0_us=2_000_000)
    hb = _heartbeat(gcs, link, clock)
    assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "TAKEOFF"


@pytest.mark.parametrize("autopilot", [PX4, M.MAV_AUTOPILOT_ARDUPILOTMEGA])
def test_a_finished_take_off_holds_as_the_personality_does(autopilot):
    """PX4 ends AUTO.TAKEOFF in Hold (AUTO.LOITER, pymavlink's "LOITER": our GUIDED);
    ArduCopter, taking off from ALT_HOLD, ends in LOITER (5). Flown, in lockstep."""
    from helpers.flying_vehicle import Flight

    f = Flight()
    clock = Clock()
    link = GcsLink(f.fc, clock=clock, autopilot=autopilot)
    gcs = Gcs(link)
    f.run(8.0)  # the estimator converges
    of_type(gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1), "COMMAND_ACK")
    (ack,) = of_type(gcs.command(M.MAV_CMD_NAV_TAKEOFF, *[0.0] * 6, 3.0), "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    f.run(8.0)
    assert abs(f.altitude_m - 3.0) < 0.1
    hb = _heartbeat(gcs, link, clock)
    if autopilot == PX4:
        assert f.fc.commander.mode is FlightMode.GUIDED
        assert mavutil.interpret_px4_mode(hb.base_mode, hb.custom_mode) == "LOITER"
    else:
        assert f.fc.commander.mode is FlightMode.LOITER and hb.custom_mode == 5


# Parameters, capabilities, missions ---------------------------------------------------
def test_integer_parameters_are_byte_packed(gcs):
    (v,) = of_type(gcs.send(gcs.mav.param_request_read_encode(1, 1, b"SYSID_THISMAV", -1)),
                   "PARAM_VALUE")
    assert v.param_type == M.MAV_PARAM_TYPE_INT32
    assert struct.unpack("<i", struct.pack("<f", v.param_value))[0] == 1


def test_autopilot_version_announces_bytewise_parameters(gcs):
    out = gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_AUTOPILOT_VERSION)
    (version,) = of_type(out, "AUTOPILOT_VERSION")
    assert version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
    assert not version.capabilities & M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST


@pytest.mark.parametrize(("autopilot", "home_first"), [
    (M.MAV_AUTOPILOT_ARDUPILOTMEGA, True), (PX4, False), (M.MAV_AUTOPILOT_GENERIC, False)])
def test_the_mission_convention_follows_the_personality(fc, clock, autopilot, home_first):
    assert GcsLink(fc, clock=clock, autopilot=autopilot).mission_home_is_item_0 is home_first


def test_the_process_accepts_the_px4_personality():
    assert build_parser().parse_args(["--autopilot", "px4"]).autopilot == "px4"


def test_an_unknown_autopilot_type_is_refused(fc):
    with pytest.raises(ValueError, match="autopilot"):
        GcsLink(fc, autopilot=M.MAV_AUTOPILOT_INVALID)
