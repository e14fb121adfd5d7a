"""The MPC law flown on the real plant through the estimator (default sensor noise,
seed 1): the report's step floors, the saturating 30 m step within its constraints, and
stability across the robustness set.

The flights bound the solver by its iteration cap only (the wall-clock deadline is at
its maximum): a loaded test machine must not change what is measured.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest
from helpers.motor_out import (
    CONTROLLED_DESCENT_M_S,
    max_airborne_descent_m_s,
    max_tilt_deg,
    motor_at_half,
)

from firmware_py.failure_detector import FailureKind
from firmware_py.laws.mpc import MpcLaw, MpcParams
from firmware_py.mixer import NO_SATURATION
from quadbase.metrics import run_metrics
from quadsitl.runner import RunConfig, run_scenario
from simulator.environment import WindParams

pytest.importorskip("osqp")

PARAMS = MpcParams(deadline_s=0.1)
WIND = WindParams(mean_wind_ned_m_s=(5.0, 0.0, 0.0), turbulence="moderate")


@functools.cache
def _fly(scenario: str, airframe: str = "report", mass: float = 1.0, inertia: float = 1.0,
         wind: bool = False):
    laws: list[MpcLaw] = []
    cut = []

    def built(plant, fc):
        laws.append(MpcLaw(fc.vehicle, PARAMS))
        fc.controller = laws[0]

    def observe(plant, fc, sensor):
        mix = fc._last_mix
        if mix is not None:
            cut.append(mix.limits is not NO_SATURATION and mix.limits != NO_SATURATION)

    cfg = RunConfig(airframe=airframe, plant_mass_scale=mass, plant_inertia_scale=inertia,
                    wind=WIND if wind else None)
    result = run_scenario(scenario, cfg, observe=observe, built=built)
    metrics = run_metrics(result.columns, result.scenario.channels,
                          sim_time_s=result.sim_time_s, wall_time_s=result.wall_time_s)
    return result, metrics, laws[0], float(np.mean(cut)) if cut else 0.0


@pytest.mark.parametrize("scenario, channel, rise_s, overshoot_pct, settling_s", [
    ("report-altitude-step", "altitude", None, 1.0, 1.6),
    ("report-roll-step", "roll", 0.15, 5.0, 0.55),
    ("report-pitch-step", "pitch", 0.15, 5.0, 0.55),
    # yaw: at least the default PID's figures (rise 0.485 s, settling 0.71 s, 1.4 %)
    ("report-yaw-step", "yaw", 0.485, 1.4, 0.71),
])
def test_step_floors_on_the_report_airframe(scenario, channel, rise_s, overshoot_pct,
                                            settling_s):
    _, metrics, law, _ = _fly(scenario)
    m = metrics["channels"][channel]
    if rise_s is not None:
        assert m["rise_time_s"] <= rise_s
    assert m["overshoot_pct"] <= overshoot_pct
    assert m["settling_time_s"] is not None and m["settling_time_s"] <= settling_s
    assert metrics["channels_true"][channel]["overshoot_pct"] <= 5.0  # estimate vs truth
    assert law.fallbacks <= 2


def test_saturating_30_m_step_overshoots_less_than_the_pid_within_the_constraints():
    """The default PID overshoots the 30 m step by 0.17 %; the MPC's climb is planned
    within the rotors' thrust and its climb-rate limit, so it stops sooner."""
    result, metrics, law, cut_fraction = _fly("report-altitude-step-30m")
    assert metrics["channels"]["altitude"]["overshoot_pct"] < 0.17
    c = result.columns
    tilt_deg = np.hypot(c["true_roll_deg"], c["true_pitch_deg"])
    assert tilt_deg.max() <= math.degrees(PARAMS.tilt_max_rad)
    assert tilt_deg.max() <= 5.0  # a vertical step stays level while the rotors saturate
    assert c["true_climb_m_s"].max() <= PARAMS.climb_max_m_s * 1.1  # the soft limit
    assert cut_fraction <= 0.05  # the mixer rarely has to cut what the MPC asks
    assert law.fallbacks <= 3


