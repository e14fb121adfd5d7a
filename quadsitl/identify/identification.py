"""What an identification found (:class:`Identification`, per parameter an
:class:`Estimate` with its standard error, the held-out :class:`Validation`) and the
files it makes: an airframe (:func:`identified_airframe`: what a log cannot fix, such as
the rotor top speed, radius and inertia or the battery, stays the base airframe's) and
a flight-controller vehicle file (:func:`identified_vehicle`: geometry, spins, d/b and
idle command stay the reference vehicle's). The method is :mod:`.estimate`'s."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field

import numpy as np

from firmware_py.config import VehicleConfig
from simulator.airframe import Airframe

from .record import Reference

__all__ = ["Estimate", "Identification", "PredictionSeries", "VALIDATION_HORIZON_S",
           "VALIDATION_RATIO", "Validation", "identified_airframe", "identified_vehicle"]

VALIDATION_HORIZON_S = 0.2
"""Length of one short-horizon prediction of the validation [s]."""
VALIDATION_RATIO = 1.5
"""A validation passes when every prediction RMS is within this factor of its floor."""


@dataclass(frozen=True)
class Estimate:
    """One identified value and its standard error (1 sigma, same unit).

    ``std_error`` is 0 for a value taken as known (the reference's scale, d/b) and NaN
    for one not identified from this log (taken from the base airframe).
    """

    value: float
    std_error: float
    unit: str = ""

    @property
    def relative_std(self) -> float:
        """``std_error / |value|`` (NaN for a zero value)."""
        return self.std_error / abs(self.value) if self.value else math.nan


@dataclass(frozen=True)
class PredictionSeries:
    """The held-out samples the validation predicted, for plots (each prediction starts
    again from the log every :data:`VALIDATION_HORIZON_S`)."""

    time_s: np.ndarray
    """(M,) sample times [s, log time]."""
    rates_measured_rad_s: np.ndarray
    """(M, 3) the logged body rates p, q, r (gyro, bias removed) [rad/s]."""
    rates_predicted_rad_s: np.ndarray
    """(M, 3) the identified plant's [rad/s]."""
    climb_measured_m_s: np.ndarray | None
    """(M,) the log's climb-rate estimate [m/s] (None: no velocity in the log)."""
    climb_predicted_m_s: np.ndarray | None
    """(M,) the identified plant's [m/s]."""


@dataclass(frozen=True)
class Validation:
    """Held-out prediction errors against the log's own noise floor.

    Attributes
    ----------
    window_s : (float, float)
        The held-out part of the log [s, log time].
    horizon_s : float
        Each prediction's length before re-initialising from the log [s].
    rate_rms_rad_s : (float, float, float)
        RMS of the predicted minus the logged body rates p, q, r [rad/s].
    rate_floor_rad_s : (float, float, float)
        The same RMS a perfect model would show from the gyro's noise [rad/s].
    climb_rate_rms_m_s : float
        RMS of the predicted minus the logged climb rate [m/s] (NaN: no velocity).
    climb_rate_floor_m_s : float
        Its floor [m/s].
    passed : bool
        Every RMS within :data:`VALIDATION_RATIO` of its floor and the fit
        well-conditioned.
    message : str
        One line: why it passed or failed.
    """

    window_s: tuple[float, float]
    horizon_s: float
    rate_rms_rad_s: tuple[float, float, float]
    rate_floor_rad_s: tuple[float, float, float]
    climb_rate_rms_m_s: float
    climb_rate_floor_m_s: float
    passed: bool
    message: str = ""
    series: PredictionSeries | None = field(default=None, compare=False, repr=False)
    """The predicted and logged samples behind the RMS figures (None: none predicted)."""

    @property
    def ratios(self) -> dict[str, float]:
        """RMS over floor per predicted signal (``p``, ``q``, ``r``, ``climb``)."""
        def ratio(rms: float, floor: float) -> float:
            return rms / floor if floor > 0.0 else math.inf if rms > 0.0 else 0.0

        out = {name: ratio(rms, floor) for name, rms, floor in
               zip("pqr", self.rate_rms_rad_s, self.rate_floor_rad_s)}
        if not math.isnan(self.climb_rate_rms_m_s):
            out["climb"] = ratio(self.climb_rate_rms_m_s, self.climb_rate_floor_m_s)
        return out


@dataclass(frozen=True)
class Identification:
    """What a log says about its airframe (see the module docstring for the method).

    ``drag_1_s`` is the linear drag over the mass per body axis [1/s];
    ``hub_force_coeff_n_s2_m`` the hub (H-) force coefficient ``c_h`` (rotor ``i``
    feels ``-c_h w_i v_inplane``; 0 with a NaN standard error where the log does not
    tell it from the linear drag). ``residual_rms`` is each equation's fit residual RMS
    after the filter (``p_dot_rad_s2`` .. ``accel_z_m_s2``).
    """

    mass_kg: Estimate
    max_thrust_per_rotor_n: Estimate
    thrust_model_factor: Estimate
    inertia_kg_m2: tuple[Estimate, Estimate, Estimate]
    yaw_moment_per_thrust_m: Estimate
    motor_time_constant_s: Estimate
    drag_1_s: tuple[Estimate, Estimate, Estimate]
    hub_force_coeff_n_s2_m: Estimate
    gyro_bias_rad_s: tuple[Estimate, Estimate, Estimate]
    accel_bias_m_s2: tuple[Estimate, Estimate, Estimate]
    residual_rms: dict[str, float]
    validation: Validation
    base_airframe: Airframe
    reference: Reference
    fit_window_s: tuple[float, float]
    condition_number: float
    notes: tuple[str, ...] = field(default=())

    @property
    def passed(self) -> bool:
        """The held-out validation passed (only then write files from it)."""
        return self.validation.passed

    @property
    def thrust_coeff_n_s2(self) -> float:
        """``b = T_max / w_max^2`` with the base airframe's top rotor speed [N s^2]."""
        return self.max_thrust_per_rotor_n.value / self.base_airframe.rotor_speed_max_rad_s**2

    @property
    def torque_coeff_n_m_s2(self) -> float:
        """``d = (d/b) b`` [N m s^2]."""
        return self.yaw_moment_per_thrust_m.value * self.thrust_coeff_n_s2

    @property
    def drag_linear_n_s_m(self) -> tuple[float, float, float]:
        """Linear drag per body axis [N s/m] (drag over mass times the mass)."""
        m = self.mass_kg.value
        return (m * self.drag_1_s[0].value, m * self.drag_1_s[1].value,
                m * self.drag_1_s[2].value)

    def table(self) -> list[tuple[str, float, float, str]]:
        """Rows ``(name, value, std_error, unit)`` of every estimate, for reports."""
        rows = [("mass_kg", self.mass_kg), ("max_thrust_per_rotor_n",
                                            self.max_thrust_per_rotor_n),
                ("thrust_model_factor", self.thrust_model_factor)]
        rows += [(f"inertia_{a}_kg_m2", e) for a, e in zip(("xx", "yy", "zz"),
                                                             self.inertia_kg_m2)]
        rows += [("yaw_moment_per_thrust_m", self.yaw_moment_per_thrust_m),
                 ("motor_time_constant_s", self.motor_time_constant_s)]
        rows += [(f"drag_{a}_1_s", e) for a, e in zip("xyz", self.drag_1_s)]
        rows += [("hub_force_coeff_n_s2_m", self.hub_force_coeff_n_s2_m)]
        rows += [(f"gyro_bias_{a}_rad_s", e) for a, e in zip("xyz", self.gyro_bias_rad_s)]
        rows += [(f"accel_bias_{a}_m_s2", e) for a, e in zip("xyz", self.accel_bias_m_s2)]
        return [(name, e.value, e.std_error, e.unit) for name, e in rows]

    def airframe(self, name: str | None = None) -> Airframe:
        """The identified airframe (fields a log cannot fix come from the base)."""
        return identified_airframe(self, name)

    def vehicle(self) -> VehicleConfig:
        """The flight controller's vehicle file for the identified airframe (geometry,
        spins, d/b and idle command from the reference's vehicle)."""
        return identified_vehicle(self)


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
