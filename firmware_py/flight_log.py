"""The run's time series: true state, estimate, set-point and motor commands per cycle.

One recorder for both shells: the in-process runner feeds it the plant's state, the
flight-controller process the plant's HIL_STATE_QUATERNION ground truth (decoded to the
same 13-float state). :meth:`FlightLog.add` keeps raw rows (cheap inside the control
loop); :meth:`FlightLog.columns` converts them (all at the end, or the new ones in
batches for a streamed CSV) into the named columns that `quadbase.metrics` and
`quadbase.plots` read.

Each row belongs to one sensor sample: the true state at the sample's time, the estimate
and the motor commands of the cycle that handled it, and the set-point in force for it.

A navigation run (``navigation=True``: a scenario that flies positions) adds
:data:`NAVIGATION_COLUMNS`: the true horizontal velocity, the flight controller's
horizontal position estimate (its ``position``: ``north_m``, ``east_m``,
``vel_north_m_s``, ``vel_east_m_s``, ``valid``) and its position set-point (its
``position_setpoint``: ``north_m``, ``east_m``, in the same frame), NaN where it has
none (no estimate yet or an invalid one, no position target). Other runs' columns are
unchanged.

Frames: the flight controller's local frame has its origin at its first good GPS fix,
which is off the truth's origin by that fix's error. Given the truth's frame
(``truth_frame``, the projection the true north/east are in), the estimate and the
set-point are logged shifted into it, by the offset of the controller's origin that its
``home`` gives (home's latitude/longitude in the truth frame minus home's local
north/east): then every position column shares one frame and their differences are
the estimate's errors. Without ``truth_frame`` they are logged as the controller has them.

A run that records its sensors (``sensors=True``: a scenario with ``log_sensors = true``,
``quad-fc --log-sensors``; the input of parameter estimation, `quadsitl.identify`) adds
:data:`SENSOR_COLUMNS` after all others: the raw HIL_SENSOR gyro [rad/s] and specific
force [m/s^2] (body FRD) of the sample the cycle handled, the battery voltage [V] the
flight controller reads (its ``battery_voltage_v``; NaN where it has none) and the true
body rates [rad/s] of the plant (NaN without truth), and, unless it is a navigation run
(whose columns have them), :data:`VELOCITY_ESTIMATE_COLUMNS`: the flight controller's
horizontal velocity estimate (the drag terms of an identification need the air speed).
Other runs' columns are unchanged.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["COLUMNS", "NAVIGATION_COLUMNS", "SENSOR_COLUMNS", "SETPOINT_COLUMNS",
           "VELOCITY_ESTIMATE_COLUMNS", "FlightLog"]

COLUMNS = (
    "time_s", "north_m", "east_m", "down_m", "true_altitude_m", "est_altitude_m",
    "true_climb_m_s", "est_climb_m_s", "true_roll_deg", "true_pitch_deg", "true_yaw_deg",
    "est_roll_deg", "est_pitch_deg", "est_yaw_deg", "esc_0", "esc_1", "esc_2", "esc_3",
    "armed",
)
"""Columns of every log: time [s], true position NED [m], altitude [m, up], climb rate
[m/s, up], Euler angles [deg] true and estimated, ESC commands [0, 1], armed (0/1)."""

SETPOINT_COLUMNS = ("sp_altitude_m", "sp_roll_deg", "sp_pitch_deg", "sp_yaw_deg")
"""Extra columns of a set-point scenario: the set-point channels [m, deg]."""

NAVIGATION_COLUMNS = (
    "true_vel_north_m_s", "true_vel_east_m_s", "est_north_m", "est_east_m",
    "est_vel_north_m_s", "est_vel_east_m_s", "sp_north_m", "sp_east_m",
)
"""Extra columns of a navigation run: true horizontal velocity NED [m/s], the estimated
horizontal position [m] and velocity [m/s] NED, the position set-point [m] (local frame,
origin at home)."""

SENSOR_COLUMNS = (
    "gyro_x_rad_s", "gyro_y_rad_s", "gyro_z_rad_s", "accel_x_m_s2", "accel_y_m_s2",
    "accel_z_m_s2", "battery_v", "true_p_rad_s", "true_q_rad_s", "true_r_rad_s",
)
"""Extra columns of a run that records its sensors: the raw HIL_SENSOR gyro [rad/s] and
specific force [m/s^2] (body FRD) of the sample the cycle handled, the flight
controller's battery voltage [V] (NaN: it has no reading) and the plant's true body
rates p, q, r [rad/s] (body FRD)."""

VELOCITY_ESTIMATE_COLUMNS = ("est_vel_north_m_s", "est_vel_east_m_s")
"""Extra columns of a run that records its sensors and is no navigation run: the flight
controller's horizontal velocity estimate NED [m/s] (NaN while it has no valid one), as
:data:`NAVIGATION_COLUMNS` name it."""

_NAN3 = (math.nan, math.nan, math.nan)
_NAN_STATE = (math.nan,) * 13
_NAN4 = (math.nan,) * 4
_NAN6 = (math.nan,) * 6


class _FrameShift:
    """Offset [m] of the flight controller's local frame in the truth's frame, from its
    home (recomputed only when the home record changes)."""

    def __init__(self, truth_frame: Any) -> None:
        self.truth_frame = truth_frame
        self._home: Any = None
        self._offset: tuple[float, float] | None = None

    def __call__(self, fc: Any) -> tuple[float, float] | None:
        if self.truth_frame is None:
            return (0.0, 0.0)
        home = getattr(fc, "home", None)
        if home is None:
            return None
        if home is not self._home:
            north, east, _ = self.truth_frame.to_ned(home.lat_deg, home.lon_deg,
                                                     home.alt_amsl_m)
            self._home, self._offset = home, (north - home.north_m, east - home.east_m)
        return self._offset


def _position_row(fc: Any, shift: tuple[float, float] | None) -> tuple[float, ...]:
    """Estimated north, east [m], velocity north, east [m/s], set-point north, east [m]
    of the flight controller, positions shifted by ``shift`` into the truth's frame
    (NaN for what it has not, and for positions when the shift is unknown)."""
    pos = getattr(fc, "position", None)
    sp = getattr(fc, "position_setpoint", None)
    dn, de = shift if shift is not None else (math.nan, math.nan)
    est = _NAN4
    if pos is not None and getattr(pos, "valid", True):
        est = (pos.north_m + dn, pos.east_m + de, pos.vel_north_m_s, pos.vel_east_m_s)
    if sp is None or sp.north_m is None or sp.east_m is None:  # none, or a velocity target
        return (*est, *_NAN3[:2])
    return (*est, sp.north_m + dn, sp.east_m + de)


def _sensor_row(sample: Any, fc: Any, state: Sequence[float] | None) -> tuple[float, ...]:
    """Gyro [rad/s], accel [m/s^2] of ``sample`` (a HIL_SENSOR or None), the flight
    controller's battery voltage [V] and the true body rates [rad/s] (NaN: not known)."""
    imu = _NAN6 if sample is None else (
        float(sample.xgyro), float(sample.ygyro), float(sample.zgyro),
        float(sample.xacc), float(sample.yacc), float(sample.zacc))
    volts = getattr(fc, "battery_voltage_v", None)
    rates = _NAN3 if state is None else (state[10], state[11], state[12])
    return (*imu, math.nan if volts is None else float(volts), *rates)


