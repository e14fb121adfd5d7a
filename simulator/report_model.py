"""The report's own model: Euler-angle equations of motion (Eq. 4-16 and 4-18).

The report integrates roll, pitch and yaw accelerations directly (Eq. 4-16) and treats
the Euler-angle rates as if they were the body rates; its translational equation
(Eq. 4-18) rotates the collective thrust with the Euler angles and applies the linear
drag ``-A v`` in the world frame. This module integrates those equations, with the
report's typos fixed and the signs derived for NED/FRD:

* Eq. 4-16 divides the roll equation by Izz; it is Ixx.
* Its gyroscopic terms multiply angles; they are rates.
* Eq. 4-15 squares the rotor speeds; the net rotor speed is
  ``Omega_r = sum(spin_i * w_i)`` (``w1 - w2 + w3 - w4`` for the report's numbering).

In NED/FRD, with the rotors' angular momentum ``h = -Jr * Omega_r`` along body z, the
gyroscopic torque ``-omega x h`` gives::

    phi_ddot   = ((Iyy - Izz) theta_dot psi_dot + Jr theta_dot Omega_r + tau_x) / Ixx
    theta_ddot = ((Izz - Ixx) phi_dot psi_dot   - Jr phi_dot Omega_r   + tau_y) / Iyy
    psi_ddot   = ((Ixx - Iyy) phi_dot theta_dot                         + tau_z) / Izz
    v_dot      = R(phi, theta, psi) (0, 0, -T) / m + (0, 0, g) - A v / m

Near hover (small angles and rates) the Euler rates equal the body rates to first order
and this model agrees with the full quaternion model of :mod:`simulator.rigid_body`.
They part when roll and pitch are large and the vehicle yaws (the Euler-rate / body-rate
distinction of Eq. 4-5 that the report drops), and the Euler form is singular at
pitch = +-90 degrees.

The model reuses the plant's rotors, battery, ground contact and sensors; only the
rigid-body integration differs.
"""

from __future__ import annotations

import math

from quadbase.rotations import euler_to_quat, quat_to_euler

from .plant import Plant

__all__ = ["ReportModel"]


class ReportModel(Plant):
    """A :class:`~simulator.plant.Plant` whose rigid body follows the report's equations.

    Uses the diagonal of the airframe's inertia and the mean of its linear drag
    coefficients (the report's A, applied in the world frame); quadratic drag is not
    part of the report's model.
    """

    def __init__(self, airframe, config=None, **kwargs) -> None:
        super().__init__(airframe, config, **kwargs)
        inertia = airframe.inertia_kg_m2
        self._ixx, self._iyy, self._izz = inertia[0][0], inertia[1][1], inertia[2][2]
        self._drag = sum(airframe.drag_linear_n_s_m) / 3.0
        self._jr = airframe.rotor_inertia_kg_m2
        self._spins = tuple(r.spin for r in airframe.rotors)
        self._derivative = self._make_euler_derivative()
        self._stage_derivative = None

    def _make_euler_derivative(self):
        ixx, iyy, izz = self._ixx, self._iyy, self._izz
        m_inv = 1.0 / self.airframe.mass_kg
        kd = self._drag * m_inv
        g = self.config.gravity_m_s2
        cos, sin = math.cos, math.sin

        def derivative(s, thrust, tx, ty, tz, hr, wn, we, wd):
            _, _, _, vx, vy, vz, phi, theta, psi, dphi, dtheta, dpsi = s
            # hr = -Jr * Omega_r  (the rotors' angular momentum along body z)
            cphi, sphi = cos(phi), sin(phi)
            cth, sth = cos(theta), sin(theta)
            cpsi, spsi = cos(psi), sin(psi)
            f = thrust * m_inv
            ax = -f * (cphi * sth * cpsi + sphi * spsi) - kd * (vx - wn)
            ay = -f * (cphi * sth * spsi - sphi * cpsi) - kd * (vy - we)
            az = -f * cphi * cth - kd * (vz - wd) + g
            ddphi = ((iyy - izz) * dtheta * dpsi - hr * dtheta + tx) / ixx
            ddtheta = ((izz - ixx) * dphi * dpsi + hr * dphi + ty) / iyy
            ddpsi = ((ixx - iyy) * dphi * dtheta + tz) / izz
            return (vx, vy, vz, ax, ay, az, dphi, dtheta, dpsi, ddphi, ddtheta, ddpsi)

        return derivative

    def _rk4(self, h: float) -> None:
        # Integrate the Euler state; the 13-float state keeps the Euler rates in its
        # rate slots (the report's model does not tell them from body rates).
        s13 = self._s
        self._s = s13[0:6] + quat_to_euler(s13[6:10]) + s13[10:13]
        super()._rk4(h)

    def _post_rk4(self, out: list[float]) -> tuple[float, ...]:
        phi, theta, psi = _wrap_pi(out[6]), _wrap_pi(out[7]), _wrap_pi(out[8])
        return tuple(out[0:6]) + euler_to_quat(phi, theta, psi) + tuple(out[9:12])


def _wrap_pi(angle: float) -> float:
    """Wrap to [-pi, pi] (report 5.3)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi
