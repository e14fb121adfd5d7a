"""The AUTOTUNE core's safety and bookkeeping (pure: fed synthetic estimates)."""

from __future__ import annotations

import math

import pytest

from firmware_py.autotune import AutotuneCore, AutotuneParams
from firmware_py.commander_types import FlightMode, Severity
from firmware_py.control import GAIN_SETS
from firmware_py.params import ParamTable

DT = 0.004
DEFAULT = GAIN_SETS["default"]


def _hover(core: AutotuneCore, seconds: float, roll_rad: float = 0.0, alt_m: float = 5.0):
    steps = []
    for _ in range(round(seconds / DT)):
        steps.append(core.update(DT, (roll_rad, 0.0, 0.0), (0.0, 0.0, 0.0), alt_m, 0.0,
                                 (0.0, 0.0, 0.0, 0.0)))
    return steps


def test_autotune_is_arducopters_mode_15_with_its_parameters():
    assert FlightMode.AUTOTUNE == 15 and FlightMode.parse("AUTOTUNE") is FlightMode.AUTOTUNE
    names = set(ParamTable({"autotune": AutotuneParams()}).names())
    assert {"AUTOTUNE_AXES", "AUTOTUNE_AGGR"} <= names


def test_arducopters_yaw_d_bit_is_refused_with_the_bits_it_has():
    with pytest.raises(ValueError, match="1 roll, 2 pitch, 4 yaw, 16 collective"):
        AutotuneParams(axes=8)


def test_the_first_twitch_steps_the_set_point_by_the_twitch_size():
    core = AutotuneCore(AutotuneParams(axes=1))
    core.start(DEFAULT, 5.0, 0.0, DT)
    rolls = [abs(s.setpoint.roll_rad) for s in _hover(core, 1.0)]
    assert max(rolls) == pytest.approx(math.radians(10.0))
    assert all(s.setpoint.altitude_m == 5.0 for s in _hover(core, 0.1))


@pytest.mark.parametrize("roll_deg, alt_m", [(30.0, 5.0), (0.0, 8.5)])
def test_leaving_the_band_aborts_with_the_start_gains(roll_deg, alt_m):
    core = AutotuneCore()
    core.start(DEFAULT, 5.0, 0.0, DT)
    step = _hover(core, DT, roll_rad=math.radians(roll_deg), alt_m=alt_m)[-1]
    assert step.aborted and step.gains is DEFAULT
    assert step.events[0][0] is Severity.CRITICAL and "band" in step.events[0][1]
    assert not core.active


def test_finish_keeps_only_finished_gains_on_disarm():
    core = AutotuneCore()
    core.start(DEFAULT, 5.0, 0.0, DT)
    core.gains = tuned = GAIN_SETS["report"]  # as if it had changed them
    gains, events = core.finish(keep=True)  # not done: the start's come back
    assert gains is DEFAULT and "restored" in events[0][1]
    core.start(DEFAULT, 5.0, 0.0, DT)
    core.gains, core.done, core.active = tuned, True, False
    gains, events = core.finish(keep=True)
    assert gains is tuned and "saved" in events[0][1]


def test_a_report_gain_set_is_not_tuned():
    core = AutotuneCore()
    events = core.start(GAIN_SETS["report"], 5.0, 0.0, DT)
    assert not core.active and "cascade" in events[0][1]
