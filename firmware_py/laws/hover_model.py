"""Linear model of a multirotor about hover, per channel, for the model-based laws.

The Newton-Euler model (the plant's rigid body: thrust along body -z, torques about the
body FRD axes) linearised at hover (level, at rest, total thrust ``m g``) decouples into
four channels, one per input of the mixer:

=========  ====================  ==================  ===========================
channel    output y              input u             gain 1/J
=========  ====================  ==================  ===========================
altitude   altitude [m, up]      U1 - m g [N]        1/m
roll       roll angle [rad]      U2 [N m]            1/Ixx
pitch      pitch angle [rad]     U3 [N m]            1/Iyy
yaw        yaw angle [rad]       U4 [N m]            1/Izz
=========  ====================  ==================  ===========================

At hover the Euler-angle rates equal the body rates (p, q, r), the gyroscopic and
Coriolis terms are products of small rates and vanish to first order, and the vertical
acceleration is (U1 cos(roll) cos(pitch) - m g)/m = (U1 - m g)/m. The rotors do not
produce a commanded thrust at once: each follows its command with a first-order lag of
time constant ``tau = vehicle.motor_time_constant_s``, and so does every sum of rotor
thrusts (a force or torque the mixer allocates). With ``w`` the delivered force or
torque and ``xi`` the integral of the output (the integral of the error once a
set-point is subtracted), each channel is::

    xi' = y                      x = (xi, y, y', w)
    y'' = w / J
    w'  = (u - w) / tau

so that::

        [0  1  0   0    ]       [ 0     ]
    A = [0  0  1   0    ]   B = [ 0     ]
        [0  0  0   1/J  ]       [ 0     ]
        [0  0  0  -1/tau]       [ 1/tau ]

With ``tau = 0`` (an ideal actuator) the lag state is dropped: x = (xi, y, y') and
B = (0, 0, 1/J). Units: xi [m s or rad s], y [m or rad], y' [m/s or rad/s], w and u
[N or N m].
"""

from __future__ import annotations

from enum import Enum

import numpy as np

from ..config import VehicleConfig

__all__ = ["Channel", "CHANNELS", "channel_gain", "channel_model", "hover_models",
           "has_lag_state"]


class Channel(Enum):
    """The decoupled channels at hover, in the mixer's input order U1..U4."""

    ALTITUDE = 0
    ROLL = 1
    PITCH = 2
    YAW = 3


CHANNELS = (Channel.ALTITUDE, Channel.ROLL, Channel.PITCH, Channel.YAW)


def channel_gain(vehicle: VehicleConfig, channel: Channel) -> float:
    """The input's effect on the output's second derivative, 1/J.

    Returns
    -------
    float
        1/m [1/kg] for the altitude, 1/Ixx, 1/Iyy, 1/Izz [1/(kg m^2)] for the angles.
    """
    if channel is Channel.ALTITUDE:
        return 1.0 / vehicle.mass_kg
    inertia = vehicle.inertia_diag_kg_m2
    assert inertia is not None  # VehicleConfig.__post_init__ fills it in
    return 1.0 / inertia[channel.value - 1]


def has_lag_state(vehicle: VehicleConfig) -> bool:
    """True when the model carries the actuator's lag (``motor_time_constant_s`` > 0)."""
    return vehicle.motor_time_constant_s > 0.0


def channel_model(vehicle: VehicleConfig, channel: Channel) -> tuple[np.ndarray, np.ndarray]:
    """(A, B) of one channel at hover (see the module docstring).

    Parameters
    ----------
    vehicle : VehicleConfig
        The flight controller's vehicle (mass, inertia, motor time constant).
    channel : Channel

    Returns
    -------
    A : ndarray, shape (n, n)
        n = 4 (xi, y, y', w) with a motor lag, 3 (xi, y, y') without.
    B : ndarray, shape (n, 1)
        Input: the commanded force [N] (U1 - m g) or torque [N m].
    """
    gain = channel_gain(vehicle, channel)
    tau = vehicle.motor_time_constant_s
    if tau > 0.0:
        a = np.array([[0.0, 1.0, 0.0, 0.0],
                      [0.0, 0.0, 1.0, 0.0],
                      [0.0, 0.0, 0.0, gain],
                      [0.0, 0.0, 0.0, -1.0 / tau]])
        b = np.array([[0.0], [0.0], [0.0], [1.0 / tau]])
    else:
        a = np.array([[0.0, 1.0, 0.0],
                      [0.0, 0.0, 1.0],
                      [0.0, 0.0, 0.0]])
        b = np.array([[0.0], [0.0], [gain]])
    return a, b


def hover_models(vehicle: VehicleConfig) -> dict[Channel, tuple[np.ndarray, np.ndarray]]:
    """:func:`channel_model` of every channel."""
    return {c: channel_model(vehicle, c) for c in CHANNELS}
