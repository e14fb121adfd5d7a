"""LQR with integral action: the design against analytic results, and the law's
behaviour at its edges (set-point modes, saturation, bad input, take-over)."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_py.control import Setpoint
from firmware_py.laws import LawDesignError
from firmware_py.laws.hover_model import CHANNELS, Channel, channel_model
from firmware_py.laws.lqr import LqrLaw, LqrParams, channel_gains, design_gain
from firmware_py.mixer import SaturationFlags
from firmware_py.vehicle_presets import load_vehicle

VEHICLE = load_vehicle("report")
PRESETS = ("report", "report-plus", "quad250", "iris")
DT_S = 0.004
LEVEL = (0.0, 0.0, 0.0)


def test_the_double_integrator_gain_is_the_closed_form_one():
    # x'' = u, J = int q1 x^2 + q2 x'^2 + r u^2: K = (sqrt(q1/r), sqrt(q2/r + 2 sqrt(q1/r)))
    q1, q2, r = 4.0, 0.5, 0.25
    k = design_gain(np.array([[0.0, 1.0], [0.0, 0.0]]), np.array([[0.0], [1.0]]),
                    np.diag([q1, q2]), np.array([[r]]))
    assert k[0] == pytest.approx([math.sqrt(q1 / r), math.sqrt(q2 / r + 2 * math.sqrt(q1 / r))],
                                 rel=1e-9)


@pytest.mark.parametrize("preset", PRESETS)
@pytest.mark.parametrize("channel", CHANNELS)
def test_every_channel_of_every_preset_has_its_closed_loop_poles_in_the_left_half_plane(
        preset, channel):
    vehicle = load_vehicle(preset)
    a, b = channel_model(vehicle, channel)
    k = np.array([channel_gains(vehicle, LqrParams(), channel)])
    assert np.all(np.linalg.eigvals(a - b @ k).real < 0.0)


def test_an_unstabilisable_system_raises_a_design_error():
    # an unstable mode the input cannot reach: no stabilising Riccati solution
    a = np.array([[1.0, 0.0], [0.0, -1.0]])
    b = np.array([[0.0], [1.0]])
    with pytest.raises(LawDesignError):
        design_gain(a, b, np.eye(2), np.array([[1.0]]))


def test_the_same_parameters_give_every_airframe_the_same_accelerations():
    # the input weight is an acceleration: the gains scale with the mass and inertia
    light, heavy = VEHICLE, dataclasses.replace(VEHICLE, mass_kg=2 * VEHICLE.mass_kg)
    g_light = channel_gains(light, LqrParams(), Channel.ALTITUDE)
    g_heavy = channel_gains(heavy, LqrParams(), Channel.ALTITUDE)
    assert g_heavy == pytest.approx(tuple(2 * g for g in g_light[:3]) + (g_light[3],),
                                    rel=1e-6)


@pytest.mark.parametrize("value", [math.nan, math.inf, -1.0, 0.0])
def test_a_bad_weight_is_refused_naming_the_field(value):
    with pytest.raises(ValueError, match="roll_rad"):
        LqrParams(roll_rad=value)


def test_at_rest_on_the_set_point_the_output_is_the_hover_thrust():
    law = LqrLaw(VEHICLE)
    u = law.update(Setpoint(altitude_m=2.0), LEVEL, LEVEL, 2.0, 0.0, DT_S)
    assert u == pytest.approx((VEHICLE.hover_thrust_n, 0.0, 0.0, 0.0), abs=1e-12)


def test_tilt_is_compensated_like_the_pid_does():
    law = LqrLaw(VEHICLE)
    roll = math.radians(20.0)
    sp = Setpoint(altitude_m=2.0, roll_rad=roll)
    u1 = law.update(sp, (roll, 0.0, 0.0), LEVEL, 2.0, 0.0, DT_S)[0]
    assert u1 == pytest.approx(VEHICLE.hover_thrust_n / math.cos(roll))


@pytest.mark.parametrize("euler, rates, alt, climb", [
    ((math.nan, 0.0, 0.0), LEVEL, 1.0, 0.0), (LEVEL, (0.0, math.inf, 0.0), 1.0, 0.0),
    (LEVEL, LEVEL, math.nan, 0.0), (LEVEL, LEVEL, 1.0, -math.inf)])
def test_a_non_finite_estimate_gives_a_finite_output(euler, rates, alt, climb):
    law = LqrLaw(VEHICLE)
    u = law.update(Setpoint(altitude_m=1.0), euler, rates, alt, climb, DT_S)
    assert all(math.isfinite(v) for v in u)
    u_next = law.update(Setpoint(altitude_m=1.0), LEVEL, LEVEL, 1.0, 0.0, DT_S)
    assert u_next == pytest.approx((VEHICLE.hover_thrust_n, 0.0, 0.0, 0.0))


def test_a_non_finite_set_point_gives_a_finite_output():
    law = LqrLaw(VEHICLE)
    u = law.update(Setpoint(altitude_m=math.nan, roll_rad=math.inf), LEVEL, LEVEL, 1.0,
                   0.0, DT_S)
    assert all(math.isfinite(v) for v in u)


def test_the_yaw_error_is_wrapped():
    # heading 179 deg, set-point -179 deg: 2 degrees to the right, not 358 to the left
    law = LqrLaw(VEHICLE)
    sp = Setpoint(altitude_m=1.0, yaw_rad=math.radians(-179.0))
    u4 = law.update(sp, (0.0, 0.0, math.radians(179.0)), LEVEL, 1.0, 0.0, DT_S)[3]
    k_e = law.gains[Channel.YAW][1]
    assert u4 == pytest.approx(k_e * math.radians(2.0), rel=1e-6)


def test_a_climb_rate_set_point_climbs_and_direct_throttle_is_the_throttle():
    law = LqrLaw(VEHICLE)
    climb = Setpoint(altitude_m=None, climb_rate_m_s=1.0)
    u1 = law.update(climb, LEVEL, LEVEL, 1.0, 0.0, DT_S)[0]
    assert u1 > VEHICLE.hover_thrust_n
    full = VEHICLE.max_thrust_per_rotor_n * len(VEHICLE.rotors)
    u1 = law.update(Setpoint(throttle=0.4), LEVEL, LEVEL, 1.0, 0.0, DT_S)[0]
    assert u1 == pytest.approx(0.4 * full)


def test_a_yaw_rate_set_point_turns_the_vehicle_the_way_asked():
    law = LqrLaw(VEHICLE)
    sp = Setpoint(altitude_m=1.0, yaw_rate_rad_s=0.5)
    assert law.update(sp, LEVEL, LEVEL, 1.0, 0.0, DT_S)[3] > 0.0
    # turning at the rate asked: nothing more to do than the integral and the lag
    sp = Setpoint(altitude_m=1.0, yaw_rate_rad_s=-0.5)
    assert law.update(sp, LEVEL, LEVEL, 1.0, 0.0, DT_S)[3] < 0.0


def _integral_after(limits, steps: int = 200) -> float:
    law = LqrLaw(VEHICLE)
    sp = Setpoint(altitude_m=1.0, roll_rad=0.01)  # within the integrator's band
    for _ in range(steps):
        law.update(sp, LEVEL, LEVEL, 1.0, 0.0, DT_S, limits)
    return law._axes[1].integral


def test_the_integrator_does_not_wind_up_against_a_saturated_axis():
    free = _integral_after(None)
    assert free > 0.0  # a positive roll error left: the integral pushes positive torque
    assert _integral_after(SaturationFlags(roll_upper=True)) == 0.0
    assert _integral_after(SaturationFlags(roll_lower=True)) == pytest.approx(free)


def test_a_seeded_law_continues_from_the_output_it_takes_over():
    law = LqrLaw(VEHICLE)
    u_other = (7.1, 0.02, -0.015, 0.004)
    law.seed(u_other)
    sp = Setpoint(altitude_m=1.3, roll_rad=0.05)
    u = law.update(sp, (0.02, -0.01, 0.1), (0.1, 0.0, -0.05), 1.0, 0.2, DT_S)
    assert u == pytest.approx(u_other, rel=1e-9)
    u_next = law.update(sp, (0.02, -0.01, 0.1), (0.1, 0.0, -0.05), 1.0, 0.2, DT_S)
    assert u_next == pytest.approx(u_other, rel=0.05, abs=0.01)


def test_a_redesign_for_a_heavier_vehicle_raises_its_gains_and_keeps_the_integrals():
    law = LqrLaw(VEHICLE)
    for _ in range(50):
        law.update(Setpoint(altitude_m=1.0, roll_rad=0.01), LEVEL, LEVEL, 1.0, 0.0, DT_S)
    integral = law._axes[1].integral
    k_alt = law.gains[Channel.ALTITUDE][1]
    law.redesign(dataclasses.replace(VEHICLE, mass_kg=2 * VEHICLE.mass_kg))
    assert law.gains[Channel.ALTITUDE][1] == pytest.approx(2 * k_alt, rel=1e-6)
    assert law._axes[1].integral == integral


def test_a_failed_redesign_keeps_the_design_in_force(monkeypatch):
    law = LqrLaw(VEHICLE)
    gains = dict(law.gains)

    def fail(*args):
        raise LawDesignError("no stabilising solution")

    monkeypatch.setattr("firmware_py.laws.lqr.channel_gains", fail)
    with pytest.raises(LawDesignError):
        law.redesign(params=LqrParams(roll_rad=0.5))
    assert law.gains == gains and law.params == LqrParams()


def test_leaving_direct_throttle_for_an_altitude_hold_does_not_jump():
    # STABILIZE (throttle) at 4 m, then ALT_HOLD at the altitude it is at: hover thrust
    law = LqrLaw(VEHICLE)
    for _ in range(100):
        law.update(Setpoint(throttle=0.5), LEVEL, LEVEL, 4.0, 0.0, DT_S)
    u = law.update(Setpoint(altitude_m=4.0), LEVEL, LEVEL, 4.0, 0.0, DT_S)
    assert u[0] == pytest.approx(VEHICLE.hover_thrust_n, rel=0.02)
