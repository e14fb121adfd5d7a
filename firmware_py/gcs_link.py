"""The flight controller's ground-station side of MAVLink: telemetry, commands, parameters.

:class:`GcsLink` is transport-agnostic: the shell hands it what arrived
(:meth:`GcsLink.handle` for a parsed message, :meth:`GcsLink.handle_datagram` for raw
bytes) and calls :meth:`GcsLink.periodic` with the wall clock; both return
``(bytes, address)`` pairs to send (and call the optional ``send(bytes, address)``).
Telemetry goes to every peer heard from in the last ``peer_timeout_s`` and to the
configured destinations (127.0.0.1:14550 for QGroundControl/MAVProxy, :14540 for
MAVSDK). Replies (COMMAND_ACK, PARAM_VALUE of a read, MISSION_*) go to the requester;
STATUSTEXT and PARAM_VALUE after a change go to everyone. One pymavlink
``MAVLink`` object per destination packs MAVLink 2 (common dialect), so each peer sees
its own consecutive sequence numbers. Streams and timeouts run on the wall clock
passed in, never on sensor time (a lockstep run at 25x real time keeps 1 Hz heartbeats).

Autopilot type (``HEARTBEAT.autopilot``): default ``MAV_AUTOPILOT_ARDUPILOTMEGA``,
``MAV_AUTOPILOT_GENERIC`` selectable. Why:

- Our mode numbers are ArduCopter's (STABILIZE 0, ALT_HOLD 2, GUIDED 4, LAND 9).
  pymavlink/MAVProxy name modes with the ArduCopter map for any non-PX4 quadrotor, so
  for MAVProxy both types are the same.
- MAVSDK decides from the heartbeat (read in its source): ArduPilot -> ArduPilot mode
  encoding (``DO_SET_MODE`` param2 = ArduCopter number, i.e. ours; ``takeoff()``
  selects GUIDED, then sends ``NAV_TAKEOFF`` with its own takeoff altitude in param7;
  no PING). Anything else -> PX4 encoding (param2 = PX4 main mode, param3 sub mode) and
  heartbeat ``custom_mode`` decoded as PX4's, so with GENERIC MAVSDK shows no flight
  mode and its mode calls send PX4 numbers. Seen with MAVSDK-Python 4.1.0 against this
  link: on connect REQUEST_MESSAGE AUTOPILOT_VERSION and HOME_POSITION and
  SET_MESSAGE_INTERVAL EXTENDED_SYS_STATE 1 Hz (both types); ``arm()`` ARM_DISARM 1;
  ``takeoff()`` DO_SET_MODE 4 then NAV_TAKEOFF param7 = 2 m (ArduPilot) or a plain
  NAV_TAKEOFF param7 = 2 m, unused params NaN, and PINGs (GENERIC); ``land()``
  NAV_LAND. Older MAVSDK sources first ask a non-ArduPilot vehicle for PX4 OFFBOARD (6)
  and read ``MIS_TAKEOFF_ALT`` (a parameter we have). With GENERIC this link
  therefore also accepts the PX4 encoding where it is unambiguous (6 OFFBOARD ->
  GUIDED, 7 STABILIZED and 1 MANUAL -> STABILIZE, AUTO with sub-mode TAKEOFF/LAND), at
  the price that ArduCopter's RTL (6) means GUIDED there.
- Integer parameters: MAVSDK C-casts them into the float field for ArduPilot and
  byte-packs them for everything else (QGroundControl is believed to do the same);
  MAVProxy byte-packs only for PX4. With ArduPilot all agree (cast); with GENERIC
  MAVSDK and MAVProxy disagree. ``param_encoding`` overrides ("cast" or "bytewise";
  default: cast for ArduPilot, bytewise, the MAVLink standard, for GENERIC);
  AUTOPILOT_VERSION announces it (``PARAM_ENCODE_C_CAST`` + ``PARAM_FLOAT``, or
  ``PARAM_ENCODE_BYTEWISE``).
- QGroundControl offers no mode, takeoff or guided UI for a generic autopilot; with
  ArduPilot it should load its ArduCopter support, which uses our mode numbers (not
  tried here; it may warn about our version and the ArduPilot parameters it lacks).
- MAVProxy tries MAVFTP for parameters first (and waits 11 s for it): every
  FILE_TRANSFER_PROTOCOL request gets a NAK at once, so tools fall back to
  PARAM_REQUEST_LIST without the wait. Nothing else ArduPilot-specific is assumed
  (REQUEST_DATA_STREAM, which ArduPilot GCSs use for rates, is honoured).

Commands: COMMAND_LONG and COMMAND_INT (``MAV_CMD_*``): COMPONENT_ARM_DISARM (param1
1/0, param2 21196 = force), NAV_TAKEOFF (param7 / z = height above home in m, i.e.
above the ground reference at arming, as ArduPilot reads it; NaN = ``MIS_TAKEOFF_ALT``;
COMMAND_INT in a global AMSL frame is converted with the home altitude), NAV_LAND,
DO_SET_MODE (param1 base mode with CUSTOM_MODE_ENABLED, param2 custom mode),
REQUEST_MESSAGE, SET_MESSAGE_INTERVAL, GET_MESSAGE_INTERVAL,
REQUEST_AUTOPILOT_CAPABILITIES; anything else is acked UNSUPPORTED. Acks carry the
sender's sysid/compid. A state-changing command repeated by the same sender with the
same parameters within ``command_repeat_window_s`` after it was accepted, while the
vehicle's state and mode are unchanged, gets the same ack and is not run again
(refused commands and requests for messages are simply run again: they changed
nothing, and a retransmission means the answer was lost). A command for another
system or component gets no answer; target 0 is broadcast. Refusals also go out as
STATUSTEXT with the reason.

Sticks: MANUAL_CONTROL (x pitch forward = nose down, y roll right, z throttle
0..1000, r yaw; INT16_MAX = axis unused) and RC_CHANNELS_OVERRIDE (channels 1-4 in
AETR order, PWM 1000-2000; 0 and 65535 leave a channel unchanged; pitch is ArduPilot's
convention, low PWM = stick forward = nose down) -> ``fc.set_sticks``. Out-of-range
values are clamped and counted. :meth:`GcsLink.rc_lost` tells when sticks stopped for
``COM_RC_LOSS_T`` of wall time (the commander's ``rc_lost`` input is not wired here).

Nothing that arrives makes :meth:`GcsLink.handle` raise: bad messages are counted in
:attr:`GcsLink.stats` and dropped.
"""

