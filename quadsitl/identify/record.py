"""A flight log as the identification reads it: what the vehicle measured and commanded.

Every reader (a run folder, a ``quad-fc`` CSV, a ``.tlog`` of this stack, MAVProxy or
QGroundControl) turns its log into one :class:`FlightRecord`; the estimator reads only
this. Only what a real vehicle has is used for the fit: the IMU (gyro, accelerometer),
the motor commands, the armed state and, where the log has them, the flight controller's
velocity and attitude estimates and the battery voltage. A simulated log's ground truth
(``truth``) is carried for tests and reports, never fitted.

Frames and units: body FRD (x forward, y right, z down), SI units; the accelerometer's
specific force is what it measures (about (0, 0, -g) at rest, level); motor commands in
[0, 1] in ESC order. Samples need not be evenly spaced (a ``.tlog`` holds what its
streams carried); ``time_s`` increases strictly.

Scale: every force and torque on a multirotor comes from its rotors, so a log fixes the
model only up to one scale (twice the mass, twice the thrust and twice the inertia fly
the same log). :class:`Reference` gives the scale: the weighed mass, or the rotors'
thrust at full command (a thrust stand, a datasheet), and the propeller's reaction
torque per thrust (d/b, a propeller figure that payload and frame do not change).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["FlightRecord", "IdentificationError", "Reference"]


class IdentificationError(ValueError):
    """A log that cannot be read or fitted: the message says what is missing and how to
    record it (shown to the user as is, without a traceback)."""


@dataclass
class FlightRecord:
    """One log's samples (N rows; the optional arrays are None when the log lacks them,
    and hold NaN where a row lacks a value)."""

    time_s: np.ndarray
    """(N,) sample time [s], strictly increasing."""
    gyro_frd_rad_s: np.ndarray
    """(N, 3) body rates measured by the gyro [rad/s]."""
    accel_frd_m_s2: np.ndarray
    """(N, 3) specific force measured by the accelerometer [m/s^2]."""
    motor_commands: np.ndarray
    """(N, n_rotors) motor commands in [0, 1], ESC order (the command in force at the
    sample)."""
    armed: np.ndarray
    """(N,) bool: motors armed."""
    source: str
    """What the log is (its path and kind), for messages."""
    velocity_ned_m_s: np.ndarray | None = None
    """(N, 3) the flight controller's velocity estimate NED [m/s] (GPS-aided)."""
    attitude_rad: np.ndarray | None = None
    """(N, 3) the flight controller's roll, pitch, yaw estimate [rad]."""
    altitude_m: np.ndarray | None = None
    """(N,) the flight controller's altitude estimate [m, up]."""
    battery_v: np.ndarray | None = None
    """(N,) battery voltage [V]."""
    airframe: str | None = None
    """The airframe the log says it flew (a run folder's or a log's own record), if any."""
    truth: dict[str, np.ndarray] = field(default_factory=dict)
    """A simulated log's ground truth by column name (``true_p_rad_s``, ...); not fitted."""
    meta: dict[str, Any] = field(default_factory=dict)
    """Anything else the reader knew (scenario name, message rates, ...)."""

    @property
    def n_rotors(self) -> int:
        return int(self.motor_commands.shape[1])

    def __len__(self) -> int:
        return int(self.time_s.shape[0])

    @property
    def duration_s(self) -> float:
        return float(self.time_s[-1] - self.time_s[0]) if len(self) > 1 else 0.0

    @property
    def sample_rate_hz(self) -> float:
        """Median sample rate [Hz] (NaN with fewer than two samples)."""
        if len(self) < 2:
            return math.nan
        return float(1.0 / np.median(np.diff(self.time_s)))


@dataclass(frozen=True)
class Reference:
    """What identification takes as known (see the module docstring, "Scale").

    Exactly one of ``mass_kg`` and ``max_thrust_per_rotor_n`` sets the scale; the other
    is estimated. ``yaw_moment_per_thrust_m`` (d/b) sets the yaw pair's scale. The
    geometry (rotor positions and spins, in ESC order) and the idle command come from
    the vehicle file the flight controller flew with.
    """

    vehicle: Any
    """The ``firmware_py.config.VehicleConfig`` the log was flown with (geometry, spins,
    d/b, idle command; its mass and thrust are beliefs, not truth)."""
    mass_kg: float | None = None
    max_thrust_per_rotor_n: float | None = None

    def __post_init__(self) -> None:
        given = [v for v in (self.mass_kg, self.max_thrust_per_rotor_n) if v is not None]
        if len(given) != 1:
            raise ValueError("reference: give exactly one of the mass (--mass-kg) and the "
                             "rotor thrust at full command (--rotor-thrust-n)")
        v = given[0]
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
            raise ValueError(f"reference: must be a positive number, got {v!r}")

    @property
    def yaw_moment_per_thrust_m(self) -> float:
        return float(self.vehicle.yaw_moment_per_thrust_m)
