"""Failure injection from the ground station: names, numbers and results (pure core).

``quad-gcs failure UNIT TYPE [--instance N]`` is PX4's ``failure`` shell command over the
link: one COMMAND_LONG MAV_CMD_INJECT_FAILURE (420) with param1 the FAILURE_UNIT,
param2 the FAILURE_TYPE and param3 the instance (0: all of that unit, 1: the first, ...;
motors are numbered 1..n in the vehicle's ESC order), param4..7 left at 0 (the
vehicle's defaults; this project's simulator reads them as magnitudes, see
`quadbase.fault_wire`). The numbers are MAVLink common.xml's:

units (FAILURE_UNIT): gyro 0, accel 1, mag 2, baro 3, gps 4, battery 100, motor 101;
types (FAILURE_TYPE): ok 0 (back to normal), off 1, stuck 2, garbage 3, wrong 4, slow 5,
delayed 6, intermittent 7.

A vehicle may refuse what it does not simulate (this project's plant has no ``slow``,
``delayed`` or ``intermittent`` failures); PX4 and this flight controller refuse every
injection unless the parameter ``SYS_FAILURE_EN`` is 1.

Results (MAVLink's command protocol): this flight controller checks the command against
the vehicle and refuses it at once, or forwards it to its simulator and acks IN_PROGRESS;
when the simulator has answered, a STATUSTEXT says what it did, ``Fault injected: ...``
or ``Fault refused: ...`` (:func:`simulator_result`), and the final COMMAND_ACK carries
the simulator's result (ACCEPTED, UNSUPPORTED, DENIED; FAILED when it did not answer in
time). PX4 acks ACCEPTED at once.

Gusts and clearing faults have no FAILURE_UNIT: ``quad-gcs gust`` and ``quad-gcs
failure clear [TARGET]`` send this project's fault extension, MAV_CMD_USER_1 (31010,
`quadbase.fault_wire.FAULT_EXTENSION_CMD`: param1 1 a gust with its speed,
direction, duration, vertical speed and shape; 2 a clear with its target and motor),
which this flight controller checks, forwards and answers as it does 420
(:func:`gust_command`, :func:`clear_command`).

A scenario's ``fault`` events (``quad-gcs fly``) become the command the flight
controller's own scenario driver sends its simulator (`firmware_py.onboard_scenario`):
MAV_CMD_INJECT_FAILURE with the magnitudes of the event where MAVLink has a failure
unit, else the extension (a gust; clearing every fault or the gust) with the same
parameters (:func:`fault_event_command`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

from quadbase.fault_wire import GUST_SHAPES, Unsupported, fault_extension_params, fault_to_mavlink
from quadbase.faults import CLEAR_TARGETS, ClearFaults, WindGust, describe
from quadbase.mav_commands import FAULT_EXTENSION_CMD, MAV_CMD_INJECT_FAILURE

__all__ = ["CLEAR_TARGETS", "ENABLE_PARAM", "FAILURE_TYPES", "FAILURE_UNITS",
           "FAULT_EXTENSION_CMD", "GUST_SHAPES", "MAV_CMD_INJECT_FAILURE", "FailureSpecError",
           "FaultCommand", "clear_command", "enable_hint", "failure_command", "failure_label",
           "failure_params",
           "fault_event_command", "gust_command", "gust_from_ned", "simulator_result"]

ENABLE_PARAM = "SYS_FAILURE_EN"
FAILURE_UNITS: dict[str, int] = {"gyro": 0, "accel": 1, "mag": 2, "baro": 3, "gps": 4,
                                 "battery": 100, "motor": 101}
"""FAILURE_UNIT values (MAVLink common.xml) by the names of PX4's ``failure`` command."""
FAILURE_TYPES: dict[str, int] = {"ok": 0, "off": 1, "stuck": 2, "garbage": 3, "wrong": 4,
                                 "slow": 5, "delayed": 6, "intermittent": 7}
