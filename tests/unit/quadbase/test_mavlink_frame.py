"""The hand-built MAVLink 2 frame is byte for byte pymavlink's, its CRC the spec's."""

from __future__ import annotations

import random

import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadbase import mavlink_frame
from quadbase.mavlink_frame import crc16, frame_v2


def test_crc_is_mcrf4xx_check_value():
    assert crc16(b"123456789") == 0x6F91  # CRC-16/MCRF4XX check value


def test_the_pure_python_crc_fallback_is_mavlinks_crc():
    from pymavlink.generator import mavcrc

    rng = random.Random(3)
    for n in (0, 1, 9, 64, 255):
        data = bytes(rng.randrange(256) for _ in range(n))
        assert mavlink_frame._crc16_slow(data) == mavcrc.x25crc_slow(data).crc


@pytest.mark.parametrize("seq,sysid,compid", [(0, 1, 1), (5, 77, 200), (255, 255, 0)])
def test_frame_matches_pymavlink_pack(seq, sysid, compid):
    # a heartbeat ends in non-zero bytes; an ATTITUDE with zero rates has a trailing run
    # of zeros that MAVLink 2 trims
    for msg in (mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3),
                mavlink.MAVLink_attitude_message(1234, 0.1, -0.2, 0.3, 0.0, 0.0, 0.0)):
        mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        mav.seq = seq
        ref = msg.pack(mav)
        payload = msg.unpacker.pack(*(getattr(msg, f) for f in msg.ordered_fieldnames))
        assert frame_v2(msg.id, msg.crc_extra, payload, seq, sysid, compid) == ref
