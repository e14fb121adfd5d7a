"""The checks a log passes before it is fitted, in one place, each with its message.

:func:`check_record` refuses (:class:`~.record.IdentificationError`, one message saying
what is missing and how to record a log that has it) a log that

- has no actuator data (no motor command above zero while armed),
- drives a different number of motors than the reference vehicle has rotors,
- has NaN in the fitted columns (time, gyro, accelerometer, motor commands) on more
  than :data:`MAX_NAN_FRACTION` of its rows, or on a run of rows longer than a gap,
- has gaps in flight: a time step longer than :data:`GAP_PERIODS` median sample
  periods while airborne (it says where, the first few; a gap on the ground, armed or
  not, is harmless: the fit takes the airborne flight only, and a ground station's
  tlog often loses a few packets while it downloads parameters or arms),
- samples too slowly (below :data:`MIN_SAMPLE_RATE_HZ`),
- never arms, never leaves the ground, or has no flight of :data:`MIN_FLIGHT_S` at
  least (the longest stretch airborne without a landing: the stretch the fit takes).

A few NaN rows are dropped (the result's ``notes`` say which); trailing motor columns
that stay at zero (a log with more output channels than rotors) are dropped too. What the
fit itself cannot determine (poor excitation) is the estimator's to refuse.

"Airborne": armed and more than :data:`AIRBORNE_HEIGHT_M` above the ground (the
altitude estimate while disarmed, else home, 0 m); a log without an altitude estimate
counts armed rows whose largest motor command is :data:`SPINNING_MARGIN` above idle.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .record import FlightRecord, IdentificationError, Reference

__all__ = ["AIRBORNE_HEIGHT_M", "GAP_PERIODS", "MAX_NAN_FRACTION", "MIN_FLIGHT_S",
           "MIN_SAMPLE_RATE_HZ", "CheckedRecord", "airborne", "check_record"]

MIN_FLIGHT_S = 20.0
"""Shortest armed, airborne time a fit is tried on [s] (the ``sysid`` scenario flies 60 s:
each axis's chirp and doublets need about 10 s, and a quarter is held out)."""
GAP_PERIODS = 5.0
"""A time step longer than this many median sample periods is a gap."""
MAX_NAN_FRACTION = 0.01
"""Rows with NaN in the fitted columns are dropped up to this fraction of the log."""
MIN_SAMPLE_RATE_HZ = 20.0
"""Slowest median sample rate [Hz]: the attitude dynamics (motor lag of a few tens of
milliseconds) need samples at least this often."""
AIRBORNE_HEIGHT_M = 0.5
"""Height above the ground [m] above which an armed vehicle counts as flying (the
estimator's own threshold)."""
SPINNING_MARGIN = 0.1
"""Without an altitude estimate: a motor command this far above idle counts as flying."""
_WHERE_MAX = 3
"""Gaps and NaN rows named in a message at most."""

RECORD_HINT = ("fly `quadsitl fly sysid` (60 s of chirps and doublets around a hover) "
               "or record a flight with `quad-fc --log-csv FILE --log-sensors`")
"""How to record a log that identification can use (for messages)."""


@dataclass(frozen=True)
class CheckedRecord:
    """A log that passed the checks.

    Attributes
    ----------
    record : FlightRecord
        The rows and motor columns the fit may use.
    notes : tuple of str
        What was dropped, and why (for the report).
    flight_s : float
        The longest stretch of armed, airborne flight [s].
    """

    record: FlightRecord
    notes: tuple[str, ...]
    flight_s: float


def check_record(record: FlightRecord, reference: Reference) -> CheckedRecord:
    """Check ``record`` for a fit against ``reference``'s vehicle (module docstring).

    Raises
    ------
    IdentificationError
        The first check the log fails, with what is missing and how to record it.
    """
    notes: list[str] = []
    src = record.source
    if len(record) < 2:
        raise IdentificationError(f"{src}: the log has {len(record)} sample(s); {RECORD_HINT}")
    if not record.armed.any():
        raise IdentificationError(
            f"{src}: the vehicle is never armed in this log: it holds no flight to fit; "
            f"{RECORD_HINT}")
    record = _rotor_columns(record, len(reference.vehicle.rotors), notes)
    record = _drop_nan_rows(record, notes)
    flying = airborne(record, reference.vehicle.idle_command)
    _check_rate_and_gaps(record, flying)
    if not flying.any():
        raise IdentificationError(
            f"{src}: the vehicle never leaves the ground in this log (armed, but never "
            f"{AIRBORNE_HEIGHT_M:g} m above the ground): the fit needs the vehicle "
            f"carrying its weight; {RECORD_HINT}")
    flight_s = _longest_flight_s(record.time_s, flying)
    if flight_s < MIN_FLIGHT_S:
        raise IdentificationError(
            f"{src}: only {flight_s:.1f} s of armed flight, {MIN_FLIGHT_S:g} s at least are "
            f"needed in one stretch (a quarter is held out for the validation); "
            f"{RECORD_HINT}")
    if record.meta.get("complete") is False:
        notes.append("the run was cut short (its metrics.json says complete: false)")
    return CheckedRecord(record, tuple(notes), flight_s)


def _longest_flight_s(time_s: np.ndarray, flying: np.ndarray) -> float:
    """Duration [s] of the longest run of ``flying`` rows."""
    edges = np.diff(np.concatenate(([0], flying.astype(np.int8), [0])))
    starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    return max(float(time_s[e - 1] - time_s[s]) for s, e in zip(starts, ends))


def airborne(record: FlightRecord, idle_command: float) -> np.ndarray:
    """(N,) bool: armed and flying (module docstring, "Airborne")."""
    alt = record.altitude_m
    if alt is not None and np.isfinite(alt).any():
        ground_rows = ~record.armed & np.isfinite(alt)
        ground_m = float(np.median(alt[ground_rows])) if ground_rows.any() else 0.0
        with np.errstate(invalid="ignore"):
            return record.armed & (alt - ground_m > AIRBORNE_HEIGHT_M)
    top = np.nan_to_num(record.motor_commands, nan=0.0).max(axis=1)
    return record.armed & (top > idle_command + SPINNING_MARGIN)


def _rotor_columns(record: FlightRecord, n_rotors: int, notes: list[str]) -> FlightRecord:
    """Refuse a log without motor commands or with a different rotor count; drop
    trailing columns that stay at zero."""
    src = record.source
    cmds = np.nan_to_num(record.motor_commands, nan=0.0)[record.armed]
    used = np.flatnonzero((np.abs(cmds) > 0).any(axis=0)) if cmds.size else np.array([], int)
    if used.size == 0:
        raise IdentificationError(
            f"{src}: no actuator data: no motor command above zero while armed "
            f"({record.n_rotors} motor column(s), armed in {int(record.armed.sum())} of "
            f"{len(record)} rows); the fit needs the commands the flight controller sent "
            "(a run folder's or quad-fc CSV's esc_* columns, a tlog's SERVO_OUTPUT_RAW or "
            "ACTUATOR_OUTPUT_STATUS)")
    n_used = int(used[-1]) + 1
    if n_used != n_rotors:
        raise IdentificationError(
            f"{src}: the log drives {n_used} motors, the reference vehicle has {n_rotors} "
            "rotors: give the airframe this log was flown with (--airframe NAME_OR_TOML, "
            "--vehicle FILE)")
    if record.n_rotors > n_rotors:
        notes.append(f"motor columns {n_rotors + 1}..{record.n_rotors} stay at zero: "
                     "dropped")
        record = replace(record, motor_commands=record.motor_commands[:, :n_rotors])
    return record


def _drop_nan_rows(record: FlightRecord, notes: list[str]) -> FlightRecord:
    """Drop the rows with NaN in a fitted column, or refuse when they are too many."""
    fitted = np.column_stack([record.time_s, record.gyro_frd_rad_s, record.accel_frd_m_s2,
                              record.motor_commands])
    bad = ~np.isfinite(fitted).all(axis=1)
    n_bad = int(bad.sum())
    if not n_bad:
        return record
    where = _times(record.time_s, np.flatnonzero(bad))
    share = n_bad / len(record)
    if share > MAX_NAN_FRACTION:
        raise IdentificationError(
            f"{record.source}: {n_bad} of {len(record)} rows ({100 * share:.1f} %) have NaN "
            f"in the time, gyro, accelerometer or motor columns ({where}); up to "
            f"{100 * MAX_NAN_FRACTION:g} % are dropped: record the log again (a sensor that "
            "drops out, a log cut while it was written)")
    notes.append(f"dropped {n_bad} row(s) with NaN in the fitted columns ({where})")
    return _rows(record, ~bad)


def _check_rate_and_gaps(record: FlightRecord, flying: np.ndarray) -> None:
    src = record.source
    if len(record) < 2:
        raise IdentificationError(f"{src}: fewer than two usable samples; {RECORD_HINT}")
    rate_hz = record.sample_rate_hz
    if rate_hz < MIN_SAMPLE_RATE_HZ:
        raise IdentificationError(
            f"{src}: samples at {rate_hz:.3g} Hz, {MIN_SAMPLE_RATE_HZ:g} Hz at least are "
            "needed: log every control cycle (quad-fc --log-every 1), or raise the tlog's "
            "IMU and actuator stream rates (MAVProxy: set streamrate 50)")
    steps = np.diff(record.time_s)
    period_s = float(np.median(steps))
    in_flight = flying[1:] | flying[:-1]
    gaps = np.flatnonzero((steps > GAP_PERIODS * period_s) & in_flight)
    if gaps.size:
        t = record.time_s
        shown = ", ".join(f"{steps[k]:.3g} s after t = {t[k]:.3f} s"
                          for k in gaps[:_WHERE_MAX])
        more = f" and {gaps.size - _WHERE_MAX} more" if gaps.size > _WHERE_MAX else ""
        raise IdentificationError(
            f"{src}: {gaps.size} gap(s) in the flight ({shown}{more}; the sample period is "
            f"{period_s * 1e3:.3g} ms): the fit differentiates the gyro and needs every "
            "sample; record without dropping rows (a tlog: a link that loses no packets, "
            "or the flight controller's own log, quad-fc --log-csv)")


def _times(time_s: np.ndarray, rows: np.ndarray) -> str:
    """``"at t = 1.234 s, 2.5 s and 3 more"`` for some rows (their time or row index)."""
    shown = []
    for k in rows[:_WHERE_MAX]:
        shown.append(f"{time_s[k]:.3f} s" if np.isfinite(time_s[k]) else f"row {k + 1}")
    more = f" and {rows.size - _WHERE_MAX} more" if rows.size > _WHERE_MAX else ""
    return "at t = " + ", ".join(shown) + more


def _rows(record: FlightRecord, keep: np.ndarray) -> FlightRecord:
    """The record's rows where ``keep`` (every per-row array, truth included)."""
    def cut(a: np.ndarray | None) -> np.ndarray | None:
        return None if a is None else a[keep]

    return replace(
        record, time_s=record.time_s[keep], gyro_frd_rad_s=record.gyro_frd_rad_s[keep],
        accel_frd_m_s2=record.accel_frd_m_s2[keep],
        motor_commands=record.motor_commands[keep], armed=record.armed[keep],
        velocity_ned_m_s=cut(record.velocity_ned_m_s), attitude_rad=cut(record.attitude_rad),
        altitude_m=cut(record.altitude_m), battery_v=cut(record.battery_v),
        truth={k: v[keep] for k, v in record.truth.items()})
