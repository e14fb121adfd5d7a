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
whose primary parameters (the thrust/mass ratio, THR_MDL_FAC, the inertia, the motor
lag) the log does not determine (poor excitation: a hover-only log) is refused with an
:class:`~.record.IdentificationError` naming the parameter (limits:
:data:`.assemble.EXCITATION_LIMITS`, half the issue's accuracy floors); a secondary one
(the drag on an axis, :data:`.assemble.SECONDARY`; the hub force) that it does not
determine keeps the base airframe's value with a NaN standard error and a note saying
which manoeuvre would excite it.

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

from simulator.airframe import Airframe

from .assemble import build_identification
from .identification import (
    VALIDATION_HORIZON_S,
    VALIDATION_RATIO,
    Estimate,
    Identification,
    Validation,
)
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
    return build_identification(record, reference, base_airframe, holdout)
