"""Gyro calibration at rest, as PX4 does on boot: while the vehicle is still, the mean
gyro reading is its bias.

The estimator's bias loop would learn the same bias, but slowly (its time constant is
seconds, to keep attitude noise low); a stationary average of two seconds removes a
turn-on bias of a few hundredths of a rad/s to within the noise / sqrt(N).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from .config import STANDARD_GRAVITY_M_S2

__all__ = ["GyroCalibration", "GyroCalibrationParams"]


@dataclass(frozen=True, slots=True)
class GyroCalibrationParams:
    """Parameters of :class:`GyroCalibration` (units in the names)."""

    duration_s: float = field(default=2.0, metadata={"unit": "s", "doc": "averaging time"})
    max_deviation_rad_s: float = field(
        default=0.05, metadata={"unit": "rad/s",
                                "doc": "a gyro sample this far from the running mean is motion"})
    max_rate_rad_s: float = field(
        default=0.06, metadata={"unit": "rad/s",
                                "doc": "a larger reading on any axis is a rotation, not a "
                                       "bias (a steady rotation has no deviation)"})
    accel_tolerance_g: float = field(
        default=0.05, metadata={"unit": "g", "doc": "|accel| within 1 g +- this at rest"})
    gravity_m_s2: float = field(default=STANDARD_GRAVITY_M_S2, metadata={"unit": "m/s^2"})

    def __post_init__(self) -> None:
        for name in ("duration_s", "max_deviation_rad_s", "max_rate_rad_s", "accel_tolerance_g",
                     "gravity_m_s2"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f"GyroCalibrationParams.{name} must be positive, got {v!r}")


class GyroCalibration:
    """Averages the gyro while still; restarts on motion; done once."""

    def __init__(self, params: GyroCalibrationParams | None = None) -> None:
        self.params = params or GyroCalibrationParams()
        self.reset()

    def reset(self) -> None:
        self.bias_rad_s: tuple[float, float, float] | None = None
        self.restarts = 0
        self._restart()

    def _restart(self) -> None:
        self._n = 0
        self._t = 0.0
        self._sx = self._sy = self._sz = 0.0

    @property
    def done(self) -> bool:
        return self.bias_rad_s is not None

    def update(self, dt_s: float, gyro, accel) -> tuple[float, float, float] | None:
        """Feed one IMU sample; returns the bias once, when the average is complete."""
        if self.bias_rad_s is not None:
            return None
        p = self.params
        gx, gy, gz = gyro
        ax, ay, az = accel
        g = math.sqrt(ax * ax + ay * ay + az * az) / p.gravity_m_s2
        lim = p.max_rate_rad_s
        if abs(g - 1.0) > p.accel_tolerance_g or abs(gx) > lim or abs(gy) > lim or abs(gz) > lim:
            self._moved()
            return None
        if self._n:
            n = self._n
            lim = p.max_deviation_rad_s
            if (abs(gx - self._sx / n) > lim or abs(gy - self._sy / n) > lim
                    or abs(gz - self._sz / n) > lim):
                self._moved()
                return None
        self._n += 1
        self._t += dt_s
        self._sx += gx
        self._sy += gy
        self._sz += gz
        if self._t >= p.duration_s:
            n = self._n
            self.bias_rad_s = (self._sx / n, self._sy / n, self._sz / n)
            return self.bias_rad_s
        return None

    def _moved(self) -> None:
        if self._n:
            self.restarts += 1
        self._restart()
