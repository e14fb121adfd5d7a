"""The run's time series: true state, estimate, set-point and motor commands per cycle.

One recorder for both shells: the in-process runner feeds it the plant's state, the
flight-controller process the plant's HIL_STATE_QUATERNION ground truth (decoded to the
same 13-float state). :meth:`FlightLog.add` keeps raw rows (cheap inside the control
loop); :meth:`FlightLog.columns` converts them (all at the end, or the new ones in
batches for a streamed CSV) into the named columns that `quadbase.metrics` and
`quadbase.plots` read.

Each row belongs to one sensor sample: the true state at the sample's time, the estimate
and the motor commands of the cycle that handled it, and the set-point in force for it.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

__all__ = ["COLUMNS", "SETPOINT_COLUMNS", "FlightLog"]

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

_NAN3 = (math.nan, math.nan, math.nan)
_NAN_STATE = (math.nan,) * 13


class FlightLog:
    """Rows of one run.

    Parameters
    ----------
    every : int
        Keep one row every this many :meth:`add` calls (>= 1).
    setpoints : bool
        Record the set-point channels (scenarios with ``input = "setpoint"``).
    """

    def __init__(self, every: int = 1, setpoints: bool = True) -> None:
        if isinstance(every, bool) or not isinstance(every, int) or every < 1:
            raise ValueError(f"every: must be an integer >= 1, got {every!r}")
        self.every = every
        self.setpoints = setpoints
        self.rows: list[tuple] = []
        self.sp_rows: list[tuple] = []
        self._k = 0

    def __len__(self) -> int:
        return len(self.rows)

    def add(self, t_s: float, state: Sequence[float] | None, fc: Any,
            sp: Mapping[str, float] | None = None) -> None:
        """One cycle: time [s], true 13-float state (None: unknown), the flight controller
        after its cycle, and the set-point dict (altitude [m], roll/pitch/yaw [deg])."""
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

    def columns(self, start: int = 0) -> dict[str, np.ndarray]:
        """The rows from row ``start`` on as named float columns (:data:`COLUMNS`, then
        :data:`SETPOINT_COLUMNS`): all of them by default, the new ones for a writer
        that streams the log."""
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
        return cols
