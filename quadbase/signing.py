"""MAVLink 2 message signing: keys, signature checks, the replay rule, the unsigned gate.

Pure: no sockets, no clock (the time is passed in, seconds since the Unix epoch), no
pymavlink; frames are the raw bytes of one MAVLink 2 message. The ground-station link
(`firmware_py.gcs_link`) checks every frame it receives with one :class:`Signing` shared
by all its sockets and signs what it sends with the same key.

The MAVLink signing semantics (the MAVLink 2 message signing specification, as
pymavlink, ArduPilot and PX4 implement it):

- A signed frame has bit 0 (MAVLINK_IFLAG_SIGNED) of its ``incompat_flags`` set and ends
  in a 13-byte block: link id (1 byte), time stamp (48-bit little-endian, units of
  10 us since 2015-01-01 00:00 UTC), signature (6 bytes). The signature is the first 6
  bytes of SHA-256(secret key + the frame from its magic byte to the CRC + link id +
  time stamp); the key is 32 bytes.
- Keys: MAVProxy's ``signing setup`` and ``signing key PASSPHRASE`` use
  SHA-256(passphrase) as the key, and so does :func:`parse_key`, so a MAVProxy user
  types the same passphrase; 64 hexadecimal digits are taken as the key itself.
- Replay rule, per stream (link id, system id, component id of the sender): a time
  stamp must be strictly greater than the last accepted one of its stream; a stream not
  seen before is accepted only if its time stamp is at most one minute behind the link's
  time stamp, which is the larger of the local clock and the newest accepted time
  stamp (and of the last one we sent).

Two choices go beyond pymavlink's own ``check_signature``, which keeps the streams per
parser and records a frame's time stamp before it compares the signature:

- the state is one per flight controller, not one per parser (the link has one parser
  per sender address, so a state per parser would let a frame recorded on one UDP port
  be replayed from another port or address);
- a stream's time stamp (and the link's) moves only after the signature verified: a
  forged frame with a huge time stamp would otherwise lock the real peer out.

The time stamps are not kept over a restart of the flight controller, so a frame
recorded in the last minute before a start can be replayed once after it (ArduPilot
keeps its time stamp in storage; this SITL keeps none).
"""

from __future__ import annotations

import enum
import hashlib
import hmac
import math
import re
import struct
from collections.abc import Mapping
from pathlib import Path

__all__ = [
    "EPOCH_2015_UNIX_S", "KEY_ENV", "KEY_LEN", "NEW_STREAM_WINDOW", "READ_ONLY_COMMANDS",
    "READ_ONLY_MESSAGES", "SIGNATURE_BLOCK_LEN", "Signing", "SigningKeyError", "Verdict",
    "key_from_passphrase", "load_key", "parse_key", "sign_frame", "signature_block",
    "timestamp_from_unix",
]

KEY_LEN = 32
"""Bytes in a MAVLink signing key."""
SIGNATURE_BLOCK_LEN = 13
"""Link id (1) + time stamp (6) + signature (6) bytes at the end of a signed frame."""
EPOCH_2015_UNIX_S = 1_420_070_400
"""2015-01-01 00:00:00 UTC in seconds since the Unix epoch: zero of the time stamps."""
NEW_STREAM_WINDOW = 6_000_000
"""How far [10 us] a new stream's time stamp may lag the link's: one minute."""
KEY_ENV = "QUADSITL_SIGNING_KEY"
"""Environment variable with a passphrase (or 64 hex digits) when no key file is given."""
_TIMESTAMP_MAX = (1 << 48) - 1
_SIGNED_FLAG = 0x01  # MAVLINK_IFLAG_SIGNED
_V2_MAGIC = 0xFD
_V2_OVERHEAD = 12  # header 10 + CRC 2
_HEX_KEY = re.compile(r"[0-9a-fA-F]{64}")

READ_ONLY_MESSAGES = frozenset({
    "HEARTBEAT", "PING", "TIMESYNC", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ",
    "REQUEST_DATA_STREAM", "MISSION_REQUEST_LIST", "MISSION_REQUEST", "MISSION_REQUEST_INT",
    "MISSION_REQUEST_PARTIAL_LIST", "FILE_TRANSFER_PROTOCOL",
})
"""Messages an unsigned peer may send when unsigned peers get read-only service: they
ask for telemetry, parameters or the mission, or change only what the asker itself is
sent (REQUEST_DATA_STREAM). MAVFTP is here because every request is refused (there is no
file system). An unsigned HEARTBEAT makes the peer a telemetry destination but does not
count as a ground station for the datalink-loss failsafe."""
READ_ONLY_COMMANDS = frozenset({
    510,  # MAV_CMD_GET_MESSAGE_INTERVAL
    511,  # MAV_CMD_SET_MESSAGE_INTERVAL (the rates towards the asker only)
    512,  # MAV_CMD_REQUEST_MESSAGE
    519,  # MAV_CMD_REQUEST_PROTOCOL_VERSION
    520,  # MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES
})
"""COMMAND_LONG/COMMAND_INT commands that count as read-only requests (above)."""


