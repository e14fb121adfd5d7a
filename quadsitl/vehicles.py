"""The flight controller's configuration for an airframe, as a user would enter it.

For a shipped preset that is the flight controller's own vehicle file
(:mod:`firmware_py.vehicle_presets`, tested against the plant preset); for another
airframe (a TOML file of the plant's) it is derived here, in the orchestration layer,
and handed to the flight controller as its vehicle file (``quad-fc --vehicle``).
"""

from __future__ import annotations

import dataclasses
from typing import Any

from firmware_py.config import RotorConfig, VehicleConfig
from firmware_py.vehicle_presets import load_vehicle, vehicle_presets
from simulator.airframe import PRESETS, Airframe, Rotor

__all__ = ["derived_vehicle_config", "vehicle_config_for"]


def vehicle_config_for(airframe: Airframe, **overrides: Any) -> VehicleConfig:
    """The flight controller's configuration for an airframe: the shipped vehicle file
    for a preset, else :func:`derived_vehicle_config`; ``overrides`` replace fields."""
    if airframe.name in vehicle_presets() and PRESETS.get(airframe.name) == airframe:
        return dataclasses.replace(load_vehicle(airframe.name), **overrides)
    return derived_vehicle_config(airframe, **overrides)


def derived_vehicle_config(airframe: Airframe, **overrides: Any) -> VehicleConfig:
    """What a user would enter for ``airframe``, derived from its constants (mass,
    rotor geometry, thrust and torque coefficients, inertia, ESC law)."""
    b = airframe.thrust_coeff_n_s2
    inertia = airframe.inertia_kg_m2
    data: dict[str, Any] = dict(
        mass_kg=airframe.mass_kg,
        rotors=tuple(_rotor_config(r) for r in airframe.rotors),
        max_thrust_per_rotor_n=b * airframe.rotor_speed_max_rad_s**2,
        yaw_moment_per_thrust_m=airframe.torque_coeff_n_m_s2 / b,
        thrust_model_factor=0.0 if airframe.thrust_linear_esc else 1.0,
        inertia_diag_kg_m2=(inertia[0][0], inertia[1][1], inertia[2][2]),
        motor_time_constant_s=airframe.motor_time_constant_s,
        drag_1_s=0.5 * (airframe.drag_linear_n_s_m[0] + airframe.drag_linear_n_s_m[1])
        / airframe.mass_kg,
    )
    data.update(overrides)
    return VehicleConfig(**data)


def _rotor_config(rotor: Rotor) -> RotorConfig:
    x, y, z = rotor.position_frd_m
    return RotorConfig((x, y, z), rotor.spin)
