"""The degraded-rotor flight the laws' closed-loop tests share: the motor-failure
scenario's hover at 10 m with motor 1 at 50 % from 3 s (its complete failure at 6 s left
out), and what a user would check of it."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from functools import cache

import numpy as np

from quadbase.scenario import load_scenario
from quadsitl.runner import RunConfig, RunResult, run_scenario

MOTOR_50_AIRFRAMES = ("report", "quad250", "iris")
CONTROLLED_DESCENT_M_S = 2.0
"""Fastest true descent counted as controlled [m/s] (the impact detector's rate)."""


@cache
def motor_at_half(airframe: str, controller: str,
                  law: Callable | None = None) -> tuple[RunResult, frozenset]:
    """The flight, by the registered law ``controller`` (or, if given, by ``law(vehicle)``
    put in its place), and the failure detector's detections (their kinds)."""
    scenario = load_scenario("motor-failure")
    scenario = replace(scenario, events=scenario.events[:2])
    assert [e.action for e in scenario.events] == ["arm", "fault"]
    kinds: set = set()

    def observe(plant, fc, sample) -> None:
        kinds.update(d.kind for d in fc.failures.detections)

    def built(plant, fc) -> None:
        if law is not None:
            fc.controller = law(fc.vehicle)

    r = run_scenario(scenario, RunConfig(airframe=airframe, controller=controller),
                     observe=observe, built=built)
    return r, frozenset(kinds)


def max_tilt_deg(r: RunResult) -> float:
    """Largest true roll or pitch magnitude of the flight [deg]."""
    c = r.columns
    return float(max(np.max(np.abs(c["true_roll_deg"])), np.max(np.abs(c["true_pitch_deg"]))))


def max_airborne_descent_m_s(r: RunResult) -> float:
    """Fastest true descent while above the ground [m/s]."""
    c = r.columns
    flying = c["true_altitude_m"] > 0.05
    return float(np.max(-c["true_climb_m_s"][flying]))