class SigningKeyError(ValueError):
    """A key or passphrase that cannot be used (empty, unreadable file, wrong length)."""


class Verdict(enum.Enum):
    """What :meth:`Signing.check` made of one frame."""

    UNSIGNED = "unsigned"  # no signature (or MAVLink 1), or no key to check it with
    SIGNED = "signed"  # the signature verified and the time stamp is fresh
    BAD_SIGNATURE = "bad signature"  # wrong key, tampered, or a malformed signature block
    REPLAYED = "replayed"  # not newer than the last accepted of its stream
    TOO_OLD = "too old"  # a new stream more than a minute behind the link's time


# --------------------------------------------------------------------------- keys
def key_from_passphrase(passphrase: str) -> bytes:
    """The 32-byte key of ``passphrase``: SHA-256 of its UTF-8 bytes (MAVProxy's rule;
    MAVProxy takes ASCII passphrases only, which encode the same)."""
    return hashlib.sha256(passphrase.encode("utf-8")).digest()


def parse_key(text: str) -> bytes:
    """A key from ``text``: 64 hex digits are the key itself, anything else is a
    passphrase. Surrounding white space (a file's newline) is ignored.

    Raises
    ------
    SigningKeyError
        ``text`` is empty or white space only.
    """
    value = text.strip()
    if not value:
        raise SigningKeyError("signing key: empty (give a passphrase or 64 hex digits)")
    if _HEX_KEY.fullmatch(value):
        return bytes.fromhex(value)
    return key_from_passphrase(value)


def load_key(path: str | Path | None, environ: Mapping[str, str]) -> tuple[bytes, str] | None:
    """The signing key and where it came from: the file ``path`` (its first line) if
    given, else the :data:`KEY_ENV` variable of ``environ`` if set, else None (off).

    Raises
    ------
    SigningKeyError
        The file cannot be read or holds no key, or the variable is set but empty.
    """
    if path is not None:
        try:
            lines = Path(path).read_text(encoding="utf-8").splitlines()
        except (OSError, UnicodeDecodeError) as exc:
            reason = getattr(exc, "strerror", None) or exc
            raise SigningKeyError(f"signing key file {path}: {reason}") from None
        try:
            return parse_key(lines[0] if lines else ""), f"file {path}"
        except SigningKeyError:
            raise SigningKeyError(f"signing key file {path}: empty first line (a "
                                  "passphrase or 64 hex digits)") from None
    if KEY_ENV in environ:
        try:
            return parse_key(environ[KEY_ENV]), f"${KEY_ENV}"
        except SigningKeyError:
            raise SigningKeyError(f"${KEY_ENV} is set but empty") from None
    return None


def _check_key(key: bytes) -> bytes:
    if not isinstance(key, (bytes, bytearray)) or len(key) != KEY_LEN:
        raise SigningKeyError(f"key: {KEY_LEN} bytes, got {key!r:.40}")
    return bytes(key)


# --------------------------------------------------------------------------- frames
def timestamp_from_unix(unix_s: float) -> int:
    """Seconds since the Unix epoch -> a signing time stamp [10 us since 2015] (0 for
    times before 2015)."""
    if not math.isfinite(unix_s):
        raise ValueError(f"unix_s: must be finite, got {unix_s!r}")
    return min(max(int((unix_s - EPOCH_2015_UNIX_S) * 100_000), 0), _TIMESTAMP_MAX)


def signature_block(key: bytes, frame: bytes, link_id: int, timestamp: int) -> bytes:
    """The 13-byte block that signs ``frame`` (magic byte to CRC, signed flag set)."""
    if not 0 <= link_id <= 255:
        raise ValueError(f"link_id: 0..255, got {link_id!r}")
    if not 0 <= timestamp <= _TIMESTAMP_MAX:
        raise ValueError(f"timestamp: 0..2^48-1 [10 us], got {timestamp!r}")
    head = bytes((link_id,)) + struct.pack("<Q", timestamp)[:6]
    digest = hashlib.sha256(_check_key(key) + bytes(frame) + head).digest()
    return head + digest[:6]


def sign_frame(key: bytes, frame: bytes, link_id: int, timestamp: int) -> bytes:
    """``frame`` (magic byte to CRC, signed flag already set, as the CRC covers it) with
    its signature block appended."""
    if len(frame) < _V2_OVERHEAD or frame[0] != _V2_MAGIC or not frame[2] & _SIGNED_FLAG:
        raise ValueError("frame: a MAVLink 2 frame with the signed flag set")
    return bytes(frame) + signature_block(key, frame, link_id, timestamp)


