"""The fuzzer makes what each kind promises, reproducibly."""

from __future__ import annotations

import pytest
from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink

from quadsitl.fuzz import (
    KINDS,
    MAX_UDP_PAYLOAD,
    OTHER_TARGET,
    DatagramFuzzer,
    raw_frame_v2,
)


def _parse(data: bytes, module=mavlink) -> list:
    mav = module.MAVLink(None)
    mav.robust_parsing = True
    return [m for m in (mav.parse_buffer(data) or []) if m.get_type() != "BAD_DATA"]


def _only(kind: str, n: int = 200, seed: int = 5):
    f = DatagramFuzzer(seed, kinds=(kind,))
    return [f.next()[1] for _ in range(n)]


def test_same_seed_gives_the_same_datagrams():
    a, b = DatagramFuzzer(9), DatagramFuzzer(9)
    assert [a.next() for _ in range(300)] == [b.next() for _ in range(300)]
    assert [a.next() for _ in range(50)] != [DatagramFuzzer(10).next() for _ in range(50)]


def test_every_kind_appears_in_the_mixed_stream():
    f = DatagramFuzzer(1)
    for _ in range(3000):
        f.next()
    assert all(f.counts[k] > 0 for k in KINDS)


def test_valid_frames_parse_with_a_good_checksum():
    for data in _only("valid"):
        msgs = _parse(data)
        assert len(msgs) == 1 and msgs[0].get_srcSystem() == 77


def test_addressed_messages_go_to_another_system():
    seen = 0
    for data in _only("valid", 3000):
        for m in _parse(data):
            if m.get_msgId() in (mavlink.MAVLINK_MSG_ID_COMMAND_LONG,
                                 mavlink.MAVLINK_MSG_ID_PARAM_SET,
                                 mavlink.MAVLINK_MSG_ID_SET_MODE):
                seen += 1
                assert m.target_system == OTHER_TARGET
            if m.get_msgId() == mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL:
                seen += 1
                assert m.target == OTHER_TARGET
    assert seen > 0


@pytest.mark.parametrize("kind", ["bad_crc", "truncated"])
def test_broken_frames_do_not_parse(kind):
    assert all(not _parse(d) for d in _only(kind))


def test_bitflips_change_the_frame():
    f = DatagramFuzzer(3, kinds=("bitflip",))
    clean = DatagramFuzzer(3, kinds=("valid",))
    for _ in range(100):
        assert f.next()[1] != clean.next()[1]


def test_unknown_ids_are_well_framed_but_not_in_the_dialect():
    for data in _only("unknown_id"):
        assert data[0] == 0xFD and len(data) == 12 + data[1]
        msg_id = int.from_bytes(data[7:10], "little")
        assert msg_id not in mavlink.mavlink_map


def test_mavlink1_frames_parse_as_mavlink1():
    for data in _only("mavlink1"):
        assert data[0] == 0xFE
        assert len(_parse(data, mavlink1)) == 1


def test_signed_frames_carry_the_signed_flag_and_13_signature_bytes():
    for data in _only("signed"):
        assert data[0] == 0xFD and data[2] & 0x01
        assert len(data) == 12 + data[1] + 13


def test_oversized_datagrams_fit_udp_but_not_mavlink():
    sizes = [len(d) for d in _only("oversized", 50)]
    assert min(sizes) >= 1500 and max(sizes) <= MAX_UDP_PAYLOAD


def test_raw_frame_v2_matches_pymavlink():
    msg = mavlink.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)
    mav = mavlink.MAVLink(None, srcSystem=77, srcComponent=1)
    mav.seq = 5
    ref = msg.pack(mav)
    payload = ref[10:-2]
    assert raw_frame_v2(0, payload, msg.crc_extra, seq=5, sysid=77, compid=1) == ref


def test_unknown_kind_is_refused():
    with pytest.raises(ValueError, match="unknown fuzz kinds"):
        DatagramFuzzer(kinds=("nonsense",))
