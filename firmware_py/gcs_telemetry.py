"""Telemetry of the ground-station link: what the flight controller streams and sends.

Two parts of :class:`firmware_py.gcs_link.GcsLink`: :class:`HomeReference` (home and
the last healthy GPS fix, what positions are measured from) and
:class:`TelemetryStreamer`. Each builder in :data:`BUILDERS` makes one message from the
flight controller's current state (None when there is nothing to say yet, e.g. no
position before the first GPS fix); the link streams them at
:data:`~firmware_py.gcs_wire.DEFAULT_RATES_HZ` or at the rates a peer asked for
(SET_MESSAGE_INTERVAL, REQUEST_DATA_STREAM in ArduPilot's groups, :data:`DATA_STREAMS`)
and answers REQUEST_MESSAGE with them.

Units on the wire are MAVLink's (degE7, mm, cm/s, cdeg, mV, cA); the conversions live
here. Positions: LOCAL_POSITION_NED is north/east of the horizontal estimate from home
and down from home's altitude (the estimator's altitude minus the ground reference at
arming); GLOBAL_POSITION_INT carries the estimate's latitude/longitude and the same
relative altitude; EKF_STATUS_REPORT (ArduPilot's dialect, in the EXTRA3 group as
ArduCopter streams it) says what the estimate is good for. RAW_IMU (scaled as ArduPilot
scales it: mG, mrad/s, mgauss) and HIGHRES_IMU (SI units) carry the last accepted IMU
sample, off until a peer asks for them; SERVO_OUTPUT_RAW carries the motor commands as
PWM ``1000 + 1000 * command`` [us]: what identification from a ground station's log
reads. ``time_boot_ms`` is sensor time
since the first control cycle.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TYPE_CHECKING, Any

from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink

from quadbase.rotations import euler_to_quat

from .autopilot_identity import AutopilotIdentity
from .commander import FlightMode, VehicleState
from .gcs_wire import (
    FIRMWARE_VERSION,
    UINT16_MAX,
    Home,
    clip,
    cm_or_unknown,
)
from .messages import GpsSample
from .position_estimator import PositionEstimate

if TYPE_CHECKING:
    from .commander import CommanderOutput
    from .gcs_wire import LinkStats
    from .loop import FlightController

__all__ = ["BUILDERS", "DATA_STREAMS", "ONLINE_VALUES", "HomeReference", "RcStatus",
           "TelemetryStreamer"]

M = mavlink

DATA_STREAMS = {
    M.MAV_DATA_STREAM_EXTENDED_STATUS: (M.MAVLINK_MSG_ID_SYS_STATUS,
                                        M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
                                        M.MAVLINK_MSG_ID_GPS_RAW_INT,
                                        M.MAVLINK_MSG_ID_MISSION_CURRENT,
                                        M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT,
                                        M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT),
    M.MAV_DATA_STREAM_RAW_SENSORS: (M.MAVLINK_MSG_ID_RAW_IMU,),
    M.MAV_DATA_STREAM_RC_CHANNELS: (M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW,),
    M.MAV_DATA_STREAM_POSITION: (M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
                                 M.MAVLINK_MSG_ID_LOCAL_POSITION_NED,
                                 M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED),
    M.MAV_DATA_STREAM_EXTRA1: (M.MAVLINK_MSG_ID_ATTITUDE, M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION,
                               M.MAVLINK_MSG_ID_ATTITUDE_TARGET),
    M.MAV_DATA_STREAM_EXTRA2: (M.MAVLINK_MSG_ID_VFR_HUD,),
    M.MAV_DATA_STREAM_EXTRA3: (M.MAVLINK_MSG_ID_BATTERY_STATUS,
                               ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT),
}
"""REQUEST_DATA_STREAM groups (ArduPilot's grouping, for what we produce; the targets go
with the estimates they are compared with). RAW_IMU, off by default
(:data:`~firmware_py.gcs_wire.OFF_BY_DEFAULT`), streams once a peer asks for
RAW_SENSORS or ALL (MAVProxy's ``set streamrate N``)."""

_G_M_S2 = 9.80665  # standard gravity: RAW_IMU's milli-g, as ArduPilot scales it
_HIGHRES_IMU_ACCEL_GYRO = 0x3F  # HIGHRES_IMU fields_updated: x/y/z acc and gyro
_HIGHRES_IMU_MAG = 0x1C0  # x/y/z mag

_POSITION_TARGET_HORIZONTAL_IGNORED = (
    M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE
    | M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AX_IGNORE | M.POSITION_TARGET_TYPEMASK_AY_IGNORE
    | M.POSITION_TARGET_TYPEMASK_AZ_IGNORE)


_POSITION_ONLY = 0x0FF8
"""type_mask: only x, y and z used (ArduCopter's POSITION_TARGET_GLOBAL_INT)."""

_APM = ardupilotmega
_EKF_ATTITUDE = _APM.EKF_ATTITUDE
_EKF_UNINITIALIZED = _APM.EKF_UNINITIALIZED
_EKF_CONST_POS_MODE = _APM.EKF_CONST_POS_MODE
_EKF_GPS_GLITCHING = 1 << 15  # ArduPilot's EKF3 sets bit 15 while the GPS glitches
_EKF_VERTICAL = _APM.EKF_VELOCITY_VERT | _APM.EKF_POS_VERT_ABS
_EKF_HORIZONTAL = (_APM.EKF_VELOCITY_HORIZ | _APM.EKF_POS_HORIZ_REL | _APM.EKF_POS_HORIZ_ABS
                   | _APM.EKF_PRED_POS_HORIZ_REL | _APM.EKF_PRED_POS_HORIZ_ABS)
"""EKF_STATUS_REPORT flags (ArduPilot's dialect) while the horizontal estimate is valid:
what DroneKit-style clients test (EKF_POS_HORIZ_ABS, EKF_PRED_POS_HORIZ_ABS) before
they arm."""

RcStatus = Callable[[], tuple[bool, bool]]
"""``rc_status() -> (seen, ok)``: sticks were ever received; they are not lost now."""


class HomeReference:
    """Home (the flight controller's, :attr:`FlightController.home`) and the last
    healthy GPS fix, for the link: what local positions are measured from.

    The core sets home (first valid position estimate, every arming, DO_SET_HOME); this
    notices each new one after a GPS fix or a commander output and calls ``on_home``.

    Parameters
    ----------
    fc : FlightController
        Read for its home, status (ground reference) and estimates.
    on_home : callable
        Called with no argument whenever home changed (the link then sends
        HOME_POSITION at once).
    """

    def __init__(self, fc: FlightController, on_home: Callable[[], None]) -> None:
        self._fc = fc
        self._on_home = on_home
        self._seen: Home | None = None
        self._gps: GpsSample | None = None  # the last healthy GPS sample

    @property
    def home(self) -> Home | None:
        """Home (None before the first valid position estimate)."""
        return self._fc.home

    @property
    def gps(self) -> GpsSample | None:
        """The last GPS sample the intake found healthy (None before any)."""
        return self._gps

    def gps_fix(self, sample: GpsSample) -> None:
        """A GPS sample the intake accepted while healthy: kept; a new home is told."""
        self._gps = sample
        self.check_home()

    def check_home(self) -> None:
        """Call ``on_home`` if the core's home changed since the last look."""
        home = self._fc.home
        if home is not None and home is not self._seen:
            self._seen = home
            self._on_home()

    def fresh_gps(self) -> GpsSample | None:
        """The last GPS sample while the intake reports the GPS healthy, else None."""
        return self._gps if self._fc.intake.health.gps.healthy else None

    def home_altitude_m(self) -> float:
        """The estimator altitude that local positions are measured from [m]: home's,
        or before home the commander's ground reference."""
        home = self._fc.home
        if home is not None:
            return home.ref_altitude_m
        status = getattr(self._fc, "status", None)
        return status.ground_altitude_m if status is not None else 0.0

    def relative_alt_m(self) -> float | None:
        """Altitude above home [m] (None: no altitude estimate yet)."""
        alt = self._fc.altitude
        return None if alt is None else alt.altitude_m - self.home_altitude_m()

    def position(self) -> PositionEstimate | None:
        """The horizontal estimate while valid for position control, else None."""
        pos = self._fc.position
        return pos if pos is not None and pos.valid else None

    def horizontal(self) -> tuple[float, float, float, float]:
        """North, east [m] from home and velocity north, east [m/s] of the estimate;
        0 without a valid estimate or home."""
        pos, home = self.position(), self._fc.home
        if pos is None or home is None:
            return 0.0, 0.0, 0.0, 0.0
        return (pos.north_m - home.north_m, pos.east_m - home.east_m, pos.vel_north_m_s,
                pos.vel_east_m_s)

    def relative_position(self) -> tuple[float, float, float] | None:
        """(north_m, east_m, altitude_above_home_m) of the vehicle from home [m]; None
        without a valid horizontal estimate, home or an altitude estimate."""
        rel = self.relative_alt_m()
        if self.position() is None or self._fc.home is None or rel is None:
            return None
        north, east, _, _ = self.horizontal()
        return north, east, rel


class TelemetryStreamer:
    """Builders of the streamed and requested messages.

    Owns what only telemetry needs: the battery readings, the sensor time of the first
    control cycle (``time_boot_ms``) and whether a commander output was seen.

    Parameters
    ----------
    fc : FlightController
        Whose state the messages describe.
    stats : LinkStats
        ``telemetry_skipped`` is counted here; ``malformed`` goes into SYS_STATUS.
    home : HomeReference
        Home and the GPS fix (positions, HOME_POSITION, GPS_RAW_INT).
    rc_status : RcStatus
        Whether sticks were seen and are not lost (SYS_STATUS's RC bits).
    sysid : int
        Our system id (AUTOPILOT_VERSION's uid).
    autopilot : int
        ``HEARTBEAT.autopilot``.
    param_encoding : {"cast", "bytewise"}
        Announced in AUTOPILOT_VERSION's capabilities.
    identity : AutopilotIdentity, optional
        How HEARTBEAT.custom_mode numbers the modes (ArduCopter's or PX4's); default:
        built from ``autopilot``.
    """

    def __init__(self, fc: FlightController, stats: LinkStats, home: HomeReference,
                 rc_status: RcStatus, sysid: int, autopilot: int,
                 param_encoding: str, identity: AutopilotIdentity | None = None) -> None:
        self.fc = fc
        self.stats = stats
        self._ref = home
        self._rc_status = rc_status
        self.sysid = sysid
        self.autopilot = autopilot
        self.param_encoding = param_encoding
        self.identity = identity if identity is not None else AutopilotIdentity(
            autopilot, param_encoding)
        self.capabilities: int | None = None  # AUTOPILOT_VERSION's bits (the link's)
        self._t0_us: int | None = None  # sensor time of the first control cycle [us]
        self._status_seen = False
        self._battery: tuple[float | None, float | None, float | None] = (None, None, None)
        self._named_next = 0  # which of ONLINE_VALUES NAMED_VALUE_FLOAT sends next

    def on_status(self, status: CommanderOutput) -> None:
        """A new commander output (the first one sets the boot time)."""
        self._status_seen = True
        if self._t0_us is None:
            self._t0_us = status.time_us

    def set_battery(self, voltage_v: float | None, current_a: float | None,
                    remaining: float | None) -> None:
        """Battery readings [V, A, 0..1] (None: unknown)."""
        self._battery = (voltage_v, current_a, remaining)

    def build(self, msg_id: int) -> Any:
        """The message with id ``msg_id`` from the current state, or None (no data yet)."""
        builder = BUILDERS.get(msg_id)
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

    def _heartbeat(self) -> Any:
        c = self.fc.commander
        mode, armed, state = c.mode, c.armed, c.state
        base = M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | M.MAV_MODE_FLAG_STABILIZE_ENABLED
        if armed:
            base |= M.MAV_MODE_FLAG_SAFETY_ARMED
        if mode in (FlightMode.STABILIZE, FlightMode.ALT_HOLD):
            base |= M.MAV_MODE_FLAG_MANUAL_INPUT_ENABLED
        elif mode in (FlightMode.GUIDED, FlightMode.TAKEOFF):  # take-off is inside GUIDED
            base |= M.MAV_MODE_FLAG_GUIDED_ENABLED
        else:
            base |= M.MAV_MODE_FLAG_AUTO_ENABLED | M.MAV_MODE_FLAG_GUIDED_ENABLED
        status = getattr(self.fc, "status", None)
        if armed and status is not None and status.failsafe:
            system_status = M.MAV_STATE_CRITICAL
        else:
            system_status = state.mav_state
        return mavlink.MAVLink_heartbeat_message(
            _mav_type(len(self.fc.vehicle.rotors)), self.autopilot, base,
            self.identity.custom_mode(mode), system_status, 3)

    def _sys_status(self) -> Any:
        present, enabled, health = self._sensor_bits()
        voltage, current, remaining = self._battery
        return mavlink.MAVLink_sys_status_message(
            present, enabled, health, 0,
            UINT16_MAX if voltage is None else clip(round(voltage * 1000), 0, 65534),
            -1 if current is None else clip(round(current * 100), -1, 32767),
            -1 if remaining is None else clip(round(remaining * 100), 0, 100),
            0, self.stats.malformed & 0xFFFF, 0, 0, 0, 0, 0, 0, 0)

    def _sensor_bits(self) -> tuple[int, int, int]:
        """SYS_STATUS's present, enabled and health bits (PX4's meaning): a part's
        health bit is cleared while the flight controller finds it unhealthy
        (:meth:`FlightController.health`: a rejected or silent sensor, a failed motor,
        a loss of control, every sensor while the plant is lost); the controllers are
        enabled while armed; the pre-arm bit says whether arming would be accepted."""
        fc = self.fc
        h = fc.health()
        armed = fc.commander.armed
        gps_seen = self._ref.gps is not None
        rc_seen, rc_ok = self._rc_status()
        prearm_ok = armed or fc.arming_refusal() is None
        battery_seen = self._battery[0] is not None
        items = (  # (bit, present, enabled, healthy)
            (M.MAV_SYS_STATUS_SENSOR_3D_GYRO, True, True, h.gyro),
            (M.MAV_SYS_STATUS_SENSOR_3D_ACCEL, True, True, h.accel),
            (M.MAV_SYS_STATUS_SENSOR_3D_MAG, True, True, h.mag),
            (M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE, True, True, h.baro),
            (M.MAV_SYS_STATUS_SENSOR_GPS, gps_seen, gps_seen, h.gps),
            (M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL, True, armed, h.attitude_control),
            (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION, True, armed, h.attitude_control),
            (M.MAV_SYS_STATUS_SENSOR_YAW_POSITION, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_Z_ALTITUDE_CONTROL, True, armed, True),
            (M.MAV_SYS_STATUS_SENSOR_XY_POSITION_CONTROL, True,
             armed and fc.position_setpoint is not None, True),
            (M.MAV_SYS_STATUS_GEOFENCE, True, fc.geofence.params.enabled,
             not fc.fence_breached),
            (M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS, True, armed, h.motors),
            (M.MAV_SYS_STATUS_SENSOR_RC_RECEIVER, rc_seen, rc_seen, rc_ok),
            (M.MAV_SYS_STATUS_AHRS, True, True, h.ahrs),
            (M.MAV_SYS_STATUS_SENSOR_BATTERY, battery_seen, battery_seen, True),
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

    def _attitude_target(self) -> Any:
        """What the attitude controller tracks (ATTITUDE_TARGET): the set-point's roll,
        pitch and yaw as a quaternion (its yaw is the estimate while a yaw rate is
        commanded, with the rate in ``body_yaw_rate``), the collective thrust [0..1]."""
        sp, att = self.fc.setpoint, self.fc.attitude
        if sp is None or att is None:
            return None
        mask = (M.ATTITUDE_TARGET_TYPEMASK_BODY_ROLL_RATE_IGNORE
                | M.ATTITUDE_TARGET_TYPEMASK_BODY_PITCH_RATE_IGNORE)
        if sp.yaw_rate_rad_s is None:
            yaw, yaw_rate = sp.yaw_rad, 0.0
            mask |= M.ATTITUDE_TARGET_TYPEMASK_BODY_YAW_RATE_IGNORE
        else:
            yaw, yaw_rate = att.yaw_rad, sp.yaw_rate_rad_s
        q = euler_to_quat(sp.roll_rad, sp.pitch_rad, yaw)
        return mavlink.MAVLink_attitude_target_message(
            self._boot_ms(), mask, q, 0.0, 0.0, yaw_rate, self.fc.collective_thrust_norm)

    def _position_target_local(self) -> Any:
        """What the position and altitude controllers track (POSITION_TARGET_LOCAL_NED,
        LOCAL_NED from home like LOCAL_POSITION_NED): x/y and vx/vy of position control's
        set-point (``fc.position_setpoint``; x/y ignored for a velocity-only one, all four
        without position control); z, or only vz in climb-rate control, neither under
        direct throttle; yaw or yaw rate."""
        sp = self.fc.setpoint
        if sp is None:
            return None
        mask = _POSITION_TARGET_HORIZONTAL_IGNORED
        x = y = vx = vy = z = vz = yaw = yaw_rate = 0.0
        flown, home = self.fc.position_setpoint, self._ref.home
        if flown is not None and home is not None:
            mask &= ~(M.POSITION_TARGET_TYPEMASK_VX_IGNORE | M.POSITION_TARGET_TYPEMASK_VY_IGNORE)
            vx, vy = flown.vel_north_m_s, flown.vel_east_m_s
            if flown.north_m is not None and flown.east_m is not None:
                mask &= ~(M.POSITION_TARGET_TYPEMASK_X_IGNORE | M.POSITION_TARGET_TYPEMASK_Y_IGNORE)
                x, y = flown.north_m - home.north_m, flown.east_m - home.east_m
        if sp.throttle is not None:
            mask |= M.POSITION_TARGET_TYPEMASK_Z_IGNORE | M.POSITION_TARGET_TYPEMASK_VZ_IGNORE
        else:
            vz = -sp.climb_rate_m_s
            if sp.altitude_m is None:
                mask |= M.POSITION_TARGET_TYPEMASK_Z_IGNORE
            else:
                z = -(sp.altitude_m - self._ref.home_altitude_m())
        if sp.yaw_rate_rad_s is None:
            yaw = sp.yaw_rad
            mask |= M.POSITION_TARGET_TYPEMASK_YAW_RATE_IGNORE
        else:
            yaw_rate = sp.yaw_rate_rad_s
            mask |= M.POSITION_TARGET_TYPEMASK_YAW_IGNORE
        return mavlink.MAVLink_position_target_local_ned_message(
            self._boot_ms(), M.MAV_FRAME_LOCAL_NED, mask, x, y, z, vx, vy, vz,
            0.0, 0.0, 0.0, yaw, yaw_rate)

    def _nav_goal(self) -> tuple[float, float, float | None] | None:
        """Where the vehicle is going (north, east [m, estimator frame], altitude [m,
        up] or None): AUTO's or RTL's navigator goal, GUIDED's target point; None
        otherwise."""
        fc = self.fc
        nav, mode = fc.nav, fc.commander.mode
        if mode in (FlightMode.AUTO, FlightMode.RTL) and nav.active:
            goal = nav.status.goal if nav.status is not None else None
            return None if goal is None else (goal.north_m, goal.east_m, goal.altitude_m)
        target = nav.target
        if mode is FlightMode.GUIDED and target is not None and (
                target.north_m is not None and target.east_m is not None):
            return target.north_m, target.east_m, target.altitude_m
        return None

    def _nav_controller_output(self) -> Any:
        """NAV_CONTROLLER_OUTPUT as ArduCopter fills it: the attitude set-point's roll,
        pitch and yaw [deg], the bearing [deg] and distance [m] to the goal
        (:meth:`_nav_goal`; 0 without one), the altitude error (set-point minus
        estimate) [m] and the cross-track error [m] (the distance from the set-point's
        path, `PositionFlight.cross_track_m`; 0 when no point is flown)."""
        att, alt, pos = self.fc.attitude, self.fc.altitude, self._ref.position()
        if att is None or alt is None:
            return None
        sp = self.fc.setpoint
        roll, pitch, yaw = (0.0, 0.0, att.yaw_rad) if sp is None else (
            sp.roll_rad, sp.pitch_rad, sp.yaw_rad if sp.yaw_rate_rad_s is None else att.yaw_rad)
        goal = self._nav_goal() if pos is not None else None
        bearing = distance = 0
        alt_error = 0.0
        if goal is not None and pos is not None:
            dn, de = goal[0] - pos.north_m, goal[1] - pos.east_m
            distance = min(round(math.hypot(dn, de)), UINT16_MAX)
            bearing = round(math.degrees(math.atan2(de, dn))) % 360
            if goal[2] is not None:
                alt_error = goal[2] - alt.altitude_m
        if sp is not None and sp.altitude_m is not None:
            alt_error = sp.altitude_m - alt.altitude_m
        xtrack = None if goal is None or pos is None else self.fc.nav.flight.cross_track_m(pos)
        return mavlink.MAVLink_nav_controller_output_message(
            math.degrees(roll), math.degrees(pitch), round(math.degrees(yaw)) % 360,
            bearing, distance, alt_error, 0.0, 0.0 if xtrack is None else xtrack)

    def _position_target_global(self) -> Any:
        """POSITION_TARGET_GLOBAL_INT as ArduCopter sends it: the goal's latitude,
        longitude and altitude AMSL (GLOBAL_INT, only x/y/z used); None without a goal."""
        goal, home = self._nav_goal(), self._ref.home
        if goal is None or home is None:
            return None
        alt = self.fc.altitude
        altitude = goal[2] if goal[2] is not None else (
            alt.altitude_m if alt is not None else home.ref_altitude_m)
        lat, lon = self.fc.estimator.position_filter.to_lat_lon(goal[0], goal[1])
        return mavlink.MAVLink_position_target_global_int_message(
            self._boot_ms(), M.MAV_FRAME_GLOBAL_INT, _POSITION_ONLY, round(lat * 1e7),
            round(lon * 1e7), home.alt_amsl_m + (altitude - home.ref_altitude_m),
            0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)

    def _local_position(self) -> Any:
        rel, alt = self._ref.relative_alt_m(), self.fc.altitude
        if rel is None or alt is None:
            return None
        north, east, vn, ve = self._ref.horizontal()
        return mavlink.MAVLink_local_position_ned_message(
            self._boot_ms(), north, east, -rel, vn, ve, -alt.climb_rate_m_s)

    def _global_position(self) -> Any:
        """GLOBAL_POSITION_INT: latitude/longitude of the horizontal estimate, altitude
        from the altitude estimate (AMSL through home), relative to home."""
        pos, rel, alt = self._ref.position(), self._ref.relative_alt_m(), self.fc.altitude
        home = self._ref.home
        if pos is None or rel is None or alt is None or home is None:
            return None
        lat, lon = self.fc.estimator.position_filter.to_lat_lon(pos.north_m, pos.east_m)
        amsl = home.alt_amsl_m + rel
        vn, ve = pos.vel_north_m_s, pos.vel_east_m_s
        return mavlink.MAVLink_global_position_int_message(
            self._boot_ms(), round(lat * 1e7), round(lon * 1e7),
            round(amsl * 1000), round(rel * 1000), clip(round(vn * 100), -32768, 32767),
            clip(round(ve * 100), -32768, 32767),
            clip(round(-alt.climb_rate_m_s * 100), -32768, 32767), self._heading_cdeg())

    def _gps_raw(self) -> Any:
        g = self._ref.gps
        if g is None:
            return None
        vn, ve, _ = g.vel_ned_m_s
        speed = math.hypot(vn, ve)
        cog = round(math.degrees(math.atan2(ve, vn)) * 100) % 36000 if speed > 0.1 else (
            UINT16_MAX)
        fix = g.fix_type if self._ref.fresh_gps() is not None else M.GPS_FIX_TYPE_NO_FIX
        return mavlink.MAVLink_gps_raw_int_message(
            g.time_us, fix, round(g.lat_deg * 1e7), round(g.lon_deg * 1e7),
            round(g.alt_amsl_m * 1000), cm_or_unknown(g.eph_m), cm_or_unknown(g.epv_m),
            cm_or_unknown(speed), cog, 255 if g.satellites < 0 else min(g.satellites, 254))

    def _heading_cdeg(self) -> int:
        a = self.fc.attitude
        return UINT16_MAX if a is None else round(math.degrees(a.yaw_rad) * 100) % 36000

    def _vfr_hud(self) -> Any:
        alt = self.fc.altitude
        rel = self._ref.relative_alt_m()
        if alt is None or rel is None:
            return None
        _, _, vn, ve = self._ref.horizontal()
        speed = math.hypot(vn, ve)
        out = self.fc.output
        throttle = round(100 * sum(out.commands) / len(out.commands)) if out.armed else 0
        heading = self._heading_cdeg()
        home = self._ref.home
        amsl = home.alt_amsl_m + rel if home is not None else rel
        return mavlink.MAVLink_vfr_hud_message(
            speed, speed, 0 if heading == UINT16_MAX else heading // 100,
            clip(throttle, 0, 100), amsl, alt.climb_rate_m_s)

    def _battery_status(self) -> Any:
        voltage, current, remaining = self._battery
        cells = [UINT16_MAX] * 10
        if voltage is not None:
            cells[0] = clip(round(voltage * 1000), 0, 65534)
        return mavlink.MAVLink_battery_status_message(
            0, M.MAV_BATTERY_FUNCTION_ALL, M.MAV_BATTERY_TYPE_LIPO, 32767, cells,
            -1 if current is None else clip(round(current * 100), -1, 32767), -1, -1,
            -1 if remaining is None else clip(round(remaining * 100), 0, 100),
            0, 0, (0, 0, 0, 0), 0, 0)

    def _extended_sys_state(self) -> Any:
        c = self.fc.commander
        if not self._status_seen:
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
        h = self._ref.home
        if h is None:
            return None
        return mavlink.MAVLink_home_position_message(
            round(h.lat_deg * 1e7), round(h.lon_deg * 1e7), round(h.alt_amsl_m * 1000),
            0.0, 0.0, 0.0, (1.0, 0.0, 0.0, 0.0), 0.0, 0.0, 0.0, 0)

    def _ekf_status_report(self) -> Any:
        """EKF_STATUS_REPORT as ArduPilot's EKF3 fills it: the flags of what the
        estimate is good for, and the innovation test ratios (< 1: passing; velocity and
        horizontal position from the last GPS fix, the others not computed here: 0)."""
        fc = self.fc
        att = fc.estimator.attitude_filter
        flags = 0
        if not att.initialised:
            flags |= _EKF_UNINITIALIZED
        elif att.converged:
            flags |= _EKF_ATTITUDE
        if fc.altitude is not None:
            flags |= _EKF_VERTICAL
        pos = fc.position
        if pos is not None and pos.valid:
            flags |= _EKF_HORIZONTAL
            if pos.pos_test_ratio > 1.0:
                flags |= _EKF_GPS_GLITCHING
        elif att.converged:
            flags |= _EKF_CONST_POS_MODE
        vel_ratio = pos.vel_test_ratio if pos is not None else 0.0
        pos_ratio = pos.pos_test_ratio if pos is not None else 0.0
        return ardupilotmega.MAVLink_ekf_status_report_message(
            flags, vel_ratio, pos_ratio, 0.0, 0.0, 0.0, 0.0)

    def _since_boot_us(self, time_us: int) -> int:
        """Sensor time ``time_us`` [us] as time since boot [us] (0 before boot)."""
        t0 = self._t0_us
        return 0 if t0 is None or time_us < t0 else time_us - t0

    def _servo_output_raw(self) -> Any:
        """SERVO_OUTPUT_RAW: the motor commands as PWM ``1000 + 1000 * command`` [us]
        (1000 disarmed), stamped with the sensor time of the cycle that computed them."""
        out = self.fc.output
        pwm = [round(1000 + 1000 * clip(c, 0.0, 1.0)) if out.armed else 1000
               for c in out.commands][:16]
        pwm += [0] * (16 - len(pwm))
        return mavlink.MAVLink_servo_output_raw_message(
            self._since_boot_us(out.time_us) & 0xFFFFFFFF, 0, *pwm)

    def _raw_imu(self) -> Any:
        """RAW_IMU as ArduPilot fills it (scaled, not sensor counts): the last accepted
        IMU sample's specific force [mG], rates [mrad/s] and field [mgauss], body FRD,
        stamped with its sensor time since boot [us]; None before a sample."""
        last = self._last_imu()
        if last is None:
            return None
        time_us, (ax, ay, az), (gx, gy, gz), (mx, my, mz), _ = last
        k = 1000.0 / _G_M_S2
        return mavlink.MAVLink_raw_imu_message(
            time_us, _int16(ax * k), _int16(ay * k), _int16(az * k),
            _int16(gx * 1000.0), _int16(gy * 1000.0), _int16(gz * 1000.0),
            _int16(mx * 1000.0), _int16(my * 1000.0), _int16(mz * 1000.0))

    def _highres_imu(self) -> Any:
        """HIGHRES_IMU as PX4 sends it: the last accepted IMU sample in SI units
        [m/s^2, rad/s, gauss], body FRD, time since boot [us]; None before a sample."""
        last = self._last_imu()
        if last is None:
            return None
        time_us, (ax, ay, az), (gx, gy, gz), (mx, my, mz), has_mag = last
        updated = _HIGHRES_IMU_ACCEL_GYRO | (_HIGHRES_IMU_MAG if has_mag else 0)
        return mavlink.MAVLink_highres_imu_message(
            time_us, ax, ay, az, gx, gy, gz, mx, my, mz, 0.0, 0.0, 0.0, 0.0, updated)

    def _last_imu(self) -> tuple[int, Any, Any, Any, bool] | None:
        """The intake's last IMU sample: (time since boot [us], specific force [m/s^2],
        rates [rad/s], the last magnetometer field [gauss] (zeros before one), whether
        there was one); None before a sample."""
        intake = self.fc.intake
        imu, mag = intake.last_imu, intake.last_mag
        if imu is None:
            return None
        field = (0.0, 0.0, 0.0) if mag is None else mag.field_frd_gauss
        return (self._since_boot_us(imu.time_us), imu.accel_frd_m_s2, imu.gyro_frd_rad_s,
                field, mag is not None)

    def autopilot_version(self) -> Any:
        """AUTOPILOT_VERSION: :attr:`capabilities` (set by the link from what it
        handles), the firmware version and a uid."""
        caps = self.capabilities
        if caps is None:  # no link told us: the parameter encoding and MAVLink 2 only
            caps = M.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | (
                M.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT
                | M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
                if self.param_encoding == "cast"
                else M.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE)
        major, minor, patch = FIRMWARE_VERSION
        version = major << 24 | minor << 16 | patch << 8 | M.FIRMWARE_VERSION_TYPE_DEV
        uid = int.from_bytes(b"QSITL\x00\x00", "big") << 8 | self.sysid
        return mavlink.MAVLink_autopilot_version_message(
            caps, version, 0, 0, 0, [0] * 8, [0] * 8, [0] * 8, 0, 0, uid, [0] * 18)


    def _named_value_float(self) -> Any:
        """NAMED_VALUE_FLOAT: the online estimates (:data:`ONLINE_VALUES`), one name
        per message in turn; none before the estimators first ran in the air."""
        online = getattr(self.fc, "online", None)
        if online is None or not online.learning:
            return None
        i = self._named_next
        self._named_next = (i + 1) % len(ONLINE_VALUES)
        name, read = ONLINE_VALUES[i]
        value = float(read(online))
        if not math.isfinite(value):
            return None
        return mavlink.MAVLink_named_value_float_message(self._boot_ms(), name.encode(), value)

    def _mission_current(self) -> Any:
        """MISSION_CURRENT from the flight controller's mission store (none without one)."""
        store = getattr(self.fc, "missions", None)
        if store is None:
            return None
        return mavlink.MAVLink_mission_current_message(
            store.current_seq, store.wire_total, store.state, store.in_mission_mode)


def _int16(value: float) -> int:
    """``value`` rounded into int16 (saturated at its ends)."""
    return clip(round(value), -32768, 32767)


def _mav_type(n_rotors: int) -> int:
    return {6: M.MAV_TYPE_HEXAROTOR, 8: M.MAV_TYPE_OCTOROTOR, 3: M.MAV_TYPE_TRICOPTER}.get(
        n_rotors, M.MAV_TYPE_QUADROTOR)


ONLINE_VALUES: tuple[tuple[str, Callable[[Any], float]], ...] = (
    ("HOVER_THR", lambda o: o.hover_thrust),  # hover thrust / full thrust [-]
    ("MASS_EST", lambda o: o.mass_kg),  # mass [kg] (held: the configured one)
    ("THR_EST", lambda o: o.max_thrust_per_rotor_n),  # one rotor at full command [N]
)
"""NAMED_VALUE_FLOAT names (<= 10 characters) and what they read of
`firmware_py.online_estimation.OnlineEstimator`; sent in turn, so each at a third of
the message's stream rate."""

BUILDERS: dict[int, Callable[[TelemetryStreamer], Any]] = {
    M.MAVLINK_MSG_ID_HEARTBEAT: TelemetryStreamer._heartbeat,
    M.MAVLINK_MSG_ID_SYS_STATUS: TelemetryStreamer._sys_status,
    M.MAVLINK_MSG_ID_EXTENDED_SYS_STATE: TelemetryStreamer._extended_sys_state,
    M.MAVLINK_MSG_ID_ATTITUDE: TelemetryStreamer._attitude,
    M.MAVLINK_MSG_ID_ATTITUDE_QUATERNION: TelemetryStreamer._attitude_quaternion,
    M.MAVLINK_MSG_ID_LOCAL_POSITION_NED: TelemetryStreamer._local_position,
    M.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: TelemetryStreamer._global_position,
    M.MAVLINK_MSG_ID_GPS_RAW_INT: TelemetryStreamer._gps_raw,
    M.MAVLINK_MSG_ID_VFR_HUD: TelemetryStreamer._vfr_hud,
    M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW: TelemetryStreamer._servo_output_raw,
    M.MAVLINK_MSG_ID_RAW_IMU: TelemetryStreamer._raw_imu,
    M.MAVLINK_MSG_ID_HIGHRES_IMU: TelemetryStreamer._highres_imu,
    M.MAVLINK_MSG_ID_BATTERY_STATUS: TelemetryStreamer._battery_status,
    M.MAVLINK_MSG_ID_HOME_POSITION: TelemetryStreamer._home_position,
    M.MAVLINK_MSG_ID_AUTOPILOT_VERSION: TelemetryStreamer.autopilot_version,
    M.MAVLINK_MSG_ID_ATTITUDE_TARGET: TelemetryStreamer._attitude_target,
    M.MAVLINK_MSG_ID_POSITION_TARGET_LOCAL_NED: TelemetryStreamer._position_target_local,
    ardupilotmega.MAVLINK_MSG_ID_EKF_STATUS_REPORT: TelemetryStreamer._ekf_status_report,
    M.MAVLINK_MSG_ID_MISSION_CURRENT: TelemetryStreamer._mission_current,
    M.MAVLINK_MSG_ID_NAV_CONTROLLER_OUTPUT: TelemetryStreamer._nav_controller_output,
    M.MAVLINK_MSG_ID_POSITION_TARGET_GLOBAL_INT: TelemetryStreamer._position_target_global,
    M.MAVLINK_MSG_ID_NAMED_VALUE_FLOAT: TelemetryStreamer._named_value_float,
}
