"""Stick validation, shaping, MAVLink encodings and the keyboard state machine."""

from __future__ import annotations

import math

import pytest
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.gcs_link import GcsLink
from gcs.sticks import (
    KeyAction,
    StickError,
    StickPositions,
    apply_expo,
    apply_key,
    decode_keys,
    manual_control_axes,
    rc_override_channels,
    shaped,
    validate_sticks,
)


@pytest.mark.parametrize("kwargs, field", [
    ({"throttle": 1.2}, "throttle"), ({"throttle": -0.01}, "throttle"),
    ({"roll": 1.5}, "roll"), ({"pitch": -1.01}, "pitch"), ({"yaw": 2}, "yaw"),
    ({"roll": math.nan}, "roll"), ({"yaw": math.inf}, "yaw"), ({"pitch": "fast"}, "pitch"),
])
def test_out_of_range_or_non_numeric_sticks_are_refused_naming_the_stick(kwargs, field):
    with pytest.raises(StickError, match=rf"^{field}: must be"):
        validate_sticks(**kwargs)


def test_stick_limits_are_inclusive_and_strings_parse():
    s = validate_sticks(throttle="1", roll=-1.0, pitch="1.0", yaw=-1)
    assert (s.throttle, s.roll, s.pitch, s.yaw) == (1.0, -1.0, 1.0, -1.0)


def test_manual_control_scales_pitch_roll_throttle_yaw_to_x_y_z_r():
    assert manual_control_axes(StickPositions(throttle=0.5, roll=0.25, pitch=-0.3, yaw=1.0)) == (
        -300, 250, 500, 1000)


def test_rc_override_is_aetr_with_pitch_reversed_and_the_rest_ignored():
    ch = rc_override_channels(StickPositions(throttle=0.25, roll=0.5, pitch=0.5, yaw=-1.0))
    assert ch[:4] == (1750, 1250, 1250, 1000)
    assert len(ch) == 18 and set(ch[4:]) == {65535}


@pytest.fixture(scope="module")
def fc_link():
    from firmware_py.loop import FlightController
    from quadsitl.vehicles import vehicle_config_for
    from simulator.airframe import get_airframe

    fc = FlightController(vehicle_config_for(get_airframe("report")), "default")
    return fc, GcsLink(fc)


@pytest.mark.parametrize("sticks", [
    StickPositions(throttle=0.7, roll=0.4, pitch=-0.6, yaw=0.2),
    StickPositions(throttle=0.0, roll=-1.0, pitch=1.0, yaw=-1.0),
    StickPositions(throttle=1.0, roll=1.0, pitch=-1.0, yaw=1.0),
])
@pytest.mark.parametrize("encoding", ["MANUAL_CONTROL", "RC_CHANNELS_OVERRIDE"])
def test_the_flight_controller_decodes_the_encoding_to_the_same_sticks(fc_link, sticks,
                                                                      encoding):
    """Round trip through the FC's own message handlers (firmware_py.gcs_link)."""
    fc, link = fc_link
    if encoding == "MANUAL_CONTROL":
        x, y, z, r = manual_control_axes(sticks)
        msg = mavlink.MAVLink_manual_control_message(1, x, y, z, r, 0)
    else:
        msg = mavlink.MAVLink_rc_channels_override_message(1, 1, *rc_override_channels(sticks))
    link.handle(msg, ("127.0.0.1", 14550))
    got = fc.sticks
    assert (got.throttle, got.roll, got.pitch, got.yaw) == pytest.approx(
        (sticks.throttle, sticks.roll, sticks.pitch, sticks.yaw), abs=1e-3)


def test_expo_keeps_the_end_points_and_flattens_the_centre():
    assert apply_expo(1.0, 0.5) == 1.0 and apply_expo(-1.0, 0.5) == -1.0
    assert apply_expo(0.5, 0.0) == 0.5
    assert 0.0 < apply_expo(0.2, 0.5) < 0.2
    assert apply_expo(-0.2, 0.5) == -apply_expo(0.2, 0.5)
    s = shaped(StickPositions(throttle=0.3, roll=0.2), 0.5)
    assert s.throttle == 0.3 and s.roll < 0.2
    with pytest.raises(StickError, match="expo"):
        apply_expo(0.5, 1.5)


def test_keys_step_the_sticks_within_their_limits():
    s = StickPositions()
    for _ in range(30):
        s, action = apply_key(s, "w")
        assert action is None
    assert s.throttle == 1.0
    s, _ = apply_key(s, "s")
    assert s.throttle == pytest.approx(0.95)
    s, _ = apply_key(s, "right")
    s, _ = apply_key(s, "l")
    assert s.roll == pytest.approx(0.2)
    s, _ = apply_key(s, "up")
    assert s.pitch == pytest.approx(0.1)  # forward = nose down
    s, _ = apply_key(s, "a")
    assert s.yaw == pytest.approx(-0.1)
    for _ in range(20):
        s, _ = apply_key(s, "j")
    assert s.roll == -1.0


def test_repeated_presses_return_exactly_to_centre():
    s = StickPositions()
    for key in ("d", "d", "d", "a", "a", "a"):
        s, _ = apply_key(s, key)
    assert s.yaw == 0.0


def test_space_centres_roll_pitch_yaw_but_not_throttle_and_h_sets_mid_throttle():
    s = StickPositions(throttle=0.8, roll=0.5, pitch=-0.4, yaw=0.3)
    s, _ = apply_key(s, " ")
    assert s == StickPositions(throttle=0.8)
    s, _ = apply_key(s, "h")
    assert s.throttle == 0.5


@pytest.mark.parametrize("key, action", [
    ("1", KeyAction("arm")), ("0", KeyAction("disarm")), ("q", KeyAction("quit")),
    ("Q", KeyAction("quit")), ("esc", KeyAction("quit")), ("ctrl-c", KeyAction("quit")),
])
def test_action_keys_leave_the_sticks_alone(key, action):
    s = StickPositions(throttle=0.4, roll=0.1)
    assert apply_key(s, key) == (s, action)


@pytest.mark.parametrize("mode, target", [
    ("STABILIZE", "ALT_HOLD"), ("ALT_HOLD", "STABILIZE"), ("GUIDED", "ALT_HOLD"),
    (None, "ALT_HOLD"),
])
def test_m_toggles_between_the_manual_modes(mode, target):
    assert apply_key(StickPositions(), "m", mode)[1] == KeyAction("mode", target)


def test_unknown_keys_change_nothing():
    s = StickPositions(throttle=0.3)
    assert apply_key(s, "z") == (s, None)
    assert apply_key(s, "f5") == (s, None)


@pytest.mark.parametrize("data, keys", [
    (b"ww", ["w", "w"]), (b"\x1b[A\x1b[D", ["up", "left"]), (b"\x1bOB", ["down"]),
    (b"\x1b", ["esc"]), (b"\x03", ["ctrl-c"]), (b" q", ["space", "q"]),
    (b"\x1b[15~d", ["d"]),  # F5 is dropped, the next key kept
])
def test_terminal_bytes_decode_to_key_names(data, keys):
    assert decode_keys(data) == keys