from __future__ import annotations

import math
import struct
import time
from collections import deque
from collections.abc import Callable, Hashable, Iterable
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from .commander import FlightMode, MavResult, Severity, VehicleState
from .loop import Sticks
from .messages import GpsSample
from .params import LinkParams, ParamTable, ParamType, UnknownParameterError

__all__ = ["DEFAULT_DESTINATIONS", "DEFAULT_RATES_HZ", "GcsLink", "Home", "LinkStats"]

Address = Hashable
Output = tuple[bytes, Address]
M = mavlink

DEFAULT_DESTINATIONS: tuple[Address, ...] = (("127.0.0.1", 14550), ("127.0.0.1", 14540))
FIRMWARE_VERSION = (0, 1, 0)
FORCE_MAGIC = 21196
_INT16_MAX = 32767
_UINT16_MAX = 65535
_EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial radius; flat-earth offsets near home
_MAX_RATE_HZ = 100.0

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
}
"""Default stream rates [Hz] per message id (SET_MESSAGE_INTERVAL 0 returns to these)."""

_DATA_STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,
                                        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                        M.MAVLINK_MSG_ID_GPS_RAW_INT),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,),
}
"""REQUEST_DATA_STREAM groups (ArduPilot's grouping, for what we produce)."""

_STATEFUL_COMMANDS = frozenset({
    M.MAV_CMD_COMPONENT_ARM_DISARM, M.MAV_CMD_NAV_TAKEOFF, M.MAV_CMD_NAV_LAND,
    M.MAV_CMD_DO_SET_MODE,
})
_PX4_MAIN_MODES = {1: FlightMode.STABILIZE, 2: FlightMode.ALT_HOLD, 6: FlightMode.GUIDED,
                   7: FlightMode.STABILIZE}
_PX4_AUTO_SUB_MODES = {2: FlightMode.TAKEOFF, 6: FlightMode.LAND}
_INT_TYPES = {int(ParamType.INT8): "<b", int(ParamType.UINT8): "<B",
              int(ParamType.INT16): "<h", int(ParamType.UINT16): "<H",
              int(ParamType.INT32): "<i", int(ParamType.UINT32): "<I"}
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_FILE_NOT_FOUND = 10
_FTP_SESSION_OPS = (1, 2)  # TerminateSession, ResetSessions: nothing to do, ACK


class _Capture:
    """File-like sink for a pymavlink ``MAVLink`` object: keeps the last packet."""

    __slots__ = ("data",)

    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class _Destination:
    """One address we send to: its packer, its stream schedule and what we know of it."""

    def __init__(self, address: Address, sysid: int, compid: int, permanent: bool) -> None:
        self.address = address
        self.permanent = permanent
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
        self.mav.send(msg)
        return self._cap.data


@dataclass
class LinkStats:
    """Counters of what the link dropped or corrected."""

    received: int = 0
    malformed: int = 0
    not_for_us: int = 0
    duplicate_commands: int = 0
    sticks_clamped: int = 0
    telemetry_skipped: int = 0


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


@dataclass
class _Cached:
    signature: bytes
    expires: float
    snapshot: tuple


