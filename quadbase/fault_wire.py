"""MAV_CMD_INJECT_FAILURE (id 420) <-> the faults of :mod:`quadbase.faults`.

PX4's ``failure`` command sends COMMAND_LONG 420 with param1 FAILURE_UNIT, param2
FAILURE_TYPE and param3 the instance (0: all, 1: the first). :func:`fault_from_mavlink`
maps that triple onto this plant's faults, or says why it cannot (:class:`Unsupported`,
for the COMMAND_ACK and a STATUSTEXT).

PX4 leaves param4..7 at 0. This project uses them for the magnitudes a scenario's fault
carries, so every fault but a wind gust crosses the HIL link in one command
(:func:`fault_to_mavlink` writes them); 0 or NaN means the default, so a plain PX4-style
command gets sensible faults:

==============  ===============  =========================================  ===========
unit            type             param4, param5, param6                     default
==============  ===============  =========================================  ===========
MOTOR           OFF / STUCK      -                                          -
MOTOR           WRONG            efficiency in (0, 1]                       0.5
GYRO .. BARO    WRONG            bias x, y, z (baro: x) in BIAS_UNITS       WRONG_BIAS
GYRO .. GPS     GARBAGE          sigma scale >= 1                           100
GPS             OFF              1: fixes without fix; else no HIL_GPS      no HIL_GPS
BATTERY         WRONG            voltage drop V, extra ohm, capacity loss   3.7 V
==============  ===============  =========================================  ===========

param7 is the duration [s] (0: until cleared). Values cross as float32 (COMMAND_LONG's
params), so 0.3 arrives as 0.30000001.

:func:`fault_command_faults` reads either command (this one or the project's
:data:`FAULT_EXTENSION_CMD`, below) as the plant will: a flight controller checks a
ground station's command with it before forwarding. The plant answers a forwarded
command with a STATUSTEXT saying what it did (``Fault injected: ...``) or why not
(``Fault refused: ...``) and then a COMMAND_ACK: ACCEPTED, UNSUPPORTED (not simulated,
bad parameters) or DENIED (this plant cannot apply it, e.g. no battery model).
"""

from __future__ import annotations

import math
import struct
from collections.abc import Sequence
from dataclasses import dataclass

from .faults import (
    CLEAR_TARGETS,
    BatterySag,
    ClearFaults,
    Fault,
    GpsLoss,
    MotorFault,
    MotorStuck,
    NoiseBurst,
    SensorBias,
    SensorOff,
    SensorStuck,
    WindGust,
)
from .mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

__all__ = ["Unsupported", "fault_command", "fault_command_faults", "fault_extension_params",
           "fault_from_extension", "fault_from_mavlink", "fault_to_mavlink", "float32_params"]

# FAILURE_UNIT and FAILURE_TYPE values of MAVLink's common.xml.
FAILURE_UNIT_SENSOR_GYRO = 0
FAILURE_UNIT_SENSOR_ACCEL = 1
FAILURE_UNIT_SENSOR_MAG = 2
FAILURE_UNIT_SENSOR_BARO = 3
FAILURE_UNIT_SENSOR_GPS = 4
FAILURE_UNIT_SYSTEM_BATTERY = 100
FAILURE_UNIT_SYSTEM_MOTOR = 101
FAILURE_TYPE_OK = 0
FAILURE_TYPE_OFF = 1
FAILURE_TYPE_STUCK = 2
FAILURE_TYPE_GARBAGE = 3
FAILURE_TYPE_WRONG = 4
FAILURE_TYPE_SLOW = 5
FAILURE_TYPE_DELAYED = 6
FAILURE_TYPE_INTERMITTENT = 7

_UNIT_SENSOR = {FAILURE_UNIT_SENSOR_GYRO: "gyro", FAILURE_UNIT_SENSOR_ACCEL: "accel",
                FAILURE_UNIT_SENSOR_MAG: "mag", FAILURE_UNIT_SENSOR_BARO: "baro",
                FAILURE_UNIT_SENSOR_GPS: "gps"}
