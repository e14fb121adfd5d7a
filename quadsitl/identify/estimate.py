"""Identify an airframe from one flight log: equation-error least squares on the
Newton-Euler equations, checked by simulating a held-out part of the log.

Method
------
The log's first ``1 - holdout`` fraction is fitted, the rest is kept for validation.

Model (body FRD, per rotor ``i`` at ``(x_i, y_i)`` with spin ``s_i``). A command ``c``
asks for the rotor-speed fraction ``u(c) = sqrt(f c^2 + (1 - f) c)`` of the top speed
(``f`` = THR_MDL_FAC: ``f = 1`` an ESC linear in speed, ``f = 0`` linear in thrust),
times the battery's voltage ratio ``V / V_full`` when the log has the voltage; the
speed fraction ``sigma_i`` follows it with the first-order motor lag ``tau`` (solved
exactly for commands held between samples); rotor ``i`` then pulls
``T_i = T_max sigma_i^2``, so that a steady command gives ``T_max (f c^2 + (1 - f) c)``.

* rotational: ``I w_dot + w x I w = tau_rotors + tau_gyro`` with
  ``tau_rotors = (-sum y_i T_i, sum x_i T_i, sum s_i (k T_i + Jr w_max dsigma_i/dt))``,
  ``k = d/b`` the propeller's yaw moment per thrust (:class:`~.record.Reference`),
  ``tau_gyro = (Jr q Omega, -Jr p Omega, 0)`` with ``Omega = w_max sum s_i sigma_i``;
* translational (the accelerometer, at the centre of mass): the specific force
  ``a_z = -sum T_i / m - D_z v_z + b_az``, ``a_x = -D_x v_x + b_ax``,
  ``a_y = -D_y v_y + b_ay``, with ``v`` the body-frame air velocity (the flight
  controller's velocity estimate less a steady horizontal wind, turned into the body
  frame by its attitude estimate), ``D`` the linear drag over the mass [1/s] and
  ``b_a`` the accelerometer bias; plus, on x and y, the rotors' hub (H-) force
  ``-(c_h / m) w_max sum(sigma_i) v`` (rotor drag proportional to rotor speed and
  in-plane air speed). The wind is kept only where it explains the log (an F-test),
  the hub force only where the log tells it from the linear drag (the coefficient over
  three standard errors).

The gyro is differentiated over each sample interval, ``(w[k+1] - w[k]) / dt``, and
the rotor terms on the right are their exact means over the same interval (the lagged
speed is known in closed form between samples), so both sides are the same integral;
then both sides go through the same zero-phase low-pass filter (``scipy.signal``
Butterworth, ``filtfilt``, 5 Hz: :data:`.fit.FILTER_CUTOFF_HZ` says why), so the
filter changes the noise and not the equation. ``scipy.optimize.least_squares`` fits
``(tau, f, T_max/m, T_max/Ixx, T_max/Iyy, T_max/Izz, D_z)`` to the three rotational
equations and the accelerometer's z (nonlinear in ``tau`` and ``f``, started from the
flight controller's belief), each equation weighted by its own residual RMS (two
passes); ``D_x, D_y``, the x and y accelerometer biases, the wind (as the products
``D w``) and the hub force enter linearly in the x and y equations and are solved by
linear least squares with the fitted motor lag. The log fixes all this only up to one
scale (see :mod:`.record`): the reference's mass or rotor thrust makes it absolute.
A log sampled below the control rate holds snapshots of the commands: the command in
force over a sample interval is then a blend of its two ends, whose weight the fit
finds too (:func:`.fit.interval_commands`; 0 for a log of every control cycle).

Uncertainty: standard errors from the Jacobian at the optimum, ``cov = (J^T W J)^-1``
with each equation's rows weighted by the inverse of its residual variance times its
residuals' integrated autocorrelation ``1 + 2 sum_k rho_k`` (filtered, correlated
residuals hold fewer independent samples than rows), then the delta method for the
physical values. They cover the sensor noise, not a model that misses physics
(gusts, aerodynamics the model lacks, a log sampled below the control rate). A fit
whose parameters the log does not determine (poor excitation: a hover-only log) is
refused with an
:class:`~.record.IdentificationError` naming the parameter (limits:
:data:`.results.EXCITATION_LIMITS`, a third of the issue's accuracy floors).

IMU biases: the gyro bias is the mean gyro reading of the at-rest part (disarmed, on
the ground); without one, the mean difference between the gyro and the body rates of
the attitude estimate's Euler-angle rates over the flight. The accelerometer's z bias
comes from the hover equilibrium (on average the vehicle carries its weight: the mean
body-z specific force is ``-g`` corrected by the estimated acceleration); the x and y
biases are the drag fit's constants.

Validation (:mod:`.validate`): on the held-out part, the plant library
(:class:`simulator.plant.Plant`) with the identified airframe is re-initialised from
the log every ``VALIDATION_HORIZON_S`` (body rates from the gyro less its bias,
velocity and attitude from the flight controller's estimates, rotor speeds from the
identified motor lag) and fed the logged motor commands; its body rates and climb rate
at every sample are compared with the log's. The floors come from the log itself: the
gyro's white noise (at-rest std, else from sample-to-sample differences) times
sqrt(2) (the starting value carries the same noise), and for the climb rate the same
short-horizon prediction made with the measured accelerometer in place of the model.
``passed``: every RMS within ``VALIDATION_RATIO`` of its floor and a well-conditioned fit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from firmware_py.config import VehicleConfig
from simulator.airframe import Airframe

from .record import FlightRecord, IdentificationError, Reference

__all__ = [
    "Estimate",
    "Identification",
    "IdentificationError",
    "VALIDATION_HORIZON_S",
    "VALIDATION_RATIO",
    "Validation",
    "identify",
]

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
        from .model import identified_airframe

        return identified_airframe(self, name)

    def vehicle(self) -> VehicleConfig:
        """The flight controller's vehicle file for the identified airframe (geometry,
        spins, d/b and idle command from the reference's vehicle)."""
        from .model import identified_vehicle

        return identified_vehicle(self)


def identify(record: FlightRecord, reference: Reference, *, base_airframe: Airframe,
             holdout: float = 0.25) -> Identification:
    """Identify the airframe that flew ``record`` (see the module docstring).

    Parameters
    ----------
    record : FlightRecord
        The log (at least ``prepare.MIN_FIT_S`` of airborne flight with motor commands,
        gyro and accelerometer; velocity and attitude estimates for the drag and the
        climb rate; the battery voltage when the airframe has a battery).
    reference : Reference
        The scale: the mass or the rotor thrust at full command, d/b, and the vehicle
        file the log was flown with (geometry, spins, the starting guesses).
    base_airframe : Airframe
        Where the fields a log cannot fix come from (rotor top speed and inertia, radius,
        battery, figure of merit); its rotor count must be the log's.
    holdout : float
        Fraction of the airborne flight, at its end, kept out of the fit for the
        validation, in [0.05, 0.5].

    Returns
    -------
    Identification

    Raises
    ------
    IdentificationError
        The log cannot be fitted: too short, no armed flight, a rotor count that is not
        the airframe's, NaN motor commands or gaps in the samples, or too little
        excitation of a parameter (the message names it and says how to record a log
        that excites it: the ``sysid`` scenario, the flight controller's SYSID mode).
    ValueError
        ``holdout`` out of range.
    """
    from .results import build_identification

    return build_identification(record, reference, base_airframe, holdout)
