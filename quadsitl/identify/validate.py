"""The held-out validation of an identification (see :mod:`.estimate`, "Validation").

Every ``VALIDATION_HORIZON_S`` of the held-out part the plant library
(:class:`simulator.plant.Plant`, the identified airframe, no ground, the battery's
voltage of that stretch as a fixed supply) is reset to the log's state, the body rates
from the gyro (bias removed), velocity and attitude from the flight
controller's estimates, rotor speeds from the identified motor lag, and flown with the
logged motor commands, one plant step per sample. The starting rates are the raw gyro
sample (bias removed): any smoothing would round off the kinks the rotors' reaction
torque puts in the yaw rate.

Floors, from the log alone: for a body rate, the gyro's white noise (its at-rest std,
else from its sample-to-sample differences) combined with the starting value's (the
same noise again: sqrt(2) times the noise); for the climb rate, the same prediction
made with the measured accelerometer (bias removed) in place of the model: what the velocity
estimate and the sensors disagree by without any model error.
"""

from __future__ import annotations

import math

import numpy as np

from simulator.plant import Plant, PlantConfig

from .fit import motor_speed_fractions
from .identification import (
    VALIDATION_HORIZON_S,
    VALIDATION_RATIO,
    Identification,
    PredictionSeries,
    Validation,
)
from .prepare import GRAVITY_M_S2, Prepared, rotation_ned_from_body

__all__ = ["validate"]

_ALTITUDE_M = 100.0  # the plant flies far from its ground


