"""Pole placement of the PID cascade and the twitch fit, against analytic plants."""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.autotune_design import (
    AxisGains,
    AxisPlant,
    PlacementError,
    cascade_poles,
    fit_axis,
    place_cascade,
)

ASKED = (-6.0 + 15.0j, -6.0 - 15.0j, -10.0, -0.4)


def _closed_loop_poles(plant: AxisPlant, g: AxisGains) -> np.ndarray:
    """The poles of the cascade written out as a state-space model (motor lag state,
    rate, angle, rate integrator), independent of the polynomial the design uses."""
    k, tau = plant.gain, plant.tau_s
    # x = [a (acceleration), w (rate), y (angle), z (integral of rate error)]
    # r = ka (ysp - y); u = kp (r - w) + ki z - kd w'; w' = k a; z' = r - w
    # tau a' = u - a  ->  a' = (kp (-ka y - w) + ki z - kd k a - a) / tau
    a_row = [(-1.0 - g.kd * k) / tau, -g.kp / tau, -g.kp * g.ka / tau, g.ki / tau]
    a = np.array([a_row, [k, 0, 0, 0], [0, 1, 0, 0], [0, -1, -g.ka, 0]], dtype=float)
    return np.linalg.eigvals(a)


def _same(p: np.ndarray, q) -> bool:
    return np.allclose(np.sort_complex(np.asarray(p)), np.sort_complex(np.asarray(q)),
                       rtol=1e-6, atol=1e-6)


@pytest.mark.parametrize("plant", [AxisPlant(1.0, 0.056), AxisPlant(1.0 / 1.5, 0.086),
                                   AxisPlant(2.0, 0.06)])
def test_placed_gains_give_the_closed_loop_poles_asked(plant):
    g = place_cascade(plant, ASKED)
    assert min(g.kp, g.ki, g.kd, g.ka) >= 0.0
    assert _same(_closed_loop_poles(plant, g), ASKED)
    assert _same(cascade_poles(plant, g), ASKED)


def test_without_d_the_three_slowest_poles_are_placed_and_the_lag_sets_the_fourth():
    plant = AxisPlant(1.0, 0.086)
    g = place_cascade(plant, (-4.0 + 4.5j, -4.0 - 4.5j, -0.4, -20.0), use_d=False)
    assert g.kd == 0.0
    poles = _closed_loop_poles(plant, g)
    fourth = -1.0 / 0.086 - (-4.0 - 4.0 - 0.4)
    assert _same(poles, (-4.0 + 4.5j, -4.0 - 4.5j, -0.4, fourth))


def test_poles_a_slow_motor_cannot_give_are_refused():
    with pytest.raises(PlacementError, match="negative gain"):
        place_cascade(AxisPlant(1.0, 0.2), (-1.0, -1.0, -1.0, -1.0))  # needs kd < 0
    with pytest.raises(PlacementError):
        place_cascade(AxisPlant(1.0, 0.05), (1.0, -1.0, -2.0, -3.0))


def test_the_fit_recovers_gain_and_lag_of_a_lagged_axis():
    dt, gain, tau = 0.004, 0.7, 0.08
    rng = np.random.default_rng(1)
    n = 500
    u = np.where((np.arange(n) // 60) % 2 == 0, 3.0, -2.0)
    alpha = 1.0 - math.exp(-dt / tau)
    a, w = u[0], 0.0  # a twitch starts from a steady command (hover)
    rate = []
    for v in u:
        rate.append(w)
        w += gain * a * dt + 0.05 * dt  # a constant disturbance acceleration
        a += alpha * (v - a)
    rate = np.array(rate) + rng.normal(0.0, 0.002, n)  # gyro noise
    fit = fit_axis(u, rate, dt)
    assert fit.gain == pytest.approx(gain, rel=0.03)
    assert fit.tau_s == pytest.approx(tau, rel=0.1)
    assert fit.explained > 0.99


def test_a_record_without_excitation_is_refused():
    with pytest.raises(ValueError, match="no excitation"):
        fit_axis([1.0] * 50, [0.0] * 50, 0.004)
