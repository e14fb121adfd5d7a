"""The flight controller's configuration for one of our airframes."""

from __future__ import annotations

from typing import Any

from firmware_py.config import RotorConfig, VehicleConfig
from simulator.airframe import Airframe, Rotor

__all__ = ["vehicle_config_for"]


def vehicle_config_for(airframe: Airframe, **overrides: Any) -> VehicleConfig:
    """The flight controller's configuration for an airframe (what a user would enter)."""
    b = airframe.thrust_coeff_n_s2
    inertia = airframe.inertia_kg_m2
    data: dict[str, Any] = dict(
        mass_kg=airframe.mass_kg,
        rotors=tuple(_rotor_config(r) for r in airframe.rotors),
        max_thrust_per_rotor_n=b * airframe.rotor_speed_max_rad_s**2,
        yaw_moment_per_thrust_m=airframe.torque_coeff_n_m_s2 / b,
        thrust_model_factor=0.0 if airframe.thrust_linear_esc else 1.0,
        inertia_diag_kg_m2=(inertia[0][0], inertia[1][1], inertia[2][2]),
    )
    data.update(overrides)
    return VehicleConfig(**data)


def _rotor_config(rotor: Rotor) -> RotorConfig:
    x, y, z = rotor.position_frd_m
    return RotorConfig((x, y, z), rotor.spin)
