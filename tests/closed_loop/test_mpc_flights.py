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