def _signed_parts(frame: bytes) -> tuple[tuple[int, int, int], int] | None:
    """((link id, system, component), time stamp) of a well-formed signed MAVLink 2
    frame, None for an unsigned frame; raises ValueError for a malformed signed one."""
    if len(frame) < 3 or frame[0] != _V2_MAGIC or not frame[2] & _SIGNED_FLAG:
        return None
    if len(frame) != _V2_OVERHEAD + frame[1] + SIGNATURE_BLOCK_LEN:
        raise ValueError("signed frame of the wrong length")
    block = frame[-SIGNATURE_BLOCK_LEN:]
    timestamp = int.from_bytes(block[1:7], "little")
    return (block[0], frame[5], frame[6]), timestamp


# --------------------------------------------------------------------------- state
class Signing:
    """The signing state of one flight controller (all its ground-station sockets).

    Parameters
    ----------
    key : bytes or None
        The 32-byte secret key; None: signing off (everything passes, nothing is signed).
    unsigned_read_only : bool
        With a key: unsigned peers still get read-only service (telemetry, parameters,
        the requests of :data:`READ_ONLY_MESSAGES` and :data:`READ_ONLY_COMMANDS`);
        False: they get nothing but the telemetry sent to the configured destinations.

    Attributes
    ----------
    timestamp : int
        The link's time stamp [10 us since 2015]: the larger of the clock at the last
        check, the newest accepted time stamp and the last one handed out for sending.
    streams : dict
        (link id, system, component) -> the last accepted time stamp of that stream.
    """

    def __init__(self, key: bytes | None = None, unsigned_read_only: bool = True) -> None:
        self.key = None if key is None else _check_key(key)
        self.unsigned_read_only = bool(unsigned_read_only)
        self.timestamp = 0
        self.streams: dict[tuple[int, int, int], int] = {}

    @property
    def enabled(self) -> bool:
        """A key is set: signed frames are checked, unsigned ones gated, output signed."""
        return self.key is not None

    def set_key(self, key: bytes | None, initial_timestamp: int = 0) -> None:
        """Change the key (None: signing off); the link's time stamp becomes at least
        ``initial_timestamp`` [10 us since 2015] (SETUP_SIGNING's). Streams stay: a
        frame older than what was accepted under the old key stays a replay."""
        self.key = None if key is None else _check_key(key)
        if 0 <= initial_timestamp <= _TIMESTAMP_MAX:
            self.timestamp = max(self.timestamp, int(initial_timestamp))

    def check(self, frame: bytes, now_unix_s: float) -> Verdict:
        """Check one received frame at ``now_unix_s`` [s since the Unix epoch].

        Only a frame whose signature verified and whose time stamp is fresh moves its
        stream's time stamp (and the link's, when it is ahead of the clock); a frame
        that does not verify changes nothing.
        """
        if self.key is None:
            return Verdict.UNSIGNED
        try:
            parts = _signed_parts(frame)
        except ValueError:
            return Verdict.BAD_SIGNATURE
        if parts is None:
            return Verdict.UNSIGNED
        stream, stamp = parts
        body = bytes(frame[:-SIGNATURE_BLOCK_LEN])
        expected = signature_block(self.key, body, stream[0], stamp)
        if not hmac.compare_digest(expected, bytes(frame[-SIGNATURE_BLOCK_LEN:])):
            return Verdict.BAD_SIGNATURE
        self.timestamp = max(self.timestamp, timestamp_from_unix(now_unix_s))
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            return Verdict.REPLAYED
        if last is None and stamp + NEW_STREAM_WINDOW < self.timestamp:
            return Verdict.TOO_OLD
        self.streams[stream] = stamp
        self.timestamp = max(self.timestamp, stamp)
        return Verdict.SIGNED

    def outgoing_timestamp(self, now_unix_s: float) -> int:
        """The time stamp for the next frame we send [10 us since 2015]: strictly
        greater than the last one handed out, and at least the link's time and the
        clock's."""
        self.timestamp = min(max(self.timestamp + 1, timestamp_from_unix(now_unix_s)),
                             _TIMESTAMP_MAX)
        return self.timestamp

    def admits(self, verdict: Verdict, msg_type: str, command: int | None = None) -> bool:
        """Whether a frame with ``verdict`` may be acted on: everything when signing is
        off or the frame is validly signed; an unsigned one only if it is a read-only
        request (``command`` for COMMAND_LONG/INT) and unsigned peers get read-only
        service; a bad or replayed one never."""
        if self.key is None or verdict is Verdict.SIGNED:
            return True
        if verdict is not Verdict.UNSIGNED or not self.unsigned_read_only:
            return False
        if msg_type in ("COMMAND_LONG", "COMMAND_INT"):
            return command in READ_ONLY_COMMANDS
        return msg_type in READ_ONLY_MESSAGES
