"""Offline autotune (``quadsitl autotune``: pole placement and a closed-loop search) on an
airframe the default gains were not tuned for, against the default gains' figures on the
report airframe (README, "Gain sets") within 20 %."""

from __future__ import annotations

import pytest

from firmware_py.control import GAIN_SETS
from quadsitl.autotune import (
    TARGETS,
    _Flights,
    _search,
    autotune,
    meets,
    min_settling_time_s,
    step_figures,
)
from quadsitl.runner import RunConfig
from simulator.airframe import get_airframe
from tests.helpers.airframes import heavy_sized_airframe, heavy_slow_airframe

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def heavy(tmp_path_factory):
    return heavy_slow_airframe(tmp_path_factory.mktemp("airframe"))


def test_offline_autotune_meets_the_default_figures_where_the_default_gains_miss(heavy):
    result = autotune(heavy, axes=("roll", "pitch", "yaw"), evaluations_per_axis=8)
    for axis in ("roll", "pitch"):
        assert not meets(result.axes[axis].before, axis), result.axes[axis].before
    for axis, res in result.axes.items():
        assert meets(res.after, axis), (axis, res.after)
    assert result.band_violations == 0
    # what it wrote flies the same through RunConfig.params (as fly --params does)
    cfg = RunConfig(airframe=heavy, params=tuple(result.values()))
    assert meets(step_figures(cfg, "roll"), "roll")


def test_the_altitude_settling_target_is_beyond_the_heavy_airframes_thrust(heavy):
    """No controller settles the 5 m step in 1.2 x 1.58 s with thrust-to-weight 1.43:
    full thrust then none enters the 2 % band only after this bound."""
    bound = min_settling_time_s(get_airframe(heavy))
    assert bound > TARGETS["altitude"].bounds()["settling_time_s"]
    # the same bound on the report airframe is below what its default gains reach
    assert min_settling_time_s(get_airframe("report")) < TARGETS["altitude"].settling_time_s


def test_autotune_brings_the_altitude_step_within_the_default_figures_when_thrust_allows(
        tmp_path):
    """Mass +40 %, inertia x1.5, 80 ms motors sized for the weight (thrust-to-weight 2):
    the default gains overshoot the 5 m step beyond 1.2 x 0.9 %; tuned, every altitude
    figure is within 20 % of the default gains' on report."""
    airframe = heavy_sized_airframe(tmp_path)
    assert get_airframe(airframe).thrust_to_weight == pytest.approx(2.0, abs=0.01)
    result = autotune(airframe, axes=("altitude",), evaluations_per_axis=8)
    res = result.axes["altitude"]
    assert not meets(res.before, "altitude"), res.before
    assert meets(res.after, "altitude"), res.after
    assert result.band_violations == 0


def test_the_search_improves_a_detuned_gain_set():
    detuned = {"ROLL_P": 10.0, "ROLL_I": 3.0, "ROLL_D": 0.05, "ROLL_ANG_P": 3.0}
    flights = _Flights(RunConfig(), GAIN_SETS["default"])
    start_cost = flights.cost("roll", detuned)
    best, cost = _search(flights, "roll", detuned, max_evaluations=12)
    assert cost < 0.5 * start_cost
    assert flights.figures("roll", best)[0]["rise_time_s"] < flights.figures(
        "roll", detuned)[0]["rise_time_s"]
