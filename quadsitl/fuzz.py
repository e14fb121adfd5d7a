"""Datagram fuzzer for the stack's UDP ports (robustness tests and ``bench/fuzz.py``).

:class:`DatagramFuzzer` makes a reproducible stream of hostile datagrams from a seed:

- ``random``: random bytes (0-300 of them), sometimes starting with a MAVLink magic byte;
- ``truncated``: a valid MAVLink 2 frame cut short;
- ``bitflip``: a valid frame with 1-8 bits flipped;
- ``bad_crc``: a valid frame whose checksum is wrong;
- ``unknown_id``: a well-formed MAVLink 2 frame of a message id no dialect defines;
- ``mavlink1``: a valid MAVLink 1 frame (message ids < 256);
- ``mixed``: several frames of both versions, some broken, in one datagram;
- ``signed``: a MAVLink 2 frame with the signed flag and a garbage signature;
- ``valid``: a valid frame of a random common-dialect message with random field values
  (NaN, inf and extreme numbers included). Messages that may legitimately change what
  the vehicle does (commands, modes, parameters, sticks, set-points, HIL data) are
  addressed to another system id, which the vehicle must ignore;
- ``oversized``: 1 500 to 65 507 bytes (the largest UDP payload), mostly a valid frame
  followed by garbage.

Frames carry system id 77 (a stranger) unless told otherwise. Nothing here sends: the
caller owns the socket (:func:`flood` is the small helper that does).
"""

from __future__ import annotations

import math
import random
import socket
import struct
from collections.abc import Iterable, Iterator
from typing import Any

from pymavlink.dialects.v10 import common as mavlink1
from pymavlink.dialects.v20 import common as mavlink

from quadbase.mavlink_frame import crc16

__all__ = ["KINDS", "DatagramFuzzer", "flood"]

KINDS = ("random", "truncated", "bitflip", "bad_crc", "unknown_id", "mavlink1", "mixed",
         "signed", "valid", "oversized")
_WEIGHTS = (14, 12, 14, 10, 8, 8, 6, 6, 20, 2)

MAX_UDP_PAYLOAD = 65507
STRANGER_SYSID = 77
OTHER_TARGET = 201
"""The system id that addressed messages go to: not the vehicle's, not broadcast (0)."""

# Messages that may legitimately change what a vehicle does when addressed to it: the
# fuzzer sends them to another system (OTHER_TARGET), or, without a target field, not at
# all (their effect would be a real command, not a robustness failure).
_ADDRESSED = {
    mavlink.MAVLINK_MSG_ID_COMMAND_LONG, mavlink.MAVLINK_MSG_ID_COMMAND_INT,
    mavlink.MAVLINK_MSG_ID_SET_MODE, mavlink.MAVLINK_MSG_ID_PARAM_SET,
    mavlink.MAVLINK_MSG_ID_MANUAL_CONTROL, mavlink.MAVLINK_MSG_ID_RC_CHANNELS_OVERRIDE,
    mavlink.MAVLINK_MSG_ID_SET_ATTITUDE_TARGET,
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_LOCAL_NED,
    mavlink.MAVLINK_MSG_ID_SET_POSITION_TARGET_GLOBAL_INT,
    mavlink.MAVLINK_MSG_ID_SET_HOME_POSITION, mavlink.MAVLINK_MSG_ID_SET_GPS_GLOBAL_ORIGIN,
    mavlink.MAVLINK_MSG_ID_MISSION_COUNT, mavlink.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
    mavlink.MAVLINK_MSG_ID_MISSION_ITEM_INT, mavlink.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
    mavlink.MAVLINK_MSG_ID_PARAM_EXT_SET, mavlink.MAVLINK_MSG_ID_FILE_TRANSFER_PROTOCOL,
}
_TARGET_FIELDS = ("target_system", "target")