class GcsLink:
    """MAVLink ground-station protocol of one flight controller (see module docstring).

    Parameters
    ----------
    fc : FlightController
    params : ParamTable, optional
        Parameter table (default: generated from ``fc``).
    sysid, compid : int
        Our MAVLink system and component id (1..255; component 1 = autopilot). A
        shell restoring a saved table passes its ``SYSID_THISMAV`` here; the table's
        value is set to ``sysid`` (a later change takes effect at the next start).
    clock : callable, optional
        Wall time in seconds (default ``time.monotonic``).
    autopilot : int
        ``MAV_AUTOPILOT_ARDUPILOTMEGA`` (default) or ``MAV_AUTOPILOT_GENERIC``.
    param_encoding : {"cast", "bytewise"}, optional
        How INT32 parameters travel in the float field (default from ``autopilot``).
    destinations : iterable of address
        Always sent telemetry, besides the peers heard from.
    send : callable, optional
        ``send(data, address)``, called for every packet produced (they are also
        returned).
    peer_timeout_s : float
        A peer silent for this long [s, wall] stops getting telemetry.
    command_repeat_window_s : float
        Window [s, wall] in which a repeated command is answered from the cache.

    Notes
    -----
    Not thread-safe: call everything from the shell's one loop. The shell calls
    :meth:`after_cycle` after every ``fc.handle_sensor`` (status texts of that cycle),
    :meth:`periodic` at 50 Hz or more, and passes GPS samples through
    :meth:`handle_gps`.
    """

    def __init__(self, fc: Any, params: ParamTable | None = None, sysid: int = 1,
                 compid: int = 1, clock: Callable[[], float] | None = None,
                 autopilot: int = M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                 param_encoding: str | None = None,
                 destinations: Iterable[Address] = DEFAULT_DESTINATIONS,
                 send: Callable[[bytes, Address], Any] | None = None,
                 peer_timeout_s: float = 10.0, command_repeat_window_s: float = 3.0) -> None:
        for name, value in (("sysid", sysid), ("compid", compid)):
            if isinstance(value, bool) or not isinstance(value, int) or not 1 <= value <= 255:
                raise ValueError(f"{name}: must be an int in 1..255, got {value!r}")
        if autopilot not in (M.MAV_AUTOPILOT_ARDUPILOTMEGA, M.MAV_AUTOPILOT_GENERIC):
            raise ValueError(f"autopilot: MAV_AUTOPILOT_ARDUPILOTMEGA (3) or _GENERIC (0), "
                             f"got {autopilot!r}")
        if param_encoding is None:
            param_encoding = "cast" if autopilot == M.MAV_AUTOPILOT_ARDUPILOTMEGA else "bytewise"
        if param_encoding not in ("cast", "bytewise"):
            raise ValueError(f"param_encoding: 'cast' or 'bytewise', got {param_encoding!r}")
        self.fc = fc
        self.params = params if params is not None else ParamTable.from_flight_controller(fc)
        if "SYSID_THISMAV" in self.params:
            self.params.set("SYSID_THISMAV", sysid)
        self.sysid, self.compid = sysid, compid
        self.autopilot = autopilot
        self.param_encoding = param_encoding
        self._clock = clock or time.monotonic
        self._send = send
        self.peer_timeout_s = peer_timeout_s
        self.command_repeat_window_s = command_repeat_window_s
        self.stats = LinkStats()
        self._dests: dict[Address, _Destination] = {}
        for address in destinations:
            self._dests[address] = _Destination(address, sysid, compid, permanent=True)
        self._texts: deque[tuple[int, str]] = deque(maxlen=64)
        self._text_id = 0
        self._cmd_cache: dict[tuple[int, int, int], _Cached] = {}
        self._last_status: Any = None
        self._was_armed = False
        self._t0_us: int | None = None
        self._gps: GpsSample | None = None
        self.home: Home | None = None
        self._rc_last: float | None = None
        self._rc_reported_lost = False
        self._gcs_last: float | None = None
        self._battery: tuple[float | None, float | None, float | None] = (None, None, None)
        self._handlers = _message_handlers()

    # ------------------------------------------------------------------ public API
    @property
    def link_params(self) -> LinkParams:
        try:
            return self.params.block("link")
        except ValueError:
            return LinkParams()

    @property
    def peers(self) -> dict[Address, tuple[int, int, float]]:
        """Peers heard from: address -> (sysid, compid, last seen [s, wall])."""
        return {a: (d.sysid, d.compid, d.last_seen) for a, d in self._dests.items()
                if d.last_seen > -math.inf}

    def message_intervals(self, address: Address) -> dict[int, float | None]:
        """Stream intervals [s] (None: off) towards one destination, by message id."""
        return dict(self._dests[address].intervals_s)

    def handle(self, msg: Any, sender: Address) -> list[Output]:
        """React to one parsed MAVLink message from ``sender``.

        Never raises on bad input (errors of the ``send`` callback are the caller's).
        """
        try:
            out = self._dispatch(msg, sender)
        except Exception:  # noqa: BLE001 - malformed input must never reach the caller
            self.stats.malformed += 1
            out = []
        return self._emit(out)

    def handle_datagram(self, data: bytes, sender: Address) -> list[Output]:
        """Parse raw bytes from ``sender`` (one parser per sender) and handle them."""
        try:
            parser = self._destination(sender, permanent=False).parser
            msgs = parser.parse_buffer(bytes(data)) or []
        except Exception:  # noqa: BLE001
            self.stats.malformed += 1
            return []
        out: list[Output] = []
        for msg in msgs:
            out.extend(self.handle(msg, sender))
        return out

    def periodic(self, now_wall_s: float | None = None) -> list[Output]:
        """Telemetry due at ``now_wall_s`` [s] (default: the clock), status texts, timeouts."""
        now = self._clock() if now_wall_s is None else now_wall_s
        self.after_cycle()
        self._check_rc(now)
        self._expire_peers(now)
        out = self._flush_texts()
        built: dict[int, Any] = {}
        for dest in list(self._dests.values()):
            for msg_id in self._due(dest, now):
                if msg_id not in built:
                    built[msg_id] = self._build(msg_id)
                if built[msg_id] is not None:
                    out.append((dest.pack(built[msg_id]), dest.address))
        return self._emit(out)

    def after_cycle(self) -> None:
        """Collect the commander's status texts of the last control cycle.

        Call after every ``fc.handle_sensor`` (the flight controller keeps only the last
        cycle's events); :meth:`periodic` calls it too. Also sets home at arming.
        """
        status = getattr(self.fc, "status", None)
        if status is None or status is self._last_status:
            return
        self._last_status = status
        if self._t0_us is None:
            self._t0_us = status.time_us
        for severity, text in status.events:
            self.statustext(int(severity), text)
        if status.armed and not self._was_armed and self._gps is not None:
            self._set_home()
        self._was_armed = status.armed

    def handle_gps(self, sample: GpsSample, forward: bool = True) -> None:
        """A GPS sample: forwarded to ``fc.handle_gps`` and kept for position telemetry.

        The first sample with a healthy GPS sets home.
        """
        rejected = self.fc.intake.health.gps.reject_count
        if forward:
            self.fc.handle_gps(sample)
        status = self.fc.intake.health.gps
        if not status.healthy or status.reject_count > rejected:
            return
        self._gps = sample
        if self.home is None:
            self._set_home()

    def set_battery(self, voltage_v: float | None = None, current_a: float | None = None,
                    remaining: float | None = None) -> None:
        """Battery readings for SYS_STATUS/BATTERY_STATUS (None: unknown; remaining 0..1)."""
        self._battery = (voltage_v, current_a, remaining)

    def statustext(self, severity: int, text: str) -> None:
        """Queue a STATUSTEXT for everyone (sent by the next :meth:`periodic`)."""
        self._texts.append((int(severity), str(text)))

    def rc_lost(self, now_wall_s: float | None = None) -> bool:
        """Sticks were seen and none came for ``COM_RC_LOSS_T`` of wall time."""
        if self._rc_last is None:
            return False
        now = self._clock() if now_wall_s is None else now_wall_s
        return now - self._rc_last > self.link_params.rc_timeout_s

    def gcs_lost(self, now_wall_s: float | None = None) -> bool:
        """A ground station's heartbeat was seen and none came for ``COM_DL_LOSS_T``."""
        if self._gcs_last is None:
            return False
        now = self._clock() if now_wall_s is None else now_wall_s
        return now - self._gcs_last > self.link_params.gcs_timeout_s

    # ------------------------------------------------------------------ plumbing
    def _emit(self, out: list[Output]) -> list[Output]:
        if self._send is not None:
            for data, address in out:
                self._send(data, address)
        return out

    def _destination(self, address: Address, permanent: bool) -> _Destination:
        dest = self._dests.get(address)
        if dest is None:
            dest = _Destination(address, self.sysid, self.compid, permanent)
            self._dests[address] = dest
        return dest

    def _expire_peers(self, now: float) -> None:
        for address, dest in list(self._dests.items()):
            if not dest.permanent and now - dest.last_seen > self.peer_timeout_s:
                del self._dests[address]

    def _due(self, dest: _Destination, now: float) -> list[int]:
        due = []
        for msg_id, interval in dest.intervals_s.items():
            if interval is None:
                continue
            next_due = dest.next_due.get(msg_id)
            if next_due is not None and now < next_due:
                continue
            late = next_due is None or now - next_due >= interval
            dest.next_due[msg_id] = now + interval if late else next_due + interval
            due.append(msg_id)
        return due

    def _broadcast(self, msg: Any) -> list[Output]:
        return [(d.pack(msg), d.address) for d in list(self._dests.values())]

    def _flush_texts(self) -> list[Output]:
        out: list[Output] = []
        while self._texts:
            severity, text = self._texts.popleft()
            for chunk in self._text_chunks(severity, text):
                out.extend(self._broadcast(chunk))
        return out

    def _text_chunks(self, severity: int, text: str) -> list[Any]:
        data = text.encode("ascii", errors="replace")
        if len(data) <= 50:
            return [mavlink.MAVLink_statustext_message(severity, data, 0, 0)]
        self._text_id = self._text_id % 65535 + 1
        pieces = [data[i:i + 50] for i in range(0, len(data), 50)]
        if len(pieces[-1]) == 50:
            pieces.append(b"")
        return [mavlink.MAVLink_statustext_message(severity, p, self._text_id, k)
                for k, p in enumerate(pieces)]

    def _texts_now(self, severity: int, text: str) -> list[Output]:
        self.statustext(severity, text)
        return self._flush_texts()

    def _targets_me(self, system: int, component: int | None = None) -> bool:
        ok = system in (0, self.sysid) and (component is None or component in (0, self.compid))
        if not ok:
            self.stats.not_for_us += 1
        return ok

    # ------------------------------------------------------------------ dispatch
    def _dispatch(self, msg: Any, sender: Address) -> list[Output]:
        msg_type = msg.get_type()
        if msg_type == "BAD_DATA":
            self.stats.malformed += 1
            return []
        src_system, src_component = int(msg.get_srcSystem()), int(msg.get_srcComponent())
        if (src_system, src_component) == (self.sysid, self.compid):
            return []  # our own packets echoed back
        self.stats.received += 1
        now = self._clock()
        peer = self._destination(sender, permanent=False)
        peer.last_seen, peer.sysid, peer.compid = now, src_system, src_component
        handler = self._handlers.get(msg_type)
        return [] if handler is None else handler(self, msg, peer, now)

    def _reply(self, peer: _Destination, msg: Any) -> Output:
        return peer.pack(msg), peer.address

    # ------------------------------------------------------------------ heartbeat etc.
    def _on_heartbeat(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if msg.type == M.MAV_TYPE_GCS:
            self._gcs_last = now
        return []

    def _on_ping(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if msg.target_system != 0 or msg.target_component != 0:
            return []  # a reply to someone's ping, not a request
        return [self._reply(peer, mavlink.MAVLink_ping_message(
            msg.time_usec, msg.seq, peer.sysid, peer.compid))]

    def _on_timesync(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if msg.tc1 != 0:
            return []
        return [self._reply(peer, mavlink.MAVLink_timesync_message(int(now * 1e9), msg.ts1))]

    def _on_ftp(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        """Refuse every MAVFTP request at once (no file system), so tools fall back."""
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        p = list(msg.payload)
        opcode = p[3]
        if opcode in (_FTP_ACK, _FTP_NAK):
            return []
        seq = (p[0] | p[1] << 8) + 1 & 0xFFFF
        reply = [seq & 0xFF, seq >> 8, p[2], _FTP_NAK, 1, opcode, 0, 0, 0, 0, 0, 0,
                 _FTP_ERR_FILE_NOT_FOUND]
        if opcode in _FTP_SESSION_OPS:
            reply[3:5] = [_FTP_ACK, 0]
            reply[12] = 0
        reply += [0] * (251 - len(reply))
        return [self._reply(peer, mavlink.MAVLink_file_transfer_protocol_message(
            0, peer.sysid, peer.compid, reply))]

    # ------------------------------------------------------------------ parameters
    def _param_value(self, name: str) -> Any:
        spec = self.params.spec(name)
        value = self.params.get(name)
        if spec.ptype is ParamType.REAL32 or self.param_encoding == "cast":
            wire = float(value)
        else:
            wire = struct.unpack("<f", struct.pack("<i", int(value)))[0]
        return mavlink.MAVLink_param_value_message(
            name.encode("ascii"), wire, int(spec.ptype), len(self.params),
            self.params.index(name))

    def _decode_param_value(self, raw: float, param_type: int) -> float:
        fmt = _INT_TYPES.get(int(param_type))
        if fmt is None or self.param_encoding == "cast":
            return float(raw)
        data = struct.pack("<f", raw)
        return float(struct.unpack(fmt, data[:struct.calcsize(fmt)])[0])

    @staticmethod
    def _param_name(raw: Any) -> str:
        if isinstance(raw, (bytes, bytearray)):
            raw = bytes(raw).split(b"\x00", 1)[0].decode("ascii", errors="replace")
        return str(raw).strip().upper()

    def _on_param_request_list(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, self._param_value(n)) for n in self.params.names()]

    def _on_param_request_read(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        try:
            if msg.param_index >= 0:
                name = self.params.name_at(int(msg.param_index))
            else:
                name = self._param_name(msg.param_id)
                self.params.index(name)
        except UnknownParameterError as exc:
            return self._texts_now(Severity.WARNING, f"Param read: {exc}")
        return [self._reply(peer, self._param_value(name))]

    def _on_param_set(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        name = self._param_name(msg.param_id)
        value = self._decode_param_value(msg.param_value, msg.param_type)
        ok, reason = self.params.set(name, value, armed=bool(self.fc.commander.armed))
        if not ok:
            out = self._texts_now(Severity.WARNING, f"Param set: {reason}")
            if name in self.params:
                out.append(self._reply(peer, self._param_value(name)))
            return out
        self.params.apply_to(self.fc)
        return self._broadcast(self._param_value(name))

    # ------------------------------------------------------------------ commands
    def _on_command_long(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6, msg.param7)
        return self._command(msg, peer, int(msg.command), p, None, now)

    def _on_command_int(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        p = (msg.param1, msg.param2, msg.param3, msg.param4, float(msg.x), float(msg.y), msg.z)
        return self._command(msg, peer, int(msg.command), p, int(msg.frame), now)

    def _command(self, msg: Any, peer: _Destination, command: int, p: tuple,
                 frame: int | None, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        handler = _COMMANDS.get(command)
        if handler is None:
            return [self._ack(peer, command, MavResult.UNSUPPORTED)]
        key = (peer.sysid, peer.compid, command)
        signature = struct.pack("<7f", *(float(v) for v in p)) + bytes([frame or 0])
        if self._is_repeat(key, signature, now):
            self.stats.duplicate_commands += 1
            return [self._ack(peer, command, MavResult.ACCEPTED)]
        try:
            result, reason, extra = handler(self, p, frame, peer)
        except (ArithmeticError, ValueError, TypeError) as exc:  # e.g. absurd parameters
            result, reason, extra = MavResult.FAILED, f"Command {command} failed: {exc}", ()
        if command in _STATEFUL_COMMANDS:
            self._remember(key, signature, result, now)
        out = [self._ack(peer, command, result)]
        out.extend(self._reply(peer, m) for m in extra)
        if result != MavResult.ACCEPTED and reason and command in _STATEFUL_COMMANDS:
            # (refused requests for messages or rates are not worth a line in the GCS log)
            severity = Severity.CRITICAL if command == M.MAV_CMD_COMPONENT_ARM_DISARM else (
                Severity.WARNING)
            out.extend(self._texts_now(severity, reason))
        return out

    def _vehicle_snapshot(self) -> tuple:
        c = self.fc.commander
        return c.state, c.mode

    def _is_repeat(self, key: tuple[int, int, int], signature: bytes, now: float) -> bool:
        """Same accepted command from the same sender, in the window, nothing changed since.

        Only accepted commands are remembered (a refused one did nothing, so running it
        again is safe and lets a retry succeed); and an entry stops matching once the
        vehicle's state or mode has changed (e.g. an auto-disarm after an accepted arm).
        """
        cached = self._cmd_cache.get(key)
        return (cached is not None and cached.signature == signature and now < cached.expires
                and cached.snapshot == self._vehicle_snapshot())

    def _remember(self, key: tuple[int, int, int], signature: bytes, result: int,
                  now: float) -> None:
        for k in [k for k, v in self._cmd_cache.items() if v.expires <= now]:
            del self._cmd_cache[k]
        if result == MavResult.ACCEPTED:
            self._cmd_cache[key] = _Cached(signature, now + self.command_repeat_window_s,
                                           self._vehicle_snapshot())
        else:
            self._cmd_cache.pop(key, None)

    def _ack(self, peer: _Destination, command: int, result: int) -> Output:
        return self._reply(peer, mavlink.MAVLink_command_ack_message(
            command, int(result), 0, 0, peer.sysid, peer.compid))

    def _cmd_arm_disarm(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        force = abs(p[1] - FORCE_MAGIC) < 0.5
        if p[0] == 1.0:
            r = self.fc.arm(force)
        elif p[0] == 0.0:
            r = self.fc.disarm(force)
        else:
            return MavResult.DENIED, f"Arm/disarm: param1 must be 1 or 0, got {p[0]:g}", ()
        return r.result, r.reason, ()

    def _cmd_takeoff(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        altitude = p[6]
        if math.isnan(altitude):
            altitude = self.fc.commander.params.takeoff_altitude_default_m
        elif frame in (M.MAV_FRAME_GLOBAL, M.MAV_FRAME_GLOBAL_INT):
            if self.home is None:
                return MavResult.DENIED, "Takeoff denied: AMSL altitude but no home yet", ()
            altitude -= self.home.alt_amsl_m
        elif frame not in (None, M.MAV_FRAME_GLOBAL_RELATIVE_ALT,
                           M.MAV_FRAME_GLOBAL_RELATIVE_ALT_INT):
            return MavResult.DENIED, f"Takeoff denied: frame {frame} not supported", ()
        r = self.fc.takeoff(float(altitude))
        return r.result, r.reason, ()

    def _cmd_land(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        r = self.fc.land()
        return r.result, r.reason, ()

    def _cmd_set_mode(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        base, custom, sub = p[0], p[1], p[2]
        if not (math.isfinite(base) and int(base) & M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED):
            return MavResult.DENIED, "Mode change denied: only custom modes are supported", ()
        if not (math.isfinite(custom) and custom == int(custom)):
            return MavResult.DENIED, f"Mode change denied: custom mode {custom!r}", ()
        sub_mode = int(sub) if math.isfinite(sub) else 0
        r = self.fc.set_mode(self._translate_mode(int(custom), sub_mode))
        return r.result, r.reason, ()

    def _translate_mode(self, custom: int, sub: int) -> FlightMode | int:
        """ArduCopter mode number, or (GENERIC only) an unambiguous PX4 one -> our mode."""
        if self.autopilot != M.MAV_AUTOPILOT_GENERIC:
            return custom
        if custom == 4 and sub in _PX4_AUTO_SUB_MODES:
            return _PX4_AUTO_SUB_MODES[sub]
        if FlightMode.parse(custom) is not None:
            return custom
        return _PX4_MAIN_MODES.get(custom, custom)

    def _cmd_request_message(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        if not math.isfinite(p[0]):
            return MavResult.DENIED, "Request message: param1 not a message id", ()
        msg_id = int(p[0])
        if msg_id not in _BUILDERS:
            return MavResult.DENIED, f"Request message: message {msg_id} not available", ()
        msg = self._build(msg_id)
        if msg is None:
            return MavResult.FAILED, "", ()
        return MavResult.ACCEPTED, "", (msg,)

    def _on_set_mode(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        """SET_MODE (deprecated, still sent by some tools): as DO_SET_MODE, acked as such."""
        if not self._targets_me(msg.target_system):
            return []
        p = (float(msg.base_mode), float(msg.custom_mode), 0.0, 0.0, 0.0, 0.0, 0.0)
        result, reason, _ = self._cmd_set_mode(p, None, peer)
        out = [self._ack(peer, M.MAV_CMD_DO_SET_MODE, result)]
        if result != MavResult.ACCEPTED and reason:
            out.extend(self._texts_now(Severity.WARNING, reason))
        return out

    def _cmd_autopilot_capabilities(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        return MavResult.ACCEPTED, "", (self._autopilot_version(),)

    def _cmd_set_message_interval(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        dest = peer
        msg_id, interval_us = p[0], p[1]
        if not (math.isfinite(msg_id) and int(msg_id) in DEFAULT_RATES_HZ):
            return MavResult.DENIED, f"Message interval: message {msg_id:g} not streamed", ()
        msg_id = int(msg_id)
        if interval_us == -1 and msg_id == M.MAVLINK_MSG_ID_HEARTBEAT:
            return MavResult.DENIED, "Message interval: HEARTBEAT cannot be disabled", ()
        if interval_us == -1:
            dest.intervals_s[msg_id] = None
        elif interval_us == 0:
            dest.intervals_s[msg_id] = 1.0 / DEFAULT_RATES_HZ[msg_id]
        elif math.isfinite(interval_us) and interval_us > 0:
            dest.intervals_s[msg_id] = max(interval_us * 1e-6, 1.0 / _MAX_RATE_HZ)
        else:
            return MavResult.DENIED, f"Message interval: {interval_us!r} us", ()
        dest.next_due.pop(msg_id, None)
        return MavResult.ACCEPTED, "", ()

    def _cmd_get_message_interval(self, p: tuple, frame: int | None, peer: _Destination) -> tuple:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        interval = peer.intervals_s.get(msg_id, 0.0)
        interval_us = -1 if interval is None else round(interval * 1e6)
        return MavResult.ACCEPTED, "", (mavlink.MAVLink_message_interval_message(
            max(msg_id, 0), interval_us),)

    # ------------------------------------------------------------------ streams
    def _on_request_data_stream(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        stream = int(msg.req_stream_id)
        if stream == M.MAV_DATA_STREAM_ALL:
            ids = tuple(i for group in _DATA_STREAMS.values() for i in group)
        else:
            ids = _DATA_STREAMS.get(stream, ())
        rate = float(msg.req_message_rate)
        for msg_id in ids:
            if msg.start_stop and rate > 0:
                peer.intervals_s[msg_id] = 1.0 / min(rate, _MAX_RATE_HZ)
            else:
                peer.intervals_s[msg_id] = None
            peer.next_due.pop(msg_id, None)
        return []

    # ------------------------------------------------------------------ mission
    def _on_mission_request_list(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, mavlink.MAVLink_mission_count_message(
            peer.sysid, peer.compid, 0, getattr(msg, "mission_type", 0)))]

    def _mission_ack(self, msg: Any, peer: _Destination, result: int) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, mavlink.MAVLink_mission_ack_message(
            peer.sysid, peer.compid, result, getattr(msg, "mission_type", 0)))]

    def _on_mission_count(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_NO_SPACE
        return self._mission_ack(msg, peer, result)

    def _on_mission_clear_all(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        return self._mission_ack(msg, peer, M.MAV_MISSION_ACCEPTED)

    def _on_mission_other(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        return self._mission_ack(msg, peer, M.MAV_MISSION_UNSUPPORTED)

    # ------------------------------------------------------------------ sticks
    def _clamp_axis(self, value: int, lo: int, hi: int) -> tuple[int, bool]:
        if value < lo:
            return lo, True
        if value > hi:
            return hi, True
        return value, False

    def _on_manual_control(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target):
            return []
        prev = self.fc.sticks or Sticks()
        values, clamped = [], False
        for raw, lo, hi in ((msg.x, -1000, 1000), (msg.y, -1000, 1000), (msg.z, 0, 1000),
                            (msg.r, -1000, 1000)):
            if raw == _INT16_MAX:
                values.append(None)
                continue
            v, c = self._clamp_axis(int(raw), lo, hi)
            values.append(v / 1000.0)
            clamped |= c
        pitch, roll, throttle, yaw = values
        sticks = Sticks(throttle=prev.throttle if throttle is None else throttle,
                        roll=0.0 if roll is None else roll,
                        pitch=0.0 if pitch is None else pitch,
                        yaw=0.0 if yaw is None else yaw)
        return self._new_sticks(sticks, clamped, now)

    def _on_rc_override(self, msg: Any, peer: _Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        raw = (msg.chan1_raw, msg.chan2_raw, msg.chan3_raw, msg.chan4_raw)
        if all(v in (0, _UINT16_MAX) for v in raw):
            return []
        prev = self.fc.sticks or Sticks()
        pwm, clamped = [], False
        for v in raw:
            if v in (0, _UINT16_MAX):
                pwm.append(None)
                continue
            value, c = self._clamp_axis(int(v), 1000, 2000)
            pwm.append(value)
            clamped |= c
        roll, pitch, throttle, yaw = pwm
        sticks = Sticks(
            throttle=prev.throttle if throttle is None else (throttle - 1000) / 1000.0,
            roll=prev.roll if roll is None else (roll - 1500) / 500.0,
            pitch=prev.pitch if pitch is None else (1500 - pitch) / 500.0,
            yaw=prev.yaw if yaw is None else (yaw - 1500) / 500.0)
        return self._new_sticks(sticks, clamped, now)

    def _new_sticks(self, sticks: Sticks, clamped: bool, now: float) -> list[Output]:
        if clamped:
            self.stats.sticks_clamped += 1
        self.fc.set_sticks(sticks)
        self._rc_last = now
        return []

    def _check_rc(self, now: float) -> None:
        lost = self.rc_lost(now)
        if lost and not self._rc_reported_lost:
            timeout = self.link_params.rc_timeout_s
            self.statustext(Severity.WARNING, f"RC lost: no stick input for {timeout:g} s")
        elif not lost and self._rc_reported_lost:
            self.statustext(Severity.INFO, "RC input regained")
        self._rc_reported_lost = lost

    # ------------------------------------------------------------------ telemetry
    def _set_home(self) -> None:
        gps = self._gps
        status = getattr(self.fc, "status", None)
        if status is not None:
            ref = status.ground_altitude_m
        else:
            alt = self.fc.altitude
            ref = alt.altitude_m if alt is not None else 0.0
        self.home = Home(gps.lat_deg, gps.lon_deg, gps.alt_amsl_m, ref)
        for dest in self._dests.values():
            dest.next_due.pop(M.MAVLINK_MSG_ID_HOME_POSITION, None)  # send it now

    def _build(self, msg_id: int) -> Any:
        """The message with id ``msg_id`` from the current state, or None (no data yet)."""
        builder = _BUILDERS.get(msg_id)
        try:
            return None if builder is None else builder(self)
        except (ArithmeticError, ValueError, TypeError):  # a non-finite estimate: skip it
            self.stats.telemetry_skipped += 1
            return None

    def _boot_ms(self) -> int:
        status = getattr(self.fc, "status", None)
        if status is None or self._t0_us is None:
            return 0
        return (status.time_us - self._t0_us) // 1000 & 0xFFFFFFFF

    def _relative_alt_m(self) -> float | None:
        alt = self.fc.altitude
        if alt is None:
            return None
        if self.home is not None:
            return alt.altitude_m - self.home.ref_altitude_m
        status = getattr(self.fc, "status", None)
        return alt.altitude_m - (status.ground_altitude_m if status is not None else 0.0)

    def _heartbeat(self) -> Any:
        c = self.fc.commander
        mode, armed, state = c.mode, c.armed, c.state
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if mode in (FlightMode.STABILIZE, FlightMode.ALT_HOLD):
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif mode is FlightMode.GUIDED:
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        status = getattr(self.fc, "status", None)
        if armed and status is not None and status.failsafe:
            system_status = M.MAV_STATE_CRITICAL
        else:
            system_status = state.mav_state
        return mavlink.MAVLink_heartbeat_message(
            _mav_type(len(self.fc.vehicle.rotors)), self.autopilot, base, int(mode),
            system_status, 3)

    def _sys_status(self) -> Any:
        present, enabled, health = self._sensor_bits()
        voltage, current, remaining = self._battery
        return mavlink.MAVLink_sys_status_message(
            present, enabled, health, 0,
            _UINT16_MAX if voltage is None else _clip(round(voltage * 1000), 0, 65534),
            -1 if current is None else _clip(round(current * 100), -1, 32767),
            -1 if remaining is None else _clip(round(remaining * 100), 0, 100),
            0, self.stats.malformed & 0xFFFF, 0, 0, 0, 0, 0, 0, 0)

    def _sensor_bits(self) -> tuple[int, int, int]:
        fc = self.fc
        h = fc.intake.health
        armed = fc.commander.armed
        converged = fc.estimator.attitude_filter.converged
        rc_seen = self._rc_last is not None
        rc_ok = rc_seen and not self.rc_lost()
        prearm_ok = fc.commander.armed or fc.commander.arming_refusal() is None
        items = (  # (bit, present, enabled, healthy)
            (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, True, True, h.gyro.healthy),
            (M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, True, True, h.accel.healthy),
            (M.MAV_SYS_STATUS_SENSOR_3D_MAG, True, True, h.mag.healthy),
            (M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, True, True, h.baro.healthy),
            (M.MAV_SYS_STATUS_SENSOR_GPS, self._gps is not None, self._gps is not None,
             h.gps.healthy),
            (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_YAW_POSITION, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER, rc_seen, rc_seen, rc_ok),
            (M.MAV_SYS_STATUS_AHRS, True, True, converged),
            (M.MAV_SYS_STATUS_SENSOR_BATTERY, self._battery[0] is not None,
             self._battery[0] is not None, True),
            (M.MAV_SYS_STATUS_PREARM_CHECK, True, True, prearm_ok),
        )
        present = enabled = health = 0
        for bit, p, e, ok in items:
            if p:
                present |= bit
                enabled |= bit if e else 0
                health |= bit if ok else 0
        return present, enabled, health

    def _attitude(self) -> Any:
        a = self.fc.attitude
        if a is None:
            return None
        p, q, r = a.rates_frd_rad_s
        return mavlink.MAVLink_attitude_message(self._boot_ms(), a.roll_rad, a.pitch_rad,
                                                a.yaw_rad, p, q, r)

    def _attitude_quaternion(self) -> Any:
        a = self.fc.attitude
        if a is None:
            return None
        w, x, y, z = a.q_wxyz
        p, q, r = a.rates_frd_rad_s
        return mavlink.MAVLink_attitude_quaternion_message(
            self._boot_ms(), w, x, y, z, p, q, r, (0.0, 0.0, 0.0, 0.0))

    def _fresh_gps(self) -> GpsSample | None:
        """The last GPS sample while the intake reports the GPS healthy, else None."""
        return self._gps if self.fc.intake.health.gps.healthy else None

    def _horizontal(self) -> tuple[float, float, float, float]:
        """North, east [m] from home and NED velocity north, east [m/s]; 0 without GPS."""
        gps, home = self._fresh_gps(), self.home
        if gps is None or home is None:
            return 0.0, 0.0, 0.0, 0.0
        north = math.radians(gps.lat_deg - home.lat_deg) * _EARTH_RADIUS_M
        east = (math.radians(gps.lon_deg - home.lon_deg) * _EARTH_RADIUS_M
                * math.cos(math.radians(home.lat_deg)))
        return north, east, gps.vel_ned_m_s[0], gps.vel_ned_m_s[1]

    def _local_position(self) -> Any:
        rel, alt = self._relative_alt_m(), self.fc.altitude
        if rel is None:
            return None
        north, east, vn, ve = self._horizontal()
        return mavlink.MAVLink_local_position_ned_message(
            self._boot_ms(), north, east, -rel, vn, ve, -alt.climb_rate_m_s)

    def _global_position(self) -> Any:
        gps, rel, alt = self._fresh_gps(), self._relative_alt_m(), self.fc.altitude
        if gps is None or rel is None:
            return None
        amsl = self.home.alt_amsl_m + rel if self.home is not None else gps.alt_amsl_m
        vn, ve, _ = gps.vel_ned_m_s
        return mavlink.MAVLink_global_position_int_message(
            self._boot_ms(), round(gps.lat_deg * 1e7), round(gps.lon_deg * 1e7),
            round(amsl * 1000), round(rel * 1000), _clip(round(vn * 100), -32768, 32767),
            _clip(round(ve * 100), -32768, 32767),
            _clip(round(-alt.climb_rate_m_s * 100), -32768, 32767), self._heading_cdeg())

    def _gps_raw(self) -> Any:
        g = self._gps
        if g is None:
            return None
        vn, ve, _ = g.vel_ned_m_s
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000 if speed > 0.1 else (
            _UINT16_MAX)
        fix = g.fix_type if self._fresh_gps() is not None else M.GPS_FIX_TYPE_NO_FIX
        return mavlink.MAVLink_gps_raw_int_message(
            g.time_us, fix, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
            round(g.alt_amsl_m * 1000), _cm_or_unknown(g.eph_m), _cm_or_unknown(g.epv_m),
            _cm_or_unknown(speed), cog, 255 if g.satellites < 0 else min(g.satellites, 254))

    def _heading_cdeg(self) -> int:
        a = self.fc.attitude
        return _UINT16_MAX if a is None else round(math.degrees(a.yaw_rad) * 100) % 36000

    def _vfr_hud(self) -> Any:
        alt = self.fc.altitude
        rel = self._relative_alt_m()
        if alt is None or rel is None:
            return None
        _, _, vn, ve = self._horizontal()
        speed = math.hypot(vn, ve)
        out = self.fc.output
        throttle = round(100 * sum(out.commands) / len(out.commands)) if out.armed else 0
        heading = self._heading_cdeg()
        amsl = self.home.alt_amsl_m + rel if self.home is not None else rel
        return mavlink.MAVLink_vfr_hud_message(
            speed, speed, 0 if heading == _UINT16_MAX else heading // 100,
            _clip(throttle, 0, 100), amsl, alt.climb_rate_m_s)

    def _battery_status(self) -> Any:
        voltage, current, remaining = self._battery
        cells = [_UINT16_MAX] * 10
        if voltage is not None:
            cells[0] = _clip(round(voltage * 1000), 0, 65534)
        return mavlink.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
            -1 if current is None else _clip(round(current * 100), -1, 32767), -1, -1,
            -1 if remaining is None else _clip(round(remaining * 100), 0, 100),
            0, 0, (0, 0, 0, 0), 0, 0)

    def _extended_sys_state(self) -> Any:
        c = self.fc.commander
        if self._last_status is None:
            landed = M.MAV_LANDED_STATE_UNDEFINED
        elif c.state is VehicleState.LANDING:
            landed = M.MAV_LANDED_STATE_LANDING
        elif c.state is VehicleState.FLYING:
            landed = (M.MAV_LANDED_STATE_TAKEOFF if c.mode is FlightMode.TAKEOFF
                      else M.MAV_LANDED_STATE_IN_AIR)
        else:
            landed = M.MAV_LANDED_STATE_ON_GROUND
        return mavlink.MAVLink_extended_sys_state_message(M.MAV_VTOL_STATE_UNDEFINED, landed)

    def _home_position(self) -> Any:
        h = self.home
        if h is None:
            return None
        return mavlink.MAVLink_home_position_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_amsl_m * 1000),
            0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0)

    def _servo_output_raw(self) -> Any:
        out = self.fc.output
        pwm = [round(1000 + 1000 * _clip(c, 0.0, 1.0)) if out.armed else 1000
               for c in out.commands][:16]
        pwm += [0] * (16 - len(pwm))
        return mavlink.MAVLink_servo_output_raw_message(
            (self._boot_ms() * 1000) & 0xFFFFFFFF, 0, *pwm)

    def _autopilot_version(self) -> Any:
        caps = (M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | M.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | M.MAV_PROTOCOL_CAPABILITY_MISSION_INT)
        if self.param_encoding == "cast":
            caps |= (M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                     | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
        else:
            caps |= M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        major, minor, patch = FIRMWARE_VERSION
        version = major << 24 | minor << 16 | patch << 8 | M.FIRMWARE_VERSION_TYPE_DEV
        uid = int.from_bytes(b"QSITL\x00\x00", "big") << 8 | self.sysid
        return mavlink.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


def _clip(v: Any, lo: Any, hi: Any) -> Any:
    return lo if v < lo else (hi if v > hi else v)


def _cm_or_unknown(metres: float) -> int:
    """Metres (or m/s) as uint16 centimetres; UINT16_MAX when unknown or too large."""
    return _UINT16_MAX if not math.isfinite(metres) else _clip(round(metres * 100), 0,
                                                                _UINT16_MAX - 1)


def _mav_type(n_rotors: int) -> int:
    return {6: M.MAV_TYPE_HEXAROTOR, 8: M.MAV_TYPE_OCTOROTOR, 3: M.MAV_TYPE_TRICOPTER}.get(
        n_rotors, M.MAV_TYPE_QUADROTOR)


def _message_handlers() -> dict[str, Callable[..., list[Output]]]:
    g = GcsLink
    mission_other = ("MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST", "MISSION_REQUEST_INT",
                     "MISSION_SET_CURRENT", "MISSION_WRITE_PARTIAL_LIST",
                     "MISSION_REQUEST_PARTIAL_LIST")
    handlers: dict[str, Callable[..., list[Output]]] = {
        "HEARTBEAT": g._on_heartbeat, "PING": g._on_ping, "TIMESYNC": g._on_timesync,
        "FILE_TRANSFER_PROTOCOL": g._on_ftp,
        "PARAM_REQUEST_LIST": g._on_param_request_list,
        "PARAM_REQUEST_READ": g._on_param_request_read, "PARAM_SET": g._on_param_set,
        "COMMAND_LONG": g._on_command_long, "COMMAND_INT": g._on_command_int,
        "SET_MODE": g._on_set_mode, "REQUEST_DATA_STREAM": g._on_request_data_stream,
        "MISSION_REQUEST_LIST": g._on_mission_request_list,
        "MISSION_COUNT": g._on_mission_count, "MISSION_CLEAR_ALL": g._on_mission_clear_all,
        "MANUAL_CONTROL": g._on_manual_control, "RC_CHANNELS_OVERRIDE": g._on_rc_override,
    }
    handlers.update({name: g._on_mission_other for name in mission_other})
    return handlers


_COMMANDS: dict[int, Callable[..., tuple]] = {
    M.MAV_CMD_COMPONENT_ARM_DISARM: GcsLink._cmd_arm_disarm,
    M.MAV_CMD_NAV_TAKEOFF: GcsLink._cmd_takeoff,
    M.MAV_CMD_NAV_LAND: GcsLink._cmd_land,
    M.MAV_CMD_DO_SET_MODE: GcsLink._cmd_set_mode,
    M.MAV_CMD_REQUEST_MESSAGE: GcsLink._cmd_request_message,
    M.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES: GcsLink._cmd_autopilot_capabilities,
    M.MAV_CMD_SET_MESSAGE_INTERVAL: GcsLink._cmd_set_message_interval,
    M.MAV_CMD_GET_MESSAGE_INTERVAL: GcsLink._cmd_get_message_interval,
}

_BUILDERS: dict[int, Callable[[GcsLink], Any]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: GcsLink._heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: GcsLink._sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: GcsLink._extended_sys_state,
    M.MAVLINK_MSG_ID_ATTITUDE: GcsLink._attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: GcsLink._attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: GcsLink._local_position,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: GcsLink._global_position,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: GcsLink._gps_raw,
    M.MAVLINK_MSG_ID_VFR_HUD: GcsLink._vfr_hud,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: GcsLink._servo_output_raw,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: GcsLink._battery_status,
    M.MAVLINK_MSG_ID_HOME_POSITION: GcsLink._home_position,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: GcsLink._autopilot_version,
}
