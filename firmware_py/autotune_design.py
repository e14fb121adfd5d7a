"""Pole placement of the PID cascade and the axis model it is placed for (pure core).

One axis of the vehicle (roll, pitch, yaw, or the collective) seen by the ``default``
gain set's cascade is, to first order,

    the motors follow a commanded acceleration ``u`` with a lag:  tau a' = u - a
    the axis accelerates:                                          y''  = g a

(``y`` the angle [rad] or the altitude [m], ``g`` the ratio of the true response to the
one the flight controller believes: its configured inertia (mass) over the true one,
1 when it is told the truth). The cascade is an outer P (``ANG_P`` / ``CTL_ALT_P``,
``ka`` [1/s]) on the angle (altitude) error giving a rate set-point, and the rate PID
(``P``, ``I``, ``D``: ``kp`` [1/s], ``ki`` [1/s^2], ``kd`` [-]; P and I on the rate
error, D on the measured rate). The closed loop's characteristic polynomial is

    tau s^4 + (1 + g kd) s^3 + g kp s^2 + g (kp ka + ki) s + g ki ka

so four gains place all four poles (:func:`place_cascade`); without D (the collective
here) the sum of the poles is fixed at ``-1/tau`` and the three slowest are placed.

The poles placed are the ``default`` gain set's on the airframe it was tuned for
(:data:`REFERENCE_PLANTS`): a vehicle with slower motors or more inertia then gets the
closed loop (and so, to first order, the step response) the default gains give there.
The sample delay of the control cycle is modelled as extra motor lag
(:data:`SAMPLE_DELAY_CYCLES` periods).

:func:`fit_axis` identifies ``g`` and ``tau`` from a short record of commanded
acceleration and measured rate (an AUTOTUNE twitch): integrated equation error, linear
least squares in ``g`` (and a constant acceleration bias) for each ``tau`` of a grid.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .control import GainSet

__all__ = ["REFERENCE_PLANTS", "SAMPLE_DELAY_CYCLES", "AxisFit", "AxisGains", "AxisPlant",
           "PlacementError", "cascade_poles", "fit_axis", "place_cascade",
           "reference_poles"]

AXES = ("roll", "pitch", "yaw", "altitude")
SAMPLE_DELAY_CYCLES = 1.5
"""The control cycle's delay (a sample's reading to the motors, plus the hold of the
command over the period) as extra first-order lag, in control periods."""


class PlacementError(ValueError):
    """The poles asked for cannot be placed with non-negative gains on this plant."""


@dataclass(frozen=True)
class AxisPlant:
    """One axis: commanded acceleration -> (lag) -> acceleration -> rate -> angle.

    Attributes
    ----------
    gain : float
        True acceleration per commanded acceleration [-] (configured / true inertia).
    tau_s : float
        Motor lag [s] (the airframe's motor time constant plus the sample delay).
    """

    gain: float
    tau_s: float

    def __post_init__(self) -> None:
        if not (self.gain > 0.0 and math.isfinite(self.gain)):
            raise ValueError(f"gain: must be a positive number, got {self.gain!r}")
        if not (self.tau_s > 0.0 and math.isfinite(self.tau_s)):
            raise ValueError(f"tau_s: must be a positive time, got {self.tau_s!r}")


@dataclass(frozen=True)
class AxisGains:
    """The cascade's gains of one axis (rate PID + outer P).

    Attributes
    ----------
    kp : float   rate P [1/s] (``ROLL_P``, ``ALT_P``...)
    ki : float   rate I [1/s^2] (``ROLL_I``)
    kd : float   rate D [-] (``ROLL_D``)
    ka : float   outer P [1/s] (``ROLL_ANG_P``, ``CTL_ALT_P``)
    """

    kp: float
    ki: float
    kd: float
    ka: float


def axis_gains(gains: GainSet, axis: str) -> AxisGains:
    """The cascade gains of ``axis`` ("roll", "pitch", "yaw", "altitude") in a gain set."""
    if not gains.cascade:
        raise ValueError(f"gain set {gains.name!r} is no cascade: nothing to place")
    pid = getattr(gains, axis)
    ka = gains.altitude_p_1_s if axis == "altitude" else gains.angle_p_1_s[AXES.index(axis)]
    return AxisGains(pid.kp, pid.ki, pid.kd, ka)


def cascade_poles(plant: AxisPlant, g: AxisGains) -> np.ndarray:
    """Closed-loop poles [1/s] of the cascade on ``plant`` (4, complex)."""
    k = plant.gain
    return np.roots([plant.tau_s, 1.0 + k * g.kd, k * g.kp, k * (g.kp * g.ka + g.ki),
                     k * g.ki * g.ka])


def place_cascade(plant: AxisPlant, poles: Sequence[complex] | np.ndarray, *,
                  use_d: bool = True) -> AxisGains:
    """The gains that give the cascade on ``plant`` the closed-loop ``poles``.

    Parameters
    ----------
    plant : AxisPlant
    poles : 4 complex [1/s]
        In conjugate pairs, all in the left half-plane.
    use_d : bool
        False: no rate D; the poles' sum cannot be placed and is ``-1/tau``: the three
        slowest poles are placed and the fastest (a real one) goes where that sum puts
        it.

    Raises
    ------
    PlacementError
        The poles need a negative gain or have no real outer gain on this plant.
    """
    p = np.asarray(poles, dtype=complex)
    if p.shape != (4,) or np.any(p.real >= 0.0):
        raise PlacementError("poles: four poles in the left half-plane are needed")
    tau, k = plant.tau_s, plant.gain
    if not use_d:
        p = p[np.argsort(np.abs(p.real))]
        if abs(p[3].imag) > 1e-9:
            raise PlacementError("use_d False: the fastest pole must be real")
        p[3] = -1.0 / tau - p[:3].sum().real
        if p[3].real >= 0.0:
            raise PlacementError(f"poles: without D the lag {tau:.3g} s leaves no room "
                                 "for the three slowest poles asked")
    c = np.real(np.poly(p))  # monic: s^4 + c1 s^3 + c2 s^2 + c3 s + c4
    kd = 0.0 if not use_d else (c[1] * tau - 1.0) / k
    kp = c[2] * tau / k
    b, a = c[3] * tau / k, c[4] * tau / k  # kp ka + ki, ki ka
    disc = b * b - 4.0 * kp * a
    kd = 0.0 if -1e-9 < kd < 0.0 else kd  # the reference's own D = 0, to rounding
    if kd < 0.0 or kp <= 0.0 or disc < 0.0:
        raise PlacementError(f"poles {np.round(p, 2)} need a negative gain on this plant "
                             f"(gain {k:.3g}, lag {tau:.3g} s)")
    ka = (b + math.sqrt(disc)) / (2.0 * kp)  # the larger root: the faster outer loop
    ki = max(b - kp * ka, 0.0)
    return AxisGains(kp=float(kp), ki=float(ki), kd=float(kd), ka=float(ka))


REFERENCE_PLANTS = {"motor_time_constant_s": 0.05, "gain": 1.0}
"""The airframe the ``default`` gains were tuned on (``report``: 50 ms motors, the
controller told its inertia and mass): where their poles are taken."""


def reference_poles(gains: GainSet, axis: str, control_period_s: float) -> np.ndarray:
    """The closed-loop poles [1/s] of ``axis`` under ``gains`` on the reference plant."""
    tau = REFERENCE_PLANTS["motor_time_constant_s"] + SAMPLE_DELAY_CYCLES * control_period_s
    return cascade_poles(AxisPlant(REFERENCE_PLANTS["gain"], tau), axis_gains(gains, axis))


@dataclass(frozen=True)
class AxisFit:
    """The axis model :func:`fit_axis` found, and how well it explains the record.

    Attributes
    ----------
    gain : float          true acceleration per commanded acceleration [-]
    tau_s : float         lag from command to acceleration [s]
    bias : float          constant acceleration the command does not explain [unit/s^2]
    residual_rms : float  RMS of the rate-change error [unit/s]
    explained : float     1 - residual variance / rate-change variance [-]
    """

    gain: float
    tau_s: float
    bias: float
    residual_rms: float
    explained: float


_TAU_GRID_S = tuple(0.005 * 1.08 ** i for i in range(48))  # 5 ms .. 0.19 s


def fit_axis(command: Sequence[float], rate: Sequence[float], dt_s: float) -> AxisFit:
    """Fit ``rate' = gain * lag_tau(command) + bias`` to a record.

    Parameters
    ----------
    command : sequence of float
        Commanded acceleration each control period [unit/s^2] (the rate PID's output).
    rate : sequence of float
        Measured rate at the same samples [unit/s] (gyro, or climb rate).
    dt_s : float
        Sample period [s].

    Returns
    -------
    AxisFit
        The best ``tau`` of a log grid (5 ms to 0.19 s); for it ``gain`` and ``bias``
        by least squares on the integrated equation
        ``rate[k] - rate[0] = gain * sum(lag(command)) dt + bias * t + offset`` (the
        offset takes up a lag state that did not start at the command).

    Raises
    ------
    ValueError
        Fewer than 20 samples, non-finite values, or no excitation (a command that does
        not change).
    """
    u = np.asarray(command, dtype=float)
    w = np.asarray(rate, dtype=float)
    if u.shape != w.shape or u.ndim != 1 or u.size < 20:
        raise ValueError("command and rate: two records of the same length >= 20 needed")
    if not (np.all(np.isfinite(u)) and np.all(np.isfinite(w))):
        raise ValueError("command and rate: non-finite samples")
    if np.ptp(u) <= 1e-9:
        raise ValueError("command: no excitation (constant)")
    dw = w - w[0]
    t = np.arange(u.size) * dt_s
    best: AxisFit | None = None
    for tau in _TAU_GRID_S:
        x = _lag(u, tau, dt_s)
        integral = np.concatenate(([0.0], np.cumsum(x[:-1]) * dt_s))
        basis = np.column_stack((integral, t, np.ones_like(t)))
        coef, *_ = np.linalg.lstsq(basis, dw, rcond=None)
        resid = dw - basis @ coef
        rms = float(np.sqrt(np.mean(resid ** 2)))
        if coef[0] > 0.0 and (best is None or rms < best.residual_rms):
            var = float(np.var(dw))
            best = AxisFit(float(coef[0]), tau, float(coef[1]), rms,
                           1.0 - rms ** 2 / var if var > 0.0 else 0.0)
    if best is None:
        raise ValueError("the record shows no positive response to the command")
    return best


def _lag(u: np.ndarray, tau_s: float, dt_s: float) -> np.ndarray:
    """First-order lag of ``u`` (exact discretisation of a zero-order-held input),
    started at ``u[0]``."""
    alpha = 1.0 - math.exp(-dt_s / tau_s)
    out = np.empty_like(u)
    y = u[0]
    for i, v in enumerate(u):
        out[i] = y
        y += alpha * (v - y)
    return out