_SENSOR_UNIT = {v: k for k, v in _UNIT_SENSOR.items()}
_TYPE_NAMES = {0: "OK", 1: "OFF", 2: "STUCK", 3: "GARBAGE", 4: "WRONG", 5: "SLOW",
               6: "DELAYED", 7: "INTERMITTENT"}
WRONG_BIAS = {"gyro": (0.1, 0.0, 0.0), "accel": (1.0, 0.0, 0.0), "mag": (0.2, 0.0, 0.0),
              "baro": (1.0,)}
"""The default bias of FAILURE_TYPE_WRONG (rad/s, m/s^2, gauss, hPa: about 6 deg/s,
0.1 g, 40 % of the earth field, 8 m of pressure altitude)."""
GARBAGE_SIGMA_SCALE = 100.0
"""The default noise scale of FAILURE_TYPE_GARBAGE."""
WRONG_MOTOR_EFFICIENCY = 0.5
"""The default efficiency of FAILURE_TYPE_WRONG on a motor."""
DEAD_CELL_V = 3.7
"""The default voltage drop of FAILURE_TYPE_WRONG on the battery (one LiPo cell) [V]."""


@dataclass(frozen=True)
class Unsupported:
    """Why a MAV_CMD_INJECT_FAILURE cannot be applied (for a COMMAND_ACK's text)."""

    reason: str


def _given(v: float) -> bool:
    return math.isfinite(v) and v != 0.0


def fault_from_mavlink(unit, failure_type, instance, n_motors: int,
                       extra: Sequence[float] = ()) -> tuple[Fault, ...] | Unsupported:
    """The faults a MAV_CMD_INJECT_FAILURE asks for.

    Parameters
    ----------
    unit, failure_type, instance : int (or integral float)
        param1 FAILURE_UNIT, param2 FAILURE_TYPE, param3 instance (0: all, else 1-based).
    n_motors : int
        Motors of the vehicle.
    extra : sequence of up to 4 float
        param4..7 (see the module docstring); empty: all defaults.

    FAILURE_TYPE_OK clears the unit's faults. Sensors (one of each here, instance 0 or
    1): OFF -> :class:`SensorOff` (mag, baro; GPS -> :class:`GpsLoss`), STUCK ->
    :class:`SensorStuck`, GARBAGE -> :class:`NoiseBurst`, WRONG -> :class:`SensorBias`.
    Motors (instance 1..n, 0: all): OFF -> :class:`MotorFault` efficiency 0, STUCK ->
    :class:`MotorStuck`, WRONG -> a reduced efficiency. Battery: WRONG ->
    :class:`BatterySag`. Anything else -> :class:`Unsupported` saying why.
    """
    ints = []
    for name, v in (("unit", unit), ("failure_type", failure_type), ("instance", instance)):
        if isinstance(v, float) and v.is_integer():
            v = int(v)
        if isinstance(v, bool) or not isinstance(v, int):
            return Unsupported(f"{name} must be an integer, got {v!r}")
        ints.append(v)
    unit, failure_type, instance = ints
    p = [float(v) for v in extra] + [0.0] * (4 - len(extra))
    if len(p) != 4:
        return Unsupported(f"extra: up to 4 values (param4..7), got {len(extra)}")
    duration = p[3] if _given(p[3]) else math.inf
    if not duration > 0.0:
        return Unsupported(f"param7 (duration) must be >= 0, got {p[3]!r}")
    tname = _TYPE_NAMES.get(failure_type)
    if tname is None:
        return Unsupported(f"unknown FAILURE_TYPE {failure_type}")
    if instance < 0:
        return Unsupported(f"instance must be >= 0, got {instance}")
    try:
        if unit in _UNIT_SENSOR:
            return _sensor_failure(_UNIT_SENSOR[unit], failure_type, tname, instance, p,
                                   duration)
        if unit == FAILURE_UNIT_SYSTEM_MOTOR:
            return _motor_failure(failure_type, tname, instance, n_motors, p, duration)
        if unit == FAILURE_UNIT_SYSTEM_BATTERY:
            return _battery_failure(failure_type, tname, p, duration)
    except ValueError as exc:  # a magnitude out of range
        return Unsupported(str(exc))
    return Unsupported(f"FAILURE_UNIT {unit} is not simulated by this plant")


