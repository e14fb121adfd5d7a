"""The true hover thrust of a plant, from its airframe and its battery's state.

The motor command ``c`` at which the rotors together carry the weight: rotor speed
``w_h = sqrt(m g / (N b))``, reached at ``c = (w_h - w_min) / (w_top - w_min)`` by an ESC
linear in speed (``(w_h^2 - w_min^2) / (w_top^2 - w_min^2)`` by one linear in thrust),
with the top speed ``w_top = w_max V / V_full`` that the battery's terminal voltage
allows now (`simulator.motors`, `simulator.battery`). A flight controller's normalized
hover thrust is that command through its own thrust curve.
"""

from __future__ import annotations

import math

from firmware_py.mixer import relative_thrust


def true_hover_command(plant) -> float:
    """The command [0, 1] at which the plant's rotors carry its weight now."""
    a = plant.airframe
    ratio = plant.battery.voltage_ratio if plant.battery is not None else 1.0
    w_min = a.rotor_speed_min_rad_s
    w_top = max(w_min, a.rotor_speed_max_rad_s * ratio)
    w_hover = math.sqrt(a.mass_kg * plant.config.gravity_m_s2
                        / (len(a.rotors) * a.thrust_coeff_n_s2))
    if a.thrust_linear_esc:
        return (w_hover ** 2 - w_min ** 2) / (w_top ** 2 - w_min ** 2)
    return (w_hover - w_min) / (w_top - w_min)


def true_hover_thrust(plant, thrust_model_factor: float) -> float:
    """The true hover command as a normalized thrust under a flight controller's thrust
    curve (what its hover-thrust estimate should read)."""
    return relative_thrust(true_hover_command(plant), thrust_model_factor)


def true_max_thrust_per_rotor_n(plant) -> float:
    """One rotor's thrust at full command at the battery's present voltage [N]."""
    a = plant.airframe
    ratio = plant.battery.voltage_ratio if plant.battery is not None else 1.0
    w_top = max(a.rotor_speed_min_rad_s, a.rotor_speed_max_rad_s * ratio)
    return a.thrust_coeff_n_s2 * w_top * w_top
