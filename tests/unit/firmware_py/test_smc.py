"""Sliding-mode law (firmware_py.laws.smc) on the nominal Newton-Euler model."""

import math
from dataclasses import fields, replace

import pytest

from firmware_py.control import Setpoint
from firmware_py.laws import LawDesignError
from firmware_py.laws.smc import SmcLaw, SmcParams
from firmware_py.mixer import NO_SATURATION, Mixer, SaturationFlags
from firmware_py.vehicle_presets import load_vehicle

DT_S = 0.001
UNIT_SUFFIXES = ("_1_s2", "_rad_s", "_m_s2", "_m_s", "_1_s", "_hz", "_s")


def lag_free(name: str = "report"):
    """The preset's vehicle with rotors that follow at once (the law adds no lead)."""
    return replace(load_vehicle(name), motor_time_constant_s=0.0)


class RigidBody:
    """The Newton-Euler model the law designs with: Euler angles (Z-Y-X), body rates,
    altitude (up); U1 along body -z, torques in body FRD, no lag, no drag."""

    def __init__(self, vehicle, roll=0.0, pitch=0.0, yaw=0.0, rates=(0.0, 0.0, 0.0),
                 altitude=10.0, climb=0.0):
        self.v = vehicle
        self.eta, self.w = [roll, pitch, yaw], list(rates)
        self.h, self.climb = altitude, climb

    def step(self, u, dt):
        (r, p_, _), (p, q, rr) = self.eta, self.w
        ixx, iyy, izz = self.v.inertia_diag_kg_m2
        dw = ((u[1] - (izz - iyy) * q * rr) / ixx, (u[2] - (ixx - izz) * p * rr) / iyy,
              (u[3] - (iyy - ixx) * p * q) / izz)
        deta = (p + math.tan(p_) * (q * math.sin(r) + rr * math.cos(r)),
                q * math.cos(r) - rr * math.sin(r),
                (q * math.sin(r) + rr * math.cos(r)) / math.cos(p_))
        acc = u[0] * math.cos(r) * math.cos(p_) / self.v.mass_kg - self.v.gravity_m_s2
        self.eta = [a + d * dt for a, d in zip(self.eta, deta)]
        self.w = [a + d * dt for a, d in zip(self.w, dw)]
        self.h += self.climb * dt
        self.climb += acc * dt

    def euler_rate(self, axis):
        (r, p_, _), (_, q, rr) = self.eta, self.w
        return (self.w[0] + math.tan(p_) * (q * math.sin(r) + rr * math.cos(r)),
                q * math.cos(r) - rr * math.sin(r),
                (q * math.sin(r) + rr * math.cos(r)) / math.cos(p_))[axis]


def fly(law, body, sp, t_s):
    for _ in range(round(t_s / DT_S)):
        u = law.update(sp, tuple(body.eta), tuple(body.w), body.h, body.climb, DT_S)
        body.step(u, DT_S)
    return body


SURFACE = SmcParams(rp_slope_1_s=4.0, rp_gain_1_s2=40.0, rp_layer_rad_s=0.5, rp_int_1_s=0.0,
                    alt_slope_1_s=2.0, alt_gain_m_s2=8.0, alt_layer_m_s=0.2, alt_int_1_s=0.0,
                    alt_lpf_hz=0.0, rate_lpf_hz=0.0)
"""Surfaces on the unfiltered state, without integral: the textbook law."""


def test_roll_reaches_the_surface_at_the_switching_rate_then_decays_with_its_slope():
    vehicle = lag_free()
    law = SmcLaw(vehicle, SURFACE)
    lam, k, layer = SURFACE.rp_slope_1_s, SURFACE.rp_gain_1_s2, SURFACE.rp_layer_rad_s
    body = RigidBody(vehicle, roll=0.05, rates=(1.5, 0.0, 0.0))
    s0 = 1.5 + lam * 0.05  # outside the layer
    s_hist, e_hist = [], []
    for _ in range(1500):
        u = law.update(Setpoint(altitude_m=10.0), tuple(body.eta), tuple(body.w), body.h,
                       body.climb, DT_S)
        s_hist.append(law.roll.s)
        body.step(u, DT_S)
        e_hist.append(body.eta[0])
    reach_s = next(i for i, s in enumerate(s_hist) if abs(s) < layer) * DT_S
    assert reach_s == pytest.approx((s0 - layer) / k, abs=3 * DT_S)  # s' = -k outside
    # inside the layer s decays with K = k / Phi; then e' = -lambda e on the surface
    i1, i2 = 500, 1000
    assert abs(s_hist[i1]) < 1e-6
    # (the sampled law on this Euler-integrated body: exactly (1 - lambda dt) per step)
    assert e_hist[i2] / e_hist[i1] == pytest.approx((1.0 - lam * DT_S) ** (i2 - i1), rel=1e-6)
    assert (1.0 - lam * DT_S) ** (i2 - i1) == pytest.approx(math.exp(-lam * 0.5), rel=0.01)


