"""Fault injection: the typed fault specifications (shared by plant, FC and GCS).

A fault is a frozen dataclass (validated on construction, units in the field names);
:class:`simulator.fault_set.FaultSet` holds the faults injected into one plant with
their times (the plant's :meth:`simulator.plant.Plant.inject_fault` applies them).

Kinds (the ``kind`` of a scenario's ``fault = { kind = "...", ... }`` table):

``motor``        :class:`MotorFault`: thrust and reaction torque of one rotor scaled by
                 ``efficiency`` (1 healthy, 0 failed: a failed motor also stops).
``motor_stuck``  :class:`MotorStuck`: the rotor keeps the speed it had when the fault began.
``bias``         :class:`SensorBias`: a step added to a sensor's output.
``noise_burst``  :class:`NoiseBurst`: a sensor's white-noise sigma multiplied.
``stuck``        :class:`SensorStuck`: a sensor repeats its first output under the fault.
``sensor_off``   :class:`SensorOff`: magnetometer or barometer sends nothing (its
                 HIL_SENSOR fields_updated bits are cleared).
``gps_loss``     :class:`GpsLoss`: no HIL_GPS at all, or fixes with no fix.
``battery``      :class:`BatterySag`: voltage drop, extra internal resistance, charge lost.
``gust``         :class:`WindGust`: a discrete 1-cosine (or step) gust.
``clear``        :class:`ClearFaults`: end the faults of a target now.

Every fault but ``clear`` takes ``duration_s`` (default: until cleared).

MAVLink: :mod:`quadbase.fault_wire` maps MAV_CMD_INJECT_FAILURE (id 420, PX4's
``failure`` command) onto these kinds and back.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from typing import Any, ClassVar

from .units import param as _p

__all__ = [
    "BIAS_UNITS",
    "BatterySag",
    "ClearFaults",
    "Fault",
    "GpsLoss",
    "MotorFault",
    "MotorStuck",
    "NoiseBurst",
    "SensorBias",
    "SensorOff",
    "SensorStuck",
    "WindGust",
    "describe",
    "fault_from_dict",
]

SENSORS = ("accel", "gyro", "mag", "baro", "gps")
BIAS_UNITS = {"accel": "m/s^2", "gyro": "rad/s", "mag": "gauss", "baro": "hPa"}
"""Unit of a :class:`SensorBias` per sensor (body FRD for the three-axis sensors)."""
CLEAR_TARGETS = ("all", "motor", "accel", "gyro", "mag", "baro", "gps", "battery", "gust")




def _number(name: str, value: Any) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ValueError(f"{name}: must be a number, got {value!r}")
    value = float(value)
    if math.isnan(value):
        raise ValueError(f"{name}: must not be NaN")
    return value


def _finite(name: str, value: Any) -> float:
    value = _number(name, value)
    if not math.isfinite(value):
        raise ValueError(f"{name}: must be finite, got {value!r}")
    return value


def _duration(obj) -> None:
    d = _number("duration_s", obj.duration_s)
    if not d > 0.0:
        raise ValueError(f"duration_s: must be > 0 (inf: until cleared), got {d!r}")
    object.__setattr__(obj, "duration_s", d)


def _index(value: Any) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise ValueError(f"index: must be a motor index >= 0 (0 = the first ESC output), "
                         f"got {value!r}")
    return value


def _sensor(value: Any, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise ValueError(f"sensor: unknown value {value!r}; use one of {list(allowed)}")
    return value


@dataclass(frozen=True)
class MotorFault:
    """One rotor gives ``efficiency`` times its thrust and reaction torque.

    ``efficiency`` 0 is a failed motor: no thrust, no torque, and its rotor spins down
    (set-point 0, with the motor's time constant). Between 0 and 1 (a damaged propeller,
    a weak motor or ESC) the rotor still follows its command. The shaft power drawn from
    the battery still follows the rotor speed.
    """

    kind: ClassVar[str] = "motor"
    index: int = _p(0, "", "motor (ESC output) index, 0-based")
    efficiency: float = _p(0.0, "1", "thrust and torque factor in [0, 1] (0: failed)")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        object.__setattr__(self, "index", _index(self.index))
        e = _finite("efficiency", self.efficiency)
        if not 0.0 <= e <= 1.0:
            raise ValueError(f"efficiency: must be in [0, 1], got {e!r}")
        object.__setattr__(self, "efficiency", e)
        _duration(self)


@dataclass(frozen=True)
class MotorStuck:
    """One rotor keeps the speed it had when the fault began, whatever it is commanded."""

    kind: ClassVar[str] = "motor_stuck"
    index: int = _p(0, "", "motor (ESC output) index, 0-based")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        object.__setattr__(self, "index", _index(self.index))
        _duration(self)


@dataclass(frozen=True)
class SensorBias:
    """A constant added to a sensor's output from the fault's start (a bias step).

    ``bias`` is in the sensor's unit (:data:`BIAS_UNITS`): three body-FRD components for
    ``accel`` [m/s^2], ``gyro`` [rad/s] and ``mag`` [gauss]; one value for ``baro``
    [hPa] on the static pressure (its pressure altitude follows through the ISA formula:
    +1 hPa reads about 8 m lower near sea level).
    """

    kind: ClassVar[str] = "bias"
    sensor: str = _p("gyro", "", "accel, gyro, mag or baro")
    bias: tuple[float, ...] = _p((0.0, 0.0, 0.0), "see BIAS_UNITS", "the step per axis")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        _sensor(self.sensor, tuple(BIAS_UNITS))
        raw = self.bias
        if isinstance(raw, (int, float)) and not isinstance(raw, bool):
            raw = (raw,)
        if not isinstance(raw, (list, tuple)):
            raise ValueError(f"bias: must be a list of numbers, got {self.bias!r}")
        n = 1 if self.sensor == "baro" else 3
        if len(raw) != n:
            raise ValueError(f"bias: {self.sensor} needs {n} value(s) "
                             f"[{BIAS_UNITS[self.sensor]}], got {len(raw)}")
        object.__setattr__(self, "bias", tuple(_finite("bias", v) for v in raw))
        _duration(self)

    @property
    def unit(self) -> str:
        return BIAS_UNITS[self.sensor]


@dataclass(frozen=True)
class NoiseBurst:
    """A sensor's white-noise standard deviation multiplied by ``sigma_scale`` (>= 1).

    The extra noise comes from a stream of its own, so the sensor's own noise stream is
    the same as without the burst. A noise-free sensor stays noise-free (0 times any
    scale). GPS: the position and velocity noise.
    """

    kind: ClassVar[str] = "noise_burst"
    sensor: str = _p("gyro", "", "accel, gyro, mag, baro or gps")
    sigma_scale: float = _p(10.0, "1", "factor on the noise standard deviation, >= 1")
    duration_s: float = _p(1.0, "s", "how long the burst lasts")

    def __post_init__(self) -> None:
        _sensor(self.sensor, SENSORS)
        k = _finite("sigma_scale", self.sigma_scale)
        if k < 1.0:
            raise ValueError(f"sigma_scale: must be >= 1, got {k!r}")
        object.__setattr__(self, "sigma_scale", k)
        _duration(self)


@dataclass(frozen=True)
class SensorStuck:
    """A sensor repeats the first output it gives under the fault (new time stamps)."""

    kind: ClassVar[str] = "stuck"
    sensor: str = _p("gyro", "", "accel, gyro, mag, baro or gps")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        _sensor(self.sensor, SENSORS)
        _duration(self)


@dataclass(frozen=True)
class SensorOff:
    """The magnetometer or the barometer gives no data (fields_updated bits cleared).

    The accelerometer and gyroscope cannot be switched off here: every HIL_SENSOR
    carries them (it is the lockstep's clock). For the GPS use :class:`GpsLoss`.
    """

    kind: ClassVar[str] = "sensor_off"
    sensor: str = _p("mag", "", "mag or baro")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        if self.sensor in ("accel", "gyro"):
            raise ValueError(f"sensor: {self.sensor} cannot be off: every HIL_SENSOR "
                             "carries the IMU (it clocks the lockstep); use 'stuck' or "
                             "'noise_burst'")
        if self.sensor == "gps":
            raise ValueError("sensor: for the GPS use kind = 'gps_loss'")
        _sensor(self.sensor, ("mag", "baro"))
        _duration(self)


@dataclass(frozen=True)
class GpsLoss:
    """GPS lost: ``mode = "no_data"`` sends no HIL_GPS; ``"no_fix"`` sends fixes with
    fix_type 0, no satellites and unknown accuracy (a receiver that lost its fix)."""

    kind: ClassVar[str] = "gps_loss"
    mode: str = _p("no_data", "", "no_data or no_fix")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        if self.mode not in ("no_data", "no_fix"):
            raise ValueError(f"mode: unknown value {self.mode!r}; use 'no_data' or 'no_fix'")
        _duration(self)


@dataclass(frozen=True)
class BatterySag:
    """The pack sags: its open-circuit voltage drops by ``voltage_drop_v`` (a dead cell),
    its internal resistance grows by ``extra_resistance_ohm`` (more sag under load), and
    ``capacity_loss`` of the charge left is lost at the fault's start (not given back
    when the fault ends). Less voltage lowers the rotors' top speed."""

    kind: ClassVar[str] = "battery"
    voltage_drop_v: float = _p(0.0, "V", "drop of the open-circuit voltage, >= 0")
    extra_resistance_ohm: float = _p(0.0, "ohm", "added internal resistance, >= 0")
    capacity_loss: float = _p(0.0, "1", "fraction of the remaining charge lost, [0, 1]")
    duration_s: float = _p(math.inf, "s", "how long the fault lasts (inf: until cleared)")

    def __post_init__(self) -> None:
        for name in ("voltage_drop_v", "extra_resistance_ohm", "capacity_loss"):
            v = _finite(name, getattr(self, name))
            if v < 0.0:
                raise ValueError(f"{name}: must be >= 0, got {v!r}")
            object.__setattr__(self, name, v)
        if self.capacity_loss > 1.0:
            raise ValueError(f"capacity_loss: must be in [0, 1], got {self.capacity_loss!r}")
        if not (self.voltage_drop_v or self.extra_resistance_ohm or self.capacity_loss):
            raise ValueError("battery: give voltage_drop_v, extra_resistance_ohm or "
                             "capacity_loss > 0")
        _duration(self)


