"""The flight controller's side of the HIL link to a PX4-style simulator (MAVLink 2, UDP).

As PX4's ``simulator_mavlink`` does: the flight controller talks first (a HEARTBEAT,
so that a simulator waiting for its first datagram starts), then sends a HEARTBEAT at
1 Hz carrying the armed bit in ``base_mode``, and answers every HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS (motor commands in [0, 1] in PX4's quad-X order in controls[0..3],
``mode`` with MAV_MODE_FLAG_SAFETY_ARMED while armed, ``flags`` bit 0 = lockstep).
HIL_GPS is converted to a typed GPS sample, BATTERY_STATUS to a battery reading (a
simulator that sends none, such as PX4's Gazebo, leaves the battery unknown). Counters
tell how many sensor samples came in, were handled and were answered.

Hot path. The messages the simulator sends every cycle (HIL_SENSOR, HIL_GPS,
HIL_STATE_QUATERNION, BATTERY_STATUS) are decoded here from the MAVLink 2 wire format
with ``struct``, after checking each frame's CRC (CRC-16/MCRF4XX over the header and
payload plus the message's CRC_EXTRA, as the MAVLink 2 spec defines it); the reply is
framed here too. That is about 1.5 us a message where pymavlink's ``parse_buffer`` and
``pack`` take 7 and 5 us. A datagram may hold several frames (a simulator may batch the
messages of one sample). Anything else (MAVLink 1, signed frames, other message ids, a
bad checksum or a truncated frame anywhere in the datagram) goes through pymavlink's
parser as a whole, which drops and counts what is bad. The decoded records carry the
fields in the names and units of the MAVLink message, like pymavlink's.

Both processes frame their own hot messages (the plant in `simulator.hil_server`): each
is plug-compatible with PX4's counterpart and neither imports the other.
"""

from __future__ import annotations

from collections import namedtuple
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from pymavlink.dialects.v20 import common as mavlink

from quadbase.mavlink_frame import HEADER_LEN, MAGIC_V2, MIN_FRAME_LEN, crc16, frame_v2

from .intake import gps_sample_from_hil_gps
from .messages import GpsSample

__all__ = ["BatteryReading", "HilCounters", "HilLink", "LOCKSTEP_FLAG", "battery_reading",
           "decode_frames"]

LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0, as PX4 sets it in lockstep
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_ZEROS = (0.0,) * 16
class _Spec:
    """How to check and decode one message id (from pymavlink's message class)."""

    __slots__ = ("crc_extra", "make", "size", "unpack")
    crc_extra: bytes
    make: Callable[[Sequence[Any]], Any]
    size: int
    unpack: Callable[[bytes], tuple[Any, ...]]

    def __init__(self, cls: Any) -> None:
        self.crc_extra = bytes((cls.crc_extra,))
        self.size = cls.unpacker.size
        self.unpack = cls.unpacker.unpack
        record = _record_type(cls)
        lengths = tuple(cls.array_lengths)
        if not any(lengths):
            self.make = record._make
        else:  # struct gives an array's items one by one: gather them
            self.make = lambda values: record._make(_regroup(values, lengths))


def _regroup(values: Sequence[Any], lengths: Sequence[int]) -> list[Any]:
    """Struct values with each array's items gathered into one tuple (``lengths`` per
    field in wire order, 0 for a scalar)."""
    out: list[Any] = []
    i = 0
    for n in lengths:
        if n:
            out.append(values[i:i + n])
            i += n
        else:
            out.append(values[i])
            i += 1
    return out


def _record_type(cls: Any) -> type[Any]:
    """A named tuple of the message's fields (wire order) that answers ``get_msgId`` and
    ``get_type`` as pymavlink's messages do."""
    # The name and the fields come from the dialect at run time, not from literals.
    base = namedtuple(cls.msgname.title().replace("_", ""),  # type: ignore[misc]
                      cls.ordered_fieldnames)
    msg_id, name = cls.id, cls.msgname
    return type(base.__name__, (base,), {
        "__slots__": (),
        "get_msgId": lambda self: msg_id,
        "get_type": lambda self: name,
        "__doc__": f"The fields of one {name} (MAVLink names and units).",
    })