"""FAILURE_TYPE values (MAVLink common.xml)."""
MAX_INSTANCE = 255
INJECTED, REFUSED = "Fault injected", "Fault refused"


class FailureSpecError(ValueError):
    """A unit, type, instance or fault that cannot be sent."""


@dataclass(frozen=True)
class FaultCommand:
    """One fault command to send.

    Attributes
    ----------
    command : int
        :data:`MAV_CMD_INJECT_FAILURE` or :data:`FAULT_EXTENSION_CMD`.
    params : tuple of 7 float
        param1..7.
    label : str
        What the ground station calls it (``"gust 8 m/s from 270 deg, 4 s (1-cos)"``).
    """

    command: int
    params: tuple[float, ...]
    label: str


def _lookup(kind: str, name: str, table: dict[str, int]) -> int:
    key = str(name).strip().lower()
    if key not in table:
        raise FailureSpecError(f"unknown failure {kind} {name!r} (use one of "
                               f"{', '.join(table)})")
    return table[key]


def failure_params(unit: str, failure_type: str, instance: int = 0) -> tuple[float, ...]:
    """param1..7 of the MAV_CMD_INJECT_FAILURE for ``unit`` ``failure_type``.

    Parameters
    ----------
    unit, failure_type : str
        Names of :data:`FAILURE_UNITS` and :data:`FAILURE_TYPES` (any case).
    instance : int
        0 for every instance of the unit, else 1-based, at most 255.

    Raises
    ------
    FailureSpecError
        An unknown name or an instance out of range, saying what is allowed.
    """
    u = _lookup("unit", unit, FAILURE_UNITS)
    t = _lookup("type", failure_type, FAILURE_TYPES)
    if isinstance(instance, bool) or not isinstance(instance, int) or not (
            0 <= instance <= MAX_INSTANCE):
        raise FailureSpecError(f"instance: a whole number 0..{MAX_INSTANCE} (0: all), "
                               f"got {instance!r}")
    return (float(u), float(t), float(instance), 0.0, 0.0, 0.0, 0.0)


def failure_command(unit: str, failure_type: str, instance: int = 0) -> FaultCommand:
    """:func:`failure_params` with :func:`failure_label` (FailureSpecError likewise)."""
    return FaultCommand(MAV_CMD_INJECT_FAILURE, failure_params(unit, failure_type, instance),
                        failure_label(unit, failure_type, instance))


def failure_label(unit: str, failure_type: str, instance: int = 0) -> str:
    """``"failure motor off (instance 1)"`` (``"(all)"`` for instance 0)."""
    which = "all" if instance == 0 else f"instance {instance}"
    return f"failure {unit.lower()} {failure_type.lower()} ({which})"


def enable_hint(reason: str) -> str:
    """A hint to add to a refusal whose reason names the enable parameter ("" else)."""
    if ENABLE_PARAM in reason or "disabled" in reason.lower():
        return f"; enable it with 'quad-gcs param set {ENABLE_PARAM} 1'"
    return ""


def simulator_result(texts: Iterable[Any]) -> tuple[bool, str] | None:
    """What the simulator did, from the vehicle's STATUSTEXTs (objects with ``text``)
    since the command was sent: ``(True, "Fault injected: ...")``, ``(False, "Fault
    refused: ...")`` (the latest such text), or None if none came."""
    found = None
    for t in texts:
        text = str(t.text)
        if text.startswith(INJECTED):
            found = (True, text)
        elif text.startswith(REFUSED):
            found = (False, text)
    return found


def fault_event_command(fault: Any) -> FaultCommand:
    """A scenario fault as the command the flight controller's scenario driver sends its
    simulator: MAV_CMD_INJECT_FAILURE where MAVLink has a failure unit for it, else the
    fault extension (a gust; clearing every fault, or the gust); the label is the
    fault's description.

    Raises
    ------
    FailureSpecError
        Neither command can carry it (e.g. a zero sensor bias: 0 means the default).
    """
    text = describe(fault)
    params = fault_to_mavlink(fault)
    if not isinstance(params, Unsupported):
        return FaultCommand(MAV_CMD_INJECT_FAILURE, tuple(float(v) for v in params), text)
    try:
        extension = fault_extension_params(fault)
    except ValueError:
        raise FailureSpecError(f"{text}: {params.reason}") from None
    return FaultCommand(FAULT_EXTENSION_CMD, tuple(float(v) for v in extension), text)


