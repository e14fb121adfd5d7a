"""The flight controller's response to a failure, in closed loop: the real plant and the
real flight controller in process, a motor fault injected by a scenario event, the
detector and the commander's response (FD_FAIL_ACT, FD_IMP_DISARM) at their defaults,
with the motor-out law off (MOUT_ENABLED 0: the failure descent of a stack without it;
`test_motor_out.py` flies the motor-out law).

Each flight is also flown with the response off (the unchanged FC of
`test_fault_flights.py`) where the comparison is the point.
"""

from __future__ import annotations

import dataclasses
import functools
import math

import numpy as np
import pytest

from firmware_py.commander import FailureAction, Severity
from firmware_py.failure_detector import FailureKind
from firmware_py.laws.motor_out import MotorOutParams
from quadbase.scenario import parse_scenario
from quadsitl.runner import RunConfig, run_scenario

PERIOD_S = 1 / 250
FAULT_AT_S = 1.0


def _hover_with_motor_fault(efficiency: float, duration_s: float) -> str:
    return f"""
duration_s = {duration_s}
start = "hover"
initial_altitude_m = 10.0
airframe = "report"
[channels.altitude]
points = [[0.0, 10.0]]
[[events]]
t_s = 0.0
action = "arm"
[[events]]
t_s = {FAULT_AT_S}
action = "fault"
fault = {{ kind = "motor", index = 0, efficiency = {efficiency} }}
"""


@dataclasses.dataclass
class Flown:
    """What a flight showed: the plant trace after the fault, the detections, the texts."""

    trace: np.ndarray  # time, altitude, landed, impact speed, tilt, |yaw rate|, armed,
    #                    max motor command
    detections: tuple
    texts: list[tuple[int, str]]
    t_fault_s: float

    def column(self, i: int) -> np.ndarray:
        return self.trace[:, i]

    @property
    def touchdown(self) -> np.ndarray | None:
        """The first row on the ground."""
        rows = self.trace[self.trace[:, 2] > 0]
        return rows[0] if len(rows) else None

    def first_disarmed_s(self) -> float | None:
        rows = self.trace[self.trace[:, 6] == 0]
        return rows[0, 0] if len(rows) else None


@functools.cache
def _fly(efficiency: float, respond: bool, duration_s: float = 6.0) -> Flown:
    scenario = parse_scenario(_hover_with_motor_fault(efficiency, duration_s), "fault.toml")
    state: dict = {"rows": [], "texts": [], "detections": (), "status": None}

    def observe(plant, fc, sample):
        if "t0" not in state:
            state["t0"] = plant.time_s - PERIOD_S  # the scenario's time 0, in plant time
            fc.motor_out_params = MotorOutParams(enabled=False)
            if not respond:
                fc.commander.params = dataclasses.replace(
                    fc.commander.params, failure_action=FailureAction.DISABLED,
                    impact_disarms=False)
        if fc.status is not state["status"]:
            state["status"] = fc.status
            state["texts"].extend((int(s), t) for s, t in fc.status.events)
        if fc.failures.detections:
            state["detections"] = fc.failures.detections  # (cleared again at disarm)
        roll, pitch, _ = plant.euler_rad
        state["rows"].append((plant.time_s, plant.altitude_m, plant.landed,
                              plant.impact_speed_m_s, max(abs(roll), abs(pitch)),
                              abs(plant.body_rates_frd_rad_s[2]), fc.output.armed,
                              max(fc.output.commands)))

    run_scenario(scenario, RunConfig(), observe=observe)
    t_fault = state["t0"] + FAULT_AT_S
    trace = np.array([r for r in state["rows"] if r[0] > t_fault], dtype=float)
    return Flown(trace, state["detections"], state["texts"], t_fault)


def test_a_motor_out_is_detected_within_half_a_second_and_said_naming_the_motor():
    f = _fly(0.0, respond=True)
    d = f.detections[0]
    assert d.kind is FailureKind.MOTOR_FAILURE and d.motor_index == 0
    assert 0.0 < d.detected_us / 1e6 - f.t_fault_s < 0.5
    critical = [t for s, t in f.texts if s == Severity.CRITICAL]
    assert any(t.startswith("Motor 1 failure (") and t.endswith("failure descent")
               for t in critical)


def test_after_a_motor_out_it_disarms_at_the_impact_and_no_motor_runs_on_the_ground():
    f = _fly(0.0, respond=True)
    touchdown = f.touchdown
    assert touchdown is not None
    disarmed_s = f.first_disarmed_s()
    assert disarmed_s is not None and disarmed_s - touchdown[0] < 0.5
    after = f.trace[f.trace[:, 0] >= disarmed_s]
    assert not after[:, 6].any() and after[:, 7].max() == 0.0  # stays off, every motor at 0
    assert any(s == Severity.CRITICAL and t.startswith("Impact (") and t.endswith("disarmed")
               for s, t in f.texts)


def test_without_the_response_the_motors_keep_running_after_the_crash():
    f = _fly(0.0, respond=False)
    touchdown = f.touchdown
    on_ground = f.trace[f.trace[:, 0] > touchdown[0] + 0.5]
    assert on_ground[:, 6].all() and on_ground[:, 7].min() > 0.0
    assert f.detections == () and f.texts == []  # nothing said either


def test_the_response_makes_the_motor_out_crash_no_harder_than_flying_on():
    # A quad-X cannot hold attitude and heading on three rotors; with this PID stack no
    # descent law found (level LAND, yaw given up, the failed rotor left out of the
    # allocation) lands it slower than flying on does: the impact speed stays the same.
    with_response, without = _fly(0.0, respond=True), _fly(0.0, respond=False)
    assert with_response.touchdown[3] < 1.05 * without.touchdown[3]
    assert math.degrees(with_response.column(4)[with_response.trace[:, 2] == 0][-1]) < 30


@pytest.mark.slow
def test_a_half_efficient_motor_is_detected_and_the_vehicle_lands_in_control_and_disarms():
    f = _fly(0.5, respond=True, duration_s=22.0)
    assert f.detections[0].kind is FailureKind.MOTOR_FAILURE
    assert all(d.kind is not FailureKind.IMPACT for d in f.detections)
    touchdown = f.touchdown
    assert touchdown is not None and touchdown[3] < 2.0  # a landing, not a crash
    in_air = f.trace[f.trace[:, 2] == 0]
    assert math.degrees(in_air[:, 4].max()) < 20 and math.degrees(in_air[:, 5].max()) < 150
    descent = in_air[(in_air[:, 1] < 8.0) & (in_air[:, 1] > 2.0)]
    speeds = -np.diff(descent[:, 1]) / np.diff(descent[:, 0])
    assert 0.5 < np.median(speeds) < 1.5  # at about FD_DESC_SPEED (1 m/s)
    assert f.first_disarmed_s() is not None  # landed, then disarmed as LAND does
    assert "Landing detected" in [t for _, t in f.texts]
