"""A flight record made ready for the fit: checked, cut to the airborne flight, on an
even time grid, with the IMU biases estimated (see :mod:`.estimate` for the method).

Every refusal is an :class:`~.record.IdentificationError` whose message says what the
log lacks and how to record one that has it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from simulator.airframe import Airframe

from .record import FlightRecord, IdentificationError, Reference

__all__ = ["MIN_FIT_S", "Prepared", "RECORD_HINT", "prepare"]

MIN_FIT_S = 10.0
"""Shortest airborne flight the fit takes [s] (before the held-out part is cut off)."""
GRAVITY_M_S2 = 9.80665
RECORD_HINT = ("record an excitation flight with the `sysid` scenario (`quadsitl fly "
               "sysid`) or the flight controller's SYSID mode")
_MIN_ALTITUDE_M = 0.5  # airborne: above this height (when the log has the altitude)
_EDGE_S = 2.0  # without altitudes: the first and last seconds armed are left out
_REST_MIN_S = 0.5  # shortest at-rest part the gyro bias is taken from
_GAP_FACTOR = 5.0  # a step this many times the median interval is a gap


@dataclass
class Prepared:
    """The airborne flight on an even grid (N rows), split into fit and held-out rows.

    Arrays are float64; ``gyro`` has the gyro bias removed. ``velocity_body`` is None
    when the log has no velocity estimate.
    """

    time_s: np.ndarray
    dt_s: float
    gyro: np.ndarray
    accel: np.ndarray
    commands: np.ndarray
    voltage_ratio: np.ndarray
    velocity_ned: np.ndarray | None
    velocity_body: np.ndarray | None
    attitude: np.ndarray | None
    split: int
    gyro_bias: tuple[tuple[float, float], ...]
    gyro_noise_rad_s: np.ndarray
    accel_bias_z: tuple[float, float]
    voltage_known: bool


def prepare(record: FlightRecord, reference: Reference, base: Airframe,
            holdout: float) -> Prepared:
    """Check ``record`` and return its airborne flight ready for the fit."""
    if not 0.05 <= holdout <= 0.5:
        raise ValueError(f"holdout: must be in [0.05, 0.5], got {holdout!r}")
    _check_shape(record, reference, base)
    rows = _airborne_rows(record)
    t = record.time_s[rows]
    _check_span(record, t)
    dt = float(np.median(np.diff(t)))
    grid = t[0] + dt * np.arange(int(math.floor((t[-1] - t[0]) / dt + 1e-9)) + 1)
    bias, noise = _gyro_bias(record, rows)
    gyro = _linear(record.time_s, record.gyro_frd_rad_s, grid) - np.array([b for b, _ in bias])
    accel = _linear(record.time_s, record.accel_frd_m_s2, grid)
    commands = _held(record.time_s, record.motor_commands, grid)
    ratio, known = _voltage_ratio(record, base, grid)
    attitude = _optional(record.time_s, record.attitude_rad, grid, angles=True)
    vel = _optional(record.time_s, record.velocity_ned_m_s, grid)
    v_body = None if vel is None or attitude is None else _to_body(vel, attitude)
    split = int(round(len(grid) * (1.0 - holdout)))
    accel_bias_z = _accel_bias_z(accel[:split], attitude, vel, dt, split)
    return Prepared(grid, dt, gyro, accel, commands, ratio, vel, v_body, attitude, split,
                    bias, noise, accel_bias_z, known)


def _check_shape(record: FlightRecord, reference: Reference, base: Airframe) -> None:
    n = record.n_rotors
    if n != len(base.rotors) or n != len(reference.vehicle.rotors):
        raise IdentificationError(
            f"{record.source}: the log has {n} motor outputs, the airframe "
            f"{base.name!r} {len(base.rotors)} rotors and the vehicle file "
            f"{len(reference.vehicle.rotors)}: identify it against its own airframe")
    if len(record) < 2 or not np.any(record.armed):
        raise IdentificationError(f"{record.source}: no armed flight in the log; "
                                  f"{RECORD_HINT}")
    for name in ("gyro_frd_rad_s", "accel_frd_m_s2", "motor_commands"):
        values = getattr(record, name)
        if values.size == 0 or np.all(np.isnan(values)):
            raise IdentificationError(f"{record.source}: the log has no {name} data; "
                                      f"log the IMU and the actuator outputs and "
                                      f"{RECORD_HINT}")


def _airborne_rows(record: FlightRecord) -> np.ndarray:
    """Indices of the longest stretch of rows armed and off the ground."""
    armed = record.armed.astype(bool)
    if record.altitude_m is not None and not np.all(np.isnan(record.altitude_m)):
        alt = np.nan_to_num(record.altitude_m, nan=-1.0)
        flying = armed & (alt > _MIN_ALTITUDE_M)
    else:
        flying = armed.copy()
        for i0, i1 in _runs(armed):
            t0, t1 = record.time_s[i0], record.time_s[i1 - 1]
            inside = (record.time_s[i0:i1] < t0 + _EDGE_S) | (record.time_s[i0:i1] > t1 - _EDGE_S)
            flying[i0:i1][inside] = False
    runs = _runs(flying)
    if not runs:
        raise IdentificationError(f"{record.source}: the vehicle never left the ground; "
                                  f"{RECORD_HINT}")
    i0, i1 = max(runs, key=lambda r: record.time_s[r[1] - 1] - record.time_s[r[0]])
    return np.arange(i0, i1)


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)))


def _check_span(record: FlightRecord, t: np.ndarray) -> None:
    span = float(t[-1] - t[0]) if len(t) > 1 else 0.0
    if span < MIN_FIT_S:
        raise IdentificationError(
            f"{record.source}: only {span:.1f} s of airborne flight, the fit needs at "
            f"least {MIN_FIT_S:.0f} s (60 s recommended); {RECORD_HINT}")
    steps = np.diff(t)
    gap = float(steps.max())
    if gap > _GAP_FACTOR * float(np.median(steps)):
        at = float(t[int(steps.argmax())])
        raise IdentificationError(
            f"{record.source}: a {gap:.3f} s gap in the samples at t = {at:.2f} s (the "
            f"median interval is {np.median(steps):.4f} s): log every control cycle "
            f"without drops")


def _finite_rows(name: str, record: FlightRecord, values: np.ndarray) -> np.ndarray:
    good = np.all(np.isfinite(values.reshape(len(values), -1)), axis=1)
    if good.sum() < 2:
        raise IdentificationError(f"{record.source}: no valid {name} rows")
    return good


def _linear(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Columns of ``values`` at ``grid`` by linear interpolation over finite rows."""
    values = np.asarray(values, dtype=float)
    out = np.empty((len(grid), values.shape[1]))
    for k in range(values.shape[1]):
        good = np.isfinite(values[:, k])
        out[:, k] = np.interp(grid, t[good], values[good, k]) if good.sum() > 1 else np.nan
    return out


