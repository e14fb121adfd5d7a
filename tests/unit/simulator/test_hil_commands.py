"""The plant server's fault commands, in process: MAV_CMD_INJECT_FAILURE (420) and the
project's fault extension, MAV_CMD_USER_1 (31010), sent as the locked flight controller
would send them (no socket; what the server sends back is captured)."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadbase.fault_wire import fault_extension_params
from quadbase.faults import WindGust
from quadbase.mav_commands import FAULT_EXTENSION_CMD
from simulator.build import build_plant
from simulator.hil_server import ServerConfig, build_server

FC = ("127.0.0.1", 14998)
GUST = WindGust(amplitude_m_s=8.0, from_direction_deg=270.0, duration_s=4.0)


class Plant:
    """A server locked onto `FC` that has sent its first sample."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []  # no socket: the datagrams sent are captured
        self.server = server = build_server(build_plant(noise_free=True),
                                            ServerConfig(port=0), send=self.sent.append)
        self._send(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))
        server.start(time.perf_counter())
        self.sent.clear()

    def _send(self, msg) -> None:
        data = bytes(msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))
        self.server.handle_datagram(data, FC)

    def command(self, command: int, params) -> tuple[list[int], str]:
        """Send COMMAND_LONG ``command``: the results of its acks and the texts sent."""
        self._send(mavlink.MAVLink_command_long_message(1, 200, command, 0, *params))
        parser = mavlink.MAVLink(None)
        msgs = [m for d in self.sent for m in parser.parse_buffer(d) or []]
        self.sent.clear()
        acks = [m.result for m in msgs if m.get_type() == "COMMAND_ACK"
                and m.command == command]
        return acks, "".join(m.text for m in msgs if m.get_type() == "STATUSTEXT")


def test_the_extension_number_is_mavlinks_first_general_user_command():
    assert FAULT_EXTENSION_CMD == mavlink.MAV_CMD_USER_1 == 31010
    assert mavlink.enums["MAV_CMD"][FAULT_EXTENSION_CMD].name == "MAV_CMD_USER_1"


def test_a_gust_on_mav_cmd_user_1_blows_and_is_acknowledged():
    p = Plant()
    acks, text = p.command(31010, fault_extension_params(GUST))
    assert acks == [mavlink.MAV_RESULT_ACCEPTED]
    assert text == ("Fault injected: gust amplitude_m_s=8.0 from_direction_deg=270.0 "
                    "duration_s=4.0 down_m_s=0.0 shape=1-cos")
    assert p.server.stats.faults_injected == 1
    p.server.plant.advance(2.0)  # the 1-cos gust peaks at half its duration
    wind = p.server.plant.wind
    assert wind is not None
    assert wind.wind_ned_m_s[1] == pytest.approx(8.0, abs=0.1)  # the air moves east


def test_clear_all_on_mav_cmd_user_1_ends_the_gust():
    p = Plant()
    p.command(31010, fault_extension_params(GUST))
    p.server.plant.advance(1.0)
    acks, text = p.command(31010, (2, 0, 0, 0, 0, 0, 0))
    assert acks == [mavlink.MAV_RESULT_ACCEPTED]
    assert text == "Fault injected: clear target=all index=None"
    p.server.plant.advance(1.0)
    wind = p.server.plant.wind
    assert wind is not None and max(abs(v) for v in wind.wind_ned_m_s) < 1e-9


def test_the_old_number_31000_is_an_unsupported_command_that_changes_nothing():
    p = Plant()
    acks, text = p.command(31000, fault_extension_params(GUST))
    assert acks == [mavlink.MAV_RESULT_UNSUPPORTED] and text == ""
    assert p.server.stats.faults_injected == 0
    assert p.server.plant.wind is None  # still air: no gust was added
