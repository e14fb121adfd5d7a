"""LQR and LQG flown in process on the report's flights and on the robustness set: the
step figures the issue sets as floors (those of the ``default`` PID) on the report
airframe, and stable flight on every preset, with a wrong mass or inertia, in wind with
turbulence, on the trajectory and on the saturating 30 m step.

The step figures are taken on the estimate each law regulates (as the README's tables
take the PID's on the complementary filter's): the LQR flies on the complementary
filter, the LQG on its own Kalman filter, whose estimate is logged here in place of it.
The true state is checked as well: no overshoot beyond the floor's, no loss of control.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from firmware_py.laws import LawKind
from firmware_py.laws.lqg import LqgLaw
from firmware_py.laws.lqr import LqrLaw
from quadbase.metrics import run_metrics
from quadsitl.runner import RunConfig, run_scenario
from simulator.environment import WindParams

pytestmark = pytest.mark.slow

WIND = WindParams(mean_wind_ned_m_s=(5.0, 0.0, 0.0), turbulence="moderate")
LAWS = ("lqr", "lqg")
ESTIMATE_COLUMNS = ("est_roll_deg", "est_pitch_deg", "est_yaw_deg", "est_altitude_m",
                    "est_climb_m_s")

# scenario: (channel, rise s, overshoot %, settling s), the default PID's floors
FLOORS = {
    "report-altitude-step": ("altitude", None, 1.0, 1.6),
    "report-roll-step": ("roll", 0.15, 5.0, 0.55),
    "report-pitch-step": ("pitch", 0.15, 5.0, 0.55),
    "report-yaw-step": ("yaw", 0.485, 5.0, 0.71),
}


def _fly(law: str, scenario: str, cfg: RunConfig) -> tuple[dict, dict]:
    """Metrics and columns of one flight with ``law`` selected on the ground."""
    built_law: list = []

    def built(plant, fc) -> None:
        declination = fc.estimator.params.attitude.mag_declination_rad
        kind = LawKind.LQR if law == "lqr" else LawKind.LQG

        def factory(vehicle, params):
            made = (LqrLaw(vehicle, params) if law == "lqr"
                    else LqgLaw(vehicle, params, declination_rad=declination))
            built_law.append(made)
            return made

        fc.laws.factories[kind] = factory
        assert fc.laws.select(kind, flying=False) == ""

    estimates: list = []

    def observe(plant, fc, sample) -> None:
        if law == "lqg":
            (roll, pitch, yaw), _, alt, climb = built_law[-1].estimate()
            estimates.append((math.degrees(roll), math.degrees(pitch), math.degrees(yaw),
                              alt, climb))

    result = run_scenario(scenario, cfg, observe=observe, built=built)
    columns = dict(result.columns)
    if law == "lqg":
        own = np.array(estimates)
        for i, name in enumerate(ESTIMATE_COLUMNS):
            columns[name] = own[:, i]
    metrics = run_metrics(columns, sim_time_s=result.sim_time_s,
                          wall_time_s=result.wall_time_s)
    return metrics, columns


def _assert_in_control(columns: dict, tilt_tol_deg: float, alt_tol_m: float,
                       window_s: float = 2.0) -> None:
    """Finite motor commands; the true attitude and altitude near their set-points
    except within ``window_s`` of the start or of a set-point change; never beyond 35
    degrees of tilt."""
    t = columns["time_s"]
    escs = np.array([columns[k] for k in columns if k.startswith("esc_")])
    assert np.all(np.isfinite(escs))
    settled = t >= t[0] + window_s
    for name in ("sp_altitude_m", "sp_roll_deg", "sp_pitch_deg", "sp_yaw_deg"):
        changes = t[1:][np.abs(np.diff(columns[name])) > 1e-9]
        for t_change in changes:
            settled &= ~((t >= t_change) & (t < t_change + window_s))
    for axis in ("roll", "pitch"):
        err = columns[f"true_{axis}_deg"] - columns[f"sp_{axis}_deg"]
        assert np.max(np.abs(columns[f"true_{axis}_deg"])) < 35.0
        assert np.max(np.abs(err[settled])) < tilt_tol_deg, axis
    alt_err = columns["true_altitude_m"] - columns["sp_altitude_m"]
    assert np.max(np.abs(alt_err[settled])) < alt_tol_m


@pytest.mark.parametrize("scenario", sorted(FLOORS))
@pytest.mark.parametrize("law", LAWS)
def test_the_report_steps_meet_the_default_pids_figures(law, scenario):
    channel, rise_s, overshoot_pct, settling_s = FLOORS[scenario]
    metrics, columns = _fly(law, scenario, RunConfig(airframe="report"))
    est, true = metrics["channels"][channel], metrics["channels_true"][channel]
    if rise_s is not None:
        assert est["rise_time_s"] <= rise_s
    assert est["overshoot_pct"] <= overshoot_pct
    assert est["settling_time_s"] <= settling_s
    assert true["overshoot_pct"] <= max(overshoot_pct, 1.5)  # the truth too, near it
    _assert_in_control(columns, tilt_tol_deg=1.5, alt_tol_m=0.2)


ROBUSTNESS = {
    "report-plus": RunConfig(airframe="report-plus"),
    "quad250": RunConfig(airframe="quad250"),
    "iris": RunConfig(airframe="iris"),
    "mass+30%": RunConfig(airframe="report", plant_mass_scale=1.3),
    "inertia-30%": RunConfig(airframe="report", plant_inertia_scale=0.7),
    "inertia+30%": RunConfig(airframe="report", plant_inertia_scale=1.3),
    "wind 5 m/s, turbulence": RunConfig(airframe="report", wind=WIND),
}


@pytest.mark.parametrize("case", sorted(ROBUSTNESS))
@pytest.mark.parametrize("law", LAWS)
def test_the_roll_step_is_flown_in_control_on_the_robustness_set(law, case):
    metrics, columns = _fly(law, "report-roll-step", ROBUSTNESS[case])
    assert metrics["channels_true"]["roll"]["overshoot_pct"] < 15.0
    windy = case.startswith("wind")
    _assert_in_control(columns, tilt_tol_deg=4.0 if windy else 2.0,
                       alt_tol_m=0.5 if windy else 0.3)


@pytest.mark.parametrize("scenario, window_s", [
    ("report-trajectory", 2.0), ("report-altitude-step-30m", 8.0)])  # 30 m take 6-7 s
@pytest.mark.parametrize("law", LAWS)
def test_the_trajectory_and_the_30_m_step_are_flown_in_control(law, scenario, window_s):
    metrics, columns = _fly(law, scenario, RunConfig(airframe="report"))
    assert metrics["channels_true"]["altitude"]["overshoot_pct"] < 10.0
    _assert_in_control(columns, tilt_tol_deg=2.0, alt_tol_m=0.5, window_s=window_s)