def gust_from_ned(north_m_s: float, east_m_s: float) -> tuple[float, float]:
    """``(speed [m/s], from_direction [deg, 0..360))`` of a horizontal air velocity whose
    north and east components [m/s] are given (the air moves *toward* them): 8 m/s east
    is a gust from 270 deg. A zero velocity is said to come from 0 deg."""
    speed = math.hypot(north_m_s, east_m_s)
    if speed == 0.0:
        return 0.0, 0.0
    return speed, math.degrees(math.atan2(-east_m_s, -north_m_s)) % 360.0


def gust_command(speed_m_s: float, from_direction_deg: float, duration_s: float,
                 down_m_s: float = 0.0, shape: str = "1-cos") -> FaultCommand:
    """The fault extension's gust (as `quadbase.faults.WindGust` reads it).

    Parameters
    ----------
    speed_m_s : float
        Horizontal peak air speed [m/s], >= 0.
    from_direction_deg : float
        Where it blows from [deg], clockwise from north (270: from the west).
    duration_s : float
        Length [s], > 0 and finite.
    down_m_s : float
        Vertical peak air speed [m/s], positive down.
    shape : str
        ``"1-cos"`` (peak at half the duration) or ``"step"``.

    Raises
    ------
    FailureSpecError
        A value out of range, naming it.
    """
    if not (isinstance(duration_s, (int, float)) and math.isfinite(duration_s)
            and duration_s > 0.0):
        raise FailureSpecError(f"gust duration: a finite number of seconds > 0, got "
                               f"{duration_s!r}")
    try:
        gust = WindGust(amplitude_m_s=speed_m_s, from_direction_deg=from_direction_deg,
                        duration_s=duration_s, down_m_s=down_m_s, shape=shape)
    except (TypeError, ValueError) as exc:
        raise FailureSpecError(f"gust: {exc}") from None
    label = (f"gust {gust.amplitude_m_s:g} m/s from {gust.from_direction_deg:g} deg"
             + (f", down {gust.down_m_s:g} m/s" if gust.down_m_s else "")
             + f", {gust.duration_s:g} s ({gust.shape})")
    return FaultCommand(FAULT_EXTENSION_CMD, fault_extension_params(gust), label)


def clear_command(target: str = "all", instance: int = 0) -> FaultCommand:
    """The fault extension's clear: end the faults of ``target`` (one of
    :data:`CLEAR_TARGETS`, any case; ``"all"`` every fault and the gust) now;
    ``instance`` 1..n one motor (target ``motor`` only), 0 every one.

    Raises
    ------
    FailureSpecError
        An unknown target, or an instance for another target than ``motor``.
    """
    key = str(target).strip().lower()
    if key not in CLEAR_TARGETS:
        raise FailureSpecError(f"unknown clear target {target!r} (use one of "
                               f"{', '.join(CLEAR_TARGETS)})")
    if isinstance(instance, bool) or not isinstance(instance, int) or not (
            0 <= instance <= MAX_INSTANCE):
        raise FailureSpecError(f"instance: a whole number 0..{MAX_INSTANCE} (0: all), "
                               f"got {instance!r}")
    if instance and key != "motor":
        raise FailureSpecError(f"clear {key}: an instance only picks a motor (clear motor "
                               f"-i N)")
    fault = ClearFaults(key, instance - 1 if instance else None)
    which = f" (instance {instance})" if instance else ""
    return FaultCommand(FAULT_EXTENSION_CMD, fault_extension_params(fault),
                        f"failure clear {key}{which}")
