"""Typed messages passed between the flight controller's blocks.

Every message is an immutable (frozen, slotted) dataclass that carries its sensor
timestamp ``time_us`` (microseconds, in whatever time base the sensor samples use:
Unix epoch or time since boot; only differences are ever used). Vectors are tuples of
three Python floats. Frames follow the project convention: world NED, body FRD,
quaternions (w, x, y, z) Hamilton rotating body FRD vectors into NED, Euler angles
roll-pitch-yaw in Z-Y-X order, SI units and radians.
"""

from __future__ import annotations

from dataclasses import dataclass

Vec3 = tuple[float, float, float]
"""A 3-vector as a tuple of floats."""

Quat = tuple[float, float, float, float]
"""A unit quaternion (w, x, y, z)."""


@dataclass(frozen=True, slots=True)
class ImuSample:
    """One accepted accelerometer + gyroscope sample.

    Attributes
    ----------
    time_us : int
        Sensor timestamp [us].
    accel_frd_m_s2 : Vec3
        Specific force in body FRD [m/s^2]; at rest and level (0, 0, -g).
    gyro_frd_rad_s : Vec3
        Angular rate in body FRD [rad/s], as measured (gyro bias not removed).
    """

    time_us: int
    accel_frd_m_s2: Vec3
    gyro_frd_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class MagSample:
    """One accepted magnetometer sample.

    Attributes
    ----------
    time_us : int
        Sensor timestamp [us].
    field_frd_gauss : Vec3
        Magnetic flux density in body FRD [gauss].
    """

    time_us: int
    field_frd_gauss: Vec3


@dataclass(frozen=True, slots=True)
class BaroSample:
    """One accepted barometer sample, as received.

    Attributes
    ----------
    time_us : int
        Sensor timestamp [us].
    pressure_hpa : float
        Absolute static pressure [hPa].
    pressure_alt_m : float
        Pressure altitude above mean sea level [m] (not referenced to the start point).
    temperature_degc : float
        Sensor temperature [degC].
    """

    time_us: int
    pressure_hpa: float
    pressure_alt_m: float
    temperature_degc: float


@dataclass(frozen=True, slots=True)
class GpsSample:
    """One GNSS fix in SI units.

    Attributes
    ----------
    time_us : int
        Sensor timestamp [us].
    lat_deg : float
        Geodetic latitude [deg], north positive.
    lon_deg : float
        Longitude [deg], east positive.
    alt_amsl_m : float
        Altitude above mean sea level [m].
    vel_ned_m_s : Vec3
        Velocity in NED [m/s].
    eph_m : float
        Horizontal position accuracy (HDOP-like) [m]; ``math.inf`` if unknown.
    epv_m : float
        Vertical position accuracy (VDOP-like) [m]; ``math.inf`` if unknown.
    fix_type : int
        MAVLink GPS_FIX_TYPE (0-1 no fix, 2 2D, 3 3D, 4 DGPS, 5 RTK float, 6 RTK fixed).
    satellites : int
        Number of satellites visible; -1 if unknown.
    """

    time_us: int
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    vel_ned_m_s: Vec3
    eph_m: float
    epv_m: float
    fix_type: int
    satellites: int


@dataclass(frozen=True, slots=True)
class AttitudeEstimate:
    """Output of the attitude filter.

    Attributes
    ----------
    time_us : int
        Timestamp of the IMU sample that produced it [us].
    q_wxyz : Quat
        Unit quaternion rotating body FRD vectors into NED.
    roll_rad, pitch_rad, yaw_rad : float
        Z-Y-X Euler angles [rad]; yaw in (-pi, pi], 0 = north, positive east.
    rates_frd_rad_s : Vec3
        Body rates with the estimated gyro bias removed [rad/s].
    gyro_bias_frd_rad_s : Vec3
        Estimated gyro bias [rad/s] (measured = true + bias).
    """

    time_us: int
    q_wxyz: Quat
    roll_rad: float
    pitch_rad: float
    yaw_rad: float
    rates_frd_rad_s: Vec3
    gyro_bias_frd_rad_s: Vec3


