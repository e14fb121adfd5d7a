"""The identified model as the project's files take it: an airframe and a vehicle file.

:func:`identified_airframe` writes the identification into the plant's
:class:`simulator.airframe.Airframe` (what a log cannot fix, such as the rotor top speed,
radius and inertia or the battery, stays the base airframe's); :func:`identified_vehicle`
into the flight controller's :class:`firmware_py.config.VehicleConfig` (geometry, spins,
d/b and idle command stay the reference vehicle's).
"""

from __future__ import annotations

import dataclasses
import math
from typing import TYPE_CHECKING

from firmware_py.config import VehicleConfig
from simulator.airframe import Airframe

if TYPE_CHECKING:
    from .estimate import Identification

__all__ = ["identified_airframe", "identified_vehicle"]


def identified_airframe(ident: Identification, name: str | None = None) -> Airframe:
    """The base airframe with the identified mass, inertia diagonal, thrust and torque
    coefficients, motor time constant, drag and ESC law.

    The hub-force coefficient is written where the airframe has the field and the log
    determined it. The plant's ESC is linear in rotor speed or in thrust: a thrust-model
    factor of 0.5 or more maps to the first (``thrust_linear_esc = False``).
    """
    base = ident.base_airframe
    extra = {}
    hub = ident.hub_force_coeff_n_s2_m
    if "hub_force_coeff_n_s2_m" in {f.name for f in dataclasses.fields(base)} and \
            math.isfinite(hub.std_error):
        extra["hub_force_coeff_n_s2_m"] = max(0.0, hub.value)
    inertia = [list(row) for row in base.inertia_kg_m2]
    for axis, est in enumerate(ident.inertia_kg_m2):
        inertia[axis][axis] = est.value
    return base.with_changes(
        name=name or f"{base.name}-identified",
        mass_kg=ident.mass_kg.value,
        inertia_kg_m2=tuple(tuple(row) for row in inertia),
        thrust_coeff_n_s2=ident.thrust_coeff_n_s2,
        torque_coeff_n_m_s2=ident.torque_coeff_n_m_s2,
        motor_time_constant_s=ident.motor_time_constant_s.value,
        drag_linear_n_s_m=ident.drag_linear_n_s_m,
        thrust_linear_esc=ident.thrust_model_factor.value < 0.5,
        **extra,
    )


def identified_vehicle(ident: Identification) -> VehicleConfig:
    """The reference vehicle file with the identified mass, rotor thrust, thrust-model
    factor (clipped to [0, 1]), motor time constant, horizontal drag and inertia."""
    drag = ident.drag_1_s
    return dataclasses.replace(
        ident.reference.vehicle,
        mass_kg=ident.mass_kg.value,
        max_thrust_per_rotor_n=ident.max_thrust_per_rotor_n.value,
        thrust_model_factor=min(1.0, max(0.0, ident.thrust_model_factor.value)),
        motor_time_constant_s=ident.motor_time_constant_s.value,
        drag_1_s=max(1e-3, 0.5 * (drag[0].value + drag[1].value)),
        inertia_diag_kg_m2=tuple(e.value for e in ident.inertia_kg_m2),
    )