def _velocity_estimate(fc: Any) -> tuple[float, float]:
    """The flight controller's horizontal velocity estimate NED [m/s] (NaN: none valid)."""
    pos = getattr(fc, "position", None)
    if pos is None or not getattr(pos, "valid", True):
        return (math.nan, math.nan)
    return (pos.vel_north_m_s, pos.vel_east_m_s)


class FlightLog:
    """Rows of one run.

    Parameters
    ----------
    every : int
        Keep one row every this many :meth:`add` calls (>= 1).
    setpoints : bool
        Record the set-point channels (scenarios with ``input = "setpoint"``).
    navigation : bool
        Record :data:`NAVIGATION_COLUMNS` (navigation scenarios).
    truth_frame : quadbase.geo.LocalProjection, optional
        The frame of the true north/east: the estimate and the position set-point are
        logged in it (module docstring, "Frames").
    sensors : bool
        Record :data:`SENSOR_COLUMNS` (the raw IMU samples, battery voltage and true
        body rates; :meth:`add` then takes the cycle's ``sample``) and, without
        ``navigation``, :data:`VELOCITY_ESTIMATE_COLUMNS`.
    """

    def __init__(self, every: int = 1, setpoints: bool = True,
                 navigation: bool = False, truth_frame: Any = None,
                 sensors: bool = False) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every: must be an integer >= 1, got {every!r}")
        self.every = every
        self.setpoints = setpoints
        self.navigation = navigation
        self.sensors = sensors
        self.rows: list[tuple] = []
        self.sp_rows: list[tuple] = []
        self.nav_rows: list[tuple] = []
        self.sensor_rows: list[tuple] = []
        self._shift = _FrameShift(truth_frame)
        self._k = 0

    def __len__(self) -> int:
        return len(self.rows)

    def add(self, t_s: float, state: Sequence[float] | None, fc: Any,
            sp: Mapping[str, float] | None = None, sample: Any = None) -> None:
        """One cycle: time [s], true 13-float state (None: unknown), the flight controller
        after its cycle, the set-point dict (altitude [m], roll/pitch/yaw [deg]) and the
        HIL_SENSOR sample the cycle handled (read only with ``sensors``; None: NaN)."""
        self._k += 1
        if (self._k - 1) % self.every:
            return
        att, alt = fc.attitude, fc.altitude
        out = fc.output
        self.rows.append((
            t_s, _NAN_STATE if state is None else state,
            (att.roll_rad, att.pitch_rad, att.yaw_rad) if att is not None else _NAN3,
            (alt.altitude_m, alt.climb_rate_m_s) if alt is not None else _NAN3[:2],
            out.commands, out.armed,
        ))
        if self.setpoints:
            if sp is None:
                self.sp_rows.append(_NAN3 + (math.nan,))
            else:
                self.sp_rows.append((sp["altitude"], sp["roll"], sp["pitch"], sp["yaw"]))
        if self.navigation:
            vel = _NAN3[:2] if state is None else (state[3], state[4])
            self.nav_rows.append((*vel, *_position_row(fc, self._shift(fc))))
        if self.sensors:
            row = _sensor_row(sample, fc, state)
            self.sensor_rows.append(row if self.navigation else (*row, *_velocity_estimate(fc)))

    def columns(self, start: int = 0) -> dict[str, np.ndarray]:
        """The rows from row ``start`` on as named float columns (:data:`COLUMNS`, then
        :data:`SETPOINT_COLUMNS`, :data:`NAVIGATION_COLUMNS` and :data:`SENSOR_COLUMNS`,
        as recorded): all of them by default, the new ones for a writer that streams
        the log."""
        if isinstance(start, bool) or not isinstance(start, int) or start < 0:
            raise ValueError(f"start: must be an integer >= 0, got {start!r}")
        rows = self.rows[start:]
        n = len(rows)
        t = np.array([r[0] for r in rows], dtype=float)
        state = np.array([r[1] for r in rows], dtype=float).reshape(n, 13)
        est = np.array([r[2] for r in rows], dtype=float).reshape(n, 3)
        alt = np.array([r[3] for r in rows], dtype=float).reshape(n, 2)
        esc = np.zeros((n, 4))
        for i, r in enumerate(rows):
            c = r[4][:4]
            esc[i, : len(c)] = c
        qw, qx, qy, qz = state[:, 6], state[:, 7], state[:, 8], state[:, 9]
        roll = np.arctan2(2 * (qw * qx + qy * qz), 1 - 2 * (qx * qx + qy * qy))
        pitch = np.arcsin(np.clip(2 * (qw * qy - qz * qx), -1.0, 1.0))
        yaw = np.arctan2(2 * (qw * qz + qx * qy), 1 - 2 * (qy * qy + qz * qz))
        values = [
            t, state[:, 0], state[:, 1], state[:, 2], -state[:, 2], alt[:, 0], -state[:, 5],
            alt[:, 1], np.degrees(roll), np.degrees(pitch), np.degrees(yaw),
            np.degrees(est[:, 0]), np.degrees(est[:, 1]), np.degrees(est[:, 2]),
            esc[:, 0], esc[:, 1], esc[:, 2], esc[:, 3],
            np.array([float(r[5]) for r in rows]),
        ]
        cols = dict(zip(COLUMNS, values, strict=True))
        if self.setpoints:
            sp = np.array(self.sp_rows[start:], dtype=float).reshape(n, 4)
            for name, k in zip(SETPOINT_COLUMNS, range(4)):
                cols[name] = sp[:, k]
        if self.navigation:
            nav = np.array(self.nav_rows[start:], dtype=float).reshape(n, 8)
            for k, name in enumerate(NAVIGATION_COLUMNS):
                cols[name] = nav[:, k]
        if self.sensors:
            names = SENSOR_COLUMNS + (() if self.navigation else VELOCITY_ESTIMATE_COLUMNS)
            sensed = np.array(self.sensor_rows[start:], dtype=float).reshape(n, len(names))
            for k, name in enumerate(names):
                cols[name] = sensed[:, k]
        return cols
