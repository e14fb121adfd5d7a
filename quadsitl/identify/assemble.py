"""From the fit's parameters to the identification: the reference's scale, standard
errors by the delta method, the excitation check, the validation."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from simulator.airframe import Airframe

from .fit import (
    FitResult,
    Geometry,
    HorizontalFit,
    battery_voltage_ratio,
    fit_horizontal,
    fit_rigid_body,
    interval_commands,
    motor_speed_fractions,
)
from .identification import Estimate, Identification, Validation
from .prepare import RECORD_HINT, Prepared, prepare
from .record import FlightRecord, IdentificationError, Reference
from .validate import validate

__all__ = ["EXCITATION_LIMITS", "SECONDARY", "build_identification", "geometry_for"]

EXCITATION_LIMITS: dict[str, tuple[float, str, str]] = {
    "thrust": (0.01, "the rotor thrust / mass ratio", "climbs and descents"),
    "f": (0.05, "the thrust-curve factor THR_MDL_FAC", "climbs and descents"),
    "tau": (0.075, "the motor time constant", "quick roll, pitch or yaw doublets"),
    "ixx": (0.05, "the roll inertia", "roll doublets"),
    "iyy": (0.05, "the pitch inertia", "pitch doublets"),
    "izz": (0.05, "the yaw inertia", "yaw doublets"),
    "drag_x": (0.10, "the forward drag", "forward and backward flight (pitch tilts)"),
    "drag_y": (0.10, "the sideways drag", "sideways flight (roll tilts)"),
    "drag_z": (0.10, "the vertical drag", "climbs and descents"),
}
"""Per parameter: the largest standard error the fit accepts (relative; absolute for
``f``), what the parameter is and what manoeuvre excites it. Half the issue's accuracy
floor (mass 2 %, inertia 10 %, motor lag 15 %, drag 20 %), so that a two-sigma error
stays inside it."""
SECONDARY = ("drag_x", "drag_y", "drag_z")
"""The parameters a log may leave unexcited without failing the identification: such
a one keeps the base airframe's value, with a NaN standard error and a note naming the
manoeuvre that would excite it (the others, :data:`EXCITATION_LIMITS`' primary ones,
refuse the fit). The hub force is secondary too: it is kept only where significant
(:func:`.fit.fit_horizontal`)."""
_MAX_CONDITION = 1e4


def geometry_for(reference: Reference, base: Airframe) -> Geometry:
    """The known part of the model: the vehicle file's rotors, d/b, the base airframe's
    rotor inertia and top speed, and the reference's scale."""
    rotors = reference.vehicle.rotors
    return Geometry(
        x_m=np.array([r.position_frd_m[0] for r in rotors]),
        y_m=np.array([r.position_frd_m[1] for r in rotors]),
        spin=np.array([float(r.spin) for r in rotors]),
        yaw_per_thrust_m=reference.yaw_moment_per_thrust_m,
        rotor_inertia_kg_m2=base.rotor_inertia_kg_m2,
        speed_max_rad_s=base.rotor_speed_max_rad_s,
        thrust_max_n=reference.max_thrust_per_rotor_n,
        mass_kg=reference.mass_kg,
    )


def _start(reference: Reference) -> np.ndarray:
    """The fit's starting point: the flight controller's belief."""
    v = reference.vehicle
    t_max = v.max_thrust_per_rotor_n
    ixx, iyy, izz = v.inertia_diag_kg_m2
    return np.array([math.log(max(v.motor_time_constant_s, 0.01)), v.thrust_model_factor,
                     t_max / v.mass_kg, t_max / ixx, t_max / iyy, t_max / izz, v.drag_1_s,
                     0.05])


def _physical(theta: np.ndarray, geo: Geometry) -> np.ndarray:
    """(mass, T_max, f, Ixx, Iyy, Izz, tau, D_z) of the fit's parameters."""
    tau, f, a, ax, ay, az, dz = math.exp(theta[0]), *theta[1:7]
    t_max = geo.thrust_max(a)
    return np.array([t_max / a, t_max, f, t_max / ax, t_max / ay, t_max / az, tau, dz])


