"""Nonlinear 6-DOF Newton-Euler rigid body in NED/FRD with quaternion attitude.

State (13 floats, a tuple): position NED [m], velocity NED [m/s], attitude quaternion
(w, x, y, z) rotating body FRD vectors into NED, body rates FRD [rad/s].

Equations (body FRD, ``H`` the angular momentum of body plus rotors)::

    p_dot = v
    v_dot = R(q) (F_thrust + F_drag) / m + (0, 0, g)
    q_dot = 1/2 q * (0, omega)
    I omega_dot = tau - omega x (I omega + h_r)

with ``h_r = (0, 0, -Jr * sum(spin_i * w_i))`` the rotors' angular momentum (a CCW rotor's
spin vector points up, along -z body). The term ``-omega x h_r`` is the rotor gyroscopic
torque of the report's Table 4.1 (its Eq. 4-16 writes ``-Jr q wr`` and ``+Jr p wr`` with
``wr = w1 - w2 + w3 - w4``, where the report mistakenly uses angles for rates). The
rotors' own spin-up reaction ``-dh_r/dt`` and the aerodynamic reaction torques enter
through ``tau``.

Forces and torques from the rotors are passed in per evaluation, so the integrator can
evaluate them at the stage times (see :mod:`simulator.plant`). The functions here are
written with Python floats on purpose: for a 13-element state, a numpy call costs more
than the arithmetic it does.
"""

from __future__ import annotations

from collections.abc import Callable

__all__ = ["RigidBody", "State"]

State = tuple[float, ...]
# Derivative(state, thrust_n, tau_x, tau_y, tau_z, h_rotor_z, wind_n, wind_e, wind_d)
Derivative = Callable[..., State]
# StageDerivative(state, k, c, thrust_n, ...): Derivative(state + c k, thrust_n, ...)
StageDerivative = Callable[..., State]


