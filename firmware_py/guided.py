"""Guided targets from a ground station, checked and turned into GUIDED set-points.

Pure functions: the MAVLink side (``firmware_py.gcs_inputs``) hands over the fields of
SET_POSITION_TARGET_LOCAL_NED and SET_ATTITUDE_TARGET that the message's ``type_mask``
says are used, with the vehicle's state; these return the new
:class:`~firmware_py.control.Setpoint` or raise :class:`GuidedTargetError` with a
sentence for a STATUSTEXT. A refused target leaves the set-point as it was, so nothing
non-finite or out of range ever reaches the controllers.

Frames (ArduCopter's reading of the MAVLink frames; the vehicle controls altitude and
attitude only, so only z and yaw of a position target are used):

============================== ============================== ==========================
frame                          altitude [m, up]               yaw
============================== ============================== ==========================
LOCAL_NED (1)                  home altitude - z              yaw (north = 0, east > 0)
LOCAL_OFFSET_NED (7)           current altitude - z           yaw
BODY_NED (8)                   current altitude - z           current heading + yaw
BODY_OFFSET_NED (9)            current altitude - z           current heading + yaw
============================== ============================== ==========================

"Home altitude" is the altitude LOCAL_POSITION_NED measures from (the ground reference
at arming), so a target of z = -3 is the vehicle at LOCAL_POSITION_NED.z = -3. An
altitude below home is refused (the vehicle has no terrain data; landing is LAND).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from quadbase.rotations import quat_to_euler

from .control import Setpoint

__all__ = [
    "FRAME_BODY_NED",
    "FRAME_BODY_OFFSET_NED",
    "FRAME_LOCAL_NED",
    "FRAME_LOCAL_OFFSET_NED",
    "GuidedTargetError",
    "VehicleNow",
    "attitude_target",
    "position_target",
]

FRAME_LOCAL_NED = 1
FRAME_LOCAL_OFFSET_NED = 7
FRAME_BODY_NED = 8
FRAME_BODY_OFFSET_NED = 9
_OFFSET_FRAMES = frozenset({FRAME_LOCAL_OFFSET_NED, FRAME_BODY_NED, FRAME_BODY_OFFSET_NED})
_RELATIVE_YAW_FRAMES = frozenset({FRAME_BODY_NED, FRAME_BODY_OFFSET_NED})
_FRAMES = frozenset({FRAME_LOCAL_NED}) | _OFFSET_FRAMES
_MIN_QUATERNION_NORM = 1e-6
_ANGLE_TOLERANCE_RAD = 1e-6  # a limit sent through float32 may come back a hair above


class GuidedTargetError(ValueError):
    """A target that cannot be flown; the message says why (for a STATUSTEXT)."""


@dataclass(frozen=True)
class VehicleNow:
    """What a target is resolved against.

    Attributes
    ----------
    altitude_m : float
        Estimated altitude, up, in the estimator's frame [m].
    home_altitude_m : float
        The estimator altitude of home (LOCAL_POSITION_NED's z = 0) [m].
    yaw_rad : float
        Estimated heading [rad].
    max_tilt_rad : float
        The largest roll or pitch set-point the controller takes (``MPC_MAX_TILT``) [rad].
    """

    altitude_m: float
    home_altitude_m: float
    yaw_rad: float
    max_tilt_rad: float


def _wrap(angle_rad: float) -> float:
    return math.atan2(math.sin(angle_rad), math.cos(angle_rad))


def _finite(name: str, value: float) -> float:
    value = float(value)
    if not math.isfinite(value):
        raise GuidedTargetError(f"{name} {value} is not finite")
    return value


def position_target(current: Setpoint, now: VehicleNow, frame: int, z_m: float | None,
                    yaw_rad: float | None) -> Setpoint:
    """The set-point after a position target (SET_POSITION_TARGET_LOCAL_NED).

    Parameters
    ----------
    current : Setpoint
        The GUIDED set-point in force; what the target does not set is kept.
    now : VehicleNow
    frame : int
        ``MAV_FRAME`` of the target (see the module docstring).
    z_m : float or None
        Down [m] in ``frame``; None when the type mask ignores it.
    yaw_rad : float or None
        Heading [rad] in ``frame``; None when ignored.

    Raises
    ------
    GuidedTargetError
        An unsupported frame, a non-finite value, an altitude below home or a target
        with neither z nor yaw.
    """
    if frame not in _FRAMES:
        raise GuidedTargetError(f"frame {frame} not supported (LOCAL_NED, LOCAL_OFFSET_NED, "
                                "BODY_NED or BODY_OFFSET_NED)")
    if z_m is None and yaw_rad is None:
        raise GuidedTargetError("neither z nor yaw set (velocity and acceleration targets "
                                "are not supported)")
    sp = replace(current, throttle=None)
    if z_m is not None:
        z = _finite("z", z_m)
        base = now.altitude_m if frame in _OFFSET_FRAMES else now.home_altitude_m
        altitude = base - z
        above_home = altitude - now.home_altitude_m
        if above_home < 0.0:
            raise GuidedTargetError(f"altitude {above_home:.2f} m is below home")
        sp = replace(sp, altitude_m=altitude, climb_rate_m_s=0.0)
    if yaw_rad is not None:
        yaw = _finite("yaw", yaw_rad)
        if frame in _RELATIVE_YAW_FRAMES:
            yaw += now.yaw_rad
        sp = replace(sp, yaw_rad=_wrap(yaw), yaw_rate_rad_s=None)
    return sp


def attitude_target(current: Setpoint, now: VehicleNow,
                    q_wxyz: tuple[float, float, float, float]) -> Setpoint:
    """The set-point after an attitude target (SET_ATTITUDE_TARGET's quaternion).

    Parameters
    ----------
    current : Setpoint
        The GUIDED set-point in force; its altitude is kept (altitude hold).
    now : VehicleNow
    q_wxyz : 4 floats
        Attitude (w, x, y, z), body FRD -> NED; normalised here.

    Raises
    ------
    GuidedTargetError
        A non-finite or zero-norm quaternion, or a roll or pitch beyond ``max_tilt_rad``.
    """
    if len(q_wxyz) != 4:
        raise GuidedTargetError(f"quaternion needs 4 components, got {len(q_wxyz)}")
    q = tuple(_finite("quaternion component", v) for v in q_wxyz)
    norm = math.sqrt(sum(v * v for v in q))
    if norm < _MIN_QUATERNION_NORM:
        raise GuidedTargetError("quaternion has zero norm")
    roll, pitch, yaw = quat_to_euler(tuple(v / norm for v in q))
    limit = now.max_tilt_rad
    for name, angle in (("roll", roll), ("pitch", pitch)):
        if abs(angle) > limit + _ANGLE_TOLERANCE_RAD:
            raise GuidedTargetError(f"{name} {math.degrees(angle):.1f} deg beyond the "
                                    f"{math.degrees(limit):.1f} deg limit (MPC_MAX_TILT)")
    return replace(current, roll_rad=roll, pitch_rad=pitch, yaw_rad=yaw, yaw_rate_rad_s=None,
                   throttle=None)
