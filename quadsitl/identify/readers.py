"""Read a flight log into a :class:`~.record.FlightRecord`: a run folder, a ``quad-fc``
CSV or a ``.tlog``.

- A run folder (``quadsitl fly --out DIR``): its ``timeseries.csv``, and from its
  ``metrics.json`` the airframe and scenario it flew (the record's ``airframe`` and
  ``meta["scenario"]``).
- A ``quad-fc --log-csv FILE`` (``.csv``): the same columns, at full precision, without
  the run's metadata (the airframe must then be named: ``quadsitl identify --airframe``).
- A ``.tlog`` (this stack's, MAVProxy's, QGroundControl's): :mod:`.tlog_reader`.

The CSV columns (:mod:`firmware_py.flight_log`): ``time_s``, ``esc_0`` .. ``esc_N``
(motor commands [0, 1]), ``armed``, the flight controller's estimates ``est_altitude_m``,
``est_climb_m_s``, ``est_roll_deg`` .. ``est_yaw_deg`` (and on navigation runs
``est_vel_north_m_s``, ``est_vel_east_m_s``), and the sensor columns that a log records
when asked to (:data:`GYRO_COLUMNS`, :data:`ACCEL_COLUMNS`, ``battery_v``, the plant's
body rates ``true_p_rad_s`` ..). The other ``true_*`` columns and the true position are
the simulation's truth: carried in ``truth``, never fitted.

A log without the sensor columns raises :class:`~.record.IdentificationError` saying how
to record them. A reader keeps NaN values as the log has them; :mod:`.checks` decides
what a fit can use.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from firmware_py.flight_log import SENSOR_COLUMNS

from .record import FlightRecord, IdentificationError

__all__ = ["ACCEL_COLUMNS", "GYRO_COLUMNS", "HOW_TO_RECORD_SENSORS", "LOG_KINDS",
           "read_fc_csv", "read_log", "read_run_folder", "record_from_columns"]

GYRO_COLUMNS = SENSOR_COLUMNS[0:3]
"""The gyro's raw sample, body FRD [rad/s] (a log's sensor columns)."""
ACCEL_COLUMNS = SENSOR_COLUMNS[3:6]
"""The accelerometer's raw specific force, body FRD [m/s^2]."""
RUN_TIMESERIES = "timeseries.csv"
RUN_METRICS = "metrics.json"
LOG_KINDS = ("run folder", "quad-fc CSV (.csv)", "tlog (.tlog)")
"""What :func:`read_log` reads."""

HOW_TO_RECORD_SENSORS = (
    "record them with `quadsitl fly sysid` (or any scenario with `log_sensors = true`), "
    "or `quad-fc --log-csv FILE --log-sensors`")
"""How to record a log with the IMU columns (for messages)."""


