"""Data services of the ground-station link: parameters, the (empty) mission, MAVFTP.

:class:`ServicesMixin` is part of :class:`firmware_py.gcs_link.GcsLink`.

- Parameter protocol: PARAM_REQUEST_LIST (the whole table to the requester),
  PARAM_REQUEST_READ (by name or index), PARAM_SET (range-checked by the table; a
  change is applied to the flight controller and echoed to everyone, a refusal is
  explained in a STATUSTEXT and answered with the unchanged value; so is a
  ``param_type`` that is no MAV_PARAM_TYPE or cannot travel in the float field: 64-bit
  types). ``param_type`` says how the float field is to be read (a REAL32 value
  or, bytewise, an integer); the number is then checked against the parameter (an
  INT32 parameter needs a whole number, whatever type it came with). INT32 values travel
  C-cast or byte-packed in the float field (``GcsLink.param_encoding``). An infinite
  value (``ROLL_OUT_MAX`` inf = no output limit, ``COM_LND_MAX_HGT`` inf = no gate)
  travels as +-FLT_MAX, the largest float32, which parameter editors show and send back
  as a number; +-FLT_MAX (or an IEEE infinity) set on a parameter whose range is open on
  that side means infinity again, so the semantics are unchanged.
- Mission protocol: there is no mission store. Lists are empty (MISSION_COUNT 0, for
  every mission type), an empty upload or a clear is accepted, items are refused.
- MAVFTP: every request is refused at once (no file system), so tools fall back to the
  parameter protocol without waiting for a time-out.
"""

from __future__ import annotations

import math
import struct
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import common as mavlink

from .commander import Severity
from .gcs_wire import Destination, Output
from .params import ParamType, UnknownParameterError

if TYPE_CHECKING:
    from .gcs_wire import LinkStats
    from .loop import FlightController
    from .params import ParamTable

__all__ = ["ServicesMixin"]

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


class ServicesMixin:
    """Parameters, mission and MAVFTP requests of ``GcsLink``."""

    # Set by GcsLink.__init__.
    fc: FlightController
    params: ParamTable
    param_encoding: str  # "cast" or "bytewise"
    stats: LinkStats

    if TYPE_CHECKING:  # provided by GcsLink
        def _targets_me(self, system: int, component: int | None = None) -> bool: ...
        def _reply(self, peer: Destination, msg: Any) -> Output: ...
        def _broadcast(self, msg: Any, tap: bool = True) -> list[Output]: ...
        def _texts_now(self, severity: int, text: str) -> list[Output]: ...

    def _on_ftp(self, msg: Any, peer: Destination, now: float) -> list[Output]:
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

    def _on_param_request_list(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, self._param_value(n)) for n in self.params.names()]

    def _on_param_request_read(self, msg: Any, peer: Destination, now: float) -> list[Output]:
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

    def _on_param_set(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        name = self._param_name(msg.param_id)
        if msg.param_type not in _SETTABLE_TYPES:
            self.stats.params_refused += 1
            out = self._texts_now(Severity.WARNING, f"Param set: {name}: param_type "
                                  f"{msg.param_type} not supported (REAL32 or an integer "
                                  "type of up to 32 bits)")
            if name in self.params:
                out.append(self._reply(peer, self._param_value(name)))
            return out
        value = self._decode_param_value(msg.param_value, msg.param_type)
        if abs(value) >= FLT_MAX and name in self.params:
            spec = self.params.spec(name)
            if (spec.max if value > 0 else -spec.min) == math.inf:
                value = math.copysign(math.inf, value)  # FLT_MAX (or inf) means no limit
        ok, reason = self.params.set(name, value, armed=bool(self.fc.commander.armed))
        if not ok:
            self.stats.params_refused += 1
            out = self._texts_now(Severity.WARNING, f"Param set: {reason}")
            if name in self.params:
                out.append(self._reply(peer, self._param_value(name)))
            return out
        self.params.apply_to(self.fc)
        return self._broadcast(self._param_value(name))

    # ------------------------------------------------------------------ mission
    def _on_mission_request_list(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, mavlink.MAVLink_mission_count_message(
            peer.sysid, peer.compid, 0, getattr(msg, "mission_type", 0)))]

    def _mission_ack(self, msg: Any, peer: Destination, result: int) -> list[Output]:
        if not self._targets_me(msg.target_system, msg.target_component):
            return []
        return [self._reply(peer, mavlink.MAVLink_mission_ack_message(
            peer.sysid, peer.compid, result, getattr(msg, "mission_type", 0)))]

    def _on_mission_count(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        result = M.MAV_MISSION_ACCEPTED if msg.count == 0 else M.MAV_MISSION_NO_SPACE
        return self._mission_ack(msg, peer, result)

    def _on_mission_clear_all(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        return self._mission_ack(msg, peer, M.MAV_MISSION_ACCEPTED)

    def _on_mission_other(self, msg: Any, peer: Destination, now: float) -> list[Output]:
        return self._mission_ack(msg, peer, M.MAV_MISSION_UNSUPPORTED)