@dataclass(frozen=True, slots=True)
class AltitudeEstimate:
    """Output of the altitude filter.

    Attributes
    ----------
    time_us : int
        Timestamp of the IMU sample that produced it [us].
    altitude_m : float
        Height above the start point [m], up positive (NED z = -altitude_m).
    climb_rate_m_s : float
        Vertical speed [m/s], up positive (NED vz = -climb_rate_m_s).
    """

    time_us: int
    altitude_m: float
    climb_rate_m_s: float


@dataclass(frozen=True, slots=True)
class SensorStatus:
    """Health of one sensor.

    Attributes
    ----------
    healthy : bool
        True once the sensor has delivered enough consecutive valid samples and has
        not been rejected or timed out since.
    reason : str
        Why it is unhealthy (``""`` when healthy), e.g. ``"no data"``,
        ``"xacc not finite"``, ``"|ygyro| > 35 rad/s"``, ``"timeout"``.
    reject_count : int
        Number of samples rejected since the intake was created or reset.
    """

    healthy: bool = False
    reason: str = "no data"
    reject_count: int = 0


_NO_DATA = SensorStatus()


@dataclass(frozen=True, slots=True)
class SensorHealth:
    """Health of all sensors seen by the intake.

    A new record is produced only when something changes, so ``a is b`` tells that
    nothing changed between two intake results.

    Attributes
    ----------
    time_us : int
        Sensor time of the last change [us] (0 before any sample).
    accel, gyro, mag, baro, gps : SensorStatus
        Per-sensor status.
    clock : SensorStatus
        Timestamp sanity: unhealthy after a non-increasing ``time_usec``;
        ``reject_count`` counts such samples.
    dt_clamped_count : int
        Number of sample intervals outside [dt_min, dt_max] that were clamped.
    """

    time_us: int = 0
    accel: SensorStatus = _NO_DATA
    gyro: SensorStatus = _NO_DATA
    mag: SensorStatus = _NO_DATA
    baro: SensorStatus = _NO_DATA
    gps: SensorStatus = _NO_DATA
    clock: SensorStatus = _NO_DATA
    dt_clamped_count: int = 0

    @property
    def imu_healthy(self) -> bool:
        """True if both accelerometer and gyroscope are healthy."""
        return self.accel.healthy and self.gyro.healthy


@dataclass(frozen=True, slots=True)
class IntakeResult:
    """What the sensor intake made of one HIL_SENSOR message.

    Attributes
    ----------
    time_us : int
        The message's ``time_usec`` [us].
    dt_s : float
        Interval since the previous accepted message [s], clamped to the intake's
        [dt_min, dt_max]; the nominal interval for the first message or after a reset;
        0.0 when ``time_ok`` is False.
    imu : ImuSample or None
        Accelerometer + gyro sample, or None if either was not updated or rejected.
    mag : MagSample or None
        Magnetometer sample, or None if not updated or rejected.
    baro : BaroSample or None
        Barometer sample as received, or None if not updated or rejected.
    baro_alt_m : float or None
        Barometric height above the start reference [m], up positive; None while the
        reference is being averaged or when ``baro`` is None.
    health : SensorHealth
        Health of all sensors after this message.
    time_ok : bool
        False if ``time_usec`` did not increase; such a message is skipped entirely
        (all samples None).
    reset : bool
        True if the sender flagged a simulation reset (``fields_updated`` bit 31 rising);
        the estimator should re-initialise.
    rebased : bool
        True if ``time_us`` starts a new time base with this message (a reset, or a
        sender whose clock jumped and stayed there, see ``IntakeParams``): later stages
        that compare time stamps must re-anchor instead of seeing time go backwards.
    """

    time_us: int
    dt_s: float
    imu: ImuSample | None
    mag: MagSample | None
    baro: BaroSample | None
    baro_alt_m: float | None
    health: SensorHealth
    time_ok: bool = True
    reset: bool = False
    rebased: bool = False
