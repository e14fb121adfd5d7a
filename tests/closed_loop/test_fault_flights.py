"""Faults in closed loop: the real plant and the real flight controller in process, the
faults injected by scenario events, the failure detector watching the FC's view.

Here the flight controller's own response is switched off (FD_FAIL_ACT 0, FD_IMP_DISARM
0: it flies on unchanged): these tests state when the detector sees the failure and what
the physics then does; `test_failure_response.py` flies the same faults with the
response on.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import math

import numpy as np
import pytest

from firmware_py.commander import FailureAction
from firmware_py.failure_detector import DetectorInputs, FailureDetector, FailureKind
from quadbase.scenario import load_scenario, parse_scenario
from quadsitl.cli import main as quadsitl_main
from quadsitl.runner import RunConfig, run_scenario

PERIOD_S = 1 / 250


def _hover_with_fault(fault: str, altitude_m: float = 10.0, t_fault_s: float = 1.0,
                      duration_s: float = 6.0, airframe: str = "report") -> str:
    return f"""
duration_s = {duration_s}
start = "hover"
initial_altitude_m = {altitude_m}
airframe = "{airframe}"
[channels.altitude]
points = [[0.0, {altitude_m}]]
[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = {t_fault_s}
action = "fault"
fault = {fault}
"""


@functools.cache
def _fly(text: str):
    """Fly a scenario; the detector's status, the plant trace after the fault event and
    the plant time of the fault. Trace rows: time, altitude, landed, impact speed, max
    |roll|,|pitch|, |yaw rate|, descent rate."""
    scenario = parse_scenario(text, "fault-study.toml")
    state: dict = {"trace": []}

    def observe(plant, fc, sample):
        if "detector" not in state:
            fc.commander.params = dataclasses.replace(
                fc.commander.params, failure_action=FailureAction.DISABLED, impact_disarms=False)
            state["detector"] = FailureDetector([r.position_frd_m for r in fc.vehicle.rotors])
            state["t0"] = plant.time_s - PERIOD_S  # the scenario's time 0, in plant time
        out = fc.output
        state["detector"].update(DetectorInputs.from_cycle(
            out.time_us, out.armed, fc.attitude, fc.altitude, fc.setpoint, out.mixer,
            (sample.xacc, sample.yacc, sample.zacc)))
        roll, pitch, _ = plant.euler_rad
        state["trace"].append((plant.time_s, plant.altitude_m, plant.landed,
                               plant.impact_speed_m_s, max(abs(roll), abs(pitch)),
                               abs(plant.body_rates_frd_rad_s[2]), plant.velocity_ned_m_s[2]))

    result = run_scenario(scenario, RunConfig(), observe=observe)
    t_fault = state["t0"] + next(ev.t_s for ev in scenario.events if ev.action == "fault")
    trace = np.array([row for row in state["trace"] if row[0] > t_fault])
    return state["detector"].status, trace, t_fault, result


def test_a_motor_out_at_hover_is_detected_within_a_third_of_a_second_naming_the_motor():
    status, _, t_fault, result = _fly(_hover_with_fault(
        '{ kind = "motor", index = 0, efficiency = 0.0 }'))
    d = status.first(FailureKind.MOTOR_FAILURE)
    assert d is not None and d.motor_index == 0
    latency = d.detected_us / 1e6 - t_fault
    assert 0.0 < latency < 0.35
    assert status.detections[0] is d  # seen as a motor failure before anything else
    assert any("fault: injected motor index=0 efficiency=0.0" in e for _, e in result.events)


def test_after_a_motor_out_at_10_m_the_quad_spins_up_falls_and_the_impact_is_seen():
    status, trace, t_fault, _ = _fly(_hover_with_fault(
        '{ kind = "motor", index = 0, efficiency = 0.0 }'))
    landed = trace[trace[:, 2] > 0]
    assert len(landed), "the vehicle should come down"
    t_ground = landed[0, 0] - t_fault
    impact_speed = landed[0, 3]
    # Three rotors cannot hold attitude and heading: it yaws up beyond 300 deg/s and
    # falls (with the flight controller unchanged) in about 2 s from 10 m, hitting the
    # ground at several m/s: free fall from 10 m would take 1.43 s and give 14 m/s.
    assert math.degrees(trace[:, 5].max()) > 300
    assert 1.5 < t_ground < 3.0
    assert 4.0 < impact_speed < 10.0
    impact = status.first(FailureKind.IMPACT)
    assert impact is not None
    assert abs(impact.detected_us / 1e6 - landed[0, 0]) < 0.1


def test_a_half_efficient_motor_is_detected_and_the_quad_holds_its_altitude():
    status, trace, _, _ = _fly(_hover_with_fault(
        '{ kind = "motor", index = 0, efficiency = 0.5 }'))
    assert status.first(FailureKind.MOTOR_FAILURE).motor_index == 0
    assert status.first(FailureKind.IMPACT) is None
    assert np.abs(trace[:, 1] - 10.0).max() < 0.5  # altitude held within 0.5 m
    assert math.degrees(trace[:, 4].max()) < 20  # tilt held


@pytest.mark.slow
@pytest.mark.parametrize("airframe", ["iris", "quad250"])
def test_a_motor_out_is_detected_on_other_airframes(airframe):
    status, trace, t_fault, _ = _fly(_hover_with_fault(
        '{ kind = "motor", index = 2, efficiency = 0.0 }', airframe=airframe))
    d = status.first(FailureKind.MOTOR_FAILURE)
    assert d is not None and d.motor_index == 2
    assert d.detected_us / 1e6 - t_fault < 0.5


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["hover", "report-roll-step", "report-altitude-step-30m",
                                      "report-trajectory", "demo-mission", "gust"])
def test_healthy_flights_raise_no_failure(scenario):
    state: dict = {}

    def observe(plant, fc, sample):
        det = state.setdefault("d", FailureDetector([r.position_frd_m
                                                     for r in fc.vehicle.rotors]))
        out = fc.output
        if fc.attitude is not None and fc.altitude is not None:
            det.update(DetectorInputs.from_cycle(out.time_us, out.armed, fc.attitude,
                                                 fc.altitude, fc.setpoint, out.mixer,
                                                 (sample.xacc, sample.yacc, sample.zacc)))

    run_scenario(scenario, RunConfig(), observe=observe)
    assert state["d"].status.detections == ()


def test_a_gust_from_the_west_pushes_the_vehicle_east_and_it_keeps_its_attitude():
    result = run_scenario("gust", RunConfig())
    c = result.columns
    assert c["east_m"].max() > 3.0 and abs(c["north_m"]).max() < 1.0
    assert np.abs(c["true_roll_deg"]).max() < 5.0
    assert np.abs(c["true_altitude_m"] - 3.0).max() < 0.3


def test_gps_loss_is_seen_by_the_flight_controller_and_it_recovers():
    health = []

    def observe(plant, fc, sample):
        health.append((plant.time_s, fc.intake.health.gps.healthy))

    run_scenario("gps-loss", RunConfig(), observe=observe)
    t0 = health[0][0]  # lost from 2 s to 10 s; the FC's GPS time-out is 2 s
    during = [h for t, h in health if t0 + 4.5 < t < t0 + 9.9]
    after = [h for t, h in health if t > t0 + 11.0]
    assert during and not any(during)
    assert after and all(after)


# Scenario fault events -------------------------------------------------------------

def test_the_shipped_fault_scenarios_load_with_typed_faults():
    kinds = {name: [ev.fault_spec.kind for ev in load_scenario(name).events
                    if ev.action == "fault"] for name in ("motor-failure", "gps-loss", "gust")}
    assert kinds == {"motor-failure": ["motor", "motor"], "gps-loss": ["gps_loss"],
                     "gust": ["gust"]}


def test_a_bad_fault_event_names_the_file_and_the_field():
    with pytest.raises(ValueError, match=r"bad\.toml: events\[1\]\.fault\.efficiency: must be"):
        parse_scenario(_hover_with_fault('{ kind = "motor", index = 0, efficiency = 2 }'),
                       "bad.toml")


def test_a_motor_the_airframe_lacks_is_refused_before_flying():
    scenario = parse_scenario(_hover_with_fault('{ kind = "motor", index = 4 }'), "six.toml")
    with pytest.raises(ValueError, match=r"six\.toml: events\[1\]\.fault\.index: motor 4"):
        run_scenario(scenario, RunConfig())


@pytest.mark.slow
def test_quadsitl_fly_motor_failure_in_process_writes_its_run_folder(tmp_path, capsys):
    out = tmp_path / "mf"
    assert quadsitl_main(["fly", "motor-failure", "--in-process", "--out", str(out)]) == 0
    for name in ("timeseries.csv", "metrics.json", "altitude.png", "attitude.png"):
        assert (out / name).is_file()
    events = [e["event"] for e in json.loads((out / "metrics.json").read_text())["events"]]
    assert events[1:] == ["fault: injected motor index=0 efficiency=0.5",
                          "fault: injected motor index=0 efficiency=0.0"]
    series = np.genfromtxt(out / "timeseries.csv", delimiter=",", names=True)
    # the half rotor saturates and is named: the motor-out law flies on three rotors and
    # lands (a stack without it comes down at ~6.4 m/s by 7.6 s)
    assert series["true_altitude_m"][-1] < 0.05
    assert series["true_climb_m_s"].min() > -3.0


def test_the_driver_hands_fault_events_to_its_sink_and_logs_refusals_and_no_sink():
    from firmware_py.scenario_driver import apply_event

    scenario = parse_scenario(_hover_with_fault('{ kind = "motor", index = 1 }'), "s.toml")
    event = scenario.events[1]

    def refuse(ev):
        raise ValueError("index: motor 1 out of range")

    assert apply_event(None, event, scenario) == "fault: not applied (no link to the plant)"
    assert apply_event(None, event, scenario, refuse) == (
        "fault: refused: index: motor 1 out of range")
    assert apply_event(None, event, scenario, lambda ev: ev.fault_spec.kind) == (
        "fault: injected motor")
