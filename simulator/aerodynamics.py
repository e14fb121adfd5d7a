"""Rotor aerodynamics beyond hover: hub force, blade flapping, induced velocity and
translational lift (an option of the plant, off by default).

In hover each rotor gives the thrust ``T0 = b w^2`` along -z body
(:mod:`simulator.rotors`). A rotor that moves through the air feels more, as the
multirotor literature models it (Mahony, Kumar & Corke, "Multirotor aerial vehicles:
modeling, estimation, and control of quadrotor", IEEE Robotics & Automation Magazine
19(3), 2012, Sec. "Aerodynamics"; Hoffmann, Huang, Waslander & Tomlin, "Quadrotor
helicopter flight dynamics and control: theory and experiment", AIAA GNC 2007; Bangura
& Mahony, "Nonlinear dynamic modeling for high performance control of a quadrotor",
ACRA 2012). Rotor i sits at the hub ``r_i = (x_i, y_i, z_i - hub_height_m)`` (body FRD,
from the centre of mass). Its air-relative velocity, in body axes, is

    u_i = R^T (v - wind) + omega x r_i

(the vehicle's air velocity plus the hub's own velocity from the body rates). Split it
into the in-plane part ``(u_x, u_y)``, of size ``V_i``, and the climb speed through the
rotor ``V_c = -u_z`` (up positive). With rotor radius ``R`` and rotor speed ``w_i``, the
advance ratio is ``mu_i = V_i / (w_i R)``.

(a) Hub (H-) force, rotor drag: the blades' profile drag in edgewise flow gives a
    force against the in-plane air velocity, in proportion to the rotor speed::

        F_h,i = -c_h w_i (u_x, u_y, 0)          c_h: ``hub_force_coeff_n_s2_m``

    (the rotor-drag form of Mahony et al. 2012, the RotorS / PX4 Gazebo motor model's
    ``rotorDragCoefficient``).
(b) Blade flapping: the advancing blade lifts more than the retreating one, the disc
    tilts back by ``a_i = k_f mu_i`` [rad] (``k_f``: ``flapping_coeff_rad``, first
    harmonic flapping, a1s = mu (8 theta/3 + 2 lambda) for a centre-hinged rotor), and
    the thrust vector with it, away from the in-plane air velocity::

        F_t,i = T_i (-sin(a_i) u_x / V_i, -sin(a_i) u_y / V_i, -cos(a_i))

    Small angles: its in-plane part is ``-(b k_f / R) w_i (u_x, u_y)``, the same form as
    (a). The force acts at the hub, so with a hub above the centre of mass it pitches
    the nose up in forward flight (the moment ``r_i x F``).
(c) Induced velocity and translational lift: with ``sigma a`` the blade lift slope
    times the rotor solidity (``blade_lift_slope_solidity``), blade-element theory gives
    the thrust at a fixed rotor speed as falling with the inflow through the disc,
    ``T = K1 w^2 (1 + 3/2 mu^2) - K2 w (V_c + v_i)`` with ``K2 = rho A sigma a R / 4``
    and ``K1`` such that the hover inflow gives ``b w^2``. The induced velocity ``v_i``
    comes from momentum theory (Glauert): ``T = 2 rho A v_i sqrt(V^2 + (V_c + v_i)^2)``.
    In units of the hover induced velocity at this rotor speed,
    ``v_h = w sqrt(b / (2 rho A))``, with ``x = v_i / v_h``, ``X = V / v_h``,
    ``Z = V_c / v_h`` and the hover inflow ratio ``lambda_h = v_h / (w R)``, the thrust
    ratio ``tau = T / (b w^2)`` solves::

        x sqrt(X^2 + (max(Z, 0) + x)^2) = tau
        tau = 1 + kappa (1 - x - Z) + 3/2 (1 + kappa) lambda_h^2 X^2,
        kappa = sigma a / (8 lambda_h)

    (solved by Newton's method from the hover solution x = 1). Edgewise flight lowers
    the induced velocity and raises the thrust (translational lift); climbing lowers it.
    Descent uses the climb-free momentum relation (the vortex-ring state is not
    modelled).

(b) and (c) take the advance ratio capped at :data:`MAX_ADVANCE_RATIO` (0.5, beyond the
uniform-inflow and first-harmonic flapping models' range; what it bounds is a rotor
spinning down in flight, e.g. after a motor failure); a rotor below
:data:`STOPPED_RAD_S` gives nothing.

The terms add to the plain model: at zero air speed and zero body rates every increment
is exactly 0.0 (``tau`` is exactly 1 at x = 1), so the forces and moments are the
plain model's to the last bit; with the coefficients 0 the same holds at any speed. The
shaft power (battery draw) stays the hover model's. Thrusts, hub forces and flapping
scale with a motor fault's efficiency, as the thrust does.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import NamedTuple

from quadbase.rotations import quat_to_rotmat

from .airframe import Airframe

__all__ = [
    "AIR_DENSITY_KG_M3",
    "MAX_ADVANCE_RATIO",
    "STOPPED_RAD_S",
    "AeroIncrements",
    "RotorAerodynamics",
    "thrust_ratio",
]

AIR_DENSITY_KG_M3 = 1.225  # ISA sea level
MAX_ADVANCE_RATIO = 0.5
"""Advance ratio at which (b) and (c) stop growing (past the models' validity: a rotor
spinning down in flight)."""
STOPPED_RAD_S = 1e-3
"""Rotors slower than this [rad/s] give no force."""
_NEWTON_TOL = 1e-8  # on a Newton step of x (about 1): the next error is ~1e-16
_NEWTON_MAX_ITER = 40


class AeroIncrements(NamedTuple):
    """What the aerodynamic terms add to the plain rotor wrench (body FRD).

    Attributes
    ----------
    thrust_n : float
        Added thrust along -z body [N] (the force's z increment is its negative).
    force_x_n, force_y_n : float
        In-plane rotor force [N] (hub force plus thrust tilt).
    roll_torque_n_m, pitch_torque_n_m, yaw_torque_n_m : float
        Added moments about the centre of mass [N m].
    """

    thrust_n: float
    force_x_n: float
    force_y_n: float
    roll_torque_n_m: float
    pitch_torque_n_m: float
    yaw_torque_n_m: float


def thrust_ratio(speed_ratio: float, climb_ratio: float, kappa: float,
                 edgewise_lift: float) -> float:
    """Thrust over the hover thrust at the same rotor speed, ``tau`` of model (c).

    Parameters
    ----------
    speed_ratio : float
        In-plane air speed over the hover induced velocity, ``X = V / v_h`` (>= 0).
    climb_ratio : float
        Climb speed through the rotor over ``v_h``, ``Z = V_c / v_h`` (up positive).
    kappa : float
        Thrust's sensitivity to the inflow, ``sigma a / (8 lambda_h)`` (> 0).
    edgewise_lift : float
        ``3/2 (1 + kappa) lambda_h^2``, the blade-element ``mu^2`` term per ``X^2``.

    Returns
    -------
    float
        ``tau`` >= 0; exactly 1.0 when ``X == Z == 0``.
    """
    x_sq = speed_ratio * speed_ratio
    ze = climb_ratio if climb_ratio > 0.0 else 0.0
    if 1.0 + kappa * (1.0 - climb_ratio) + edgewise_lift * x_sq <= 0.0:
        return 0.0  # climbing faster than the rotor can push air: no thrust
    x = 1.0
    for _ in range(_NEWTON_MAX_ITER):
        axial = ze + x
        s = math.sqrt(x_sq + axial * axial)
        tau = 1.0 + kappa * ((1.0 - x) - climb_ratio) + edgewise_lift * x_sq
        g = x * s - tau
        if g == 0.0:
            return tau
        step = g / (s + x * axial / s + kappa)
        x -= step
        if abs(step) < _NEWTON_TOL:
            break
    return 1.0 + kappa * ((1.0 - x) - climb_ratio) + edgewise_lift * x_sq


class RotorAerodynamics:
    """The aerodynamic terms of an airframe's rotors, precomputed for the plant's step.

    Parameters
    ----------
    airframe : Airframe
        ``hub_force_coeff_n_s2_m``, ``flapping_coeff_rad``,
        ``blade_lift_slope_solidity``, ``hub_height_m`` (see the module docstring),
        with ``thrust_coeff_n_s2``, ``rotor_radius_m`` and the rotor positions.
    """

    def __init__(self, airframe: Airframe) -> None:
        b = airframe.thrust_coeff_n_s2
        radius = airframe.rotor_radius_m
        area = math.pi * radius * radius
        self._b = b
        self._hub_force = airframe.hub_force_coeff_n_s2_m
        self._radius = radius
        self._flapping_coeff = airframe.flapping_coeff_rad
        self._flapping = airframe.flapping_coeff_rad > 0.0
        sigma_a = airframe.blade_lift_slope_solidity
        # Hover induced velocity per rotor speed, v_h / w [m/rad].
        self._vh_per_w = math.sqrt(b / (2.0 * AIR_DENSITY_KG_M3 * area))
        lambda_h = self._vh_per_w / radius
        self._lambda_h = lambda_h
        self._inflow = sigma_a > 0.0
        self._kappa = sigma_a / (8.0 * lambda_h)
        self._edgewise_lift = 1.5 * (1.0 + self._kappa) * lambda_h * lambda_h
        h = airframe.hub_height_m
        self.hubs_frd_m = tuple(
            (r.position_frd_m[0], r.position_frd_m[1], r.position_frd_m[2] - h)
            for r in airframe.rotors
        )

    @property
    def kappa(self) -> float:
        """``sigma a / (8 lambda_h)``: the thrust ratio's slope against the inflow."""
        return self._kappa

    @property
    def edgewise_lift(self) -> float:
        """``3/2 (1 + kappa) lambda_h^2``: the thrust ratio's ``X^2`` term."""
        return self._edgewise_lift

    @property
    def hover_induced_velocity_per_rad_s(self) -> float:
        """``v_h / w = sqrt(b / (2 rho A))`` [m/rad]."""
        return self._vh_per_w

    def increments(
        self,
        air_velocity_frd_m_s: Sequence[float],
        body_rates_frd_rad_s: Sequence[float],
        rotor_speeds_rad_s: Sequence[float],
        efficiency: Sequence[float] | None = None,
    ) -> AeroIncrements:
        """The increments to the plain rotor wrench at one instant.

        Parameters
        ----------
        air_velocity_frd_m_s : (u, v, w)
            Velocity of the centre of mass relative to the air, body FRD [m/s].
        body_rates_frd_rad_s : (p, q, r) [rad/s]
        rotor_speeds_rad_s : one per rotor [rad/s]
        efficiency : one per rotor, optional
            Motor faults' thrust factors (None: all 1).

        Returns
        -------
        AeroIncrements
            All exactly 0.0 at zero air velocity and zero body rates.
        """
        ub, vb, wb = air_velocity_frd_m_s
        p, q, r = body_rates_frd_rad_s
        b, c_h, k_f = self._b, self._hub_force, self._flapping_coeff
        inflow, flapping = self._inflow, self._flapping
        d_thrust = fx = fy = tx = ty = tz = 0.0
        for i, (px, py, pz) in enumerate(self.hubs_frd_m):
            w = rotor_speeds_rad_s[i]
            if w <= STOPPED_RAD_S:
                continue
            k = 1.0 if efficiency is None else efficiency[i]
            ux = ub + q * pz - r * py
            uy = vb + r * px - p * pz
            uz = wb + p * py - q * px
            t0 = k * b * w * w
            v_sq = ux * ux + uy * uy
            v = math.sqrt(v_sq) if inflow or flapping else 0.0
            mu = v / (w * self._radius)  # advance ratio, capped: a stopping rotor
            if mu > MAX_ADVANCE_RATIO:
                mu = MAX_ADVANCE_RATIO
            if inflow:
                t = t0 * thrust_ratio(mu / self._lambda_h, -uz / (w * self._vh_per_w),
                                      self._kappa, self._edgewise_lift)
            else:
                t = t0
            hx = -c_h * k * w * ux
            hy = -c_h * k * w * uy
            if flapping and v_sq > 0.0:
                tilt = k_f * mu
                lateral = t * math.sin(tilt) / v
                hx -= lateral * ux
                hy -= lateral * uy
                dz = t0 - t * math.cos(tilt)  # the force's z increment: -t cos(a) + t0
            else:
                dz = t0 - t
            d_thrust -= dz
            fx += hx
            fy += hy
            tx += py * dz - pz * hy
            ty += pz * hx - px * dz
            tz += px * hy - py * hx
        return AeroIncrements(d_thrust, fx, fy, tx, ty, tz)

    def body_increments(self, s, wind_ned_m_s, rotor_speeds_rad_s,
                        efficiency=None) -> tuple[AeroIncrements, tuple[float, ...]]:
        """:meth:`increments` at a rigid-body state ``s`` (:mod:`simulator.rigid_body`)
        in the wind ``(n, e, d)`` [m/s], and the NED components of the body x and y
        axes ``(r00, r10, r20, r01, r11, r21)`` (to rotate the in-plane force)."""
        (r00, r01, r02), (r10, r11, r12), (r20, r21, r22) = quat_to_rotmat(s[6:10])
        wn, we, wd = wind_ned_m_s
        an, ae, ad = s[3] - wn, s[4] - we, s[5] - wd
        air = (r00 * an + r10 * ae + r20 * ad,
               r01 * an + r11 * ae + r21 * ad,
               r02 * an + r12 * ae + r22 * ad)
        inc = self.increments(air, s[10:13], rotor_speeds_rad_s, efficiency)
        return inc, (r00, r10, r20, r01, r11, r21)
