"""The MAVLink 2 wire frame and its checksum, for the hand-built hot-path messages.

Both lockstep processes frame their hot-path HIL messages by hand (~1 us instead of
pymavlink's ~5 us) and check incoming frames themselves; this is the one place that
knows the frame layout (MAVLink 2 spec: magic 0xFD, payload length, incompatibility and
compatibility flags, sequence, system and component id, a 24-bit message id, the payload
without trailing zero bytes, then CRC-16/MCRF4XX over everything after the magic plus the
message's CRC_EXTRA byte).
"""

from __future__ import annotations

import struct

from pymavlink.generator import mavcrc

__all__ = [
    "HEADER_LEN",
    "MAGIC_V2",
    "MIN_FRAME_LEN",
    "crc16",
    "frame_v2",
]

MAGIC_V2 = 0xFD
HEADER_LEN = 10  # magic, len, incompat, compat, seq, sysid, compid, msgid (3 bytes)
MIN_FRAME_LEN = HEADER_LEN + 2  # + CRC



def _crc16_slow(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/MCRF4XX (poly 0x1021 reflected, init 0xFFFF), byte by byte (the MAVLink
    spec's ``crc_accumulate``), for when pymavlink has no compiled CRC."""
    for b in data:
        tmp = (b ^ crc) & 0xFF
        tmp = (tmp ^ (tmp << 4)) & 0xFF
        crc = (crc >> 8) ^ (tmp << 8) ^ (tmp << 3) ^ (tmp >> 4)
    return crc


crc16 = mavcrc.mcrf4xx or _crc16_slow
"""CRC-16/MCRF4XX of a byte string (pymavlink's compiled one when it has it)."""
_CRC = struct.Struct("<H")


def frame_v2(msg_id: int, crc_extra: int, payload: bytes, seq: int, sysid: int,
             compid: int) -> bytes:
    """One unsigned MAVLink 2 frame: header, payload without trailing zeros, CRC.

    Byte for byte what pymavlink's ``pack`` produces for the same message, sequence and
    ids (MAVLink 2 trims trailing zero bytes of the payload, keeping at least one).
    """
    body = payload.rstrip(b"\0") or b"\0"
    core = bytes((len(body), 0, 0, seq, sysid, compid,
                  msg_id & 0xFF, (msg_id >> 8) & 0xFF, msg_id >> 16)) + body
    return b"\xfd" + core + _CRC.pack(crc16(core + bytes((crc_extra,))))
