"""Motor out through the three processes: `quadsitl fly motor-out` (a rotor stops in a
10 m hover) with the plant and flight-controller processes in lockstep lands every
airframe under control, and flies exactly what the in-process run flies."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_py.onboard_scenario import read_log_csv
from quadsitl import stack_runner
from quadsitl.cli import main as quadsitl_main
from quadsitl.runner import RunConfig, run_scenario

pytestmark = pytest.mark.slow

FAULT_AT_S = 3.0
TOUCHDOWN_M_S = {"quad250": 1.5, "report": 3.0, "iris": 3.0}
"""Issue floors: the vertical speed at touchdown [m/s]."""


@pytest.fixture(scope="module", params=sorted(TOUCHDOWN_M_S))
def stack_run(request, tmp_path_factory):
    airframe = request.param
    folder = tmp_path_factory.mktemp(f"motor-out-{airframe}") / "run"
    assert quadsitl_main(["fly", "motor-out", "--airframe", airframe, "--out", str(folder),
                          "--timeout", "120"]) == 0
    return airframe, read_log_csv(folder / "stack" / stack_runner.FC_LOG)


def _touchdown_speed_m_s(cols: dict) -> float:
    """The true descent rate [m/s] over the last 0.1 s before the vehicle first reaches
    the ground after the fault (the log's truth is HIL_STATE_QUATERNION's)."""
    t, alt = np.asarray(cols["time_s"]), np.asarray(cols["true_altitude_m"])
    after = t > FAULT_AT_S
    down = np.flatnonzero(after & (alt < 0.02))
    assert len(down), "never reached the ground"
    k = down[0]
    before = np.flatnonzero(t <= t[k] - 0.1)[-1]
    return float((alt[before] - alt[k]) / (t[k] - t[before]))


def test_the_stack_lands_a_quad_with_a_dead_rotor_under_control(stack_run):
    airframe, cols = stack_run
    assert _touchdown_speed_m_s(cols) <= TOUCHDOWN_M_S[airframe]  # before: ~7.5 m/s
    air = np.asarray(cols["true_altitude_m"]) > 0.3
    for axis in ("roll", "pitch"):
        assert np.abs(np.asarray(cols[f"true_{axis}_deg"])[air]).max() < 60.0  # no flip


def test_the_stack_flies_the_motor_out_law_as_the_in_process_run_does(stack_run):
    airframe, cols = stack_run
    local = run_scenario("motor-out", RunConfig(airframe=airframe, truth="hil")).columns
    assert set(cols) == set(local)
    for column, values in local.items():
        np.testing.assert_array_equal(cols[column], values, err_msg=column)
