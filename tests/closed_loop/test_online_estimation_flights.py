"""Online estimation in flight (`firmware_py.online_estimation`), against the plant's truth.

The true hover thrust is the command at which the plant's rotors carry its weight at the
battery's present voltage (`helpers.hover_truth`), read through the flight controller's
thrust curve; the true thrust over mass is the plant's rotor thrust at full command at
that voltage over its mass. Issue floor: the hover-thrust estimate within 3 % of the
truth 10 s after take-off on every preset and on a vehicle 40 % heavier than the flight
controller was told, and it follows a battery sag.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from helpers.hover_truth import (
    true_hover_command,
    true_hover_thrust,
    true_max_thrust_per_rotor_n,
)

from firmware_py.online_estimation import HoverLearn, RlsHold
from quadbase.metrics import channel_metrics
from quadbase.scenario import parse_scenario
from quadsitl.runner import RunConfig, run_scenario

FLOOR = 0.03

TAKEOFF = parse_scenario("""
name = "online-takeoff"
duration_s = 13.0
start = "ground"
input = "setpoint"
[channels.altitude]
interp = "step"
points = [[0.0, 5.0]]
[[events]]
t_s = 0.0
action = "arm"
""")


class Record:
    """Per cycle: time [s], true height [m], the estimates and their truths."""

    def __init__(self) -> None:
        self.rows: list[tuple[float, ...]] = []

    def __call__(self, plant, fc, sample) -> None:
        online, vehicle = fc.online, fc.vehicle
        theta_true = true_max_thrust_per_rotor_n(plant) / plant.airframe.mass_kg
        self.rows.append((sample.time_usec * 1e-6, -plant.position_ned_m[2],
                          online.hover_thrust,
                          true_hover_thrust(plant, vehicle.thrust_model_factor),
                          online.hover_command, true_hover_command(plant),
                          online.mass_kg, vehicle.max_thrust_per_rotor_n / theta_true,
                          online.max_thrust_per_rotor_n, theta_true * vehicle.mass_kg))

    def at(self, t_s: float, window_s: float = 0.5) -> np.ndarray:
        """Estimates at ``t_s`` and truths averaged over the ``window_s`` before it (the
        true hover thrust moves with the battery's load, cycle by cycle)."""
        a = np.array(self.rows)
        k = int(np.searchsorted(a[:, 0], t_s))
        out = a[k].copy()
        truth = a[(a[:, 0] > t_s - window_s) & (a[:, 0] <= t_s)]
        out[3::2] = truth[:, 3::2].mean(axis=0)
        return out

    def takeoff_s(self) -> float:
        a = np.array(self.rows)
        return float(a[np.argmax(a[:, 1] > 0.1), 0])


def learning(**params):
    """A ``built`` hook: the flight controller learns (MOT_HOVER_LEARN 1) with
    ``params`` (fields of OnlineEstimationParams)."""
    def built(_, fc) -> None:
        fc.online.params = dataclasses.replace(
            fc.online.params, **{"hover_learn": HoverLearn.LEARN, **params})
    return built


def _rel(estimate: float, truth: float) -> float:
    return abs(estimate - truth) / truth


CASES = [("report", 1.0), ("report-plus", 1.0), ("quad250", 1.0), ("iris", 1.0),
         ("report", 1.4)]


@pytest.mark.parametrize("airframe, mass_scale", CASES)
def test_the_hover_thrust_and_the_mass_are_learnt_10_s_after_take_off(airframe, mass_scale):
    record = Record()
    run_scenario(TAKEOFF, RunConfig(airframe=airframe, plant_mass_scale=mass_scale),
                 observe=record, built=learning())
    t = record.takeoff_s() + 10.0
    row = record.at(t)
    h, h_true, c, c_true, m, m_true = row[2:8]
    print(f"{airframe} x{mass_scale} at take-off + 10 s: hover thrust {h:.4f} (true "
          f"{h_true:.4f}, {100 * _rel(h, h_true):.2f} %), command {c:.4f} (true "
          f"{c_true:.4f}), mass {m:.4f} kg (true {m_true:.4f}, thrust held)")
    assert _rel(h, h_true) < FLOOR
    assert _rel(c, c_true) < FLOOR
    assert _rel(m, m_true) < FLOOR


def test_with_the_mass_held_the_thrust_at_full_command_is_learnt():
    record = Record()
    run_scenario(TAKEOFF, RunConfig(airframe="iris"), observe=record,
                 built=learning(rls_hold=RlsHold.MASS))
    thrust, thrust_true = record.at(record.takeoff_s() + 10.0)[8:10]
    print(f"iris thrust at full command per rotor {thrust:.3f} N (true {thrust_true:.3f} N "
          "at the battery's voltage)")
    assert _rel(thrust, thrust_true) < FLOOR


SAG_AT_S = 6.0
SAG = parse_scenario(f"""
name = "online-battery-sag"
duration_s = 12.0
start = "hover"
initial_altitude_m = 5.0
input = "setpoint"
[channels.altitude]
points = [[0.0, 5.0]]
[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = {SAG_AT_S}
action = "fault"
fault = {{ kind = "battery", voltage_drop_v = 1.2 }}
""")


def test_the_hover_thrust_estimate_follows_a_battery_sag():
    record = Record()
    result = run_scenario(SAG, RunConfig(airframe="report"), observe=record,
                          built=learning())
    t0 = record.rows[-1][0] - result.sim_time_s  # sensor time of the scenario's t = 0
    before = record.at(t0 + SAG_AT_S - 0.1)
    after = record.at(t0 + SAG_AT_S + 3.0)
    print(f"hover thrust before the sag {before[2]:.4f} (true {before[3]:.4f}), 3 s after "
          f"{after[2]:.4f} (true {after[3]:.4f}, {100 * _rel(after[2], after[3]):.2f} %)")
    assert after[3] > 1.1 * before[3]  # the sag takes 10 % more thrust to hover
    assert _rel(before[2], before[3]) < FLOOR
    assert _rel(after[2], after[3]) < FLOOR


STEP_AT_S = 12.0
STEP = parse_scenario(f"""
name = "online-altitude-step"
duration_s = 30.0
start = "hover"
initial_altitude_m = 2.0
input = "setpoint"
[channels.altitude]
interp = "step"
points = [[0.0, 2.0], [{STEP_AT_S}, 7.0]]
[[events]]
t_s = 0.0
action = "arm"
""")


def _step(gains: str, use: bool) -> dict:
    result = run_scenario(STEP, RunConfig(airframe="report", plant_mass_scale=1.4,
                                          gains=gains), built=learning(use_hover_estimate=use))
    return channel_metrics(result.columns, ["altitude"], "true", 0.02,
                           {"altitude": STEP_AT_S})["altitude"]


@pytest.mark.parametrize("gains", ["default", "report"])
def test_the_learnt_hover_thrust_improves_a_heavy_vehicles_altitude_step(gains):
    """40 % heavier than configured: the default cascade's integrator runs into its
    limit (a steady sag), the report's single loop overshoots and rings; with
    MPC_USE_HTE the loop flies the weight it learnt."""
    told, learnt = _step(gains, False), _step(gains, True)
    for name, m in (("configured mass", told), ("MPC_USE_HTE 1", learnt)):
        print(f"{gains} gains, {name}: steady-state error {m['steady_state_error']:.3f} m, "
              f"settling (2 %) {m['settling_time_s']:.2f} s, overshoot "
              f"{m['overshoot_pct']:.1f} %")
    assert learnt["steady_state_error"] <= max(told["steady_state_error"], 0.01)
    assert learnt["settling_time_s"] < told["settling_time_s"]
    if gains == "default":
        assert told["steady_state_error"] > 0.03 > 3 * learnt["steady_state_error"]


def test_learning_without_mpc_use_hte_changes_nothing_the_vehicle_does():
    """MOT_HOVER_LEARN 1 (estimates only) flies exactly as the default (learning off)."""
    seen = []

    def observe(_, fc, __):
        seen.append((fc.online.learning, fc.controller.altitude.mass_kg))
    cfg = RunConfig(airframe="report", plant_mass_scale=1.4)
    default = run_scenario(TAKEOFF, cfg)
    learnt = run_scenario(TAKEOFF, cfg, observe=observe, built=learning())
    assert seen[-1][0] and {mass for _, mass in seen} == {0.65}
    assert default.columns.keys() == learnt.columns.keys()
    for name, column in default.columns.items():
        assert np.array_equal(column, learnt.columns[name], equal_nan=True), name
