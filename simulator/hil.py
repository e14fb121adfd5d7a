"""Sensor readings as the fields of MAVLink HIL_SENSOR and HIL_GPS (PX4 units).

Pure data conversion, no pymavlink: the in-process runner hands these records straight
to the flight controller (which reads them by attribute, as it reads a pymavlink
message), and the plant process packs the same fields into MAVLink.

HIL_SENSOR: accelerations m/s^2 (body FRD specific force), gyro rad/s, magnetometer
gauss, abs_pressure hPa, pressure_alt m, temperature degC, ``fields_updated`` bits
0-2 accel, 3-5 gyro, 6-8 mag, 9 abs_pressure, 10 diff_pressure, 11 pressure_alt,
12 temperature (as PX4's simulator bridge reads them).
HIL_GPS: lat/lon degE7, alt mm AMSL, eph/epv cm, vel cm/s, vn/ve/vd cm/s, cog cdeg.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = [
    "BITS_ACCEL",
    "BITS_BARO",
    "BITS_GYRO",
    "BITS_MAG",
    "HilGps",
    "HilSensor",
    "hil_gps",
    "hil_sensor",
]

BITS_ACCEL = 0b111
BITS_GYRO = 0b111 << 3
BITS_MAG = 0b111 << 6
BITS_BARO = (1 << 9) | (1 << 11) | (1 << 12)  # abs_pressure, pressure_alt, temperature


@dataclass(frozen=True, slots=True)
class HilSensor:
    """The fields of one HIL_SENSOR message (MAVLink names and units)."""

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


def hil_sensor(time_usec: int, readings, last_mag=None, last_baro=None) -> HilSensor:
    """HIL_SENSOR fields from :class:`simulator.sensor_suite.SensorReadings`.

    A sensor that has no new sample repeats ``last_mag`` / ``last_baro`` (the previous
    sample, or zeros) with its ``fields_updated`` bits clear, as PX4's simulators do.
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
    return HilSensor(time_usec, ax, ay, az, gx, gy, gz, mx, my, mz, p, 0.0, alt, temp, bits)


def hil_gps(time_usec: int, gps) -> HilGps:
    """HIL_GPS fields from a :class:`simulator.sensors.GpsSample`."""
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
