"""Closed-loop flights of the real plant with the flight-controller core in process,
through the estimator with default sensor noise: the numbers the product promises.

Step responses are measured on the flight controller's estimate (``channels``, what it
regulates, as PX4's flight review plots set-point against estimate); the true state
(``channels_true``) differs by the estimator's error, which is bounded separately. Rise
time and overshoot are also asserted on the true state.
"""

from __future__ import annotations

import functools

import numpy as np
import pytest

from quadbase.metrics import run_metrics
from quadsitl.runner import RunConfig, run_scenario


@functools.cache
def _fly(scenario: str, gains: str = "default", airframe: str | None = None,
         mass: float = 1.0, inertia: float = 1.0, physics_rate_hz: float = 250.0):
    overrides = {}
    cfg = RunConfig(gains=gains, airframe=airframe, physics_rate_hz=physics_rate_hz,
                    plant_mass_scale=mass, plant_inertia_scale=inertia,
                    vehicle_overrides=overrides)
    result = run_scenario(scenario, cfg)
    metrics = run_metrics(result.columns, result.scenario.channels,
                          sim_time_s=result.sim_time_s, wall_time_s=result.wall_time_s)
    return result, metrics


def test_default_altitude_step_settles_fast_without_overshoot():
    metrics = _fly("report-altitude-step")[1]
    m = metrics["channels"]["altitude"]
    assert m["settling_time_s"] <= 3.0
    assert m["overshoot_pct"] <= 5.0
    assert m["steady_state_error"] <= 0.02
    assert metrics["channels_true"]["altitude"]["overshoot_pct"] <= 5.0


@pytest.mark.parametrize("scenario, channel", [("report-roll-step", "roll"),
                                               ("report-pitch-step", "pitch")])
def test_default_roll_and_pitch_steps(scenario, channel):
    result, metrics = _fly(scenario)
    m = metrics["channels"][channel]
    assert m["rise_time_s"] <= 0.25
    assert m["overshoot_pct"] <= 10.0
    assert m["settling_time_s"] <= 0.8
    true = metrics["channels_true"][channel]
    assert true["rise_time_s"] <= 0.25
    assert true["overshoot_pct"] <= 10.0
    assert metrics["estimator"]["attitude_rms_deg"] <= 1.5


def test_default_yaw_step():
    metrics = _fly("report-yaw-step")[1]
    m = metrics["channels"]["yaw"]
    assert m["settling_time_s"] <= 2.0
    assert m["overshoot_pct"] <= 10.0
    assert metrics["channels_true"]["yaw"]["overshoot_pct"] <= 10.0


def test_default_ramp_is_tracked_within_30_cm():
    """After lift-off (motors spun up from rest), the 1.5 m/s ramp is followed closely."""
    result, _ = _fly("report-altitude-ramp")
    c = result.columns
    climbing = (c["time_s"] >= 1.0) & (c["sp_altitude_m"] < 5.0)
    error = np.abs(c["sp_altitude_m"] - c["true_altitude_m"])[climbing]
    assert error.max() <= 0.3


def test_estimator_accuracy_in_hover():
    est = _fly("hover")[1]["estimator"]
    assert est["attitude_rms_deg"] <= 0.5
    assert est["altitude_rms_m"] <= 0.1


def test_saturating_30_m_step_does_not_wind_up():
    result, metrics = _fly("report-altitude-step-30m")
    esc = np.column_stack([result.columns[f"esc_{k}"] for k in range(4)])
    assert esc.max() >= 0.999  # the motors did saturate
    assert metrics["channels"]["altitude"]["overshoot_pct"] <= 10.0
    assert metrics["channels_true"]["altitude"]["overshoot_pct"] <= 10.0


def test_report_gains_settle_the_5_m_step_within_10_s():
    metrics = _fly("report-altitude-step", "report")[1]
    assert metrics["channels"]["altitude"]["settling_time_s"] <= 10.0
    assert metrics["channels_true"]["altitude"]["settling_time_s"] <= 10.0


@pytest.mark.slow
@pytest.mark.parametrize("airframe", ["report", "quad250", "iris"])
@pytest.mark.parametrize("mass, inertia", [(1.3, 1.0), (1.0, 1.3), (1.0, 0.7), (1.3, 1.3)])
def test_default_gains_stay_stable_with_mass_and_inertia_errors(airframe, mass, inertia):
    """The controller is told the nominal airframe; the plant is heavier or its inertia
    is off by 30 %: the trajectory scenario still flies and ends up where commanded."""
    result, metrics = _fly("report-trajectory", airframe=airframe, mass=mass, inertia=inertia)
    c = result.columns
    for axis in ("roll", "pitch"):
        assert np.abs(c[f"true_{axis}_deg"]).max() < 25.0
    assert abs(c["true_altitude_m"][-1] - c["sp_altitude_m"][-1]) < 0.3
    assert metrics["channels"]["altitude"]["tracking_rms"] < 1.0


@pytest.mark.slow
@pytest.mark.parametrize("gains", ["default", "report"])
@pytest.mark.parametrize("scenario", ["report-altitude-step", "report-altitude-ramp",
                                      "report-roll-step", "report-pitch-step",
                                      "report-yaw-step", "report-trajectory"])
def test_default_physics_rate_matches_1_khz(scenario, gains):
    """The closed loop runs its physics at 250 Hz: every report scenario stays within
    1 mm and 0.01 degree of the same run at 1 kHz."""
    fast = _fly(scenario, gains)[0].columns
    ref = _fly(scenario, gains, physics_rate_hz=1000.0)[0].columns
    dpos = max(np.abs(fast[k] - ref[k]).max() for k in ("north_m", "east_m", "down_m"))
    dang = max(np.abs(fast[k] - ref[k]).max()
               for k in ("true_roll_deg", "true_pitch_deg", "true_yaw_deg"))
    assert dpos <= 1e-3
    assert dang <= 0.01
