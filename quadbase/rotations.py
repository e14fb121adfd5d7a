"""Attitude conversions: unit quaternions (w, x, y, z), Z-Y-X Euler angles, rotation
matrices.

Conventions (CONTRIBUTING.md): Hamilton quaternions rotating body FRD vectors into NED;
Euler angles roll, pitch, yaw [rad] in Z-Y-X order (the report's Eq. 4-1 to 4-3).
Plain floats and the math module: these run in the physics step and the control cycle.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

__all__ = ["euler_to_quat", "quat_to_euler", "quat_to_rotmat"]


def quat_to_rotmat(q: Sequence[float]) -> tuple[tuple[float, float, float], ...]:
    """Rotation matrix body FRD -> NED from a unit quaternion (w, x, y, z)."""
    qw, qx, qy, qz = q
    return (
        (1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)),
        (2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)),
        (2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)),
    )


def quat_to_euler(q: Sequence[float]) -> tuple[float, float, float]:
    """Roll, pitch, yaw [rad] (Z-Y-X order) from (w, x, y, z); roll and yaw in
    [-pi, pi], pitch in [-pi/2, pi/2] (the sine is clamped, so a quaternion a rounding
    error off unit norm gives +-pi/2, not a domain error)."""
    qw, qx, qy, qz = q
    roll = math.atan2(2.0 * (qw * qx + qy * qz), 1.0 - 2.0 * (qx * qx + qy * qy))
    sp = 2.0 * (qw * qy - qz * qx)
    pitch = math.asin(-1.0 if sp < -1.0 else (1.0 if sp > 1.0 else sp))
    yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
    return roll, pitch, yaw


def euler_to_quat(roll: float, pitch: float, yaw: float) -> tuple[float, float, float, float]:
    """Quaternion (w, x, y, z) from roll, pitch, yaw [rad] (Z-Y-X order)."""
    cr, sr = math.cos(0.5 * roll), math.sin(0.5 * roll)
    cp, sp = math.cos(0.5 * pitch), math.sin(0.5 * pitch)
    cy, sy = math.cos(0.5 * yaw), math.sin(0.5 * yaw)
    return (
        cr * cp * cy + sr * sp * sy,
        sr * cp * cy - cr * sp * sy,
        cr * sp * cy + sr * cp * sy,
        cr * cp * sy - sr * sp * cy,
    )
