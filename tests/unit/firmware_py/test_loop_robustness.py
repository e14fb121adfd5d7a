"""Whatever arrives as HIL_SENSOR, a flying flight controller never raises and never
commands a motor outside [0, 1] (a stranger's datagram, a restarted or broken sender)."""

from __future__ import annotations

import copy
import math

import pytest
from helpers.flying_vehicle import hovering
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from firmware_py.commander import FlightMode, VehicleState
from firmware_py.intake import RESET_BIT
from firmware_py.laws import LawKind
from firmware_py.laws.registry import LAW_FACTORIES
from quadbase.hil_messages import HilSensor

_FLOATS = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=32),
    st.sampled_from([0.0, -9.80665, 1e30, -1e30, math.nan, math.inf, 954.6, 500.0, 15.0]),
)
_TIME_STEPS = st.one_of(
    st.sampled_from([4000, 4000, 4000, 0, -4000, -10**6, 10**7, 10**13]),
    st.integers(-2**63, 2**64),
)
_BITS = st.one_of(st.just(0x1FFF), st.just(0x1FFF | RESET_BIT), st.integers(0, 2**32 - 1))


@st.composite
def _samples(draw):
    """(time step or absolute stamp, 13 fields, fields_updated)."""
    absolute = draw(st.one_of(st.none(), st.sampled_from(
        [1.4e19, 2**64 - 1, 0, -1, math.nan, math.inf, -math.inf, 1.5, 1e300])))
    step = draw(_TIME_STEPS)
    fields = draw(st.lists(_FLOATS, min_size=13, max_size=13))
    keep = draw(st.lists(st.booleans(), min_size=13, max_size=13))
    return absolute, step, fields, keep, draw(_BITS)


_FLIGHTS: dict[LawKind, object] = {}
LAWS = [LawKind.PID, *sorted(LAW_FACTORIES)]


def _flight(law: LawKind):
    """One hover per law and test session (copied per example): the law switched to
    in flight and flown for 2 s."""
    if law not in _FLIGHTS:
        f = hovering(3.0)
        if law is not LawKind.PID:
            assert f.fc.laws.select(law, flying=True) == ""
            f.run(2.0)
            assert f.fc.laws.kind is law and abs(f.altitude_m - 3.0) < 0.5
        _FLIGHTS[law] = f
    return _FLIGHTS[law]


@pytest.mark.parametrize("law", LAWS, ids=[k.name.lower() for k in LAWS])
@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sequence=st.lists(_samples(), min_size=1, max_size=60))
def test_any_sensor_sequence_keeps_the_motors_finite_and_in_range(law, sequence):
    f = copy.deepcopy(_flight(law))
    fc = f.fc
    assert fc.status.armed and fc.output.armed
    t = f.loop.sample_time_us()
    base = HilSensor(t, 0.0, 0.0, -9.80665, 0.0, 0.0, 0.0, 0.216, 0.0, 0.429, 954.6, 0.0,
                     500.0, 15.0, 0x1FFF)
    for absolute, step, fields, keep, bits in sequence:
        t = absolute if absolute is not None else t + step
        values = [v if k else b for v, k, b in zip(fields, keep, base[1:14], strict=True)]
        out = fc.handle_sensor(HilSensor(t, *values, bits))
        assert len(out.commands) == 4
        for c in out.commands:
            assert isinstance(c, float) and math.isfinite(c) and 0.0 <= c <= 1.0, out
        t = int(t) if isinstance(t, float) and math.isfinite(t) else (
            base.time_usec if isinstance(t, float) else t)


@pytest.mark.parametrize("stray", [1, 30], ids=["one stamp", "a new time base and back"])
def test_far_ahead_time_stamps_do_not_stop_the_control_loop(stray):
    """A stranger's HIL_SENSOR at time 1.4e19 us (the fuzzer's find): one is skipped;
    enough of them are a new time base, and the plant's own stamps after them another;
    the commander re-anchors each time and the vehicle hovers on."""
    f = hovering(3.0)
    sent = [0]

    def stranger(msg):
        sent[0] += 1
        return msg._replace(time_usec=14_000_000_000_000_000_000 + sent[0] * 4000) if (
            sent[0] <= stray) else msg

    f.fault = stranger
    lowest = f.run(4.0)
    c = f.fc.commander
    # A new time base restarts the horizontal estimate's history: LOITER may fall back to
    # ALT_HOLD meanwhile (the position modes' GPS-loss answer); either way it flies on.
    assert c.state is VehicleState.FLYING and c.mode in (FlightMode.LOITER,
                                                          FlightMode.ALT_HOLD)
    assert lowest > 2.7 and abs(f.altitude_m - 3.0) < 0.2
    now_us = f.loop.sample_time_us() - 4000  # the last sample's: the plant's time again
    assert f.fc.output.time_us == now_us and 0 <= now_us - f.fc.status.time_us < 5 * 4000