def test_inside_the_layer_the_sliding_variable_decays_with_gain_over_width():
    vehicle = lag_free()
    law = SmcLaw(vehicle, SURFACE)
    body = RigidBody(vehicle, roll=0.02)  # s0 = 0.08 rad/s, inside the 0.5 rad/s layer
    s = []
    for _ in range(50):
        u = law.update(Setpoint(altitude_m=10.0), tuple(body.eta), tuple(body.w), body.h,
                       body.climb, DT_S)
        s.append(law.roll.s)
        body.step(u, DT_S)
    big_k = SURFACE.rp_gain_1_s2 / SURFACE.rp_layer_rad_s
    # sampled: s(k+1) = (1 - K dt) s(k), the discrete form of s' = -K s
    assert s[40] / s[10] == pytest.approx((1.0 - big_k * DT_S) ** 30, rel=1e-6)


def test_altitude_surface_gives_exponential_decay_with_tilt_compensation():
    vehicle = lag_free()
    law = SmcLaw(vehicle, SURFACE)
    body = RigidBody(vehicle, altitude=9.8)  # 0.2 m low: inside the linear region
    h = []
    sp = Setpoint(altitude_m=10.0, roll_rad=math.radians(20.0))
    for _ in range(3000):
        u = law.update(sp, tuple(body.eta), tuple(body.w), body.h, body.climb, DT_S)
        body.step(u, DT_S)
        h.append(body.h - 10.0)
    lam = SURFACE.alt_slope_1_s
    assert body.eta[0] == pytest.approx(math.radians(20.0), abs=1e-4)
    assert h[2500] / h[1500] == pytest.approx(math.exp(-lam * 1.0), rel=0.01)


def test_a_rate_set_point_is_tracked_in_climb_and_yaw():
    vehicle = lag_free()
    law = SmcLaw(vehicle)
    body = RigidBody(vehicle)
    sp = Setpoint(altitude_m=None, climb_rate_m_s=-1.0, yaw_rate_rad_s=0.5)
    fly(law, body, sp, 6.0)  # the integral's slow pole (kappa) sets the tail
    assert body.climb == pytest.approx(-1.0, abs=0.01)
    assert body.euler_rate(2) == pytest.approx(0.5, abs=0.01)


def test_direct_throttle_is_passed_through():
    vehicle = load_vehicle("report")
    law = SmcLaw(vehicle)
    u = law.update(Setpoint(throttle=0.4), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5.0, 0.0, 0.004)
    assert u[0] == pytest.approx(0.4 * 4 * vehicle.max_thrust_per_rotor_n)


def test_the_integral_removes_the_offset_of_a_heavier_vehicle():
    told = lag_free()
    law = SmcLaw(told)
    body = RigidBody(replace(told, mass_kg=1.3 * told.mass_kg))
    fly(law, body, Setpoint(altitude_m=10.0), 20.0)
    assert body.h == pytest.approx(10.0, abs=0.005)


def test_the_integral_stops_while_the_mixer_cuts_the_demand():
    law = SmcLaw(lag_free())
    sat = SaturationFlags(roll_upper=True)
    for _ in range(2000):  # roll 0.01 rad too low: a positive torque is asked
        law.update(Setpoint(roll_rad=0.01), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0,
                   DT_S, sat)
    assert law.roll.integral == 0.0