def _sensor_failure(sensor: str, ftype: int, tname: str, instance: int, p: list[float],
                    duration: float) -> tuple[Fault, ...] | Unsupported:
    if instance > 1:
        return Unsupported(f"{sensor}: this vehicle has one, no instance {instance}")
    if ftype == FAILURE_TYPE_OK:
        return (ClearFaults(sensor),)
    if ftype == FAILURE_TYPE_STUCK:
        return (SensorStuck(sensor, duration),)
    if ftype == FAILURE_TYPE_GARBAGE:
        return (NoiseBurst(sensor, p[0] if _given(p[0]) else GARBAGE_SIGMA_SCALE, duration),)
    if ftype == FAILURE_TYPE_OFF:
        if sensor == "gps":
            return (GpsLoss("no_fix" if p[0] == 1.0 else "no_data", duration),)
        if sensor in ("accel", "gyro"):
            return Unsupported(f"{sensor} OFF: every HIL_SENSOR carries the IMU")
        return (SensorOff(sensor, duration),)
    if ftype == FAILURE_TYPE_WRONG and sensor in WRONG_BIAS:
        n = len(WRONG_BIAS[sensor])
        given = [0.0 if not math.isfinite(v) else v for v in p[:n]]
        bias = tuple(given) if any(given) else WRONG_BIAS[sensor]
        return (SensorBias(sensor, bias, duration),)
    return Unsupported(f"{sensor} failure {tname} is not simulated")


def _motor_failure(ftype: int, tname: str, instance: int, n_motors: int, p: list[float],
                   duration: float) -> tuple[Fault, ...] | Unsupported:
    if instance > n_motors:
        return Unsupported(f"motor instance {instance}: this vehicle has {n_motors} motors")
    indices = range(n_motors) if instance == 0 else (instance - 1,)
    if ftype == FAILURE_TYPE_OK:
        return (ClearFaults("motor", None if instance == 0 else instance - 1),)
    if ftype == FAILURE_TYPE_OFF:
        return tuple(MotorFault(i, 0.0, duration) for i in indices)
    if ftype == FAILURE_TYPE_STUCK:
        return tuple(MotorStuck(i, duration) for i in indices)
    if ftype == FAILURE_TYPE_WRONG:
        eff = p[0] if _given(p[0]) else WRONG_MOTOR_EFFICIENCY
        return tuple(MotorFault(i, eff, duration) for i in indices)
    return Unsupported(f"motor failure {tname} is not simulated")


def _battery_failure(ftype: int, tname: str, p: list[float],
                     duration: float) -> tuple[Fault, ...] | Unsupported:
    if ftype == FAILURE_TYPE_OK:
        return (ClearFaults("battery"),)
    if ftype == FAILURE_TYPE_WRONG:
        drop, ohm, loss = (v if math.isfinite(v) else 0.0 for v in p[:3])
        if not (drop or ohm or loss):
            drop = DEAD_CELL_V
        return (BatterySag(drop, ohm, loss, duration),)
    return Unsupported(f"battery failure {tname} is not simulated (WRONG: a sagging pack)")