@dataclass(frozen=True)
class WindGust:
    """A discrete gust added to the wind (MIL-F-8785C's 1 - cosine shape by default).

    The air velocity of the gust is ``amplitude_m_s`` horizontally, blowing *from*
    ``from_direction_deg`` (meteorological: 0 = from the north, the air moving south;
    90 = from the east), plus ``down_m_s`` vertically (NED, positive down). ``'1-cos'``:
    ``v (1 - cos(2 pi t / duration_s)) / 2``, peaking at half the duration;
    ``'step'``: ``v`` for the whole duration.
    """

    kind: ClassVar[str] = "gust"
    amplitude_m_s: float = _p(5.0, "m/s", "horizontal peak air speed, >= 0")
    from_direction_deg: float = _p(0.0, "deg", "where the gust comes from, clockwise from N")
    duration_s: float = _p(2.0, "s", "length of the gust, finite")
    down_m_s: float = _p(0.0, "m/s", "vertical peak air speed, positive down")
    shape: str = _p("1-cos", "", "1-cos or step")

    def __post_init__(self) -> None:
        for name in ("amplitude_m_s", "from_direction_deg", "down_m_s"):
            object.__setattr__(self, name, _finite(name, getattr(self, name)))
        if self.amplitude_m_s < 0.0:
            raise ValueError(f"amplitude_m_s: must be >= 0, got {self.amplitude_m_s!r}")
        if self.shape not in ("1-cos", "step"):
            raise ValueError(f"shape: unknown value {self.shape!r}; use '1-cos' or 'step'")
        _duration(self)
        if math.isinf(self.duration_s):
            raise ValueError("duration_s: a gust must have a finite duration")

    @property
    def velocity_ned_m_s(self) -> tuple[float, float, float]:
        """Peak air velocity NED [m/s] (the direction the air moves)."""
        a = math.radians(self.from_direction_deg)
        return (-self.amplitude_m_s * math.cos(a), -self.amplitude_m_s * math.sin(a),
                self.down_m_s)