ROBUSTNESS = [
    dict(airframe="quad250"), dict(airframe="iris"), dict(airframe="report-plus"),
    dict(mass=1.3), dict(inertia=0.7), dict(inertia=1.3), dict(wind=True),
]


@pytest.mark.parametrize("case", ROBUSTNESS, ids=lambda c: "-".join(f"{k}{v}" for k, v in
                                                                     c.items()))
def test_stable_across_the_robustness_set(case):
    """A roll step and back while holding 1 m: the step is followed, the altitude held,
    the motors never NaN and the rotors do not chatter."""
    result, metrics, law, _ = _fly("report-roll-step", **case)
    c = result.columns
    esc = np.array([c[f"esc_{i}"] for i in range(4)])
    assert np.all(np.isfinite(esc))
    roll = metrics["channels"]["roll"]
    assert roll["overshoot_pct"] <= 15.0 and roll["settling_time_s"] is not None
    assert np.abs(c["true_altitude_m"] - 1.0).max() <= 0.5
    assert np.mean(np.abs(np.diff(esc, axis=1))) <= 0.05  # mean command step per cycle


def test_a_seeded_mpc_takes_over_from_the_pid_in_hover_without_a_bump():
    swap_s = 4.0
    state: dict = {}

    def observe(plant, fc, sample) -> None:
        t_s = sample.time_usec * 1e-6
        if "law" not in state and t_s >= state.setdefault("t0", t_s) + swap_s:
            law = MpcLaw(fc.vehicle, PARAMS)
            law.seed(fc._last_mix.allocated)  # hover: the PID's demand, delivered as is
            state["law"], fc.controller = law, law

    c = run_scenario("hover", RunConfig(airframe="report"), observe=observe).columns
    assert "law" in state
    t = c["time_s"]
    k = int(np.searchsorted(t, swap_s))
    motors = np.array([c[f"esc_{i}"] for i in range(4)])
    step = np.max(np.abs(np.diff(motors[:, k - 5:k + 5], axis=1)))
    usual_mpc = np.max(np.abs(np.diff(motors[:, k + 100:k + 300], axis=1)))
    assert step <= 1.5 * usual_mpc  # the take-over is no larger than the MPC's own steps
    after = (t > swap_s) & (t < swap_s + 2.0)
    assert np.max(np.abs(c["true_altitude_m"][after] - 2.0)) < 0.1
    assert np.max(np.abs(c["true_roll_deg"][after])) < 1.0
    assert state["law"].fallbacks == 0


def _mpc(vehicle) -> MpcLaw:
    return MpcLaw(vehicle, PARAMS)


@pytest.mark.parametrize("airframe", [
    "report", "quad250",
    pytest.param("iris", marks=pytest.mark.xfail(
        strict=True, reason="the iris's weak rotor gives 0.96 of its hover share: capped "
        "for heading it sinks past the cap's limit, and uncapped the mixer spends yaw "
        "until the vehicle spins up and hits (the SMC also loses yaw control there)")),
])
def test_mpc_flies_on_with_a_motor_at_half_thrust(airframe):
    """A rotor at 50 % gives at most its hover share (report) or less (iris): an X quad
    with a bounded yaw rate cannot hold heading and altitude. The MPC learns the weak
    rotor from its disturbance estimates and caps the collective where yaw stays
    controllable: heading kept, altitude yielded at a controlled descent, never the
    spin-up the mixer's collective-over-yaw priority gives a law that keeps climbing."""
    r, kinds = motor_at_half(airframe, "mpc", _mpc)
    c = r.columns
    assert np.all(np.isfinite(np.array([c[f"esc_{i}"] for i in range(4)])))
    assert FailureKind.LOSS_OF_CONTROL not in kinds
    assert FailureKind.IMPACT not in kinds
    assert max_tilt_deg(r) < 60.0
    assert max_airborne_descent_m_s(r) < CONTROLLED_DESCENT_M_S
    assert np.max(np.abs(c["true_yaw_deg"])) < 90.0  # the heading is held, not given up
    if airframe == "quad250":  # thrust to spare: the altitude is held
        assert np.max(np.abs(c["true_altitude_m"] - 10.0)) < 0.5
