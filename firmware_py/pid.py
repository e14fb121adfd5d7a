"""PID controller block with derivative on measurement and directional anti-windup.

The structure follows the usual flight-stack PID (PX4 rate control, ArduPilot AC_PID,
Crazyflie pid.c), written from the textbook form::

    e   = setpoint - measurement            (wrapped to [-pi, pi] for angles)
    P   = kp * e
    I  += ki * e * dt                       (anti-windup and |I| <= integral_limit)
    D   = -kd * lowpass(d measurement / dt) (or -kd * lowpass(measurement_rate))
    FF  = ff_gain * setpoint
    out = clamp(P + I + D + FF, output_min, output_max)

The integrator is kept in output units, so changing ``ki`` does not make the output jump.
The derivative low-pass is ``y += dt / (dt + tau) * (x - y)`` with
``tau = 1 / (2 pi d_cutoff_hz)``, started at the first derivative sample. While the
unclamped output is beyond a limit, or the matching ``limit_upper``/``limit_lower`` flag
is set, the integrator may only move away from that limit.

Invalid input (a non-finite set-point, measurement, measured rate or dt, or dt <= 0)
leaves the state untouched and returns the last good output (0 after :meth:`Pid.reset`).
The next valid sample then gives a normal output; its derivative is not formed across
the gap (the filtered derivative is held for that one sample).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from quadbase.units import param as _param

_isfinite = math.isfinite
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class PidParams:
    """Gains and limits of one PID loop.

    Units are those of the loop: ``[out]`` is the output unit, ``[in]`` the unit of
    set-point and measurement (e.g. [in] = rad/s and [out] = N m for a rate loop).

    Parameters
    ----------
    kp : float
        Proportional gain [out/in], >= 0. Default 0.
    ki : float
        Integral gain [out/(in s)], >= 0. Default 0.
    kd : float
        Derivative gain [out s/in], >= 0, applied to the measurement's rate. Default 0.
    d_cutoff_hz : float
        Cut-off of the first-order low-pass on the derivative [Hz], >= 0; 0 = no filter.
    integral_limit : float
        Bound on |I term| [out], >= 0 (may be inf). Default inf.
    output_min, output_max : float
        Output clamp [out], output_min < output_max (may be -inf/inf).
    ff_gain : float
        Feed-forward gain on the set-point [out/in]. Default 0.
    wrap_angle : bool
        Treat set-point and measurement as angles in rad: the error and the measurement
        difference are wrapped to [-pi, pi] (yaw). Default False.
    """

    kp: float = _param(0.0, "out/in", "proportional gain")
    ki: float = _param(0.0, "out/(in s)", "integral gain")
    kd: float = _param(0.0, "out s/in", "derivative gain on the measurement rate")
    d_cutoff_hz: float = _param(0.0, "Hz", "derivative low-pass cut-off, 0 = off")
    integral_limit: float = _param(math.inf, "out", "bound on |I term|")
    output_min: float = _param(-math.inf, "out", "lower output clamp")
    output_max: float = _param(math.inf, "out", "upper output clamp")
    ff_gain: float = _param(0.0, "out/in", "feed-forward gain on the set-point")
    wrap_angle: bool = _param(False, "-", "wrap angle error to [-pi, pi]")

    def __post_init__(self) -> None:
        for name in ("kp", "ki", "kd", "d_cutoff_hz", "integral_limit"):
            value = getattr(self, name)
            if not isinstance(value, (int, float)) or math.isnan(value) or value < 0.0:
                raise ValueError(f"{name}: must be a number >= 0, got {value!r}")
        for name in ("kp", "ki", "kd", "d_cutoff_hz", "ff_gain"):
            if not _isfinite(getattr(self, name)):
                raise ValueError(f"{name}: must be finite, got {getattr(self, name)!r}")
        lo, hi = self.output_min, self.output_max
        if math.isnan(lo) or math.isnan(hi) or not lo < hi:
            raise ValueError(f"output_min/output_max: need output_min < output_max, got {lo}, {hi}")


class Pid:
    """One PID loop; call :meth:`update` once per control cycle.

    Parameters
    ----------
    params : PidParams
        Gains and limits; replace later through the :attr:`params` property (the state
        is kept, the integrator is re-clamped on the next update).
    """

    __slots__ = (
        "_params", "_kp", "_ki", "_kd", "_tau_s", "_ilim", "_omin", "_omax", "_kff",
        "_wrap", "_integral", "_prev_meas", "_rate_filt", "_output", "_terms", "_valid",
    )

    def __init__(self, params: PidParams) -> None:
        self.params = params
        self.reset()

    @property
    def params(self) -> PidParams:
        """Current gains and limits."""
        return self._params

    @params.setter
    def params(self, params: PidParams) -> None:
        if not isinstance(params, PidParams):
            raise ValueError(f"params: expected PidParams, got {type(params).__name__}")
        self._params = params
        self._kp, self._ki, self._kd = float(params.kp), float(params.ki), float(params.kd)
        self._tau_s = 1.0 / (_TWO_PI * params.d_cutoff_hz) if params.d_cutoff_hz > 0 else 0.0
        self._ilim = float(params.integral_limit)
        self._omin, self._omax = float(params.output_min), float(params.output_max)
        self._kff = float(params.ff_gain)
        self._wrap = bool(params.wrap_angle)

    def reset(self) -> None:
        """Zero the integrator, forget the derivative history, output 0."""
        self._integral = 0.0
        self._prev_meas: float | None = None
        self._rate_filt: float | None = None
        self._output = 0.0
        self._terms = (0.0, 0.0, 0.0, 0.0)
        self._valid = True

    @property
    def integral(self) -> float:
        """Integrator state (the I term) [out]."""
        return self._integral

    def shift_integral(self, delta: float) -> None:
        """Add ``delta`` [out] to the integrator (kept within ``integral_limit``): a
        bumpless transfer when a feed-forward outside the PID changes by ``-delta``."""
        if _isfinite(delta):
            ilim = self._ilim
            self._integral = min(max(self._integral + delta, -ilim), ilim)

    @property
    def output(self) -> float:
        """Last output returned by :meth:`update` [out]."""
        return self._output

    @property
    def terms(self) -> tuple[float, float, float, float]:
        """(P, I, D, FF) of the last valid update [out], before the output clamp."""
        return self._terms

    @property
    def last_input_valid(self) -> bool:
        """False if the last :meth:`update` rejected its input and held the output."""
        return self._valid

    def update(
        self,
        setpoint: float,
        measurement: float,
        dt_s: float,
        limit_upper: bool = False,
        limit_lower: bool = False,
        measurement_rate: float | None = None,
    ) -> float:
        """Advance one step and return the clamped output [out].

        Parameters
        ----------
        setpoint, measurement : float
            Desired and measured value [in] (rad if ``wrap_angle``).
        dt_s : float
            Time since the previous update [s]; must be finite and > 0, else the
            update is rejected (see the module docstring).
        limit_upper, limit_lower : bool
            The actuator downstream is saturated upwards / downwards (e.g. the mixer's
            flags for this axis): the integrator may then only decrease / increase.
        measurement_rate : float, optional
            Measured time derivative of the measurement [in/s] (e.g. the gyro for an
            angle loop); used instead of differentiating the measurement.
        """
        if not (_isfinite(setpoint) and _isfinite(measurement) and _isfinite(dt_s)
                and dt_s > 0.0):
            return self._reject()
        if measurement_rate is not None and not _isfinite(measurement_rate):
            return self._reject()

        error = setpoint - measurement
        if self._wrap:
            error = math.remainder(error, _TWO_PI)  # in [-pi, pi]
        rate, rate_state = self._filtered_rate(measurement, measurement_rate, dt_s)

        p = self._kp * error
        d = -self._kd * rate
        ff = self._kff * setpoint
        i = self._integral
        unsaturated = p + i + d + ff
        di = self._ki * error * dt_s
        if (di > 0.0 and (limit_upper or unsaturated >= self._omax)) or (
            di < 0.0 and (limit_lower or unsaturated <= self._omin)
        ):
            di = 0.0
        ilim = self._ilim
        i = min(max(i + di, -ilim), ilim)
        total = p + i + d + ff
        if not _isfinite(total):  # finite but huge inputs overflowed
            return self._reject()
        output = min(max(total, self._omin), self._omax)

        self._integral = i
        self._prev_meas = measurement
        self._rate_filt = rate_state
        self._output = output
        self._terms = (p, i, d, ff)
        self._valid = True
        return output

    def _filtered_rate(
        self, measurement: float, measurement_rate: float | None, dt_s: float
    ) -> tuple[float, float | None]:
        """Return (low-passed measurement rate [in/s], new filter state); pure."""
        prev = self._rate_filt
        if measurement_rate is not None:
            raw = measurement_rate
        elif self._prev_meas is None:  # no history: hold the filtered rate
            return (0.0 if prev is None else prev), prev
        else:
            delta = measurement - self._prev_meas
            if self._wrap:
                delta = math.remainder(delta, _TWO_PI)
            raw = delta / dt_s
        if prev is not None and self._tau_s > 0.0:
            raw = prev + dt_s / (dt_s + self._tau_s) * (raw - prev)
        return raw, raw

    def _reject(self) -> float:
        self._prev_meas = None
        self._valid = False
        return self._output
