"""Building blocks of the ground-station link: per-destination packers, counters, home.

Shared by :mod:`firmware_py.gcs_link` and the modules it is split into (telemetry,
commands, parameters, inputs): constants of the wire, the ``(bytes, address)`` output
type, one :class:`Destination` per address we send to, :class:`LinkStats`,
:class:`Home` and :class:`OutgoingSigning` (how a link signs what it sends).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.signing import Signing

__all__ = [
    "DEFAULT_DESTINATIONS", "DEFAULT_RATES_HZ", "Address", "Destination", "Home", "LinkStats",
    "OutgoingSigning", "Output", "clip", "cm_or_unknown",
]

Address = Hashable
Output = tuple[bytes, Address]
M = mavlink

DEFAULT_DESTINATIONS: tuple[Address, ...] = (("127.0.0.1", 14550), ("127.0.0.1", 14540))
FIRMWARE_VERSION = (0, 1, 0)
FORCE_MAGIC = 21196
INT16_MAX = 32767
UINT16_MAX = 65535
EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius; flat-earth offsets near home
MAX_RATE_HZ = 100.0

DEFAULT_RATES_HZ: dict[int, float] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: 1.0,
    M.MAVLINK_MSG_ID_SYS_STATUS: 1.0,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: 1.0,
    M.MAVLINK_MSG_ID_ATTITUDE: 20.0,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: 10.0,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: 5.0,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 5.0,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: 2.0,
    M.MAVLINK_MSG_ID_VFR_HUD: 4.0,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: 2.0,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: 0.5,
    M.MAVLINK_MSG_ID_HOME_POSITION: 0.5,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: 5.0,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: 5.0,
}
"""Default stream rates [Hz] per message id (SET_MESSAGE_INTERVAL 0 returns to these)."""


class _Capture:
    """File-like sink for a pymavlink ``MAVLink`` object: keeps the last packet."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class OutgoingSigning:
    """How one link signs what it sends: the shared :class:`~quadbase.signing.Signing`
    state (its key, None: unsigned), this link's MAVLink link id (0..255) and the clock
    of the time stamps (seconds since the Unix epoch, default ``time.time``)."""

    def __init__(self, state: Signing, link_id: int = 0,
                 unix_clock: Callable[[], float] | None = None) -> None:
        if isinstance(link_id, bool) or not isinstance(link_id, int) or not 0 <= link_id <= 255:
            raise ValueError(f"link_id: an int in 0..255, got {link_id!r}")
        self.state = state
        self.link_id = link_id
        self.unix_clock = unix_clock or time.time

    def prepare(self, mav: Any) -> None:
        """Set up pymavlink ``mav`` to sign its next packet (or not, without a key),
        with a time stamp above every one handed out before, on any link."""
        signing, key = mav.signing, self.state.key
        if key is None:
            signing.sign_outgoing = False
            return
        signing.secret_key, signing.link_id, signing.sign_outgoing = key, self.link_id, True
        signing.timestamp = self.state.outgoing_timestamp(self.unix_clock())


class Destination:
    """One address we send to: its packer, its stream schedule and what we know of it.

    ``intervals_s`` [s] (None: off) start at :data:`DEFAULT_RATES_HZ`; ``next_due`` is
    on the clock of whoever schedules the streams; ``sysid``/``compid`` are the peer's
    ids as last heard (0 before). With ``signing``, every packet is signed (the parser
    does not check signatures: the link does, see `quadbase.signing`).
    """

    def __init__(self, address: Address, sysid: int, compid: int, permanent: bool,
                 signing: OutgoingSigning | None = None) -> None:
        self.address = address
        self.permanent = permanent
        self.signing = signing
        self._cap = _Capture()
        self.mav = mavlink.MAVLink(self._cap, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser.robust_parsing = True
        self.intervals_s: dict[int, float | None] = {
            k: 1.0 / v for k, v in DEFAULT_RATES_HZ.items()}
        self.next_due: dict[int, float] = {}
        self.last_seen = -math.inf
        self.sysid = 0
        self.compid = 0

    def pack(self, msg: Any) -> bytes:
        if self.signing is not None:
            self.signing.prepare(self.mav)
        self.mav.send(msg)
        return self._cap.data

    def due(self, now: float) -> list[int]:
        """Ids of the streams due at ``now`` [s], each rescheduled one interval on (or
        from ``now`` when it fell a whole interval behind: no bursts after a stall)."""
        due = []
        for msg_id, interval in self.intervals_s.items():
            if interval is None:
                continue
            next_due = self.next_due.get(msg_id)
            if next_due is not None and now < next_due:
                continue
            if next_due is None or now - next_due >= interval:  # first, or a stall
                self.next_due[msg_id] = now + interval
            else:
                self.next_due[msg_id] = next_due + interval
            due.append(msg_id)
        return due


@dataclass
class LinkStats:
    """Counters of what the link dropped or corrected."""

    received: int = 0
    malformed: int = 0
    not_for_us: int = 0
    duplicate_commands: int = 0
    sticks_clamped: int = 0
    sticks_refused: int = 0
    params_refused: int = 0
    telemetry_skipped: int = 0
    signed: int = 0  # validly signed frames (signing on)
    unsigned_refused: int = 0  # unsigned frames that were not read-only requests
    bad_signature: int = 0  # signed with another key, tampered or malformed: dropped
    replayed: int = 0  # old time stamp (a replay, or a new stream over a minute old)


@dataclass(frozen=True)
class Home:
    """Home position: where the vehicle armed (or first had a GPS fix).

    ``ref_altitude_m`` is the estimator altitude that corresponds to ``alt_amsl_m``
    (the commander's ground reference at the time).
    """

    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    ref_altitude_m: float


def clip(v: Any, lo: Any, hi: Any) -> Any:
    """``v`` limited to [lo, hi]."""
    return lo if v < lo else (hi if v > hi else v)


def cm_or_unknown(metres: float) -> int:
    """Metres (or m/s) as uint16 centimetres; UINT16_MAX when unknown or too large."""
    return UINT16_MAX if not math.isfinite(metres) else clip(round(metres * 100), 0,
                                                                UINT16_MAX - 1)

