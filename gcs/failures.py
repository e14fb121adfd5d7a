"""Failure injection from the ground station: names, numbers and results (pure core).

``quad-gcs failure UNIT TYPE [--instance N]`` is PX4's ``failure`` shell command over the
link: one COMMAND_LONG MAV_CMD_INJECT_FAILURE (420) with param1 the FAILURE_UNIT,
param2 the FAILURE_TYPE and param3 the instance (0: all of that unit, 1: the first, ...;
motors are numbered 1..n in the vehicle's ESC order), param4..7 left at 0 (the
vehicle's defaults; this project's simulator reads them as magnitudes, see
`simulator.faults_mavlink`). The numbers are MAVLink common.xml's:

units (FAILURE_UNIT): gyro 0, accel 1, mag 2, baro 3, gps 4, battery 100, motor 101;
types (FAILURE_TYPE): ok 0 (back to normal), off 1, stuck 2, garbage 3, wrong 4, slow 5,
delayed 6, intermittent 7.

A vehicle may refuse what it does not simulate (this project's plant has no ``slow``,
``delayed`` or ``intermittent`` failures); PX4 and this flight controller refuse every
injection unless the parameter ``SYS_FAILURE_EN`` is 1.

Results: this flight controller acks ACCEPTED once it has checked the command against
the vehicle and forwarded it to its simulator; what the simulator then did comes as a
STATUSTEXT, ``Fault injected: ...`` or ``Fault refused: ...`` (:func:`simulator_result`).

A scenario's ``fault`` events (``quad-gcs fly``) become the same command with the
magnitudes of the event (:func:`fault_event_command`).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

from simulator.faults import describe
from simulator.faults_mavlink import Unsupported, fault_to_mavlink

__all__ = ["ENABLE_PARAM", "FAILURE_TYPES", "FAILURE_UNITS", "MAV_CMD_INJECT_FAILURE",
           "FailureSpecError", "enable_hint", "failure_label", "failure_params",
           "fault_event_command", "simulator_result"]

MAV_CMD_INJECT_FAILURE = 420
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
    """A unit, type or instance that cannot be sent."""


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


def fault_event_command(fault: Any) -> tuple[tuple[float, ...] | None, str]:
    """A scenario fault as MAV_CMD_INJECT_FAILURE: ``(param1..7, description)``, or
    ``(None, why not)`` for a fault MAVLink has no failure unit for (a wind gust,
    clearing every fault at once)."""
    params = fault_to_mavlink(fault)
    if isinstance(params, Unsupported):
        return None, f"{describe(fault)}: {params.reason}"
    return tuple(float(v) for v in params), describe(fault)