def read_log(path: str | Path, **tlog_options: Any) -> FlightRecord:
    """The flight record of a log, by its kind: a folder is a run folder, ``.csv`` a
    ``quad-fc`` CSV, ``.tlog`` a MAVLink telemetry log (read by
    :func:`.tlog_reader.read_tlog` with ``tlog_options``, e.g. ``pwm_min_us``).

    Raises
    ------
    IdentificationError
        No such file, a kind it does not read, or a log that lacks what identification
        needs (the message says what and how to record it).
    """
    path = Path(path)
    if not path.exists():
        raise IdentificationError(f"{path}: no such file or folder")
    if path.is_dir():
        return read_run_folder(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return read_fc_csv(path)
    if suffix == ".tlog":
        from .tlog_reader import read_tlog

        return read_tlog(path, **tlog_options)
    raise IdentificationError(f"{path}: not a log this reads (a {', a '.join(LOG_KINDS)})")


def read_run_folder(folder: str | Path) -> FlightRecord:
    """The record of a ``quadsitl fly`` run folder (``timeseries.csv`` and
    ``metrics.json``); the airframe and scenario come from the metrics."""
    folder = Path(folder)
    csv = folder / RUN_TIMESERIES
    if not csv.is_file():
        raise IdentificationError(
            f"{folder}: not a run folder (no {RUN_TIMESERIES}); give a folder written by "
            "`quadsitl fly --out DIR`, a `quad-fc --log-csv` file or a .tlog")
    info = _run_metrics(folder / RUN_METRICS)
    keys = ("scenario", "gains", "controller", "seed", "complete", "control_rate_hz")
    meta: dict[str, Any] = {key: info[key] for key in keys if key in info}
    airframe = info.get("airframe")
    return record_from_columns(_read_csv(csv), f"{folder} (run folder)",
                               airframe=str(airframe) if airframe else None, meta=meta)


def read_fc_csv(path: str | Path) -> FlightRecord:
    """The record of a ``quad-fc --log-csv`` file (or a run's ``timeseries.csv`` alone)."""
    path = Path(path)
    return record_from_columns(_read_csv(path), f"{path} (quad-fc CSV)")


def record_from_columns(columns: Mapping[str, np.ndarray], source: str, *,
                        airframe: str | None = None,
                        meta: Mapping[str, Any] | None = None) -> FlightRecord:
    """A :class:`FlightRecord` from a flight log's named columns (module docstring).

    Raises
    ------
    IdentificationError
        No ``time_s``, no motor commands, no sensor columns, or rows not in time order.
    """
    cols = {name: np.asarray(v, dtype=float) for name, v in columns.items()}
    if "time_s" not in cols:
        raise IdentificationError(f"{source}: no time_s column: not a flight log of this stack")
    missing = [n for n in GYRO_COLUMNS + ACCEL_COLUMNS if n not in cols]
    if missing:
        raise IdentificationError(
            f"{source}: the log has no IMU columns ({', '.join(missing)}): identification "
            f"fits the gyro and accelerometer samples; {HOW_TO_RECORD_SENSORS}")
    esc = _esc_names(cols)
    if not esc:
        raise IdentificationError(
            f"{source}: the log has no motor commands (esc_0, esc_1, ...): a flight log "
            "of this stack records them (quadsitl fly, quad-fc --log-csv)")
    time_s = cols["time_s"]
    _check_time_order(time_s, source)
    motors = np.column_stack([cols[n] for n in esc])
    return FlightRecord(
        time_s=time_s,
        gyro_frd_rad_s=np.column_stack([cols[n] for n in GYRO_COLUMNS]),
        accel_frd_m_s2=np.column_stack([cols[n] for n in ACCEL_COLUMNS]),
        motor_commands=motors,
        armed=_armed(cols, motors),
        source=source,
        velocity_ned_m_s=_velocity(cols),
        attitude_rad=_attitude(cols),
        altitude_m=cols.get("est_altitude_m"),
        battery_v=_battery(cols),
        airframe=airframe,
        truth={n: v for n, v in cols.items() if _is_truth(n)},
        meta=dict(meta or {}),
    )


def _read_csv(path: Path) -> dict[str, np.ndarray]:
    from firmware_py.onboard_scenario import read_log_csv

    try:
        return read_log_csv(path)
    except (OSError, ValueError) as exc:  # unreadable, no header, a malformed row
        raise IdentificationError(f"{path}: cannot read the CSV: {exc}") from None


def _run_metrics(path: Path) -> dict[str, Any]:
    """A run folder's metrics (empty when it has none or they are unreadable)."""
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def _esc_names(cols: Mapping[str, np.ndarray]) -> list[str]:
    """``esc_0``, ``esc_1``, ... as far as they go without a hole."""
    names: list[str] = []
    while f"esc_{len(names)}" in cols:
        names.append(f"esc_{len(names)}")
    return names


def _check_time_order(time_s: np.ndarray, source: str) -> None:
    """Rows in time order (rows without a time are left to :mod:`.checks`)."""
    rows = np.flatnonzero(np.isfinite(time_s))
    bad = np.flatnonzero(np.diff(time_s[rows]) <= 0)
    if bad.size:
        k, j = int(rows[bad[0]]), int(rows[bad[0] + 1])
        raise IdentificationError(
            f"{source}: time does not increase at data row {j + 1} (t = {time_s[k]:.6g} s, then "
            f"{time_s[j]:.6g} s): rows out of order or repeated; a log of one flight "
            "has one row per sample, in time order")


def _armed(cols: Mapping[str, np.ndarray], motors: np.ndarray) -> np.ndarray:
    """The log's armed flag; without one, a row with a motor command above zero."""
    armed = cols.get("armed")
    if armed is None:
        return np.nan_to_num(motors, nan=0.0).max(axis=1) > 0.0
    return np.nan_to_num(armed, nan=0.0) > 0.5


def _velocity(cols: Mapping[str, np.ndarray]) -> np.ndarray | None:
    """NED velocity estimate: north/east where the log has them (NaN otherwise), down
    from the climb-rate estimate; None without a climb rate."""
    climb = cols.get("est_climb_m_s")
    if climb is None:
        return None
    nan = np.full(len(climb), math.nan)
    north = cols.get("est_vel_north_m_s", nan)
    east = cols.get("est_vel_east_m_s", nan)
    return np.column_stack([north, east, -climb])


def _attitude(cols: Mapping[str, np.ndarray]) -> np.ndarray | None:
    names = ("est_roll_deg", "est_pitch_deg", "est_yaw_deg")
    if not all(n in cols for n in names):
        return None
    return np.radians(np.column_stack([cols[n] for n in names]))


def _battery(cols: Mapping[str, np.ndarray]) -> np.ndarray | None:
    v = cols.get("battery_v")
    if v is None or not np.isfinite(v).any():
        return None
    return v


def _is_truth(name: str) -> bool:
    return name.startswith("true_") or name in ("north_m", "east_m", "down_m")