def _torque_for_roll_error(params, e):
    law = SmcLaw(lag_free(), params)
    return law.update(Setpoint(), (e, 0.0, 0.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0.004)[1]


def test_the_boundary_layer_makes_the_switching_term_continuous():
    p = SmcParams(rp_int_1_s=0.0, rate_lpf_hz=0.0)
    lam, k, layer = p.rp_slope_1_s, p.rp_gain_1_s2, p.rp_layer_rad_s
    de = 1e-4
    es = [i * de for i in range(-400, 401)]  # s = lambda e across the whole layer
    u = [_torque_for_roll_error(p, e) for e in es]
    ixx = lag_free().inertia_diag_kg_m2[0]
    slope = ixx * k / layer * lam  # d torque / d e inside the layer
    assert max(abs(b - a) for a, b in zip(u, u[1:])) <= slope * de * 1.001
    sign = replace(p, rp_layer_rad_s=0.0)  # the ideal law: a jump of 2 k at s = 0
    jump = _torque_for_roll_error(sign, -1e-6) - _torque_for_roll_error(sign, 1e-6)
    assert jump == pytest.approx(2.0 * ixx * k, rel=1e-3)


@pytest.mark.parametrize("where", ["roll", "rate", "altitude", "climb", "sp_roll", "sp_alt",
                                   "yaw_rate", "throttle", "dt"])
def test_a_nan_input_never_reaches_the_output(where):
    nan = math.nan
    law = SmcLaw(load_vehicle("report"))
    good = law.update(Setpoint(altitude_m=2.0), (0.01, 0.0, 0.0), (0.1, 0.0, 0.0), 1.9, 0.0,
                      0.004)
    sp = {"sp_roll": Setpoint(altitude_m=2.0, roll_rad=nan),
          "sp_alt": Setpoint(altitude_m=nan),
          "yaw_rate": Setpoint(altitude_m=2.0, yaw_rate_rad_s=nan),
          "throttle": Setpoint(throttle=nan)}.get(where,
                                                                     Setpoint(altitude_m=2.0))
    u = law.update(sp, (nan if where == "roll" else 0.01, 0.0, 0.0),
                   (nan if where == "rate" else 0.1, 0.0, 0.0),
                   nan if where == "altitude" else 1.9, nan if where == "climb" else 0.0,
                   nan if where == "dt" else 0.004)
    assert all(math.isfinite(v) for v in u)
    assert u[0] == pytest.approx(good[0], rel=0.2)
    again = law.update(Setpoint(altitude_m=2.0), (0.01, 0.0, 0.0), (0.1, 0.0, 0.0), 1.9, 0.0,
                       0.004)
    assert all(math.isfinite(v) for v in again)


def test_seed_continues_from_the_other_law_s_output():
    vehicle = load_vehicle("report")
    law = SmcLaw(vehicle)
    other = (7.0, 0.02, -0.01, 0.003)
    law.seed(other)
    state = ((0.09, -0.01, 0.21), (0.05, -0.02, 0.01), 3.98, 0.05)  # near its set-point
    sp = Setpoint(altitude_m=4.0, roll_rad=0.1, yaw_rad=0.2)
    u = law.update(sp, *state, 0.004)
    assert u == pytest.approx(other, rel=1e-9, abs=1e-12)
    nxt = law.update(sp, *state, 0.004)
    assert nxt[0] == pytest.approx(other[0], rel=0.05)


def test_every_field_has_unit_range_and_a_short_parameter_name():
    for f in fields(SmcParams):
        assert {"unit", "doc", "min", "max"} <= set(f.metadata), f.name
        assert f.metadata["min"] <= getattr(SmcParams(), f.name) <= f.metadata["max"]
        stem = next((f.name[: -len(u)] for u in UNIT_SUFFIXES if f.name.endswith(u)), f.name)
        assert len(stem) <= 11, f.name


@pytest.mark.parametrize("name, value", [("rp_slope_1_s", math.nan), ("alt_gain_m_s2", -1.0),
                                         ("yaw_layer_rad_s", 1e6), ("lag_tc_s", math.inf),
                                         ("alt_int_1_s", True)])
def test_a_bad_parameter_is_refused_by_name(name, value):
    with pytest.raises(ValueError, match=name):
        SmcParams(**{name: value})


def test_a_vehicle_that_cannot_roll_is_a_design_error():
    from firmware_py.config import RotorConfig, VehicleConfig
    vehicle = VehicleConfig(mass_kg=1.0, rotors=(RotorConfig((0.0, 0.0, 0.0), 1),) * 4,
                            max_thrust_per_rotor_n=5.0, yaw_moment_per_thrust_m=0.02,
                            inertia_diag_kg_m2=(0.01, 0.01, 0.02))
    with pytest.raises(LawDesignError):
        SmcLaw(vehicle)
    with pytest.raises(LawDesignError):
        SmcLaw(load_vehicle("report"), params={"rp_slope_1_s": 3.0})


def test_while_the_mixer_cuts_yaw_the_collective_leaves_room_for_it():
    """The mixer gives the collective priority over yaw; once it has cut yaw the law
    asks no more collective than lets every rotor give the torques, for yaw_hold_s."""
    vehicle = lag_free()
    mixer, law = Mixer(vehicle), SmcLaw(vehicle)
    sp = Setpoint(altitude_m=10.0, yaw_rad=0.02)  # 5 m low, heading 0.02 rad off
    state = ((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), 5.0, 0.0)
    u = law.update(sp, *state, DT_S)
    cut = mixer.update(*u)
    assert cut.limits.yaw_upper and cut.allocated[3] < 0.5 * u[3]  # full climb, no yaw
    u = law.update(sp, *state, DT_S, cut.limits)
    fit = mixer.update(*u)
    assert not (fit.limits.yaw_upper or fit.limits.yaw_lower)
    assert u[3] > 0.0 and fit.allocated[3] == pytest.approx(u[3])
    assert u[0] < cut.allocated[0]
    assert max(fit.commands) == pytest.approx(1.0)  # the collective yields no more
    for _ in range(round(law.params.yaw_hold_s / DT_S) + 1):
        u = law.update(sp, *state, DT_S, NO_SATURATION)
    assert mixer.update(*u).limits.yaw_upper  # the cap lapses: climb first again