def _held(t: np.ndarray, values: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """The command in force at each grid time (the last sample at or before it)."""
    idx = np.clip(np.searchsorted(t, grid + 1e-9, side="right") - 1, 0, len(t) - 1)
    out = np.asarray(values, dtype=float)[idx]
    if np.isnan(out).any():
        raise IdentificationError("NaN motor commands in the airborne flight: log every "
                                  "actuator output")
    return np.clip(out, 0.0, 1.0)


def _optional(t: np.ndarray, values: np.ndarray | None, grid: np.ndarray,
              angles: bool = False) -> np.ndarray | None:
    if values is None:
        return None
    values = np.asarray(values, dtype=float)
    if np.isfinite(values).all(axis=1).sum() < 0.9 * len(values):
        return None
    if angles:
        values = values.copy()
        good = np.isfinite(values[:, 2])
        values[good, 2] = np.unwrap(values[good, 2])
    return _linear(t, values, grid)


def _voltage_ratio(record: FlightRecord, base: Airframe,
                   grid: np.ndarray) -> tuple[np.ndarray, bool]:
    """The pack voltage over its full-charge voltage (1 without a battery reading)."""
    volts = record.battery_v
    if base.battery is None or volts is None or np.isfinite(volts).sum() < 2:
        return np.ones(len(grid)), False
    full = base.battery.cells * base.battery.cell_full_v
    return _linear(record.time_s, volts[:, None], grid)[:, 0] / full, True


def _to_body(vel_ned: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """NED vectors into body FRD with Z-Y-X Euler angles (row by row)."""
    r = rotation_ned_from_body(euler)
    return np.einsum("nji,nj->ni", r, vel_ned)


def rotation_ned_from_body(euler: np.ndarray) -> np.ndarray:
    """(N, 3, 3) rotation matrices body FRD -> NED for Z-Y-X roll, pitch, yaw [rad]."""
    cr, sr = np.cos(euler[:, 0]), np.sin(euler[:, 0])
    cp, sp = np.cos(euler[:, 1]), np.sin(euler[:, 1])
    cy, sy = np.cos(euler[:, 2]), np.sin(euler[:, 2])
    r = np.empty((len(euler), 3, 3))
    r[:, 0, 0], r[:, 0, 1], r[:, 0, 2] = cp * cy, sr * sp * cy - cr * sy, cr * sp * cy + sr * sy
    r[:, 1, 0], r[:, 1, 1], r[:, 1, 2] = cp * sy, sr * sp * sy + cr * cy, cr * sp * sy - sr * cy
    r[:, 2, 0], r[:, 2, 1], r[:, 2, 2] = -sp, sr * cp, cr * cp
    return r


def _gyro_bias(record: FlightRecord, flight: np.ndarray,
               ) -> tuple[tuple[tuple[float, float], ...], np.ndarray]:
    """Gyro bias ``((value, std), ...)`` per axis and the gyro's white-noise std: from
    the at-rest rows, else from the attitude estimate over the ``flight`` rows (NaN
    standard errors without either), the noise then from the flight's second
    differences."""
    rest = _rest_rows(record)
    g = record.gyro_frd_rad_s
    if rest is not None:
        sample = g[rest]
        noise = sample.std(axis=0, ddof=1)
        std = noise / math.sqrt(len(sample))
        return tuple((float(m), float(s)) for m, s in zip(sample.mean(axis=0), std)), noise
    noise = _white_noise_std(g[flight])
    euler = None if record.attitude_rad is None else record.attitude_rad[flight]
    if euler is None or not np.isfinite(euler).all():
        return tuple((0.0, math.nan) for _ in range(3)), noise
    diff = g[flight] - _euler_body_rates(record.time_s[flight], euler)
    n_eff = max(1.0, float(record.time_s[flight][-1] - record.time_s[flight][0]))
    return tuple((float(np.mean(d)), float(np.std(d) / math.sqrt(n_eff)))
                 for d in diff.T), noise


def _white_noise_std(x: np.ndarray) -> np.ndarray:
    """Per column, the std of a signal's white noise from its second differences (which
    a smooth motion hardly moves; var = 6 sigma^2 for white noise), robustly (MAD)."""
    d2 = x[2:] - 2.0 * x[1:-1] + x[:-2]
    mad = np.nanmedian(np.abs(d2 - np.nanmedian(d2, axis=0)), axis=0)
    return 1.4826 * mad / math.sqrt(6.0)


def _euler_body_rates(t: np.ndarray, euler: np.ndarray) -> np.ndarray:
    """Body rates (p, q, r) of Z-Y-X Euler angles' time derivatives [rad/s]."""
    phi, theta = euler[:, 0], euler[:, 1]
    d_phi, d_theta, d_psi = (np.gradient(a, t) for a in
                             (euler[:, 0], euler[:, 1], np.unwrap(euler[:, 2])))
    return np.column_stack([
        d_phi - d_psi * np.sin(theta),
        d_theta * np.cos(phi) + d_psi * np.sin(phi) * np.cos(theta),
        -d_theta * np.sin(phi) + d_psi * np.cos(phi) * np.cos(theta)])


def _rest_rows(record: FlightRecord) -> np.ndarray | None:
    """Rows disarmed and still (the accelerometer near 1 g, the gyro quiet), or None."""
    a = record.accel_frd_m_s2
    norm = np.linalg.norm(a, axis=1)
    still = (~record.armed.astype(bool)) & (np.abs(norm - GRAVITY_M_S2) < 0.3)
    still &= np.all(np.isfinite(record.gyro_frd_rad_s), axis=1)
    rows = np.flatnonzero(still)
    if len(rows) < 2 or np.ptp(record.time_s[rows]) < _REST_MIN_S:
        return None
    return rows


def _accel_bias_z(accel: np.ndarray, attitude: np.ndarray | None,
                  vel: np.ndarray | None, dt: float, n: int) -> tuple[float, float]:
    """The accelerometer's z bias from the hover equilibrium: the mean measured body-z
    specific force less what the estimated motion asks for (``R^T (dv/dt - g)``)."""
    if attitude is None:
        return 0.0, math.nan
    r = rotation_ned_from_body(attitude[:n])
    dvdt = np.zeros((n, 3)) if vel is None else np.gradient(vel[:n], dt, axis=0)
    dvdt[:, 2] -= GRAVITY_M_S2
    expected_z = np.einsum("ni,ni->n", r[:, :, 2], dvdt)
    diff = accel[:n, 2] - expected_z
    n_eff = max(1.0, n * dt / 1.0)  # the residual wanders on the scale of a second
    return float(diff.mean()), float(diff.std(ddof=1) / math.sqrt(n_eff))
