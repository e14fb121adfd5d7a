"""The rotors' forces and torques on the airframe, as the report writes them.

These are the report's thrust equations (chapter 4, Tables 4.1-4.3, Eq. 4-7 to 4-16)
in plain form, for reading and as the reference the plant is tested against:
:class:`simulator.plant.Plant` evaluates the same terms folded into polynomials of the
motor lag (several times per RK4 step), and ``tests/unit/simulator/test_rotors.py``
checks that both give the same numbers.

Body FRD (x forward, y right, z down); a rotor's ``spin`` is +1 counter-clockwise seen
from above, -1 clockwise (:class:`simulator.airframe.Rotor`). With rotor speeds
``w_i`` [rad/s], hub positions ``(x_i, y_i)`` [m], thrust coefficient ``b`` and torque
coefficient ``d``:

* collective thrust along -z body, the report's ``U1 = b sum(w_i^2)`` (Eq. 4-7);
* roll torque ``tau_x = -b sum(y_i w_i^2)``: a rotor on the left (y < 0) rolls right;
* pitch torque ``tau_y = b sum(x_i w_i^2)``: a rotor at the front pitches nose up;
* yaw torque ``tau_z = d sum(spin_i w_i^2)``, the report's ``U4`` (Eq. 4-10): a CCW
  rotor's drag reaction yaws the body nose right; plus, while a rotor's speed changes,
  the inertial counter torque of Table 4.1, ``Jr sum(spin_i dw_i/dt)``.

For the report's '+' frame (rotors 1 front, 2 right, 3 rear, 4 left at arm length
``l``; 1 and 3 CCW, Table 4.2, :func:`simulator.airframe.quad_plus`) these are exactly
the report's ``l U2 = l b (w4^2 - w2^2)``, ``l U3 = l b (w1^2 - w3^2)`` and
``U4 = d (w1^2 - w2^2 + w3^2 - w4^2)`` with its signs in NED/FRD. For an 'x' frame every
hub sits ``l sin(pi/4)`` from both axes, the factor of Table 4.3, and all four rotors
act on roll and on pitch.

The rotors' angular momentum ``h_r = -Jr Omega_r`` along body z, with the net rotor
speed ``Omega_r = sum(spin_i w_i)`` (Eq. 4-15 squares the speeds; they are not squared:
``w1 - w2 + w3 - w4`` for the '+' numbering), gives the gyroscopic torque
``-omega x h_r = (Jr q Omega_r, -Jr p Omega_r, 0)`` of Table 4.1 (Eq. 4-16 writes it
with angles; it takes the body rates p, q). :class:`simulator.rigid_body.RigidBody`
applies it through the momentum ``h_r`` it is given.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

from .airframe import Airframe

__all__ = [
    "RotorWrench",
    "net_rotor_speed_rad_s",
    "rotor_angular_momentum_n_m_s",
    "rotor_gyroscopic_torque_n_m",
    "rotor_wrench",
]


class RotorWrench(NamedTuple):
    """The rotors' total force and torque on the body (FRD).

    Attributes
    ----------
    thrust_n : float
        Collective thrust [N], along -z body (up for a level vehicle).
    roll_torque_n_m : float
        Torque about body x [N m]; positive rolls right.
    pitch_torque_n_m : float
        Torque about body y [N m]; positive pitches nose up.
    yaw_torque_n_m : float
        Torque about body z [N m]; positive yaws nose right.
    """

    thrust_n: float
    roll_torque_n_m: float
    pitch_torque_n_m: float
    yaw_torque_n_m: float


def _per_rotor(name: str, values: Sequence[float] | None, n: int,
               default: float) -> Sequence[float]:
    if values is None:
        return (default,) * n
    if len(values) != n:
        raise ValueError(f"{name} needs {n} values (one per rotor), got {len(values)}")
    return values


def rotor_wrench(
    rotor_speeds_rad_s: Sequence[float],
    airframe: Airframe,
    rotor_accels_rad_s2: Sequence[float] | None = None,
    efficiency: Sequence[float] | None = None,
) -> RotorWrench:
    """Thrust and body torques of the rotors (report Eq. 4-7 to 4-14, Table 4.1).

    Parameters
    ----------
    rotor_speeds_rad_s : sequence of float, one per rotor
        Rotor speeds [rad/s] (>= 0), in the airframe's rotor order.
    airframe : Airframe
        Rotor positions and spins, ``b`` (``thrust_coeff_n_s2``), ``d``
        (``torque_coeff_n_m_s2``) and ``Jr`` (``rotor_inertia_kg_m2``).
    rotor_accels_rad_s2 : sequence of float, optional
        Rotor speed rates dw_i/dt [rad/s^2]; their reaction (the inertial counter
        torque ``Jr spin_i dw_i/dt``) adds to the yaw torque. None: steady rotors.
    efficiency : sequence of float, optional
        Factor on each rotor's thrust and drag torque (1 healthy, 0 failed; a motor
        fault). None: all healthy.

    Returns
    -------
    RotorWrench
        Thrust [N] and roll, pitch, yaw torques [N m] in body FRD (see the module
        docstring for the formulas and their signs).
    """
    rotors = airframe.rotors
    n = len(rotors)
    if len(rotor_speeds_rad_s) != n:
        raise ValueError(
            f"rotor_speeds_rad_s needs {n} values (one per rotor), got {len(rotor_speeds_rad_s)}")
    accels = _per_rotor("rotor_accels_rad_s2", rotor_accels_rad_s2, n, 0.0)
    gains = _per_rotor("efficiency", efficiency, n, 1.0)
    b = airframe.thrust_coeff_n_s2
    d = airframe.torque_coeff_n_m_s2
    jr = airframe.rotor_inertia_kg_m2
    thrust = roll = pitch = yaw = 0.0
    for rotor, w, w_dot, k in zip(rotors, rotor_speeds_rad_s, accels, gains):
        x, y, _ = rotor.position_frd_m
        t_i = k * b * w * w  # T = b w^2
        thrust += t_i
        roll += -y * t_i
        pitch += x * t_i
        yaw += rotor.spin * (k * d * w * w + jr * w_dot)  # Q = d w^2, plus Jr dw/dt
    return RotorWrench(thrust, roll, pitch, yaw)


def net_rotor_speed_rad_s(rotor_speeds_rad_s: Sequence[float], airframe: Airframe) -> float:
    """``Omega_r = sum(spin_i w_i)`` [rad/s] (Eq. 4-15, not squared; > 0: net CCW)."""
    return sum(r.spin * w for r, w in zip(airframe.rotors, rotor_speeds_rad_s))


def rotor_angular_momentum_n_m_s(rotor_speeds_rad_s: Sequence[float],
                                 airframe: Airframe) -> float:
    """The rotors' angular momentum along body z, ``h_r = -Jr Omega_r`` [N m s].

    A CCW rotor's spin vector points up (-z body), hence the sign.
    """
    return -airframe.rotor_inertia_kg_m2 * net_rotor_speed_rad_s(rotor_speeds_rad_s, airframe)


def rotor_gyroscopic_torque_n_m(
    body_rates_frd_rad_s: Sequence[float],
    rotor_speeds_rad_s: Sequence[float],
    airframe: Airframe,
) -> tuple[float, float, float]:
    """Gyroscopic torque of the spinning rotors on a rotating body [N m, FRD].

    ``-omega x (0, 0, h_r) = (Jr q Omega_r, -Jr p Omega_r, 0)``: Table 4.1's propeller
    gyroscopic effect, Eq. 4-16 with rates instead of angles, signs for NED/FRD.

    Parameters
    ----------
    body_rates_frd_rad_s : (p, q, r) [rad/s]
    rotor_speeds_rad_s : sequence of float, one per rotor [rad/s]
    airframe : Airframe
    """
    p, q, _ = body_rates_frd_rad_s
    jr_omega = airframe.rotor_inertia_kg_m2 * net_rotor_speed_rad_s(rotor_speeds_rad_s, airframe)
    return (jr_omega * q, -jr_omega * p, 0.0)
