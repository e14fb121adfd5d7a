"""The HIL messages as records: the fields of MAVLink HIL_SENSOR, HIL_GPS,
HIL_STATE_QUATERNION and BATTERY_STATUS (PX4 units), shared by both ends of the link.

Pure data, no pymavlink: the plant builds these records (:mod:`simulator.hil_fields`),
the in-process runner hands them straight to the flight controller (which reads them by
attribute, as it reads a pymavlink message), and the plant process packs the same
fields into MAVLink.

HIL_SENSOR: accelerations m/s^2 (body FRD specific force), gyro rad/s, magnetometer
gauss, abs_pressure hPa, pressure_alt m, temperature degC, ``fields_updated`` bits
0-2 accel, 3-5 gyro, 6-8 mag, 9 abs_pressure, 10 diff_pressure, 11 pressure_alt,
12 temperature (as PX4's simulator bridge reads them).
HIL_GPS: lat/lon degE7, alt mm AMSL, eph/epv cm, vel cm/s, vn/ve/vd cm/s, cog cdeg.
HIL_STATE_QUATERNION (ground truth): attitude quaternion (w, x, y, z) NED from FRD, body
rates rad/s, lat/lon degE7, alt mm AMSL, vx/vy/vz cm/s NED, ind/true airspeed cm/s,
xacc/yacc/zacc mG (body FRD specific force: what an ideal accelerometer reads, so
-1000 mG on zacc at rest, as HIL_SENSOR's accelerometer in MAVLink's unit).
BATTERY_STATUS: cell voltages mV (UINT16_MAX: no such cell), current_battery cA,
current_consumed mAh, energy_consumed hJ, battery_remaining %, temperature cdegC
(INT16_MAX: unknown).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, NamedTuple

if TYPE_CHECKING:
    from quadbase.geo import LocalProjection

__all__ = [
    "BATTERY_LOW",
    "BITS_ACCEL",
    "BITS_BARO",
    "BITS_GYRO",
    "BITS_MAG",
    "BatteryStatus",
    "HilGps",
    "HilSensor",
    "HilStateQuaternion",
    "state_from_hil_state_quaternion",
]

BITS_ACCEL = 0b111
BITS_GYRO = 0b111 << 3
BITS_MAG = 0b111 << 6
BITS_BARO = (1 << 9) | (1 << 11) | (1 << 12)  # abs_pressure, pressure_alt, temperature
BATTERY_LOW = (0.15, 0.07, 0.05)  # charge thresholds LOW, CRITICAL, EMERGENCY (PX4's
#                                   BAT_LOW_THR, BAT_CRIT_THR, BAT_EMERGEN_THR defaults)


class HilSensor(NamedTuple):
    """The fields of one HIL_SENSOR message (MAVLink names and units).

    A named tuple: built once per control cycle, so it must be cheap.
    """

    time_usec: int
    xacc: float
    yacc: float
    zacc: float
    xgyro: float
    ygyro: float
    zgyro: float
    xmag: float
    ymag: float
    zmag: float
    abs_pressure: float
    diff_pressure: float
    pressure_alt: float
    temperature: float
    fields_updated: int
    id: int = 0


@dataclass(frozen=True, slots=True)
class HilGps:
    """The fields of one HIL_GPS message (MAVLink names and units)."""

    time_usec: int
    fix_type: int
    lat: int
    lon: int
    alt: int
    eph: int
    epv: int
    vel: int
    vn: int
    ve: int
    vd: int
    cog: int
    satellites_visible: int
    id: int = 0
    yaw: int = 0


@dataclass(frozen=True, slots=True)
class HilStateQuaternion:
    """The fields of one HIL_STATE_QUATERNION message (MAVLink names, order and units)."""

    time_usec: int
    attitude_quaternion: tuple[float, float, float, float]
    rollspeed: float
    pitchspeed: float
    yawspeed: float
    lat: int
    lon: int
    alt: int
    vx: int
    vy: int
    vz: int
    ind_airspeed: int
    true_airspeed: int
    xacc: int
    yacc: int
    zacc: int


class BatteryStatus(NamedTuple):
    """The fields of one BATTERY_STATUS message (MAVLink names, order and units)."""

    id: int
    battery_function: int
    type: int
    temperature: int
    voltages: tuple[int, ...]
    current_battery: int
    current_consumed: int
    energy_consumed: int
    battery_remaining: int
    time_remaining: int
    charge_state: int
    voltages_ext: tuple[int, int, int, int]
    mode: int
    fault_bitmask: int


def state_from_hil_state_quaternion(msg: Any, projection: LocalProjection) -> tuple[float, ...]:
    """The 13-float state (as :attr:`simulator.plant.Plant.state`) that a
    HIL_STATE_QUATERNION reports: the inverse of the plant's
    :func:`simulator.hil_fields.hil_state_quaternion` up to the message's resolution
    (position via lat/lon degE7 and alt mm: about 1 cm and 1 mm; velocity 1 cm/s;
    quaternion and rates float32 on the wire).

    Parameters
    ----------
    msg : object
        The message's fields by attribute (a :class:`HilStateQuaternion` or a decoded
        pymavlink message).
    projection : quadbase.geo.LocalProjection
        The home point the sender used (the NED origin).
    """
    n, e, d = projection.to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
    qw, qx, qy, qz = msg.attitude_quaternion
    return (n, e, d, msg.vx * 0.01, msg.vy * 0.01, msg.vz * 0.01, float(qw), float(qx),
            float(qy), float(qz), float(msg.rollspeed), float(msg.pitchspeed),
            float(msg.yawspeed))
