"""Building blocks of the ground-station link: per-destination packers, counters, home.

Shared by :mod:`firmware_py.gcs_link` and the parts it is built from (telemetry,
commands, services, inputs): constants of the wire, the ``(bytes, address)`` output
type, one :class:`Destination` per address we send to, :class:`LinkStats`,
:class:`Home`, :class:`OutgoingSigning` (how a link signs what it sends) and
:class:`LinkSession`, the part every other part answers through (our ids, the peers, the
``send`` function, the tap, the status texts).
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.signing import Signing

from .commander import Severity
from .home import Home

__all__ = [
    "DEFAULT_DESTINATIONS", "DEFAULT_RATES_HZ", "OFF_BY_DEFAULT", "Address", "Destination",
    "Handler", "Home", "LinkSession",
    "LinkStats", "OutgoingSigning", "Output", "Send", "clip", "cm_or_unknown",
]

Address = Hashable
Output = tuple[bytes, Address]
Send = Callable[[bytes, Address], Any]
"""``send(data, address)``: puts one packet on the wire (a socket's ``sendto``, a test's
list)."""
Handler = Callable[[Any, "Destination", float], list[Output]]
"""``handler(msg, peer, now)``: a part's answer to one message from ``peer`` at wall time
``now`` [s] (the packets to send)."""
M = mavlink

DEFAULT_DESTINATIONS: tuple[Address, ...] = (("127.0.0.1", 14550), ("127.0.0.1", 14540))
FIRMWARE_VERSION = (0, 1, 0)
FORCE_MAGIC = 21196
INT16_MAX = 32767
UINT16_MAX = 65535
EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius; flat-earth offsets near home
MAX_RATE_HZ = 100.0
REPEAT_TEXT_S = 1.0
"""The same refusal text at most once per this much wall time [s]."""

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
    193: 1.0,  # EKF_STATUS_REPORT (ArduPilot's dialect), as ArduCopter's EXTRA3 default
    M.MAVLINK_MSG_ID_MISSION_CURRENT: 1.0,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: 2.0,  # ArduCopter's EXTENDED_STATUS group
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: 1.0,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: 10.0,  # the online estimates in turn: ~3.3 Hz each
}
"""Default stream rates [Hz] per message id (SET_MESSAGE_INTERVAL 0 returns to these)."""

OFF_BY_DEFAULT: frozenset[int] = frozenset({
    M.MAVLINK_MSG_ID_RAW_IMU,  # ArduCopter's RAW_SENSORS group (REQUEST_DATA_STREAM)
    M.MAVLINK_MSG_ID_HIGHRES_IMU,  # PX4's IMU message, by SET_MESSAGE_INTERVAL only
})
"""Streams that are off until a peer asks for them (REQUEST_DATA_STREAM of their group,
SET_MESSAGE_INTERVAL; interval 0, "the default", turns them off again): the IMU, which a
ground station records for identification at tens of hertz."""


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

    ``intervals_s`` [s] (None: off) start at :data:`DEFAULT_RATES_HZ` (and off for
    :data:`OFF_BY_DEFAULT`); ``next_due`` is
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
        self.intervals_s.update(dict.fromkeys(OFF_BY_DEFAULT))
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


class LinkSession:
    """Who we are and whom we talk to: the part of a ground-station link that every other
    part answers through.

    Owns our MAVLink ids, one :class:`Destination` per address (the configured ones and
    the peers heard from), the ``send`` function, the ``tap``, the signing of what
    leaves, and the queue of STATUSTEXTs for everyone. Nothing here reads the flight
    controller.

    Parameters
    ----------
    sysid, compid : int
        Our system and component id.
    stats : LinkStats
        The link's counters (``not_for_us`` is counted here).
    destinations : iterable of address
        Always sent telemetry, besides the peers heard from.
    send : Send, optional
        Called for every packet :meth:`emit` is given (None: the caller sends them).
    tap : callable, optional
        ``tap(data)`` gets one copy of every reply and broadcast (see
        :class:`~firmware_py.gcs_link.GcsLink`); settable.
    signing : OutgoingSigning
        How every packet is signed.
    """

    def __init__(self, sysid: int, compid: int, stats: LinkStats,
                 destinations: Iterable[Address], send: Send | None,
                 tap: Callable[[bytes], Any] | None, signing: OutgoingSigning) -> None:
        self.sysid, self.compid = sysid, compid
        self.stats = stats
        self.send = send
        self.tap = tap
        self.signing = signing
        self._dests: dict[Address, Destination] = {}
        for address in destinations:
            self._dests[address] = Destination(address, sysid, compid, permanent=True,
                                               signing=signing)
        self._texts: deque[tuple[int, str, bool]] = deque(maxlen=64)
        self._text_id = 0
        self._refusal_texted: dict[str, float] = {}  # text -> when last sent [s, wall]

    # ------------------------------------------------------------------ peers
    def destination(self, address: Address, permanent: bool = False) -> Destination:
        """The destination of ``address`` (made on first use)."""
        dest = self._dests.get(address)
        if dest is None:
            dest = Destination(address, self.sysid, self.compid, permanent, self.signing)
            self._dests[address] = dest
        return dest

    def destinations(self) -> list[Destination]:
        """Every destination now (a copy: safe to change the table meanwhile)."""
        return list(self._dests.values())

    def interval_table(self, address: Address) -> dict[int, float | None]:
        """Stream intervals [s] (None: off) towards ``address``, by message id."""
        return dict(self._dests[address].intervals_s)

    def expire(self, now: float, timeout_s: float) -> None:
        """Forget the peers (not the configured destinations) silent for ``timeout_s``."""
        for address, dest in list(self._dests.items()):
            if not dest.permanent and now - dest.last_seen > timeout_s:
                del self._dests[address]

    def send_soon(self, msg_id: int) -> None:
        """Stream ``msg_id`` to everyone at the next look at the streams."""
        for dest in self._dests.values():
            dest.next_due.pop(msg_id, None)

    def streams_due(self, now: float, build: Callable[[int], Any]) -> list[Output]:
        """The streamed messages due at ``now`` [s], each built once by ``build(msg_id)``
        (None: nothing to send) and packed for every destination it is due to."""
        out: list[Output] = []
        built: dict[int, Any] = {}
        for dest in list(self._dests.values()):
            for msg_id in dest.due(now):
                if msg_id not in built:
                    built[msg_id] = build(msg_id)
                if built[msg_id] is not None:
                    out.append((dest.pack(built[msg_id]), dest.address))
        return out

    def targets_me(self, system: int, component: int | None = None) -> bool:
        """A message for our system (and component; 0 is broadcast); else counted."""
        ok = system in (0, self.sysid) and (component is None or component in (0, self.compid))
        if not ok:
            self.stats.not_for_us += 1
        return ok

    # ------------------------------------------------------------------ packets
    def emit(self, out: list[Output]) -> list[Output]:
        """Hand ``out`` to ``send`` (if any) and return it."""
        if self.send is not None:
            for data, address in out:
                self.send(data, address)
        return out

    def reply(self, peer: Destination, msg: Any) -> Output:
        """``msg`` packed for ``peer`` (and tapped)."""
        data = peer.pack(msg)
        if self.tap is not None:
            self.tap(data)
        return data, peer.address

    def broadcast(self, msg: Any, tap: bool = True) -> list[Output]:
        """``msg`` packed for every destination (one packing tapped, unless ``tap`` is
        False)."""
        out = [(d.pack(msg), d.address) for d in list(self._dests.values())]
        if tap and out and self.tap is not None:
            self.tap(out[0][0])
        return out

    # ------------------------------------------------------------------ status texts
    def statustext(self, severity: int, text: str, tap: bool = True) -> None:
        """Queue a STATUSTEXT for everyone (sent by the next :meth:`flush_texts`)."""
        self._texts.append((int(severity), str(text), tap))

    def flush_texts(self) -> list[Output]:
        """The queued STATUSTEXTs, packed for everyone."""
        out: list[Output] = []
        while self._texts:
            severity, text, tap = self._texts.popleft()
            for chunk in self.text_chunks(severity, text):
                out.extend(self.broadcast(chunk, tap))
        return out

    def texts_now(self, severity: int, text: str) -> list[Output]:
        """Queue ``text`` and flush the queue at once."""
        self.statustext(severity, text)
        return self.flush_texts()

    def refusal_text(self, text: str, now: float) -> list[Output]:
        """``text`` as a WARNING STATUSTEXT, the same one at most once per
        :data:`REPEAT_TEXT_S` of wall time ``now`` [s]."""
        last = self._refusal_texted.get(text)
        if last is not None and now - last < REPEAT_TEXT_S:
            return []
        if len(self._refusal_texted) > 64:
            self._refusal_texted.clear()
        self._refusal_texted[text] = now
        return self.texts_now(Severity.WARNING, text)

    def text_chunks(self, severity: int, text: str) -> list[Any]:
        """STATUSTEXT messages for ``text``: one, or 50-character chunks with one id."""
        data = text.encode("ascii", errors="replace")
        if len(data) <= 50:
            return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
        self._text_id = self._text_id % 65535 + 1
        pieces = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(pieces[-1]) == 50:
            pieces.append(b"")
        return [mavlink.MAVLink_statustext_message(severity, p, self._text_id, k)
                for k, p in enumerate(pieces)]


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


def clip(v: Any, lo: Any, hi: Any) -> Any:
    """``v`` limited to [lo, hi]."""
    return lo if v < lo else (hi if v > hi else v)


def cm_or_unknown(metres: float) -> int:
    """Metres (or m/s) as uint16 centimetres; UINT16_MAX when unknown or too large."""
    return UINT16_MAX if not math.isfinite(metres) else clip(round(metres * 100), 0,
                                                                UINT16_MAX - 1)

