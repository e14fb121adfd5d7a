"""Flight logs for the identification's readers, checks and command line.

- :func:`fly_sensor_run`: an in-process flight of a scenario that logs its sensors
  (``log_sensors = true``), written as a ``quadsitl fly`` run folder.
- :func:`hover_columns`: a hand-made log of a hovering vehicle (known values in every
  column), to break on purpose: NaN rows, gaps, missing columns.
- :func:`fake_identification`: a result with the estimator's shape and chosen values,
  for the command line's tests (the fit itself is the estimator's to test).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from quadsitl.runner import RunConfig
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe

G = 9.80665


def sensor_scenario(folder: Path, name: str | Path = "hover", **keys: Any) -> Path:
    """A copy of the scenario ``name`` (shipped, or a file) that logs its sensors
    (``log_sensors = true``), with other top-level ``keys`` changed; its path."""
    from importlib.resources import files

    path = Path(name)
    if path.suffix == ".toml":
        text = path.read_text()
    else:
        text = (files("quadbase") / "scenarios" / f"{name}.toml").read_text()
    keys = {"log_sensors": True, **keys}
    lines = [line for line in text.splitlines()
             if line.split("=")[0].strip() not in keys]
    out = folder / f"{path.stem}-sensors.toml"
    out.write_text("\n".join([f"{k} = {json.dumps(v)}" for k, v in keys.items()] + lines)
                   + "\n")
    return out


def fly_sensor_run(out: Path, scenario: str = "hover", airframe: str = "report",
                   **cfg: Any) -> dict[str, np.ndarray]:
    """Fly ``scenario`` (logging its sensors) in process into the run folder ``out``
    with the project's writer; return the columns written."""
    from quadbase.plots import read_timeseries_csv
    from quadsitl.flight import fly_to_folder

    out.mkdir(parents=True, exist_ok=True)
    path = sensor_scenario(out.parent, scenario)
    fly_to_folder(str(path), RunConfig(airframe=airframe, **cfg), out)
    return read_timeseries_csv(out / "timeseries.csv")


def hover_columns(duration_s: float = 30.0, rate_hz: float = 250.0,
                  n_motors: int = 4) -> dict[str, np.ndarray]:
    """A log's columns for a vehicle hovering 2 m up, armed throughout: gyro a small
    roll-rate sine, specific force (0, 0, -g), every motor at 0.5."""
    t = np.arange(0.0, duration_s, 1.0 / rate_hz)
    n = len(t)
    zero = np.zeros(n)
    cols: dict[str, np.ndarray] = {
        "time_s": t, "est_altitude_m": np.full(n, 2.0), "est_climb_m_s": zero.copy(),
        "est_roll_deg": zero.copy(), "est_pitch_deg": zero.copy(), "est_yaw_deg": zero.copy(),
        "armed": np.ones(n),
        "gyro_x_rad_s": 0.1 * np.sin(2 * np.pi * t), "gyro_y_rad_s": zero.copy(),
        "gyro_z_rad_s": zero.copy(), "accel_x_m_s2": zero.copy(),
        "accel_y_m_s2": zero.copy(), "accel_z_m_s2": np.full(n, -G),
        "battery_v": np.full(n, 12.0), "true_altitude_m": np.full(n, 2.0),
    }
    for k in range(n_motors):
        cols[f"esc_{k}"] = np.full(n, 0.5)
    return cols


def write_csv(path: Path, cols: dict[str, np.ndarray]) -> Path:
    """Write columns as ``quad-fc --log-csv`` does."""
    from firmware_py.onboard_scenario import write_log_csv

    write_log_csv(path, cols)
    return path


@dataclass(frozen=True)
class FakeEstimate:
    value: float
    std_error: float
    unit: str = ""


@dataclass(frozen=True)
class FakeValidation:
    passed: bool
    message: str = ""
    window_s: tuple[float, float] = (22.5, 30.0)
    horizon_s: float = 0.2
    rate_rms_rad_s: tuple[float, float, float] = (0.004, 0.004, 0.002)
    rate_floor_rad_s: tuple[float, float, float] = (0.003, 0.003, 0.002)
    climb_rate_rms_m_s: float = 0.01
    climb_rate_floor_m_s: float = 0.008
    series: Any = None


@dataclass(frozen=True)
class FakeSeries:
    time_s: np.ndarray
    rates_measured_rad_s: np.ndarray
    rates_predicted_rad_s: np.ndarray
    climb_measured_m_s: np.ndarray
    climb_predicted_m_s: np.ndarray


@dataclass(frozen=True)
class FakeIdentification:
    """What :func:`quadsitl.identify.estimate.identify` returns, with chosen values:
    the base airframe's constants with its mass times ``mass_scale``."""

    base_airframe: Any
    validation: FakeValidation
    mass_scale: float = 1.0
    residual_rms: dict[str, float] = field(
        default_factory=lambda: {"p_dot_rad_s2": 0.5, "accel_z_m_s2": 0.05})
    fit_window_s: tuple[float, float] = (0.0, 22.5)
    condition_number: float = 40.0
    notes: tuple[str, ...] = ()
    seen: dict[str, Any] = field(default_factory=dict)

    @property
    def passed(self) -> bool:
        return self.validation.passed

    @property
    def mass_kg(self) -> FakeEstimate:
        return FakeEstimate(self.base_airframe.mass_kg * self.mass_scale, 0.002, "kg")

    def table(self) -> list[tuple[str, float, float, str]]:
        a = self.base_airframe
        rows = [("mass_kg", self.mass_kg.value, 0.002, "kg"),
                ("max_thrust_per_rotor_n", a.thrust_coeff_n_s2 * a.rotor_speed_max_rad_s**2,
                 0.0, "N"),
                ("motor_time_constant_s", a.motor_time_constant_s, 0.001, "s"),
                ("rotor_drag_n_s2_m", math.nan, math.nan, "N s^2/m")]
        return rows

    def airframe(self, name: str | None = None) -> Any:
        a = self.base_airframe
        return replace(a, name=name or a.name, mass_kg=self.mass_kg.value)

    def vehicle(self) -> Any:
        return vehicle_config_for(self.airframe("fake-identified"))


def fake_identify(passed: bool = True, message: str = "", mass_scale: float = 1.0,
                  with_series: bool = True):
    """An ``identify`` stand-in returning a :class:`FakeIdentification`; the call's
    arguments land in the result's ``seen``."""
    def identify(record, reference, *, base_airframe, holdout=0.25):
        series = None
        if with_series:
            t = record.time_s[-50:]
            series = FakeSeries(t, record.gyro_frd_rad_s[-50:], record.gyro_frd_rad_s[-50:],
                                np.zeros(len(t)), np.zeros(len(t)))
        val = FakeValidation(passed=passed, message=message or
                             ("every RMS within 1.5x its floor" if passed else
                              "p RMS 3.1x its floor"), series=series)
        return FakeIdentification(base_airframe, val, mass_scale,
                                  seen={"record": record, "reference": reference,
                                        "holdout": holdout})
    return identify


def airframe_and_vehicle(name: str = "report") -> tuple[Any, Any]:
    airframe = get_airframe(name)
    return airframe, vehicle_config_for(airframe)
