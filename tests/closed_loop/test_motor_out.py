"""Motor-out flight in closed loop: the real plant and flight controller in process, a
rotor failing completely in a 10 m hover (quadbase/scenarios/motor-out.toml), the
failure detector naming it and the motor-out law (firmware_py.laws.motor_out) flying on
three rotors. Everything is measured on the plant's true state."""

from __future__ import annotations

import functools
import math

import numpy as np
import pytest

from quadsitl.runner import RunConfig, run_scenario

FAULT_AT_S = 3.0


@functools.cache
def _fly(airframe: str, scenario: str = "motor-out"):
    """Rows after the fault: time from the fault [s], true altitude [m], true climb rate
    [m/s], tilt [deg], |body z rate| [rad/s], landed, armed; and the texts (time, text)."""
    state: dict = {"rows": [], "texts": [], "status": None}

    def observe(plant, fc, sample):
        if "t0" not in state:
            state["t0"] = plant.time_s
        t = plant.time_s - state["t0"] - FAULT_AT_S
        if fc.status is not state["status"]:
            state["status"] = fc.status
            state["texts"].extend((t, text) for _, text in fc.status.events)
        roll, pitch, _ = plant.euler_rad
        tilt = math.degrees(math.acos(min(1.0, math.cos(roll) * math.cos(pitch))))
        state["rows"].append((t, plant.altitude_m, -plant.velocity_ned_m_s[2], tilt,
                              abs(plant.body_rates_frd_rad_s[2]), plant.landed,
                              fc.output.armed))

    run_scenario(scenario, RunConfig(airframe=airframe), observe=observe)
    rows = np.array([r for r in state["rows"] if r[0] > 0.0], dtype=float)
    return rows, state["texts"]


def _took_over_s(texts) -> float:
    return next(t for t, text in texts if text.startswith("Motor 1 out: spinning"))


def _touchdown(rows):
    """(time [s], vertical speed just before [m/s], tilt just before [deg])."""
    i = int(np.argmax(rows[:, 5] > 0))
    assert rows[i, 5] > 0, "never landed"
    return rows[i, 0], rows[i - 1, 2], rows[i - 1, 3]


@pytest.mark.parametrize("airframe, max_touchdown_m_s", [
    ("quad250", 1.5), ("report", 3.0), ("iris", 3.0)])
def test_a_quad_with_a_rotor_out_lands_under_control_and_disarms(airframe, max_touchdown_m_s):
    rows, texts = _fly(airframe)
    took_over = _took_over_s(texts)
    assert 0.0 < took_over < 0.1  # the rotor-loss watch names it within a few cycles
    t_down, climb, tilt = _touchdown(rows)
    assert -max_touchdown_m_s <= climb < 0.0  # without the law: ~ -7.5 m/s
    assert tilt < 35.0  # right side up, as it was spinning
    air = rows[(rows[:, 0] > took_over) & (rows[:, 0] < t_down)]
    assert air[:, 3].max() < 60.0  # it never tips over
    assert air[:, 4].max() < 33.0  # within the gyro's range (34.9 rad/s)
    on_ground = rows[rows[:, 0] > t_down + 0.1]
    assert not on_ground[:, 6].any()  # disarmed at touchdown, stays on the ground
    assert np.all(on_ground[:, 5] > 0)
    assert any(text == "Disarmed: motor-out landing" for _, text in texts)


def test_quad250_holds_its_altitude_within_a_metre_for_10_s_then_lands_slowly():
    rows, texts = _fly("quad250")
    took_over = _took_over_s(texts)
    hold = rows[(rows[:, 0] >= took_over) & (rows[:, 0] <= took_over + 10.0)]
    assert np.abs(hold[:, 1] - hold[0, 1]).max() <= 1.0
    assert hold[:, 4].min() < 5.0 and hold[-1, 4] > 15.0  # it spun up and flies spinning
    landing = next(t for t, text in texts if text.startswith("Motor-out: landing"))
    assert landing == pytest.approx(took_over + 10.0, abs=0.05)
    t_down, _, _ = _touchdown(rows)
    assert t_down > landing + 8.0  # ~10 m at 0.7 m/s, not a fall


def test_a_half_efficient_rotor_named_by_the_detector_is_flown_as_out_and_lands():
    # TWR 2: the half rotor saturates and the generic detector names it at ~3.3 s; the law
    # flies on the three others and lands (without it: an impact at ~6.4 m/s at 7.6 s,
    # once the rotor fails completely at 6 s).
    rows, texts = _fly("report", "motor-failure")
    took_over = next(t for t, text in texts if text.startswith("Motor 1 out: spinning"))
    assert 0.2 < took_over < 0.6
    t_down, climb, tilt = _touchdown(rows)
    assert -3.0 <= climb < 0.0 and tilt < 35.0
