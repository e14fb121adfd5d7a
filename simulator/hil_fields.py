"""The plant's readings as HIL message records (:mod:`quadbase.hil_messages`, which
gives every field's unit; PX4 units).

Pure data conversion, no pymavlink: from the sensor suite's readings, the true state
and the battery to HIL_SENSOR, HIL_GPS, HIL_STATE_QUATERNION and BATTERY_STATUS fields,
rounded and clamped to the wire's integer types where the message has them.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from quadbase.hil_messages import (
    BATTERY_LOW,
    BITS_ACCEL,
    BITS_BARO,
    BITS_GYRO,
    BITS_MAG,
    BatteryStatus,
    HilGps,
    HilSensor,
    HilStateQuaternion,
)

from .environment import GRAVITY_M_S2
from .sensors import ISA_EXPONENT, ISA_LAPSE_RATE_K_M, ISA_SEA_LEVEL_TEMPERATURE_K

if TYPE_CHECKING:  # annotations only: the codec takes any object with these fields
    from quadbase.geo import LocalProjection

    from .airframe import BatterySpec
    from .battery import BatteryState
    from .sensor_suite import SensorReadings
    from .sensors import BaroReading, GpsReading, MagReading

__all__ = [
    "battery_status",
    "hil_gps",
    "hil_sensor",
    "hil_sensor_fields",
    "hil_state_quaternion",
    "hil_state_quaternion_fields",
]

_UINT16_MAX = 0xFFFF
_INT16_MAX = 0x7FFF


def hil_sensor(time_usec: int, readings: SensorReadings, last_mag: MagReading | None = None,
               last_baro: BaroReading | None = None) -> HilSensor:
    """HIL_SENSOR fields from :class:`simulator.sensor_suite.SensorReadings`.

    A sensor that has no new sample repeats ``last_mag`` / ``last_baro`` (the previous
    sample, or zeros) with its ``fields_updated`` bits clear, as PX4's simulators do.
    """
    return HilSensor(*hil_sensor_fields(time_usec, readings, last_mag, last_baro))


def hil_sensor_fields(time_usec: int, readings: SensorReadings,
                      last_mag: MagReading | None = None,
                      last_baro: BaroReading | None = None) -> tuple[Any, ...]:
    """The fields of :func:`hil_sensor` as a plain tuple in MAVLink's field order.

    ``(time_usec, xacc, ..., temperature, fields_updated, id)``: what
    ``MAVLink.hil_sensor_encode(*fields)`` takes, without building a record (the plant
    process's hot path).
    """
    imu, mag, baro = readings.imu, readings.mag, readings.baro
    bits = BITS_ACCEL | BITS_GYRO
    if mag is not None:
        bits |= BITS_MAG
    else:
        mag = last_mag
    if baro is not None:
        bits |= BITS_BARO
    else:
        baro = last_baro
    ax, ay, az = imu.accel_frd_m_s2
    gx, gy, gz = imu.gyro_frd_rad_s
    mx, my, mz = mag.field_frd_gauss if mag is not None else (0.0, 0.0, 0.0)
    if baro is not None:
        p, alt, temp = baro.abs_pressure_hpa, baro.pressure_alt_m, baro.temperature_degc
    else:
        p = alt = temp = 0.0
    return (time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, p, 0.0, alt, temp, bits, 0)


def hil_gps(time_usec: int, gps: GpsReading) -> HilGps:
    """HIL_GPS fields from a :class:`simulator.sensors.GpsReading`."""
    vn, ve, vd = gps.vel_ned_m_s
    return HilGps(
        time_usec=time_usec,
        fix_type=int(gps.fix_type),
        lat=round(gps.lat_deg * 1e7),
        lon=round(gps.lon_deg * 1e7),
        alt=round(gps.alt_amsl_m * 1000.0),
        eph=min(65535, round(gps.eph_m * 100.0)),
        epv=min(65535, round(gps.epv_m * 100.0)),
        vel=min(65535, round(gps.ground_speed_m_s * 100.0)),
        vn=round(vn * 100.0),
        ve=round(ve * 100.0),
        vd=round(vd * 100.0),
        cog=min(35999, round(gps.course_over_ground_deg * 100.0)) % 36000,
        satellites_visible=int(gps.satellites_visible),
    )


def _clamp_int(value: float, lo: int, hi: int) -> int:
    return lo if value <= lo else (hi if value >= hi else round(value))


def hil_state_quaternion(
    time_usec: int,
    state: Sequence[float],
    specific_force_frd_m_s2: Sequence[float],
    projection: LocalProjection,
    wind_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
) -> HilStateQuaternion:
    """HIL_STATE_QUATERNION (ground truth) fields from the plant's true state.

    Parameters
    ----------
    time_usec : int
        Timestamp [us] (the same clock as HIL_SENSOR).
    state : sequence of 13 float
        Position NED [m] from home, velocity NED [m/s], quaternion (w, x, y, z) rotating
        FRD into NED, body rates FRD [rad/s] (:attr:`simulator.plant.Plant.state`).
    specific_force_frd_m_s2 : sequence of 3 float
        True specific force, body FRD [m/s^2] (sent in mG).
    projection : quadbase.geo.LocalProjection
        Home point: NED position to latitude, longitude, altitude AMSL.
    wind_ned_m_s : sequence of 3 float
        Air velocity NED [m/s]; airspeed is the speed relative to it.

    Notes
    -----
    Velocities saturate at the int16 range (+-327.67 m/s), airspeeds at uint16 and
    accelerations at +-32.767 g. Indicated airspeed is the true airspeed scaled by the
    square root of the ISA density ratio at the vehicle's altitude AMSL.
    """
    f = hil_state_quaternion_fields(time_usec, state, specific_force_frd_m_s2, projection,
                                    wind_ned_m_s)
    return HilStateQuaternion(f[0], f[1:5], *f[5:])


def hil_state_quaternion_fields(time_usec: int, state: Sequence[float],
                                specific_force_frd_m_s2: Sequence[float],
                                projection: LocalProjection,
                                wind_ned_m_s: Sequence[float] = (0.0, 0.0, 0.0),
                                ) -> tuple[Any, ...]:
    """The fields of :func:`hil_state_quaternion` as one flat tuple in MAVLink's wire
    order, the quaternion's four floats inline: ``(time_usec, qw, qx, qy, qz, rollspeed,
    ..., zacc)`` (the plant process's hot path packs it without building a record)."""
    n, e, d, vn, ve, vd, qw, qx, qy, qz, p, q, r = state
    lat, lon, alt = projection.to_geodetic(n, e, d)
    wn, we, wd = wind_ned_m_s
    tas = math.sqrt((vn - wn) ** 2 + (ve - we) ** 2 + (vd - wd) ** 2)
    theta = 1.0 - ISA_LAPSE_RATE_K_M * alt / ISA_SEA_LEVEL_TEMPERATURE_K
    ias = tas * math.sqrt(theta ** (ISA_EXPONENT - 1.0)) if theta > 0.0 else 0.0
    to_mg = 1000.0 / GRAVITY_M_S2
    ax, ay, az = specific_force_frd_m_s2
    return (time_usec, qw, qx, qy, qz, p, q, r, round(lat * 1e7), round(lon * 1e7),
            round(alt * 1000.0),
            _clamp_int(vn * 100.0, -32768, 32767), _clamp_int(ve * 100.0, -32768, 32767),
            _clamp_int(vd * 100.0, -32768, 32767), _clamp_int(ias * 100.0, 0, 65535),
            _clamp_int(tas * 100.0, 0, 65535), _clamp_int(ax * to_mg, -32768, 32767),
            _clamp_int(ay * to_mg, -32768, 32767), _clamp_int(az * to_mg, -32768, 32767))

def battery_status(reading: BatteryState, spec: BatterySpec) -> BatteryStatus:
    """BATTERY_STATUS fields from a :class:`simulator.battery.BatteryState`.

    Parameters
    ----------
    reading : BatteryState
        Terminal voltage [V], current [A], state of charge [0..1], charge used [mAh].
    spec : simulator.airframe.BatterySpec
        The pack (cell count, capacity, open-circuit cell voltages full and empty).

    Notes
    -----
    Each cell reads the terminal voltage over the cell count (cells 1-10 in
    ``voltages``, 11-14 in ``voltages_ext``); a pack of more than 14 cells reports the
    total in cell 1 (and the excess over 65.534 V in cell 2), as the message's
    definition says. ``energy_consumed`` is the energy drawn from the cells since full
    charge at their open-circuit voltage (which falls linearly with the charge), the
    same reference as ``current_consumed``. ``charge_state`` is OK, LOW, CRITICAL or
    EMERGENCY at PX4's default thresholds (`BATTERY_LOW`). Battery function ALL, type
    LIPO, temperature unknown, no time estimate.
    """
    cells, v = spec.cells, reading.voltage_v
    mv = [_UINT16_MAX] * 10
    ext = [0, 0, 0, 0]
    if cells <= 14:
        cell_mv = _clamp_int(1000.0 * v / cells, 0, _UINT16_MAX - 1)
        for k in range(cells):
            if k < 10:
                mv[k] = cell_mv
            else:
                ext[k - 10] = cell_mv
    else:
        total = _clamp_int(1000.0 * v, 0, 2 * (_UINT16_MAX - 1))
        mv[0] = min(total, _UINT16_MAX - 1)
        if total > mv[0]:
            mv[1] = total - mv[0]
    used = 1.0 - reading.state_of_charge  # fraction of the capacity drawn since full
    dv = spec.cell_full_v - spec.cell_empty_v
    energy_j = (3.6 * spec.capacity_mah * cells
                * (spec.cell_full_v * used - 0.5 * dv * used * used))
    soc = reading.state_of_charge
    low, critical, emergency = BATTERY_LOW
    charge_state = (1 if soc > low else 2 if soc > critical else 3 if soc > emergency else 4)
    return BatteryStatus(
        id=0, battery_function=1, type=1, temperature=_INT16_MAX, voltages=tuple(mv),
        current_battery=_clamp_int(100.0 * reading.current_a, -1, 32767),
        current_consumed=round(reading.consumed_mah),
        energy_consumed=round(energy_j / 100.0),
        battery_remaining=_clamp_int(100.0 * soc, 0, 100),
        time_remaining=0, charge_state=charge_state,
        voltages_ext=(ext[0], ext[1], ext[2], ext[3]), mode=0,
        fault_bitmask=0)