_INT_RANGES = {
    "uint8_t": (0, 0xFF), "int8_t": (-0x80, 0x7F), "uint16_t": (0, 0xFFFF),
    "int16_t": (-0x8000, 0x7FFF), "uint32_t": (0, 0xFFFFFFFF),
    "int32_t": (-0x80000000, 0x7FFFFFFF), "uint64_t": (0, 0xFFFFFFFFFFFFFFFF),
    "int64_t": (-0x8000000000000000, 0x7FFFFFFFFFFFFFFF),
}
_ODD_FLOATS = (math.nan, math.inf, -math.inf, 0.0, -0.0, 1e38, -1e38, 1e-45, 3.4e38)


def raw_frame_v2(msg_id: int, payload: bytes, crc_extra: int, *, seq: int = 0,
                 sysid: int = STRANGER_SYSID, compid: int = 1, incompat: int = 0) -> bytes:
    """A MAVLink 2 frame with the payload as given (not trimmed, unlike
    :func:`quadbase.mavlink_frame.frame_v2`) and any incompatibility flags (no signature
    bytes even if ``incompat`` says signed): a hostile peer's frame."""
    header = struct.pack("<BBBBBB", len(payload), incompat, 0, seq & 0xFF, sysid, compid)
    header += struct.pack("<I", msg_id)[:3]
    crc = crc16(header + payload + bytes((crc_extra,)))
    return b"\xfd" + header + payload + struct.pack("<H", crc)


