"""Every preset airframe with both gain sets takes off and holds through the real
processes: ``python -m quadsitl fly hover --airframe A --gains G`` (the plant and the
flight-controller processes in lockstep), as a user runs it.

The hover scenario starts in the air: the flight controller takes off to the scenario's
initial altitude before its time 0, so the vehicle must be there, armed, at time 0 and
hold the scenario's altitude to its end. Two flights run at a time (each is a lockstep
pair of processes); every run is bounded by ``--timeout`` and the subprocess's own
timeout.
"""

from __future__ import annotations

import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest

from firmware_py.control import GAIN_SETS
from firmware_py.onboard_scenario import read_log_csv
from quadbase.scenario import load_scenario
from simulator.airframe import PRESETS

pytestmark = pytest.mark.slow

SCENARIO = "hover"
AIRFRAMES = sorted(PRESETS)
GAINS = sorted(GAIN_SETS)
TIMEOUT_S = 120  # quadsitl fly --timeout; the subprocess gets 30 s more
START_TOL_M = 0.2  # at the initial altitude within this at time 0
HOLD_TOL_M = 0.15  # and the set-point held within this


def _fly(folder: Path, airframe: str, gains: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "quadsitl", "fly", SCENARIO, "--airframe", airframe,
         "--gains", gains, "--out", str(folder), "--timeout", str(TIMEOUT_S)],
        capture_output=True, text=True, timeout=TIMEOUT_S + 30)


@pytest.fixture(scope="module")
def flights(tmp_path_factory):
    """(airframe, gains) -> (run folder, completed process), two flights at a time."""
    base = tmp_path_factory.mktemp("every-preset")
    keys = [(af, g) for af in AIRFRAMES for g in GAINS]
    with ThreadPoolExecutor(2) as pool:
        runs = list(pool.map(lambda k: _fly(base / f"{k[0]}-{k[1]}", *k), keys))
    return {k: (base / f"{k[0]}-{k[1]}", run) for k, run in zip(keys, runs)}


@pytest.mark.parametrize("airframe", AIRFRAMES)
@pytest.mark.parametrize("gains", GAINS)
def test_it_takes_off_and_holds_through_the_stack(flights, airframe, gains):
    folder, run = flights[airframe, gains]
    said = run.stdout + run.stderr
    assert run.returncode == 0, said
    c = read_log_csv(folder / "timeseries.csv")
    scenario = load_scenario(SCENARIO)
    target = scenario.track("altitude").value(0.0)
    alt = c["true_altitude_m"]
    assert abs(alt[0] - scenario.initial_altitude_m) < START_TOL_M, said
    assert c["armed"].all(), said
    assert np.abs(alt - target).max() < HOLD_TOL_M, said
    assert "Impact" not in said and "Impact" not in (folder / "stack" / "stack.log").read_text()
