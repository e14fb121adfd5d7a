"""The plant's hot-path MAVLink codec and the rule for incoming actuator commands.

Part of the plant's HIL server (`simulator.hil_server`). pymavlink spends ~5 us building
and packing a HIL_SENSOR and ~7 us (``parse_buffer``) on one HIL_ACTUATOR_CONTROLS;
framing them here from the MAVLink 2 wire format takes ~1 us each, byte for byte the
same. Anything else, and any actuator datagram that is not exactly one unsigned MAVLink 2
frame with a good checksum, goes through pymavlink's ``parse_buffer``
(`simulator.hil_peer`). The flight controller has its own codec (`firmware_py.hil_link`):
neither process imports the other, each stays plug-compatible with PX4's.

The ids are those PX4's Gazebo plugin uses: system 1, component 200 (MAV_COMP_ID_IMU).
"""

from __future__ import annotations

from collections.abc import Sequence

from pymavlink.dialects.v20 import common as mavlink

from quadbase.hil_messages import BatteryStatus, HilGps
from quadbase.mavlink_frame import crc16

__all__ = [
    "ARMED_FLAG",
    "COMPONENT_ID",
    "GROUND_TRUTH_ID",
    "LOCKSTEP_FLAG",
    "SYSTEM_ID",
    "decode_actuator_controls",
    "pack_battery_status",
    "pack_hil_gps",
    "sanitize_controls",
]

Buffer = bytes | bytearray | memoryview

SYSTEM_ID = 1
COMPONENT_ID = mavlink.MAV_COMP_ID_IMU  # 200, as PX4's Gazebo plugin
LOCKSTEP_FLAG = 1  # HIL_ACTUATOR_CONTROLS.flags bit 0
ARMED_FLAG = mavlink.MAV_MODE_FLAG_SAFETY_ARMED
GROUND_TRUTH_ID = mavlink.MAVLINK_MSG_ID_HIL_STATE_QUATERNION  # 115

HIL_SENSOR = mavlink.MAVLink_hil_sensor_message
HS_ID = HIL_SENSOR.id
HS_CRC_EXTRA = HIL_SENSOR.crc_extra
HS_PACK = HIL_SENSOR.unpacker.pack
GPS = mavlink.MAVLink_hil_gps_message
_GPS_PACK = GPS.unpacker.pack
GROUND_TRUTH = mavlink.MAVLink_hil_state_quaternion_message
GT_PACK = GROUND_TRUTH.unpacker.pack
BATTERY = mavlink.MAVLink_battery_status_message
_BAT_PACK = BATTERY.unpacker.pack
_ACT = mavlink.MAVLink_hil_actuator_controls_message
ACT_ID = _ACT.id
_ACT_CRC_EXTRA = bytes((_ACT.crc_extra,))
_ACT_STRUCT = _ACT.unpacker  # time_usec, flags, controls[16], mode (wire order)
_ACT_LEN = _ACT_STRUCT.size


def decode_actuator_controls(data: Buffer) -> tuple[int, int, tuple[float, ...], int] | None:
    """(time_usec, flags, controls (16), mode) of a datagram holding exactly one unsigned
    MAVLink 2 HIL_ACTUATOR_CONTROLS with a valid checksum; None for anything else."""
    n = len(data)
    if n < 12 or data[0] != 0xFD or data[2] != 0 or data[7] != ACT_ID or data[8] or data[9]:
        return None
    plen = data[1]
    if n != plen + 12 or plen > _ACT_LEN:
        return None
    raw = bytes(data)
    if crc16(raw[1:10 + plen] + _ACT_CRC_EXTRA) != raw[10 + plen] | (raw[11 + plen] << 8):
        return None
    v = _ACT_STRUCT.unpack(raw[10:10 + plen] + bytes(_ACT_LEN - plen))
    return v[0], v[1], v[2:18], v[18]


def pack_hil_gps(g: HilGps) -> bytes:
    """HIL_GPS payload (wire order) from a `quadbase.hil_messages.HilGps`."""
    return _GPS_PACK(g.time_usec, g.lat, g.lon, g.alt, g.eph, g.epv, g.vel, g.vn, g.ve,
                     g.vd, g.cog, g.fix_type, g.satellites_visible, g.id, g.yaw)


def pack_battery_status(b: BatteryStatus) -> bytes:
    """BATTERY_STATUS payload (wire order) from a `quadbase.hil_messages.BatteryStatus`."""
    return _BAT_PACK(b.current_consumed, b.energy_consumed, b.temperature, *b.voltages,
                     b.current_battery, b.id, b.battery_function, b.type,
                     b.battery_remaining, b.time_remaining, b.charge_state,
                     *b.voltages_ext, b.mode, b.fault_bitmask)


def sanitize_controls(controls: Sequence[float], n: int) -> tuple[tuple[float, ...], bool, bool]:
    """ESC commands in [0, 1] from the first ``n`` HIL_ACTUATOR_CONTROLS channels.

    Returns ``(commands, nonfinite, clamped)``: a non-finite value (NaN, +-inf) gives 0
    (motor stopped) and sets ``nonfinite``; a finite value outside [0, 1] is clamped and
    sets ``clamped``.
    """
    out: list[float] = []
    nonfinite = clamped = False
    for c in controls[:n]:
        if c - c != 0.0:  # NaN or +-inf
            nonfinite = True
            c = 0.0
        elif c < 0.0:
            clamped = True
            c = 0.0
        elif c > 1.0:
            clamped = True
            c = 1.0
        out.append(c)
    if len(out) < n:
        raise ValueError(f"controls need {n} channels, got {len(out)}")
    return tuple(out), nonfinite, clamped