_FAST = {cls.id: _Spec(cls) for cls in (
    mavlink.MAVLink_hil_sensor_message,
    mavlink.MAVLink_hil_gps_message,
    mavlink.MAVLink_hil_state_quaternion_message,
    mavlink.MAVLink_battery_status_message,
)}
_ACT = mavlink.MAVLink_hil_actuator_controls_message
_ACT_PACK = _ACT.unpacker.pack  # time_usec, flags, controls[16], mode (wire order)


def decode_frames(data: bytes) -> list[Any] | None:
    """The messages of a datagram made only of unsigned MAVLink 2 frames of HIL_SENSOR,
    HIL_GPS, HIL_STATE_QUATERNION or BATTERY_STATUS with good checksums, as named tuples
    of their fields (trailing-zero-trimmed payloads padded back); None if the datagram
    holds anything else (empty, truncated, a bad CRC, another id, MAVLink 1, signed)."""
    n = len(data)
    out: list[Any] = []
    i = 0
    while i < n:
        if n - i < MIN_FRAME_LEN or data[i] != MAGIC_V2 or data[i + 2]:
            return None
        plen = data[i + 1]
        end = i + MIN_FRAME_LEN + plen
        spec = _FAST.get(data[i + 7] | (data[i + 8] << 8) | (data[i + 9] << 16))
        if end > n or spec is None or plen > spec.size:
            return None
        body = i + HEADER_LEN + plen
        if crc16(data[i + 1:body] + spec.crc_extra) != data[body] | (data[body + 1] << 8):
            return None
        payload = data[i + HEADER_LEN:body]
        if plen < spec.size:
            payload += bytes(spec.size - plen)
        out.append(spec.make(spec.unpack(payload)))
        i = end
    return out or None


@dataclass(frozen=True)
class BatteryReading:
    """What a BATTERY_STATUS says, in SI units (None: the sender does not know).

    Attributes
    ----------
    voltage_v : float or None
        Pack voltage [V]: the sum of the cell voltages.
    current_a : float or None
        Current drawn [A].
    remaining : float or None
        Remaining charge [0..1].
    """

    voltage_v: float | None
    current_a: float | None
    remaining: float | None


_CELL_UNKNOWN = 0xFFFF  # voltages[]: UINT16_MAX = cell not present / unknown


def battery_reading(msg: Any) -> BatteryReading:
    """A `BatteryReading` from a BATTERY_STATUS (voltages mV per cell, UINT16_MAX for
    none, cells 11-14 in voltages_ext with 0 for none; current_battery cA, -1 unknown;
    battery_remaining %, -1 unknown). ValueError if it reports nothing usable."""
    cells = [v for v in msg.voltages if v != _CELL_UNKNOWN]
    cells += [v for v in (getattr(msg, "voltages_ext", None) or ()) if v]
    voltage = 1e-3 * sum(cells) if cells else None
    current = 0.01 * msg.current_battery if msg.current_battery >= 0 else None
    remaining = (msg.battery_remaining / 100.0 if 0 <= msg.battery_remaining <= 100
                 else None)
    if voltage is None and current is None and remaining is None:
        raise ValueError("BATTERY_STATUS reports no voltage, current or charge")
    return BatteryReading(voltage, current, remaining)


@dataclass
class HilCounters:
    """What crossed the HIL link (``fast_decoded``: messages decoded without pymavlink).

    ``reply_s`` and ``cycle_s`` sum, over the HIL_SENSOR samples, the wall time from the
    receipt of the datagram to the reply being ready to send and to the end of the
    sample's work (ground-station hooks and the on-board scenario included) [s].
    """

    sensor_received: int = 0
    sensor_handled: int = 0
    actuator_sent: int = 0
    gps_received: int = 0
    battery_received: int = 0
    heartbeats_sent: int = 0
    malformed: int = 0
    other: int = 0
    bad_sensor: int = 0
    fast_decoded: int = 0
    reply_s: float = 0.0
    cycle_s: float = 0.0
    by_type: dict[str, int] = field(default_factory=dict)