class DatagramFuzzer:
    """A reproducible stream of hostile datagrams.

    Parameters
    ----------
    seed : int
        Random seed: the same seed gives the same datagrams.
    sysid : int
        System id the fuzzer's frames claim (a stranger by default).
    kinds : sequence of str, optional
        Restrict the stream to these kinds (see :data:`KINDS`).
    """

    def __init__(self, seed: int = 0, *, sysid: int = STRANGER_SYSID,
                 kinds: tuple[str, ...] | None = None) -> None:
        unknown = set(kinds or ()) - set(KINDS)
        if unknown:
            raise ValueError(f"unknown fuzz kinds {sorted(unknown)}; known: {', '.join(KINDS)}")
        self.rng = random.Random(seed)
        self.sysid = sysid
        self._kinds = tuple(kinds) if kinds else KINDS
        self._weights = tuple(_WEIGHTS[KINDS.index(k)] for k in self._kinds)
        self._seq = 0
        self._mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._mav1 = mavlink1.MAVLink(None, srcSystem=sysid, srcComponent=1)
        self._classes_v1 = sorted((cls for cls in mavlink1.mavlink_map.values()
                                   if cls.id not in _ADDRESSED or _has_target(cls)),
                                  key=lambda c: c.id)
        self._classes = [cls for cls in mavlink.mavlink_map.values()
                         if cls.id not in _ADDRESSED or _has_target(cls)]
        self._classes.sort(key=lambda c: c.id)
        self.counts = dict.fromkeys(self._kinds, 0)

    def __iter__(self) -> Iterator[bytes]:
        while True:
            yield self.next()[1]

    def next(self) -> tuple[str, bytes]:
        """The next ``(kind, datagram)``."""
        kind = self.rng.choices(self._kinds, self._weights)[0]
        self.counts[kind] += 1
        return kind, getattr(self, "_" + kind)()

    # Valid material ----------------------------------------------------------------
    def valid_frame(self) -> bytes:
        """A valid MAVLink 2 frame of a random common message with random fields."""
        cls = self.rng.choice(self._classes)
        return self._pack(cls)

    def _pack(self, cls: Any, wire_v1: bool = False) -> bytes:
        lengths = dict(zip(cls.ordered_fieldnames, cls.array_lengths))  # wire order
        args = [self._value(cls, name, ftype, lengths[name])
                for name, ftype in zip(cls.fieldnames, cls.fieldtypes)]
        try:
            msg = cls(*args)
        except TypeError:  # some constructors take their char fields as bytes
            args = [a.encode() if isinstance(a, str) else a for a in args]
            msg = cls(*args)
        mav = self._mav1 if wire_v1 else self._mav
        self._seq = (self._seq + 1) & 0xFF
        mav.seq = self._seq
        return msg.pack(mav)

    def _value(self, cls: Any, name: str, ftype: str, n: int) -> Any:
        if name in _TARGET_FIELDS and cls.id in _ADDRESSED:
            return OTHER_TARGET
        if ftype == "char":
            k = n or 1
            return "".join(chr(self.rng.randint(32, 126)) for _ in range(self.rng.randint(0, k)))
        one = self._float if ftype in ("float", "double") else self._int
        if n:
            return [one(ftype) for _ in range(n)]
        return one(ftype)

    def _float(self, _ftype: str) -> float:
        r = self.rng.random()
        if r < 0.25:
            return self.rng.choice(_ODD_FLOATS)
        return self.rng.uniform(-1e4, 1e4) if r < 0.9 else self.rng.uniform(-1.0, 1.0)

    def _int(self, ftype: str) -> int:
        lo, hi = _INT_RANGES[ftype]
        r = self.rng.random()
        if r < 0.3:
            return self.rng.choice((lo, hi, 0))
        return self.rng.randint(lo, hi)

    # Kinds -------------------------------------------------------------------------
    def _random(self) -> bytes:
        data = bytearray(self.rng.randbytes(self.rng.randint(0, 300)))
        if data and self.rng.random() < 0.5:
            data[0] = self.rng.choice((0xFD, 0xFE))
        return bytes(data)

    def _truncated(self) -> bytes:
        frame = self.valid_frame()
        return frame[: self.rng.randint(0, len(frame) - 1)]

    def _bitflip(self) -> bytes:
        frame = bytearray(self.valid_frame())
        for _ in range(self.rng.randint(1, 8)):
            bit = self.rng.randrange(len(frame) * 8)
            frame[bit // 8] ^= 1 << (bit % 8)
        return bytes(frame)

    def _bad_crc(self) -> bytes:
        frame = bytearray(self.valid_frame())
        frame[-1 - self.rng.randint(0, 1)] ^= self.rng.randint(1, 255)
        return bytes(frame)

    def _unknown_id(self) -> bytes:
        while True:
            msg_id = self.rng.randint(0, 0xFFFFFF)
            if msg_id not in mavlink.mavlink_map:
                break
        payload = self.rng.randbytes(self.rng.randint(1, 255))
        return raw_frame_v2(msg_id, payload, self.rng.randint(0, 255), seq=self._seq,
                        sysid=self.sysid)

    def _mavlink1(self) -> bytes:
        return self._pack(self.rng.choice(self._classes_v1), wire_v1=True)

    def _mixed(self) -> bytes:
        parts = []
        for _ in range(self.rng.randint(2, 6)):
            kind = self.rng.choice(("valid", "mavlink1", "truncated", "bad_crc", "random"))
            parts.append(getattr(self, "_" + kind)())
        return b"".join(parts)[:MAX_UDP_PAYLOAD]

    def _signed(self) -> bytes:
        frame = bytearray(self.valid_frame())
        frame[2] |= 0x01  # MAVLINK_IFLAG_SIGNED; the checksum now covers a changed header
        return bytes(frame) + self.rng.randbytes(13)

    def _valid(self) -> bytes:
        return self.valid_frame()

    def _oversized(self) -> bytes:
        size = self.rng.randint(1500, MAX_UDP_PAYLOAD)
        head = self.valid_frame() if self.rng.random() < 0.7 else b""
        return head + self.rng.randbytes(size - len(head))


def _has_target(cls: Any) -> bool:
    return any(f in cls.fieldnames for f in _TARGET_FIELDS)


def flood(address: tuple[str, int], datagrams: Iterable[bytes], *,
          sock: socket.socket | None = None) -> int:
    """Send ``datagrams`` to ``address`` as fast as the socket takes them; how many sent.

    A refused send (nobody listening yet, a full buffer) is counted as not sent, never
    raised: the fuzzer must outlive what it attacks.
    """
    own = sock is None
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM) if sock is None else sock
    if own:
        s.bind(("127.0.0.1", 0))
    sent = 0
    try:
        for data in datagrams:
            try:
                s.sendto(data, address)
                sent += 1
            except OSError:
                continue
    finally:
        if own:
            s.close()
    return sent