def fault_to_mavlink(fault: Fault) -> tuple[float, ...] | Unsupported:
    """param1..7 of the MAV_CMD_INJECT_FAILURE that :func:`fault_from_mavlink` reads
    back as ``fault`` (for a flight controller that forwards a scenario's faults)."""
    dur = getattr(fault, "duration_s", math.inf)
    p7 = 0.0 if math.isinf(dur) else dur
    if isinstance(fault, MotorFault):
        if fault.efficiency == 0.0:
            return (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OFF, fault.index + 1, 0, 0, 0, p7)
        return (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_WRONG, fault.index + 1,
                fault.efficiency, 0, 0, p7)
    if isinstance(fault, MotorStuck):
        return (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_STUCK, fault.index + 1, 0, 0, 0, p7)
    if isinstance(fault, SensorBias):
        b = (*fault.bias, 0.0, 0.0)[:3]
        if not any(b):
            return Unsupported("a zero bias cannot be sent (0 means the default)")
        return (_SENSOR_UNIT[fault.sensor], FAILURE_TYPE_WRONG, 1, *b, p7)
    if isinstance(fault, NoiseBurst):
        return (_SENSOR_UNIT[fault.sensor], FAILURE_TYPE_GARBAGE, 1, fault.sigma_scale, 0, 0,
                p7)
    if isinstance(fault, SensorStuck):
        return (_SENSOR_UNIT[fault.sensor], FAILURE_TYPE_STUCK, 1, 0, 0, 0, p7)
    if isinstance(fault, SensorOff):
        return (_SENSOR_UNIT[fault.sensor], FAILURE_TYPE_OFF, 1, 0, 0, 0, p7)
    if isinstance(fault, GpsLoss):
        return (FAILURE_UNIT_SENSOR_GPS, FAILURE_TYPE_OFF, 1,
                1.0 if fault.mode == "no_fix" else 0.0, 0, 0, p7)
    if isinstance(fault, BatterySag):
        return (FAILURE_UNIT_SYSTEM_BATTERY, FAILURE_TYPE_WRONG, 1, fault.voltage_drop_v,
                fault.extra_resistance_ohm, fault.capacity_loss, p7)
    if isinstance(fault, ClearFaults):
        return _clear_to_mavlink(fault)
    if isinstance(fault, WindGust):
        return Unsupported("MAVLink has no failure unit for the wind")
    return Unsupported(f"not a fault: {fault!r}")


def _clear_to_mavlink(fault: ClearFaults) -> tuple[float, ...] | Unsupported:
    if fault.target == "motor":
        instance = 0 if fault.index is None else fault.index + 1
        return (FAILURE_UNIT_SYSTEM_MOTOR, FAILURE_TYPE_OK, instance, 0, 0, 0, 0)
    if fault.target == "battery":
        return (FAILURE_UNIT_SYSTEM_BATTERY, FAILURE_TYPE_OK, 0, 0, 0, 0, 0)
    if fault.target in _SENSOR_UNIT:
        return (_SENSOR_UNIT[fault.target], FAILURE_TYPE_OK, 0, 0, 0, 0, 0)
    return Unsupported(f"clear {fault.target}: one command per unit (MAVLink has no 'all')")


# The project's extension for what MAV_CMD_INJECT_FAILURE cannot say -----------------
EXT_GUST, EXT_CLEAR = 1.0, 2.0
GUST_SHAPES = ("1-cos", "step")
_F32_7 = struct.Struct("<7f")


def float32_params(params: Sequence[float]) -> tuple[float, ...]:
    """Command parameters (param1..7) as COMMAND_LONG carries them (float32)."""
    if len(params) == 7:
        return _F32_7.unpack(_F32_7.pack(*params))
    f32 = struct.Struct(f"<{len(params)}f")
    return f32.unpack(f32.pack(*params))


def fault_extension_params(fault: Fault) -> tuple[float, ...]:
    """param1..7 of the :data:`FAULT_EXTENSION_CMD` for a gust or a clear.

    Raises
    ------
    ValueError
        Another kind of fault (those go as MAV_CMD_INJECT_FAILURE).
    """
    if isinstance(fault, WindGust):
        return (EXT_GUST, fault.amplitude_m_s, fault.from_direction_deg, fault.duration_s,
                fault.down_m_s, float(GUST_SHAPES.index(fault.shape)), 0.0)
    if isinstance(fault, ClearFaults):
        index = 0.0 if fault.index is None else fault.index + 1.0
        return (EXT_CLEAR, float(CLEAR_TARGETS.index(fault.target)), index, 0.0, 0.0, 0.0,
                0.0)
    kind = getattr(fault, "kind", type(fault).__name__)
    raise ValueError(f"{kind}: not carried by the fault extension command")