class _Capture:
    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class HilLink:
    """Packs and parses the HIL messages; the shell owns the socket.

    Parameters
    ----------
    sysid, compid : int
        Our MAVLink system and component ids.
    lockstep : bool
        Set HIL_ACTUATOR_CONTROLS.flags bit 0 (the FC runs on the simulator's clock).
    fast_codec : bool
        Decode the hot messages and frame HIL_ACTUATOR_CONTROLS here (False: pymavlink
        for everything; the same messages and bytes, slower).
    """

    def __init__(self, sysid: int = 1, compid: int = 1, lockstep: bool = True,
                 fast_codec: bool = True) -> None:
        self._cap = _Capture()
        self.mav = mavlink.MAVLink(self._cap, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser.robust_parsing = True
        self.flags = LOCKSTEP_FLAG if lockstep else 0
        self.fast_codec = fast_codec
        self.counters = HilCounters()
        self._ids = (sysid, compid)

    def heartbeat(self, armed: bool) -> bytes:
        """A 1 Hz HEARTBEAT for the simulator (quadrotor, armed bit in base_mode)."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (_ARMED if armed else 0)
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, base, 0,
            mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY,
        )
        self.counters.heartbeats_sent += 1
        return self._cap.data

    def actuator_controls(self, time_usec: int, commands: Sequence[float], armed: bool) -> bytes:
        """HIL_ACTUATOR_CONTROLS for one handled sensor sample."""
        controls = (*map(float, commands), *_ZEROS[len(commands):])
        mode = _ARMED if armed else 0
        self.counters.actuator_sent += 1
        mav = self.mav
        if not self.fast_codec:
            mav.hil_actuator_controls_send(time_usec, controls, mode, self.flags)
            return self._cap.data
        seq = mav.seq
        mav.seq = (seq + 1) & 0xFF  # one sequence with the pymavlink-packed messages
        return frame_v2(_ACT.id, _ACT.crc_extra,
                        _ACT_PACK(time_usec, self.flags, *controls, mode), seq, *self._ids)

    def set_message_interval(self, message_id: int, interval_us: float,
                             target_system: int = 0, target_component: int = 0) -> bytes:
        """COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL for the simulator (e.g. id 115,
        HIL_STATE_QUATERNION ground truth, as PX4 asks for it; -1 off, 0 default rate)."""
        self.mav.command_long_send(
            target_system, target_component, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
            float(message_id), float(interval_us), 0.0, 0.0, 0.0, 0.0, 0.0)
        return self._cap.data

    def command_long(self, command: int, params: Iterable[float], target_system: int = 0,
                     target_component: int = 0) -> bytes:
        """A COMMAND_LONG for the simulator (``params``: param1..7; target 0: any)."""
        p = [float(v) for v in params]
        if len(p) != 7:
            raise ValueError(f"params: 7 values (param1..7), got {len(p)}")
        self.mav.command_long_send(target_system, target_component, int(command), 0, *p)
        return self._cap.data

    def parse(self, data: bytes) -> list[Any]:
        """Messages in one datagram; a malformed datagram is counted and gives []."""
        if self.fast_codec:
            msgs = decode_frames(data)
            if msgs is not None:
                self.counters.fast_decoded += len(msgs)
                return msgs
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
            self.counters.malformed += 1
            self._reset_parser()
            return []
        if self.parser.buf_len() > 0:  # a truncated frame: never joins the next datagram
            self.counters.malformed += 1
            self._reset_parser()
        out: list[Any] = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.counters.malformed += 1
            else:
                out.append(m)
        return out

    def _reset_parser(self) -> None:
        p = self.parser
        p.buf = bytearray()
        p.buf_index = 0
        p.expected_length = mavlink.HEADER_LEN_V1 + 2

    def gps_sample(self, msg: Any) -> GpsSample | None:
        """A typed GPS sample from HIL_GPS, or None if its fields are unusable."""
        self.counters.gps_received += 1
        try:
            return gps_sample_from_hil_gps(msg)
        except (ValueError, TypeError, OverflowError):
            self.counters.malformed += 1
            return None

    def battery(self, msg: Any) -> BatteryReading | None:
        """A battery reading from BATTERY_STATUS, or None if it reports nothing usable."""
        self.counters.battery_received += 1
        try:
            return battery_reading(msg)
        except (ValueError, TypeError, AttributeError):
            self.counters.malformed += 1
            return None
