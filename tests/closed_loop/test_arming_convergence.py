"""The vehicle arms at the end of its warm-up whatever the sensor noise: the attitude
filter's convergence judges its systematic error, not the noise (a magnetometer whose
heading noise exceeds the 2 deg threshold still lets it converge).

Only the warm-up and the arm command are flown (the scenario cut to a few cycles).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from quadbase.scenario import load_scenario
from quadsitl.runner import RunConfig, run_scenario

pytestmark = pytest.mark.slow

REFUSED = "refused"


def _arm(seed: int, noise_scale: float = 1.0):
    """report-altitude-step's warm-up and arm command: (its arm event, armed column)."""
    scenario = dataclasses.replace(load_scenario("report-altitude-step"), duration_s=0.1)
    result = run_scenario(scenario, RunConfig(seed=seed, noise_scale=noise_scale))
    arm = [text for _, text in result.events if text.startswith("arm")]
    return arm, np.asarray(result.columns["armed"])


# seeds whose warm-up ended with "estimator not converged" when the criterion was the
# innovations' mean square (sensor noise counted as error)
@pytest.mark.parametrize("seed", [28, 46, 66, 106])
def test_seeds_refused_by_a_noise_sensitive_criterion_arm(seed):
    arm, armed = _arm(seed)
    assert arm and not any(REFUSED in text for text in arm), arm
    assert armed[-1]


@pytest.mark.parametrize("seed", [1, 2])
def test_three_times_the_sensor_noise_still_arms(seed):
    # x3: the magnetometer's heading noise alone is about 3 deg RMS, over the threshold
    arm, armed = _arm(seed, noise_scale=3.0)
    assert arm and not any(REFUSED in text for text in arm), arm
    assert armed[-1]
