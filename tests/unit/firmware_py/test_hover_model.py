"""The hover linearisation per channel against the rigid body's physics at hover."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import scipy.linalg

from firmware_py.laws.hover_model import CHANNELS, Channel, channel_model, hover_models
from firmware_py.vehicle_presets import load_vehicle

VEHICLE = load_vehicle("report")
TAU_S = VEHICLE.motor_time_constant_s


def _inertia(axis: int) -> float:
    assert VEHICLE.inertia_diag_kg_m2 is not None
    return VEHICLE.inertia_diag_kg_m2[axis]


@pytest.mark.parametrize("channel, j", [
    (Channel.ALTITUDE, VEHICLE.mass_kg), (Channel.ROLL, _inertia(0)),
    (Channel.PITCH, _inertia(1)), (Channel.YAW, _inertia(2))])
def test_a_delivered_force_or_torque_accelerates_by_it_over_the_mass_or_inertia(channel, j):
    # hover: z'' = dU1 / m; roll'' = tau / Ixx (Euler's equation at zero rates)
    a, _ = channel_model(VEHICLE, channel)
    delivered = 0.3  # N or N m
    x_dot = a @ np.array([0.0, 0.0, 0.0, delivered])
    assert x_dot[2] == pytest.approx(delivered / j, rel=1e-12)
    assert x_dot[:2] == pytest.approx([0.0, 0.0])


@pytest.mark.parametrize("channel", CHANNELS)
def test_the_integral_state_integrates_the_output_and_the_output_its_rate(channel):
    a, _ = channel_model(VEHICLE, channel)
    x_dot = a @ np.array([0.0, 2.0, 5.0, 0.0])
    assert x_dot[0] == pytest.approx(2.0) and x_dot[1] == pytest.approx(5.0)


def test_the_delivered_thrust_follows_a_command_with_the_motor_lag():
    a, b = channel_model(VEHICLE, Channel.ALTITUDE)
    # w' = (u - w) / tau: a step command reaches 1 - 1/e of itself after tau
    t = TAU_S
    n = a.shape[0]
    big = np.zeros((n + 1, n + 1))
    big[:n, :n], big[:n, n:] = a, b
    x = scipy.linalg.expm(big * t)[:n, n]  # response to a unit step of u from rest
    assert x[3] == pytest.approx(1.0 - math.exp(-1.0), rel=1e-9)


def test_the_free_response_of_a_lagged_thrust_is_the_analytic_one():
    # w(t) = w0 e^(-t/tau); v = (w0/m) tau (1 - e^(-t/tau)); z = (w0/m) tau (t - v m/w0)
    a, _ = channel_model(VEHICLE, Channel.ALTITUDE)
    w0, t, m = 1.5, 0.12, VEHICLE.mass_kg
    x = scipy.linalg.expm(a * t) @ np.array([0.0, 0.0, 0.0, w0])
    decay = math.exp(-t / TAU_S)
    v = w0 / m * TAU_S * (1.0 - decay)
    z = w0 / m * TAU_S * (t - TAU_S * (1.0 - decay))
    assert x[3] == pytest.approx(w0 * decay, rel=1e-9)
    assert x[2] == pytest.approx(v, rel=1e-9)
    assert x[1] == pytest.approx(z, rel=1e-9)


def test_an_ideal_motor_drops_the_lag_state_and_drives_the_acceleration_directly():
    vehicle = dataclasses.replace(VEHICLE, motor_time_constant_s=0.0)
    a, b = channel_model(vehicle, Channel.ROLL)
    assert a.shape == (3, 3)
    assert b[:, 0] == pytest.approx([0.0, 0.0, 1.0 / _inertia(0)])


def test_every_channel_is_controllable_from_its_input():
    for a, b in hover_models(VEHICLE).values():
        n = a.shape[0]
        ctrb = np.hstack([np.linalg.matrix_power(a, k) @ b for k in range(n)])
        assert np.linalg.matrix_rank(ctrb) == n
