"""The shared command numbers are the MAVLink dialect's."""

from pymavlink.dialects.v20 import common as mavlink

from quadbase import mav_commands


def test_command_numbers_are_the_dialects():
    assert mav_commands.MAV_CMD_INJECT_FAILURE == mavlink.MAV_CMD_INJECT_FAILURE
    assert mav_commands.FAULT_EXTENSION_CMD == mavlink.MAV_CMD_USER_1