def _predict(ident: Identification, prep: Prepared, sigma: np.ndarray, rates0: np.ndarray,
             k0: int, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Body rates and climb rates the identified plant flies from row ``k0`` for
    ``steps`` samples (rows k0+1 .. k0+steps)."""
    base = ident.airframe()
    ratio = float(np.mean(prep.voltage_ratio[k0:k0 + steps]))
    airframe = base.with_changes(rotor_speed_max_rad_s=base.rotor_speed_max_rad_s * ratio,
                                 battery=None)
    plant = Plant(airframe, PlantConfig(physics_rate_hz=1.0 / prep.dt_s, ground=False,
                                        battery=False))
    att = prep.attitude[k0] if prep.attitude is not None else (0.0, 0.0, 0.0)
    vel = prep.velocity_ned[k0] if prep.velocity_ned is not None else (0.0, 0.0, 0.0)
    plant.reset(position_ned_m=(0.0, 0.0, -_ALTITUDE_M), velocity_ned_m_s=tuple(vel),
                attitude=tuple(att), body_rates_frd_rad_s=tuple(rates0[k0]),
                rotor_speeds_rad_s=tuple(base.rotor_speed_max_rad_s * sigma[k0]))
    rates = np.empty((steps, 3))
    climb = np.empty(steps)
    for j in range(steps):
        plant.step(prep.dt_s, esc_commands=tuple(prep.commands[k0 + j]))
        rates[j] = plant.body_rates_frd_rad_s
        climb[j] = -plant.velocity_ned_m_s[2]
    return rates, climb


def _accel_climb(prep: Prepared, bias: np.ndarray, k0: int, steps: int) -> np.ndarray | None:
    """Climb rates from the log's velocity at ``k0`` plus the measured accelerometer
    (bias removed) integrated (rows k0+1 .. k0+steps)."""
    if prep.velocity_ned is None or prep.attitude is None:
        return None
    rows = slice(k0, k0 + steps + 1)
    r = rotation_ned_from_body(prep.attitude[rows])
    down = np.einsum("nj,nj->n", r[:, 2, :], prep.accel[rows] - bias) + GRAVITY_M_S2
    v = prep.velocity_ned[k0, 2] + np.concatenate(
        ([0.0], np.cumsum(0.5 * (down[1:] + down[:-1]) * prep.dt_s)))
    return -v[1:]


def _ratio(rms: float, floor: float) -> float:
    """RMS over floor; a noise-free log (floor 0) passes only an exact prediction."""
    if floor > 0.0:
        return rms / floor
    return math.inf if rms > 0.0 else 0.0


def validate(ident: Identification, prep: Prepared, conditioned: bool) -> Validation:
    """Short-horizon predictions of the held-out rows against the log (module doc)."""
    steps = max(1, int(round(VALIDATION_HORIZON_S / prep.dt_s)))
    rates0 = prep.gyro
    sigma, _ = motor_speed_fractions(prep.commands, prep.voltage_ratio, prep.dt_s,
                                     ident.motor_time_constant_s.value,
                                     ident.thrust_model_factor.value)
    bias = np.array([e.value for e in ident.accel_bias_m_s2])
    rate_err, climb_err, floor_err = [], [], []
    predicted: list[tuple[slice, np.ndarray, np.ndarray]] = []
    for k0 in range(prep.split, len(prep.time_s) - steps, steps):
        rates, climb = _predict(ident, prep, sigma, rates0, k0, steps)
        rows = slice(k0 + 1, k0 + steps + 1)
        rate_err.append(rates - prep.gyro[rows])
        predicted.append((rows, rates, climb))
        ref = _accel_climb(prep, bias, k0, steps)
        if ref is not None and prep.velocity_ned is not None:
            logged = -prep.velocity_ned[rows, 2]
            climb_err.append(climb - logged)
            floor_err.append(ref - logged)
    window = (float(prep.time_s[prep.split]), float(prep.time_s[-1]))
    if not rate_err:
        return Validation(window, VALIDATION_HORIZON_S, (math.nan,) * 3, (math.nan,) * 3,
                          math.nan, math.nan, False, "the held-out part is too short")
    err = np.concatenate(rate_err)
    rms_v = np.sqrt(np.mean(err * err, axis=0))
    floor_v = prep.gyro_noise_rad_s * math.sqrt(2.0)
    rms = (float(rms_v[0]), float(rms_v[1]), float(rms_v[2]))
    floor = (float(floor_v[0]), float(floor_v[1]), float(floor_v[2]))
    climb_rms = climb_floor = math.nan
    if climb_err:
        c, fl = np.concatenate(climb_err), np.concatenate(floor_err)
        climb_rms, climb_floor = float(np.sqrt(np.mean(c * c))), float(np.sqrt(np.mean(fl * fl)))
    ratios = {name: _ratio(a, b) for name, a, b in zip("pqr", rms, floor)}
    if climb_err:
        ratios["climb"] = _ratio(climb_rms, climb_floor)
    worst = max(ratios, key=lambda k: ratios[k])
    ok = ratios[worst] <= VALIDATION_RATIO
    if not conditioned:
        message = "the fit is ill-conditioned (parameters not separately excited)"
    elif ok:
        message = (f"held-out predictions within {ratios[worst]:.2f}x the noise floor "
                   f"(worst: {worst}; the limit is {VALIDATION_RATIO}x)")
    else:
        message = (f"held-out {worst} prediction error is {ratios[worst]:.2f}x its noise "
                   f"floor (the limit is {VALIDATION_RATIO}x): the model misses something "
                   f"this flight does")
    return Validation(window, VALIDATION_HORIZON_S, rms, floor, climb_rms, climb_floor,
                      ok and conditioned, message,
                      series=_series(prep, predicted, bool(climb_err)))


def _series(prep: Prepared, predicted: list[tuple[slice, np.ndarray, np.ndarray]],
            with_climb: bool) -> PredictionSeries:
    """The predicted and logged held-out samples, for the report's plots."""
    rows = np.concatenate([np.arange(r.start, r.stop) for r, _, _ in predicted])
    rates = np.concatenate([p for _, p, _ in predicted])
    if not with_climb or prep.velocity_ned is None:
        return PredictionSeries(prep.time_s[rows], prep.gyro[rows], rates, None, None)
    climb = np.concatenate([c for _, _, c in predicted])
    return PredictionSeries(prep.time_s[rows], prep.gyro[rows], rates,
                            -prep.velocity_ned[rows, 2], climb)
