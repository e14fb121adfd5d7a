"""The set of faults in force in one plant, with their start and end times.

:class:`FaultSet` derives from the injected :mod:`quadbase.faults` specifications the
few numbers the plant's blocks read (per-motor efficiency, frozen motors, per-sensor
bias, noise scale, stuck and off flags, the GPS state, the battery's extra sag). The
plant (:meth:`simulator.plant.Plant.inject_fault`) applies them; with no fault in force
nothing in the plant's step changes.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

from quadbase.faults import (
    KINDS,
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

__all__ = ["ActiveFault", "FaultSet", "SensorFaults"]


# The faults in force -----------------------------------------------------------------

@dataclass(frozen=True)
class ActiveFault:
    """A fault in force: its spec and its start and end times [s, plant time]."""

    fault: Fault
    start_s: float
    end_s: float


@dataclass(frozen=True, eq=False)
class SensorFaults:
    """What the sensor suite applies: per sensor name, see the fault classes."""

    bias: Mapping[str, tuple[float, ...]]
    noise_scale: Mapping[str, float]
    stuck: frozenset[str]
    off: frozenset[str]
    gps_mode: str  # "ok", "no_data" or "no_fix"


class FaultSet:
    """The faults injected into one plant, with their times.

    Parameters
    ----------
    n_motors : int
        Number of motors (checks :class:`MotorFault` indices).
    """

    def __init__(self, n_motors: int) -> None:
        self.n_motors = int(n_motors)
        self.reset()

    def reset(self) -> None:
        """Remove every fault."""
        self.active: tuple[ActiveFault, ...] = ()
        self.next_end_s = math.inf

    def __bool__(self) -> bool:
        return bool(self.active)

    def inject(self, fault: Fault, time_s: float) -> None:
        """Put ``fault`` in force from ``time_s`` [s]; a :class:`ClearFaults` ends faults.

        A fault on a motor or sensor that already has one of the same kind replaces it.
        """
        self.check(fault)
        if isinstance(fault, ClearFaults):
            self.active = tuple(a for a in self.active if not _clears(fault, a.fault))
        else:
            kept = self.active if isinstance(fault, WindGust) else tuple(  # gusts add up
                a for a in self.active if _slot(a.fault) != _slot(fault))
            self.active = (*kept, ActiveFault(fault, time_s, time_s + fault.duration_s))
        self._update_next_end()

    def check(self, fault: object) -> None:
        """ValueError if ``fault`` is no fault or names a motor this vehicle lacks."""
        if not isinstance(fault, tuple(KINDS.values())):
            raise ValueError(f"not a fault: {fault!r}")
        index = getattr(fault, "index", None)
        if index is not None and index >= self.n_motors:
            raise ValueError(f"index: motor {index} out of range: this vehicle has motors "
                             f"0..{self.n_motors - 1}")

    def expire(self, time_s: float) -> bool:
        """Drop the faults whose end is at or before ``time_s``; True if any was."""
        before = len(self.active)
        self.active = tuple(a for a in self.active if a.end_s > time_s + 1e-9)
        self._update_next_end()
        return len(self.active) != before

    def _update_next_end(self) -> None:
        self.next_end_s = min((a.end_s for a in self.active), default=math.inf)

    def _of(self, cls):
        return [a.fault for a in self.active if isinstance(a.fault, cls)]

    def motor_efficiency(self) -> tuple[float, ...] | None:
        """Per-motor thrust/torque factor, or None when every motor is healthy."""
        faults = self._of(MotorFault)
        if not faults:
            return None
        eff = [1.0] * self.n_motors
        for f in faults:
            eff[f.index] = f.efficiency
        return tuple(eff)

    def stuck_motors(self) -> list[tuple[int, float]]:
        """(index, start time [s]) of each stuck motor."""
        return [(a.fault.index, a.start_s) for a in self.active
                if isinstance(a.fault, MotorStuck)]

    def sensor_faults(self) -> SensorFaults | None:
        """The sensor-side faults, or None when there are none."""
        bias = {f.sensor: f.bias for f in self._of(SensorBias)}
        noise = {f.sensor: f.sigma_scale for f in self._of(NoiseBurst)}
        stuck = frozenset(f.sensor for f in self._of(SensorStuck))
        off = frozenset(f.sensor for f in self._of(SensorOff))
        gps = self._of(GpsLoss)
        gps_mode = gps[-1].mode if gps else "ok"
        if not (bias or noise or stuck or off or gps):
            return None
        return SensorFaults(bias, noise, stuck, off, gps_mode)

    def battery_sag(self) -> tuple[float, float]:
        """(voltage drop [V], extra resistance [ohm]) of the battery faults in force."""
        sag = self._of(BatterySag)
        return (sum(f.voltage_drop_v for f in sag), sum(f.extra_resistance_ohm for f in sag))


def _slot(fault: Fault) -> tuple:
    """Faults that share a slot replace each other."""
    if isinstance(fault, (MotorFault, MotorStuck)):
        return ("motor", fault.index)
    if isinstance(fault, (SensorBias, NoiseBurst, SensorStuck, SensorOff)):
        return (fault.kind, fault.sensor)
    return (fault.kind,)


def _clears(clear: ClearFaults, fault: Fault) -> bool:
    target = clear.target
    if target == "all":
        return True
    if target == "motor":
        return isinstance(fault, (MotorFault, MotorStuck)) and (
            clear.index is None or fault.index == clear.index)
    if target == "gps":
        return isinstance(fault, GpsLoss) or getattr(fault, "sensor", None) == "gps"
    if target in ("battery", "gust"):
        return fault.kind == target
    return getattr(fault, "sensor", None) == target