def _delta_method(fit: FitResult, geo: Geometry) -> tuple[np.ndarray, np.ndarray]:
    """Physical values and their standard errors (central-difference gradients)."""
    theta = fit.theta
    value = _physical(theta, geo)
    grad = np.zeros((len(value), len(theta)))
    for k in range(len(theta)):
        h = 1e-6 * max(1.0, abs(theta[k]))
        up, down = theta.copy(), theta.copy()
        up[k] += h
        down[k] -= h
        grad[:, k] = (_physical(up, geo) - _physical(down, geo)) / (2.0 * h)
    cov = np.nan_to_num(fit.covariance, nan=0.0)
    std = np.sqrt(np.maximum(0.0, np.einsum("ik,kl,il->i", grad, cov, grad)))
    if math.isnan(fit.covariance[6, 6]):
        std[7] = math.nan
    return value, std


def _unexcited(key: str, value: float, std: float) -> str | None:
    """Why ``key``'s estimate is not excited enough (None: it is, or it was not fitted)."""
    limit = EXCITATION_LIMITS[key][0]
    rel = std if key == "f" else std / abs(value) if value else math.inf
    if math.isfinite(value) and (math.isnan(std) or rel <= limit):
        return None
    shown = f"{rel:.3g}" if key == "f" else f"{100 * rel:.2g} %"
    need = f"{limit:.3g}" if key == "f" else f"{100 * limit:.2g} %"
    spread = (f"its standard error is {shown}" if rel < 10.0
              else "the log does not determine it at all")
    return f"{spread}; the fit needs a standard error of at most {need}"


def _check_excitation(record: FlightRecord, checks: dict[str, tuple[float, float]]
                      ) -> list[str]:
    """Refuse a fit whose primary parameters' standard errors exceed
    :data:`EXCITATION_LIMITS`; the :data:`SECONDARY` ones that exceed theirs, which
    the caller replaces by the base airframe's value."""
    unexcited = []
    for key, (value, std) in checks.items():
        why = _unexcited(key, value, std)
        if why is None:
            continue
        if key in SECONDARY:
            unexcited.append(key)
            continue
        _, what, manoeuvre = EXCITATION_LIMITS[key]
        raise IdentificationError(
            f"{record.source}: {what} is not excited by this flight ({why}): the log "
            f"needs {manoeuvre}; {RECORD_HINT}")
    return unexcited


def _keep_base_drag(est: dict, unexcited: list[str], checks: dict, base: Airframe
                    ) -> list[str]:
    """Replace each unexcited drag by the base airframe's (NaN standard error, the
    same N s/m at the identified mass); the notes that say so."""
    drags, notes = list(est["drag_1_s"]), []
    mass = est["mass_kg"].value
    for key in unexcited:
        k = SECONDARY.index(key)
        value, std = checks[key]
        _, what, manoeuvre = EXCITATION_LIMITS[key]
        drags[k] = Estimate(base.drag_linear_n_s_m[k] / mass, math.nan, "1/s")
        notes.append(f"{what} not identified (not excited: {_unexcited(key, value, std)}): "
                     f"the base airframe's {base.drag_linear_n_s_m[k]:.4g} N s/m kept; "
                     f"{manoeuvre} would excite it")
    est["drag_1_s"] = tuple(drags)
    return notes


def _estimates(prep: Prepared, fit: FitResult, horiz: HorizontalFit | None,
               geo: Geometry, base: Airframe) -> dict:
    value, std = _delta_method(fit, geo)
    known_t, known_m = geo.thrust_max_n is not None, geo.mass_kg is not None
    e = {"mass_kg": Estimate(value[0], 0.0 if known_m else std[0], "kg"),
         "max_thrust_per_rotor_n": Estimate(value[1], 0.0 if known_t else std[1], "N"),
         "thrust_model_factor": Estimate(value[2], std[2], ""),
         "inertia_kg_m2": tuple(Estimate(value[k], std[k], "kg m^2") for k in (3, 4, 5)),
         "motor_time_constant_s": Estimate(value[6], std[6], "s"),
         "yaw_moment_per_thrust_m": Estimate(geo.yaw_per_thrust_m, 0.0, "m")}
    if horiz is None:
        drags = [Estimate(base.drag_linear_n_s_m[k] / base.mass_kg, math.nan, "1/s")
                 for k in range(3)]
        acc_xy = [Estimate(0.0, math.nan, "m/s^2")] * 2
    else:
        drags = [Estimate(horiz.drag_1_s[k], math.sqrt(horiz.covariance[k][0, 0]), "1/s")
                 for k in range(2)]
        drags.append(Estimate(value[7], std[7], "1/s"))
        acc_xy = [Estimate(horiz.bias_m_s2[k], math.sqrt(horiz.covariance[k][1, 1]),
                           "m/s^2") for k in range(2)]
    e["drag_1_s"] = tuple(drags)
    e["accel_bias_m_s2"] = (*acc_xy, Estimate(*prep.accel_bias_z, "m/s^2"))
    e["gyro_bias_rad_s"] = tuple(Estimate(v, s, "rad/s") for v, s in prep.gyro_bias)
    # hub force per rotor -c_h w v: h S = c_h w_max sum(sigma) / m
    hub = (0.0, math.nan) if horiz is None else (horiz.hub_1_s, horiz.hub_std_1_s)
    per = value[0] / geo.speed_max_rad_s
    e["hub_force_coeff_n_s2_m"] = Estimate(hub[0] * per, hub[1] * per, "N s^2/m")
    return e


