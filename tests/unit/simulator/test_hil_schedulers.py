"""The plant server's lockstep scheduler, in process: the test hands it the datagrams a
flight controller would send (no socket; what it sends is captured)."""

from __future__ import annotations

import time

import pytest
from pymavlink.dialects.v20 import common as mavlink

from simulator.build import build_plant
from simulator.hil_server import ServerConfig, build_server

PERIOD_US = 4000  # 250 Hz
FC = ("127.0.0.1", 14999)


class Bench:
    """A lockstep server that has sent its first sample to `FC`."""

    def __init__(self) -> None:
        self.sent: list[bytes] = []  # no socket: the datagrams sent are captured
        self.server = server = build_server(build_plant(noise_free=True),
                                            ServerConfig(port=0), send=self.sent.append)
        server.handle_datagram(
            self._pack(mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3)), FC)
        server.start(time.perf_counter())
        self.sent.clear()

    def _pack(self, msg) -> bytes:
        return bytes(msg.pack(mavlink.MAVLink(None, srcSystem=1, srcComponent=1)))

    def reply(self, time_usec: int, command: float = 0.6, lockstep: bool = True) -> None:
        msg = mavlink.MAVLink_hil_actuator_controls_message(
            time_usec, [command] * 4 + [0.0] * 12, 128, int(lockstep))
        self.server.handle_datagram(self._pack(msg), FC)

    def samples(self) -> list[int]:
        """time_usec of the HIL_SENSORs sent since the last call."""
        parser = mavlink.MAVLink(None)
        out = [m.time_usec for d in self.sent for m in parser.parse_buffer(d)
               if m.get_type() == "HIL_SENSOR"]
        self.sent.clear()
        return out


def test_each_fresh_reply_advances_the_plant_one_sensor_period_and_sends_the_next():
    b = Bench()
    for k in range(5):
        b.reply(k * PERIOD_US)
    assert b.samples() == [k * PERIOD_US for k in range(1, 6)]
    assert b.server.plant.time_s == pytest.approx(5 * PERIOD_US * 1e-6)
    assert b.server.stats.replies == 5 and b.server.stats.stale_replies == 0


def test_a_reply_to_an_older_sample_keeps_its_commands_but_does_not_advance():
    b = Bench()
    b.reply(0)
    b.reply(PERIOD_US)
    assert b.samples() == [PERIOD_US, 2 * PERIOD_US]
    b.reply(PERIOD_US, command=0.75)  # the second sample again (a resend's late twin)
    assert b.samples() == []
    assert b.server.stats.stale_replies == 1 and b.server.scheduler.commands == (0.75,) * 4
    b.reply(2 * PERIOD_US)
    assert b.samples() == [3 * PERIOD_US]


def test_a_reply_without_the_lockstep_flag_paces_with_the_wall_clock_until_it_returns():
    b = Bench()
    b.reply(0)
    assert b.server.lockstep_active
    b.reply(PERIOD_US, lockstep=False)  # an FC on its own clock: it does not advance
    assert not b.server.lockstep_active and b.samples() == [PERIOD_US]
    assert b.server.stats.fc_lockstep_flag is False
    b.reply(PERIOD_US)  # the flag is back: lockstep on this reply
    assert b.server.lockstep_active and b.server.stats.fc_lockstep_flag is True
    assert b.samples() == [2 * PERIOD_US]