class RigidBody:
    """Constants of the rigid body and its state derivative.

    Parameters
    ----------
    mass_kg : float
    inertia_kg_m2 : 3x3 nested sequence, body FRD.
    drag_linear_n_s_m : 3 floats, linear drag per body axis on air-relative velocity.
    drag_quadratic_n_s2_m2 : 3 floats, quadratic drag per body axis.
    gravity_m_s2 : float
    fast_path : bool
        With a diagonal inertia and isotropic linear drag (no quadratic drag), use the
        specialised :attr:`derivative` and :attr:`stage_derivative` (fewer operations,
        same equations). False: always the general derivative, and no stage derivative
        (to check the two against each other).

    Attributes
    ----------
    derivative : callable
        ``derivative(s, thrust_n, tau_x, tau_y, tau_z, h_rotor_z, wind_n, wind_e, wind_d)``
        -> the state's time derivative; thrust [N] along -z body, torques [N m] and the
        rotors' angular momentum [N m s] in body FRD, wind NED [m/s].
    stage_derivative : callable or None
        ``stage_derivative(s, k, c, ...)``: ``derivative(s + c k, ...)`` without building
        the stage state (fast path only).
    """

    def __init__(
        self,
        mass_kg: float,
        inertia_kg_m2,
        drag_linear_n_s_m=(0.0, 0.0, 0.0),
        drag_quadratic_n_s2_m2=(0.0, 0.0, 0.0),
        gravity_m_s2: float = 9.80665,
        fast_path: bool = True,
    ) -> None:
        import numpy as np

        inertia = np.asarray(inertia_kg_m2, dtype=float)
        self.mass_kg = float(mass_kg)
        self.gravity_m_s2 = float(gravity_m_s2)
        self.inertia = tuple(tuple(float(v) for v in row) for row in inertia)
        self.inertia_inv = tuple(tuple(float(v) for v in row) for row in np.linalg.inv(inertia))
        self.drag_linear = tuple(float(v) for v in drag_linear_n_s_m)
        self.drag_quadratic = tuple(float(v) for v in drag_quadratic_n_s2_m2)
        diagonal = not np.any(inertia - np.diag(np.diag(inertia)))
        isotropic_linear = (
            self.drag_linear[0] == self.drag_linear[1] == self.drag_linear[2]
            and not any(self.drag_quadratic)
        )
        if fast_path and diagonal and isotropic_linear:
            self.derivative: Derivative = self._make_fast_derivative()
            self.stage_derivative: StageDerivative | None = self._make_fast_stage_derivative()
        else:
            self.derivative = self._make_general_derivative()
            self.stage_derivative = None

    # ---------------------------------------------------------------------------------
    def _make_fast_derivative(self) -> Derivative:
        """Diagonal inertia and isotropic linear drag: drag needs no frame change."""
        m_inv = 1.0 / self.mass_kg
        g = self.gravity_m_s2
        kd = self.drag_linear[0] * m_inv
        ixx, iyy, izz = self.inertia[0][0], self.inertia[1][1], self.inertia[2][2]
        jxx, jyy, jzz = 1.0 / ixx, 1.0 / iyy, 1.0 / izz

        def derivative(s, thrust, tx, ty, tz, hr, wn, we, wd):
            _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
            f = thrust * m_inv
            ax = -2.0 * f * (qx * qz + qw * qy) - kd * (vx - wn)
            ay = -2.0 * f * (qy * qz - qw * qx) - kd * (vy - we)
            az = -f * (1.0 - 2.0 * (qx * qx + qy * qy)) - kd * (vz - wd) + g
            hx = ixx * p
            hy = iyy * q
            hz = izz * r + hr
            dp = (tx - (q * hz - r * hy)) * jxx
            dq = (ty - (r * hx - p * hz)) * jyy
            dr = (tz - (p * hy - q * hx)) * jzz
            return (
                vx,
                vy,
                vz,
                ax,
                ay,
                az,
                -0.5 * (qx * p + qy * q + qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                dp,
                dq,
                dr,
            )

        return derivative

    def _make_fast_stage_derivative(self) -> StageDerivative:
        """The fast derivative evaluated at ``s + c k`` (an RK4 stage state) without
        building that state: only velocity, attitude and rates enter the derivative."""
        m_inv = 1.0 / self.mass_kg
        g = self.gravity_m_s2
        kd = self.drag_linear[0] * m_inv
        ixx, iyy, izz = self.inertia[0][0], self.inertia[1][1], self.inertia[2][2]
        jxx, jyy, jzz = 1.0 / ixx, 1.0 / iyy, 1.0 / izz

        def stage_derivative(s, k, c, thrust, tx, ty, tz, hr, wn, we, wd):
            _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
            _, _, _, kvx, kvy, kvz, kqw, kqx, kqy, kqz, kp, kq, kr = k
            vx += c * kvx
            vy += c * kvy
            vz += c * kvz
            qw += c * kqw
            qx += c * kqx
            qy += c * kqy
            qz += c * kqz
            p += c * kp
            q += c * kq
            r += c * kr
            f = thrust * m_inv
            hx = ixx * p
            hy = iyy * q
            hz = izz * r + hr
            return (
                vx,
                vy,
                vz,
                -2.0 * f * (qx * qz + qw * qy) - kd * (vx - wn),
                -2.0 * f * (qy * qz - qw * qx) - kd * (vy - we),
                -f * (1.0 - 2.0 * (qx * qx + qy * qy)) - kd * (vz - wd) + g,
                -0.5 * (qx * p + qy * q + qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                (tx - (q * hz - r * hy)) * jxx,
                (ty - (r * hx - p * hz)) * jyy,
                (tz - (p * hy - q * hx)) * jzz,
            )

        return stage_derivative

    def _make_general_derivative(self) -> Derivative:
        """Full inertia tensor, per-axis linear and quadratic drag in the body frame."""
        m_inv = 1.0 / self.mass_kg
        g = self.gravity_m_s2
        (i00, i01, i02), (i10, i11, i12), (i20, i21, i22) = self.inertia
        (j00, j01, j02), (j10, j11, j12), (j20, j21, j22) = self.inertia_inv
        cx, cy, cz = self.drag_linear
        kx, ky, kz = self.drag_quadratic

        def derivative(s, thrust, tx, ty, tz, hr, wn, we, wd):
            _, _, _, vx, vy, vz, qw, qx, qy, qz, p, q, r = s
            # Rotation body -> NED.
            r00 = 1.0 - 2.0 * (qy * qy + qz * qz)
            r01 = 2.0 * (qx * qy - qw * qz)
            r02 = 2.0 * (qx * qz + qw * qy)
            r10 = 2.0 * (qx * qy + qw * qz)
            r11 = 1.0 - 2.0 * (qx * qx + qz * qz)
            r12 = 2.0 * (qy * qz - qw * qx)
            r20 = 2.0 * (qx * qz - qw * qy)
            r21 = 2.0 * (qy * qz + qw * qx)
            r22 = 1.0 - 2.0 * (qx * qx + qy * qy)
            an, ae, ad = vx - wn, vy - we, vz - wd
            ub = r00 * an + r10 * ae + r20 * ad
            vb = r01 * an + r11 * ae + r21 * ad
            wb = r02 * an + r12 * ae + r22 * ad
            fx = -cx * ub - kx * ub * abs(ub)
            fy = -cy * vb - ky * vb * abs(vb)
            fz = -cz * wb - kz * wb * abs(wb) - thrust
            ax = (r00 * fx + r01 * fy + r02 * fz) * m_inv
            ay = (r10 * fx + r11 * fy + r12 * fz) * m_inv
            az = (r20 * fx + r21 * fy + r22 * fz) * m_inv + g
            hx = i00 * p + i01 * q + i02 * r
            hy = i10 * p + i11 * q + i12 * r
            hz = i20 * p + i21 * q + i22 * r + hr
            mx = tx - (q * hz - r * hy)
            my = ty - (r * hx - p * hz)
            mz = tz - (p * hy - q * hx)
            return (
                vx,
                vy,
                vz,
                ax,
                ay,
                az,
                -0.5 * (qx * p + qy * q + qz * r),
                0.5 * (qw * p + qy * r - qz * q),
                0.5 * (qw * q + qz * p - qx * r),
                0.5 * (qw * r + qx * q - qy * p),
                j00 * mx + j01 * my + j02 * mz,
                j10 * mx + j11 * my + j12 * mz,
                j20 * mx + j21 * my + j22 * mz,
            )

        return derivative