def build_identification(record: FlightRecord, reference: Reference, base: Airframe,
                         holdout: float) -> Identification:
    """Prepare, fit, check the excitation, validate (see :func:`.estimate.identify`)."""
    geo = geometry_for(reference, base)
    prep = prepare(record, reference, base, holdout)
    fit = fit_rigid_body(prep, geo, _start(reference))
    if not prep.voltage_known and base.battery is not None:
        for _ in range(2):  # the voltage the fitted rotors' power leaves, then refit
            tau, f = math.exp(fit.theta[0]), float(fit.theta[1])
            b = geo.thrust_max(float(fit.theta[2])) / base.rotor_speed_max_rad_s**2
            commands = interval_commands(prep.commands, float(fit.theta[7]))
            prep.voltage_ratio = battery_voltage_ratio(commands, prep.dt_s, tau, f, base, b)
            fit = fit_rigid_body(prep, geo, fit.theta)
    tau, f = math.exp(fit.theta[0]), float(fit.theta[1])
    prep.commands = interval_commands(prep.commands, float(fit.theta[7]))
    sigma, _ = motor_speed_fractions(prep.commands, prep.voltage_ratio, prep.dt_s, tau, f)
    horiz = fit_horizontal(prep, sigma.sum(axis=1))
    est = _estimates(prep, fit, horiz, geo, base)
    scale_est = est["max_thrust_per_rotor_n"] if geo.mass_kg is not None else est["mass_kg"]
    checks = {"thrust": (scale_est.value, scale_est.std_error),
              "f": (est["thrust_model_factor"].value, est["thrust_model_factor"].std_error),
              "tau": (est["motor_time_constant_s"].value,
                      est["motor_time_constant_s"].std_error)}
    for key, e in zip(("ixx", "iyy", "izz"), est["inertia_kg_m2"]):
        checks[key] = (e.value, e.std_error)
    for key, e in zip(("drag_x", "drag_y", "drag_z"), est["drag_1_s"]):
        checks[key] = (e.value, e.std_error)
    notes = _keep_base_drag(est, _check_excitation(record, checks), checks, base)
    if horiz is None:
        notes.append("no velocity estimate in the log: drag taken from the base airframe")
    if horiz is not None and math.hypot(*horiz.wind_ne_m_s) > 0.5:
        wn, we = horiz.wind_ne_m_s
        notes.append(f"a steady wind of {math.hypot(wn, we):.1f} m/s from "
                     f"{math.degrees(math.atan2(-we, -wn)) % 360.0:.0f} deg was fitted "
                     "with the drag")
    if not prep.voltage_known:
        notes.append("no battery voltage in the log: " + (
            "thrust taken as from an ideal supply" if base.battery is None else
            "the base airframe's battery model stands in for it (full at the log's "
            "start)"))
    t = prep.time_s
    pending = Validation((float(t[prep.split]), float(t[-1])), 0.0, (math.nan,) * 3,
                         (math.nan,) * 3, math.nan, math.nan, False, "not validated")
    residuals = dict(fit.residual_rms)
    if horiz is not None:
        residuals.update(horiz.residual_rms)
    ident = Identification(**est, residual_rms={k: float(v) for k, v in residuals.items()},
                           validation=pending, base_airframe=base, reference=reference,
                           fit_window_s=(float(t[0]), float(t[prep.split - 1])),
                           condition_number=fit.condition_number, notes=tuple(notes))
    conditioned = fit.condition_number <= _MAX_CONDITION
    return dataclasses.replace(ident, validation=validate(ident, prep, conditioned))
