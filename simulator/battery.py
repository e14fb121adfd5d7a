"""Battery: open-circuit voltage from state of charge, internal resistance, sag.

The pack's open-circuit voltage falls linearly per cell from ``cell_full_v`` to
``cell_empty_v`` as charge is used. The current is what the motors draw for their shaft
power at an electrical efficiency ``eta``; the plant computes the shaft power from
momentum theory, ``P = T^1.5 / (FM sqrt(2 rho A))`` per rotor (FM the rotor's figure of
merit, A its disc area), which gives realistic hover currents even for airframes whose
yaw-moment coefficient is a fitted number (PX4's Gazebo models). With an internal resistance
``R`` the terminal voltage solves ``V = V_oc - R P / (eta V)``, i.e.
``V = (V_oc + sqrt(V_oc^2 - 4 R P / eta)) / 2``. The reachable rotor speed scales with
``V / V_full`` (a motor's no-load speed is proportional to its voltage), so a sagging
or depleted pack lowers the top speed and with it the climb rate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from .airframe import BatterySpec

__all__ = ["Battery", "BatteryState"]


@dataclass(frozen=True)
class BatteryState:
    """A reading of the pack."""

    voltage_v: float
    current_a: float
    state_of_charge: float
    consumed_mah: float


class Battery:
    """A LiPo pack discharged by the motors' shaft power."""

    def __init__(self, spec: BatterySpec, state_of_charge: float = 1.0) -> None:
        self.spec = spec
        self.full_v = spec.cells * spec.cell_full_v
        self._initial_soc = state_of_charge
        self.reset(state_of_charge)

    def reset(self, state_of_charge: float | None = None) -> None:
        soc = self._initial_soc if state_of_charge is None else state_of_charge
        if not (math.isfinite(soc) and 0.0 <= soc <= 1.0):
            raise ValueError(f"state_of_charge must be in [0, 1], got {soc}")
        self.state_of_charge = float(soc)
        self.current_a = 0.0
        self.extra_resistance_ohm = 0.0  # fault injection: added internal resistance
        self.voltage_drop_v = 0.0  # fault injection: open-circuit voltage lost (dead cell)
        self.voltage_v = self.open_circuit_v

    @property
    def open_circuit_v(self) -> float:
        s = self.spec
        v = s.cells * (s.cell_empty_v + self.state_of_charge * (s.cell_full_v - s.cell_empty_v))
        v -= self.voltage_drop_v
        return v if v > 0.0 else 0.0

    @property
    def voltage_ratio(self) -> float:
        """Terminal voltage over the full-charge voltage (scales the top rotor speed)."""
        return self.voltage_v / self.full_v

    @property
    def consumed_mah(self) -> float:
        return (1.0 - self.state_of_charge) * self.spec.capacity_mah

    def terminal_voltage_v(self, shaft_power_w: float) -> float:
        """Terminal voltage while delivering ``shaft_power_w`` (the state is unchanged)."""
        s = self.spec
        voc = self.open_circuit_v
        r = s.internal_resistance_ohm + self.extra_resistance_ohm
        disc = voc * voc - 4.0 * r * max(0.0, shaft_power_w) / s.efficiency
        return 0.5 * (voc + math.sqrt(disc)) if disc > 0.0 else 0.5 * voc

    def update(self, dt_s: float, shaft_power_w: float) -> None:
        """Draw ``shaft_power_w`` for ``dt_s`` seconds."""
        s = self.spec
        v = self.terminal_voltage_v(shaft_power_w)
        self.voltage_v = v
        self.current_a = max(0.0, shaft_power_w) / s.efficiency / v if v > 0.0 else 0.0
        used = self.current_a * dt_s / 3.6 / s.capacity_mah  # mAh used / capacity
        self.state_of_charge = max(0.0, self.state_of_charge - used)

    def reading(self) -> BatteryState:
        return BatteryState(self.voltage_v, self.current_a, self.state_of_charge, self.consumed_mah)