def fault_from_extension(params: Sequence[float]) -> Fault:
    """The fault a :data:`FAULT_EXTENSION_CMD`'s param1..7 describe (the plant's side of
    :func:`fault_extension_params`); ValueError says what is wrong."""
    p = [float(v) for v in params]
    if len(p) != 7:
        raise ValueError(f"params: 7 values (param1..7), got {len(p)}")
    if p[0] == EXT_GUST:
        shape = int(p[5]) if p[5] in (0.0, 1.0) else None
        if shape is None:
            raise ValueError(f"gust shape: 0 (1-cos) or 1 (step), got {p[5]!r}")
        return WindGust(amplitude_m_s=p[1], from_direction_deg=p[2], duration_s=p[3],
                        down_m_s=p[4], shape=GUST_SHAPES[shape])
    if p[0] == EXT_CLEAR:
        if not (p[1].is_integer() and 0 <= p[1] < len(CLEAR_TARGETS)):
            raise ValueError(f"clear target: 0..{len(CLEAR_TARGETS) - 1}, got {p[1]!r}")
        if not (p[2].is_integer() and p[2] >= 0):
            raise ValueError(f"clear motor: an index + 1 >= 0, got {p[2]!r}")
        return ClearFaults(CLEAR_TARGETS[int(p[1])], None if p[2] == 0 else int(p[2]) - 1)
    raise ValueError(f"unknown fault extension kind {p[0]!r} (1 gust, 2 clear)")


def fault_command(fault: Fault, n_motors: int) -> tuple[int, tuple[float, ...]]:
    """The COMMAND_LONG (command, param1..7) that makes the plant apply ``fault``.

    MAV_CMD_INJECT_FAILURE where MAVLink has a failure unit for it (checked: its float32
    parameters must read back as a fault, as the simulator will read them), else
    :data:`FAULT_EXTENSION_CMD`.

    Raises
    ------
    ValueError
        The fault cannot be sent (e.g. a magnitude float32 cannot carry, a motor this
        vehicle does not have).
    """
    params = fault_to_mavlink(fault)
    if isinstance(params, Unsupported):
        return FAULT_EXTENSION_CMD, float32_params(fault_extension_params(fault))
    wire = float32_params(params)
    back = fault_from_mavlink(wire[0], wire[1], wire[2], n_motors, extra=wire[3:])
    if isinstance(back, Unsupported):
        raise ValueError(back.reason)
    return MAV_CMD_INJECT_FAILURE, wire


def fault_command_faults(command: int, params: Sequence[float],
                         n_motors: int) -> tuple[Fault, ...] | Unsupported:
    """The faults a fault command asks for, read as the plant reads it.

    Parameters
    ----------
    command : int
        :data:`MAV_CMD_INJECT_FAILURE` or :data:`FAULT_EXTENSION_CMD`.
    params : sequence of 7 float
        param1..7 as they arrive (float32 values).
    n_motors : int
        Motors of the vehicle.

    Returns
    -------
    tuple of Fault or Unsupported
        What the plant will apply, or why it cannot (an unknown command, bad
        parameters): a flight controller checks a ground station's command with this
        before it forwards it.
    """
    p = [float(v) for v in params]
    if len(p) != 7:
        return Unsupported(f"params: 7 values (param1..7), got {len(p)}")
    if command == MAV_CMD_INJECT_FAILURE:
        return fault_from_mavlink(p[0], p[1], p[2], n_motors, extra=p[3:])
    if command == FAULT_EXTENSION_CMD:
        try:
            fault = fault_from_extension(p)
        except ValueError as exc:
            return Unsupported(str(exc))
        if isinstance(fault, ClearFaults) and fault.index is not None and (
                fault.index >= n_motors):
            return Unsupported(f"clear motor {fault.index + 1}: this vehicle has {n_motors} "
                               "motors")
        return (fault,)
    return Unsupported(f"command {command} is no fault command (420 or {FAULT_EXTENSION_CMD})")
