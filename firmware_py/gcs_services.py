"""Data services of the ground-station link: parameters, the mission protocol, MAVFTP,
and the answers of message signing (refusals of unsigned messages, SETUP_SIGNING).

:class:`ServiceHandler` is a part of :class:`firmware_py.gcs_link.GcsLink`.

- Parameter protocol: PARAM_REQUEST_LIST (the whole table to the requester, ArduCopter
  aliases included and counted), PARAM_REQUEST_READ (by name, alias or index),
  PARAM_SET (range-checked by the table; a change is applied to the flight controller
  and echoed to everyone under every name of the value, e.g. ``RTL_ALT`` and
  ``RTL_RETURN_ALT``; a refusal is explained in a STATUSTEXT, the unchanged value goes
  to everyone, as the protocol asks, and PARAM_ERROR to the sender; so is a
  ``param_type`` that is no MAV_PARAM_TYPE or cannot travel in the float field: 64-bit
  types). An unknown name has no value to send: a STATUSTEXT and PARAM_ERROR
  DOES_NOT_EXIST only (older tools, which know no PARAM_ERROR, see the silence the
  older protocol specified and time out). ``param_type`` says how the float field is
  to be read (a REAL32 value or, bytewise, an integer); the number is then checked
  against the parameter (an INT32 parameter needs a whole number, whatever type it
  came with). INT32 values travel
  C-cast or byte-packed in the float field (``param_encoding``). An infinite
  value (``ROLL_OUT_MAX`` inf = no output limit, ``COM_LND_MAX_HGT`` inf = no gate)
  travels as +-FLT_MAX, the largest float32, which parameter editors show and send back
  as a number; +-FLT_MAX (or an IEEE infinity) set on a parameter whose range is open on
  that side means infinity again, so the semantics are unchanged.
- Mission protocol (`firmware_py.mission_protocol`, one per link, on the flight
  controller's store ``fc.missions``, `firmware_py.mission_store`): every MISSION_*
  message for us goes to it with the requester's address and ids; what it returns is
  encoded here (replies to the requester, STATUSTEXTs to everyone). :meth:`periodic`
  runs its time-outs, sends MISSION_ITEM_REACHED to everyone for each item the store
  reports reached, and has MISSION_CURRENT (a 1 Hz stream, in ArduPilot's extended
  status group) sent at once when the current item changes. The store's home is the
  link's (``home``) and item 0 is home with the ArduPilot identity. A fence upload is
  judged by `firmware_py.geofence.upload_verdict` with :attr:`ServiceHandler.vehicle_position`
  (the link sets it from the estimate; unknown: accepted) and the vehicle's state
  (refused while flying).
- MAVFTP: every request is refused at once (no file system), so tools fall back to the
  parameter protocol without waiting for a time-out.
- Signing (the gate is `firmware_py.gcs_link`'s, the rules `quadbase.signing`'s):
  the refusal of an unsigned message that would change something, the STATUSTEXT of a
  dropped bad or replayed frame, and SETUP_SIGNING.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase import mission_items as mi
from quadbase.signing import Verdict

from .commander import Severity
from .commander_types import VehicleState
from .gcs_nav import guided_item_reply, is_guided_item
from .gcs_wire import Destination, Handler, Output
from .geofence import GeofenceParams, upload_verdict
from .home import Home
from .mission_protocol import (
    AckOut,
    CountOut,
    CurrentOut,
    ItemOut,
    MissionProtocol,
    Out,
    Reply,
    Requester,
    RequestOut,
    TextOut,
)
from .mission_store import TYPES, MissionStore
from .params import ParamType, UnknownParameterError

if TYPE_CHECKING:
    from quadbase.signing import Signing

    from .gcs_wire import LinkSession, LinkStats
    from .loop import FlightController
    from .params import ParamTable

__all__ = ["ServiceHandler"]

M = mavlink

FLT_MAX = 3.4028234663852886e38
"""The largest finite float32: how an infinite parameter (no limit, never) travels."""
_INT_TYPES = {int(ParamType.INT8): "<b", int(ParamType.UINT8): "<B",
              int(ParamType.INT16): "<h", int(ParamType.UINT16): "<H",
              int(ParamType.INT32): "<i", int(ParamType.UINT32): "<I"}
_SETTABLE_TYPES = frozenset(_INT_TYPES) | {int(ParamType.REAL32)}
_FTP_ACK, _FTP_NAK = 128, 129
_FTP_ERR_FILE_NOT_FOUND = 10
_FTP_SESSION_OPS = (1, 2)  # TerminateSession, ResetSessions: nothing to do, ACK
_MISSION_WRITES = frozenset({"MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT",
                             "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                             "MISSION_WRITE_PARTIAL_LIST"})
_MISSION_MESSAGES = ("MISSION_COUNT", "MISSION_ITEM", "MISSION_ITEM_INT", "MISSION_REQUEST",
                     "MISSION_REQUEST_INT", "MISSION_REQUEST_LIST", "MISSION_ACK",
                     "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
                     "MISSION_WRITE_PARTIAL_LIST", "MISSION_REQUEST_PARTIAL_LIST")
_DROPPED_TEXTS = {
    Verdict.BAD_SIGNATURE: "Badly signed message dropped (wrong key?)",
    Verdict.REPLAYED: "Replayed signed message dropped",
    Verdict.TOO_OLD: "Signed message over a minute old dropped",
}


class ServiceHandler:
    """Parameters, mission and MAVFTP requests, and the answers of signing, of ``GcsLink``.

    Owns the parameter table's wire form (``param_encoding``).

    Parameters
    ----------
    fc : FlightController
        Whose parameters the table holds (a change is applied to it).
    session : LinkSession
        Replies, broadcasts, addressing checks and status texts.
    stats : LinkStats
        ``params_refused``, ``unsigned_refused``, ``bad_signature`` and ``replayed``
        are counted here.
    params : ParamTable
    param_encoding : {"cast", "bytewise"}
        How INT32 parameters travel in the float field.
    signing : Signing
        The signing state SETUP_SIGNING changes and the refusals consult.
    home : callable, optional
        ``home() -> Home or None``: the home a mission download gives as item 0.
    home_at_seq0 : bool
        The mission's item 0 is home (the ArduPilot identity; False for PX4's).

    Attributes
    ----------
    missions : MissionProtocol
        This link's mission transfers (on ``fc.missions``).
    vehicle_position : callable
        ``() -> (north_m, east_m, altitude_above_home_m)`` or None: where the vehicle is
        for the check of a fence upload (default: unknown). Settable.
    geofence_params : GeofenceParams
        The fence parameters a fence upload is judged with: the parameter table's
        FENCE_* block.
    """

    mission_types: frozenset[int] = frozenset(TYPES)
    """The ``MAV_MISSION_TYPE`` values whose lists are stored and served (the store's:
    mission, fence, rally); AUTOPILOT_VERSION announces MISSION_INT, MISSION_FENCE and
    MISSION_RALLY from it (`firmware_py.gcs_link.capabilities`)."""

    def __init__(self, fc: FlightController, session: LinkSession, stats: LinkStats,
                 params: ParamTable, param_encoding: str, signing: Signing,
                 home: Callable[[], Home | None] | None = None,
                 home_at_seq0: bool = True) -> None:
        self.fc = fc
        self._session = session
        self.stats = stats
        self.params = params
        self.param_encoding = param_encoding
        self._signing = signing
        store = getattr(fc, "missions", None)
        if not isinstance(store, MissionStore):
            store = MissionStore()
        store.home_at_seq0 = home_at_seq0
        if home is not None:
            store.home = lambda: _home_tuple(home())
        self._store = store
        self.missions = MissionProtocol(store, link_id=id(self), fence_guard=self._fence_guard)
        self.vehicle_position: Callable[[], tuple[float, float, float] | None] = lambda: None
        self._reached_seen = store.reached_since(0)[0]
        self._current_seen = store.current_changes

    def handlers(self) -> dict[str, Handler]:
        """Message type -> handler ``(msg, peer, now)`` of the messages handled here."""
        handlers: dict[str, Handler] = {
            "FILE_TRANSFER_PROTOCOL": self.on_ftp,
            "PARAM_REQUEST_LIST": self.on_param_request_list,
            "PARAM_REQUEST_READ": self.on_param_request_read, "PARAM_SET": self.on_param_set,
            "SETUP_SIGNING": self.on_setup_signing,
        }
        handlers.update({name: self.on_mission for name in _MISSION_MESSAGES})
        return handlers

    def on_ftp(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """Refuse every MAVFTP request at once (no file system), so tools fall back."""
        if not self._session.targets_me(msg.target_system, msg.target_component):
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
        return [self._session.reply(peer, mavlink.MAVLink_file_transfer_protocol_message(
            0, peer.sysid, peer.compid, reply))]

    # ------------------------------------------------------------------ parameters
    def param_value(self, name: str) -> Any:
        spec = self.params.spec(name)
        value = self.params.get(name)
        if spec.ptype is ParamType.REAL32 or self.param_encoding == "cast":
            wire = float(value)
            if math.isinf(wire):  # "no limit": the largest float32, which editors can show
                wire = math.copysign(FLT_MAX, wire)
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

    def on_param_request_list(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        self.params.refresh(self.fc)  # values changed without a set are read as they are
        return [self._session.reply(peer, self.param_value(n)) for n in self.params.names()]

    def _param_error(self, peer: Destination, name: str, index: int,
                     error: int) -> Output:
        """PARAM_ERROR (MAVLink's newer answer to a failed read or set) to ``peer``."""
        return self._session.reply(peer, mavlink.MAVLink_param_error_message(
            peer.sysid, peer.compid, name.encode("ascii", errors="replace")[:16], index,
            error))

    def on_param_request_read(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        self.params.refresh(self.fc)  # values changed without a set are read as they are
        name, index = "", int(msg.param_index)
        try:
            if index >= 0:
                name = self.params.name_at(index)
            else:
                name = self._param_name(msg.param_id)
                self.params.index(name)
        except UnknownParameterError as exc:
            out = self._session.texts_now(Severity.WARNING, f"Param read: {exc}")
            out.append(self._param_error(peer, name, index, M.MAV_PARAM_ERROR_DOES_NOT_EXIST))
            return out
        return [self._session.reply(peer, self.param_value(name))]

    def on_param_set(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """Set a parameter: on success the new value of every name it has (an ArduCopter
        alias and its target) to everyone; on a refusal a STATUSTEXT with the reason, the
        unchanged value to everyone (the parameter protocol: "whether successful or
        not") and PARAM_ERROR to the sender; for an unknown name only the text and
        PARAM_ERROR (there is no value to send)."""
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        name = self._param_name(msg.param_id)
        self.params.refresh(self.fc)  # a set changes one value of the running block
        if msg.param_type not in _SETTABLE_TYPES:
            return self._refuse_set(peer, name, f"{name}: param_type {msg.param_type} not "
                                    "supported (REAL32 or an integer type of up to 32 bits)",
                                    M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        value = self._decode_param_value(msg.param_value, msg.param_type)
        if abs(value) >= FLT_MAX and name in self.params:
            spec = self.params.spec(name)
            if (spec.max if value > 0 else -spec.min) == math.inf:
                value = math.copysign(math.inf, value)  # FLT_MAX (or inf) means no limit
        armed = bool(self.fc.commander.armed)
        ok, reason = self.params.set(name, value, armed=armed)
        if not ok:
            error = M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE
            if name not in self.params:
                error = M.MAV_PARAM_ERROR_DOES_NOT_EXIST
            elif armed and not self.params.check(name, value)[0]:
                error = M.MAV_PARAM_ERROR_PERMISSION_DENIED  # fine once disarmed
            return self._refuse_set(peer, name, reason, error)
        self.params.apply_to(self.fc)
        if self.params.refused:  # the part refused it (a law that cannot fly now)
            reason = "; ".join(self.params.refused)
            return self._refuse_set(peer, name, reason, M.MAV_PARAM_ERROR_VALUE_OUT_OF_RANGE)
        out: list[Output] = []
        for linked in self.params.linked(name):  # every name of the value, so caches agree
            out.extend(self._session.broadcast(self.param_value(linked)))
        return out

    def _refuse_set(self, peer: Destination, name: str, reason: str,
                    error: int) -> list[Output]:
        self.stats.params_refused += 1
        out = self._session.texts_now(Severity.WARNING, f"Param set: {reason}")
        known = name in self.params
        if known:
            out.extend(self._session.broadcast(self.param_value(name)))
        index = self.params.index(name) if known else -1
        out.append(self._param_error(peer, name, index, error))
        return out

    # ------------------------------------------------------------------ mission
    def on_mission(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """A MISSION_* message for us: the protocol's answer, encoded."""
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        if is_guided_item(msg.get_type(), msg):  # ArduPilot's guided go-to, not an upload
            ack, text = guided_item_reply(self.fc, msg)
            return [self._session.reply(peer, ack)] + (
                self._session.refusal_text(text, now) if text else [])
        frm = Requester(peer, peer.sysid, peer.compid)
        out = self._encode(self.missions.handle(msg.get_type(), msg, frm, now))
        return out + self._mission_news()

    def periodic(self, now: float) -> list[Output]:
        """Upload time-outs, MISSION_ITEM_REACHED and a changed current item, at ``now``
        [s, wall]."""
        return self._encode(self.missions.poll(now)) + self._mission_news()

    def _mission_news(self) -> list[Output]:
        store, out = self._store, []
        self._reached_seen, seqs = store.reached_since(self._reached_seen)
        for seq in seqs:
            out.extend(self._session.broadcast(mavlink.MAVLink_mission_item_reached_message(
                seq)))
        if store.current_changes != self._current_seen:
            self._current_seen = store.current_changes
            self._session.send_soon(M.MAVLINK_MSG_ID_MISSION_CURRENT)
        return out

    @property
    def geofence_params(self) -> GeofenceParams:
        """The fence parameters a fence upload is judged with: the table's FENCE_*
        (defaults when the table has no geofence block)."""
        try:
            block = self.params.block("geofence")
        except ValueError:
            return GeofenceParams()
        return block if isinstance(block, GeofenceParams) else GeofenceParams()

    def _fence_guard(self, items: tuple) -> tuple[int, str | None]:
        flying = self.fc.commander.state in (VehicleState.FLYING, VehicleState.LANDING)
        return upload_verdict(items, self._store.home(), self.vehicle_position(), flying,
                              self.geofence_params)

    def _encode(self, records: list[Out]) -> list[Output]:
        out: list[Output] = []
        for r in records:
            if isinstance(r, TextOut):
                out.extend(self._session.texts_now(r.severity, r.text))
            else:
                peer = r.to.peer
                assert isinstance(peer, Destination)
                out.append(self._session.reply(peer, _mission_message(r)))
        return out

    def _mission_ack(self, msg: Any, peer: Destination, result: int) -> list[Output]:
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        return [self._session.reply(peer, mavlink.MAVLink_mission_ack_message(
            peer.sysid, peer.compid, result, getattr(msg, "mission_type", 0)))]

    # ------------------------------------------------------------------ signing
    def signature_dropped(self, verdict: Verdict, now: float) -> list[Output]:
        """A frame with a bad signature or an old time stamp: counted, and a STATUSTEXT
        (the same at most once a second)."""
        if verdict is Verdict.BAD_SIGNATURE:
            self.stats.bad_signature += 1
        else:
            self.stats.replayed += 1
        return self._session.refusal_text(_DROPPED_TEXTS[verdict], now)

    def refuse_unsigned(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """An unsigned message that is not a read-only request, with signing on: nothing
        changes; the MAVLink refusal of its protocol and a STATUSTEXT saying why."""
        msg_type = msg.get_type()
        if msg_type in ("HEARTBEAT", "MISSION_ACK"):
            return []  # ignored, silently: a heartbeat without service, the end of a read
        system = getattr(msg, "target_system", getattr(msg, "target", 0))
        if not self._session.targets_me(system, getattr(msg, "target_component", None)):
            return []
        self.stats.unsigned_refused += 1
        name, out = msg_type, []
        if msg_type in ("COMMAND_LONG", "COMMAND_INT"):
            entry = M.enums["MAV_CMD"].get(int(msg.command))
            name = entry.name.removeprefix("MAV_CMD_") if entry else f"command {msg.command}"
            out.append(self._session.reply(peer, mavlink.MAVLink_command_ack_message(
                int(msg.command), M.MAV_RESULT_DENIED, 0, 0, peer.sysid, peer.compid)))
        elif msg_type == "PARAM_SET":
            param = self._param_name(msg.param_id)
            name = f"{param}: unsigned PARAM_SET"  # "Param set: NAME" explains a set
            if param in self.params and self._signing.unsigned_read_only:
                out.append(self._session.reply(peer, self.param_value(param)))
        elif msg_type in _MISSION_WRITES:
            out.extend(self._mission_ack(msg, peer, M.MAV_MISSION_DENIED))
        text = f"{name} refused: signing required"
        text = f"Param set: {text}" if msg_type == "PARAM_SET" else f"Unsigned {text}"
        return self._session.refusal_text(text, now) + out

    def on_setup_signing(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        """SETUP_SIGNING from a validly signed peer (the gate refuses unsigned ones):
        the new key (all zeros and time stamp 0: signing off) for the rest of this run.
        With signing off there is no signed peer: refused."""
        if not self._session.targets_me(msg.target_system, msg.target_component):
            return []
        state = self._signing
        if not state.enabled:
            return self._session.refusal_text("SETUP_SIGNING refused: signing is off here", now)
        key = bytes(msg.secret_key)
        stamp = int(msg.initial_timestamp)
        if stamp == 0 and not any(key):
            state.set_key(None)
            return self._session.texts_now(Severity.NOTICE, "Signing turned off by SETUP_SIGNING "
                                   "(until restart)")
        state.set_key(key, stamp)
        return self._session.texts_now(Severity.NOTICE, "Signing key changed by SETUP_SIGNING "
                               "(until restart)")


def _home_tuple(home: Home | None) -> tuple[float, float, float] | None:
    return None if home is None else (home.lat_deg, home.lon_deg, home.alt_amsl_m)


def _mission_message(r: Reply) -> Any:
    """The pymavlink message of one protocol reply to ``r.to``."""
    m, ts, tc = r.message, r.to.sysid, r.to.compid
    if isinstance(m, CountOut):
        return mavlink.MAVLink_mission_count_message(ts, tc, m.count, m.mission_type)
    if isinstance(m, RequestOut):
        return mavlink.MAVLink_mission_request_int_message(ts, tc, m.seq, m.mission_type)
    if isinstance(m, AckOut):
        return mavlink.MAVLink_mission_ack_message(ts, tc, m.result, m.mission_type)
    if isinstance(m, CurrentOut):
        return mavlink.MAVLink_mission_current_message(m.seq, m.total, m.state, m.mode)
    assert isinstance(m, ItemOut)
    it = m.item
    args = (ts, tc, it.seq, it.frame, it.command, it.current, it.autocontinue, it.param1,
            it.param2, it.param3, it.param4)
    if not m.legacy:
        return mavlink.MAVLink_mission_item_int_message(*args, it.x, it.y, it.z,
                                                        it.mission_type)
    x, y = (it.lat_deg, it.lon_deg) if it.frame not in mi.LOCAL_FRAMES \
        else (it.north_m, it.east_m)
    return mavlink.MAVLink_mission_item_message(*args, x, y, it.z, it.mission_type)
