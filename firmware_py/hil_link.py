"""The flight controller's side of the HIL link to a PX4-style simulator (MAVLink 2, UDP).

As PX4's ``simulator_mavlink`` does: the flight controller talks first (a HEARTBEAT,
so that a simulator waiting for its first datagram starts), then sends a HEARTBEAT at
1 Hz carrying the armed bit in ``base_mode``, and answers every HIL_SENSOR with one
HIL_ACTUATOR_CONTROLS (motor commands in [0, 1] in PX4's quad-X order in controls[0..3],
``mode`` with MAV_MODE_FLAG_SAFETY_ARMED while armed, ``flags`` bit 0 = lockstep).
HIL_GPS is converted to a typed GPS sample. Counters tell how many sensor samples came
in, were handled and were answered.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pymavlink.dialects.v20 import common as mavlink

from .intake import gps_sample_from_hil_gps
from .messages import GpsSample

__all__ = ["HilCounters", "HilLink", "LOCKSTEP_FLAG"]

LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0, as PX4 sets it in lockstep
_ARMED = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
_ZEROS = (0.0,) * 16


@dataclass
class HilCounters:
    """What crossed the HIL link."""

    sensor_received: int = 0
    sensor_handled: int = 0
    actuator_sent: int = 0
    gps_received: int = 0
    heartbeats_sent: int = 0
    malformed: int = 0
    other: int = 0
    bad_sensor: int = 0
    by_type: dict = field(default_factory=dict)


class _Capture:
    def __init__(self) -> None:
        self.data = b""

    def write(self, data: bytes) -> None:
        self.data = bytes(data)


class HilLink:
    """Packs and parses the HIL messages; the shell owns the socket."""

    def __init__(self, sysid: int = 1, compid: int = 1, lockstep: bool = True) -> None:
        self._cap = _Capture()
        self.mav = mavlink.MAVLink(self._cap, srcSystem=sysid, srcComponent=compid)
        self.parser = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
        self.parser.robust_parsing = True
        self.flags = LOCKSTEP_FLAG if lockstep else 0
        self.counters = HilCounters()

    def heartbeat(self, armed: bool) -> bytes:
        """A 1 Hz HEARTBEAT for the simulator (quadrotor, armed bit in base_mode)."""
        base = mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | (_ARMED if armed else 0)
        self.mav.heartbeat_send(
            mavlink.MAV_TYPE_QUADROTOR, mavlink.MAV_AUTOPILOT_GENERIC, base, 0,
            mavlink.MAV_STATE_ACTIVE if armed else mavlink.MAV_STATE_STANDBY,
        )
        self.counters.heartbeats_sent += 1
        return self._cap.data

    def actuator_controls(self, time_usec: int, commands, armed: bool) -> bytes:
        """HIL_ACTUATOR_CONTROLS for one handled sensor sample."""
        controls = tuple(float(c) for c in commands) + _ZEROS[len(commands):]
        self.mav.hil_actuator_controls_send(
            time_usec, controls, _ARMED if armed else 0, self.flags
        )
        self.counters.actuator_sent += 1
        return self._cap.data

    def set_message_interval(self, message_id: int, interval_us: float,
                             target_system: int = 0, target_component: int = 0) -> bytes:
        """COMMAND_LONG MAV_CMD_SET_MESSAGE_INTERVAL for the simulator (e.g. id 115,
        HIL_STATE_QUATERNION ground truth, as PX4 asks for it; -1 off, 0 default rate)."""
        self.mav.command_long_send(
            target_system, target_component, mavlink.MAV_CMD_SET_MESSAGE_INTERVAL, 0,
            float(message_id), float(interval_us), 0.0, 0.0, 0.0, 0.0, 0.0)
        return self._cap.data

    def parse(self, data: bytes) -> list:
        """Messages in one datagram; a malformed datagram is counted and gives []."""
        try:
            msgs = self.parser.parse_buffer(data) or []
        except Exception:  # noqa: BLE001 - pymavlink raises assorted errors on garbage
            self.counters.malformed += 1
            return []
        out = []
        for m in msgs:
            if m.get_type() == "BAD_DATA":
                self.counters.malformed += 1
            else:
                out.append(m)
        return out

    def gps_sample(self, msg) -> GpsSample | None:
        """A typed GPS sample from HIL_GPS, or None if its fields are unusable."""
        self.counters.gps_received += 1
        try:
            return gps_sample_from_hil_gps(msg)
        except (ValueError, TypeError, OverflowError):
            self.counters.malformed += 1
            return None