@dataclass(frozen=True)
class ClearFaults:
    """End the faults of ``target`` now (``all``, ``motor`` (``index`` or all motors), a
    sensor name, ``battery``, ``gust``). Charge lost to a battery fault stays lost."""

    kind: ClassVar[str] = "clear"
    target: str = _p("all", "", "what to clear (see CLEAR_TARGETS)")
    index: int | None = _p(None, "", "motor index (target motor only; None: every motor)")

    def __post_init__(self) -> None:
        if self.target not in CLEAR_TARGETS:
            raise ValueError(f"target: unknown value {self.target!r}; "
                             f"use one of {list(CLEAR_TARGETS)}")
        if self.index is not None:
            if self.target != "motor":
                raise ValueError("index: only with target = 'motor'")
            object.__setattr__(self, "index", _index(self.index))


Fault = (MotorFault | MotorStuck | SensorBias | NoiseBurst | SensorStuck | SensorOff
         | GpsLoss | BatterySag | WindGust | ClearFaults)
KINDS: dict[str, type] = {cls.kind: cls for cls in (
    MotorFault, MotorStuck, SensorBias, NoiseBurst, SensorStuck, SensorOff, GpsLoss,
    BatterySag, WindGust, ClearFaults)}


def fault_from_dict(data: Mapping[str, Any]) -> Fault:
    """A fault from plain data (a scenario's ``fault`` table): ``kind`` and the fields
    of that kind's dataclass. Lists become tuples. ValueError names the bad field."""
    if not isinstance(data, Mapping):
        raise ValueError(f"must be a table with a 'kind', got {data!r}")
    kind = data.get("kind")
    if kind not in KINDS:
        raise ValueError(f"kind: unknown value {kind!r}; use one of {sorted(KINDS)}")
    cls = KINDS[kind]
    known = {f.name for f in fields(cls)}
    unknown = sorted(set(data) - known - {"kind"})
    if unknown:
        raise ValueError(f"unknown field(s) {unknown} for kind {kind!r}; "
                         f"known: {sorted(known)}")
    kwargs = {k: tuple(v) if isinstance(v, list) else v for k, v in data.items()
              if k != "kind"}
    return cls(**kwargs)


def describe(fault: Fault) -> str:
    """A one-line description for logs: ``motor index=0 efficiency=0.5``."""
    parts = []
    for f in fields(fault):
        value = getattr(fault, f.name)
        if not (f.name == "duration_s" and math.isinf(value)):  # held to the end: unsaid
            parts.append(f"{f.name}={value!r}")
    return " ".join([fault.kind, *parts]).replace("'", "")
