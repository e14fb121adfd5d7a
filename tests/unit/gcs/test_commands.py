"""The ground station's command sequencing, mode names and parameter checks."""

from __future__ import annotations

import math
import struct

import pytest

from gcs.commands import (
    ARDUCOPTER,
    PX4,
    PX4_MODES,
    VEHICLE_MODES,
    CommandRetry,
    ModeTable,
    ParamFileError,
    ParamValueError,
    UnknownModeError,
    WaitCondition,
    check_param_name,
    decode_param_value,
    echo_matches,
    encode_param_value,
    format_param_file,
    parse_param_file,
    parse_param_value,
    px4_custom_mode,
    result_name,
)

ARM = 400  # MAV_CMD_COMPONENT_ARM_DISARM
ACCEPTED, TEMP_REJECTED, DENIED, IN_PROGRESS = 0, 1, 2, 5
REAL32, INT8, UINT16, INT32 = 9, 2, 3, 6


# ------------------------------------------------------------------ retries
def _run_silent(retry: CommandRetry, until_s: float, step_s: float = 0.05) -> list[tuple]:
    """Tick with no ack; (time, confirmation) of every resend."""
    sends = [(0.0, retry.start(0.0))]
    t = 0.0
    while t < until_s and not retry.done:
        t = round(t + step_s, 6)
        c = retry.tick(t)
        if c is not None:
            sends.append((t, c))
    return sends


def test_unanswered_command_is_resent_with_increasing_confirmation_then_times_out():
    retry = CommandRetry(ARM, retries=3, interval_s=1.0)
    sends = _run_silent(retry, 10.0)
    assert [c for _, c in sends] == [0, 1, 2, 3]
    assert [t for t, _ in sends] == pytest.approx([0.0, 1.0, 2.0, 3.0])
    assert retry.done and retry.outcome.timed_out and retry.outcome.name == "TIMEOUT"
    assert retry.outcome.attempts == 4
    assert retry.outcome.elapsed_s == pytest.approx(4.0)


def test_ack_ends_the_command_with_its_result():
    retry = CommandRetry(ARM)
    retry.start(0.0)
    assert retry.tick(0.5) is None
    retry.on_ack(ARM, DENIED, 0.6)
    assert retry.done and retry.outcome.result == DENIED and retry.outcome.name == "DENIED"
    assert not retry.outcome.accepted and retry.outcome.attempts == 1
    assert retry.tick(5.0) is None  # nothing more is sent


def test_ack_for_another_command_is_ignored():
    retry = CommandRetry(ARM)
    retry.start(0.0)
    retry.on_ack(176, ACCEPTED, 0.1)
    assert not retry.done
    assert retry.tick(1.0) == 1


def test_in_progress_stops_resending_and_extends_the_wait():
    retry = CommandRetry(ARM, retries=3, interval_s=1.0, progress_timeout_s=5.0)
    retry.start(0.0)
    retry.on_ack(ARM, IN_PROGRESS, 0.5)
    assert all(retry.tick(t) is None for t in (1.0, 2.0, 3.0, 4.0, 5.4))
    assert not retry.done
    retry.on_ack(ARM, IN_PROGRESS, 5.0)  # a further IN_PROGRESS extends again
    assert retry.tick(9.9) is None and not retry.done
    retry.on_ack(ARM, ACCEPTED, 9.95)
    assert retry.outcome.accepted and retry.outcome.attempts == 1


def test_in_progress_without_final_ack_times_out_after_the_progress_timeout():
    retry = CommandRetry(ARM, progress_timeout_s=2.0)
    retry.start(0.0)
    retry.on_ack(ARM, IN_PROGRESS, 0.2)
    assert retry.tick(2.1) is None and not retry.done
    retry.tick(2.3)
    assert retry.done and retry.outcome.timed_out


def test_late_ack_after_a_resend_is_accepted():
    retry = CommandRetry(ARM)
    retry.start(0.0)
    assert retry.tick(1.0) == 1
    retry.on_ack(ARM, ACCEPTED, 1.2)
    assert retry.outcome.accepted and retry.outcome.attempts == 2


@pytest.mark.parametrize("kwargs", [{"retries": -1}, {"retries": 1.5}, {"interval_s": 0},
                                    {"interval_s": math.nan}, {"progress_timeout_s": -1}])
def test_bad_retry_settings_are_refused(kwargs):
    name = next(iter(kwargs))
    with pytest.raises(ValueError, match=name):
        CommandRetry(ARM, **kwargs)


def test_starting_twice_is_refused():
    retry = CommandRetry(ARM)
    retry.start(0.0)
    with pytest.raises(ValueError, match="already started"):
        retry.start(1.0)


def test_result_names_follow_mav_result():
    assert [result_name(i) for i in range(6)] == [
        "ACCEPTED", "TEMPORARILY_REJECTED", "DENIED", "UNSUPPORTED", "FAILED", "IN_PROGRESS"]
    assert result_name(99) == "RESULT_99"


# ------------------------------------------------------------------ modes
ARDUCOPTER_MODES_BY_NAME = {name: number for number, name in ARDUCOPTER.modes}


@pytest.mark.parametrize("name, number", [("STABILIZE", 0), ("alt_hold", 2), (" Guided ", 4),
                                          ("LAND", 9), ("4", 4)])
def test_mode_names_resolve_to_the_flight_controllers_numbers(name, number):
    assert ARDUCOPTER.number(name) == number


def test_takeoff_is_no_mode_name_and_12_is_no_mode():
    with pytest.raises(UnknownModeError, match="unknown mode 'TAKEOFF'"):
        ARDUCOPTER.number("TAKEOFF")
    assert ARDUCOPTER.name(12) == "MODE_12"


@pytest.mark.parametrize("name", ["HOVER", "ACRO", "SMART_RTL"])
def test_an_unknown_mode_lists_only_the_modes_the_vehicle_flies(name):
    with pytest.raises(UnknownModeError) as exc:
        ARDUCOPTER.number(name)
    assert str(exc.value) == (f"unknown mode {name!r} (this vehicle flies: STABILIZE, "
                              "ALT_HOLD, GUIDED, LAND, AUTO, LOITER, RTL, POSHOLD, "
                              "AUTOTUNE, SYSTEMID)")
    assert ARDUCOPTER.name(ARDUCOPTER_MODES_BY_NAME["ACRO"]) == "ACRO"  # still shown


@pytest.mark.parametrize("name, number", [("AUTO", 3), ("loiter", 5), ("RTL", 6),
                                          ("PosHold", 16)])
def test_the_navigation_modes_have_arducopters_numbers(name, number):
    assert ARDUCOPTER.number(name) == number


def test_the_modes_offered_are_those_the_flight_controller_takes():
    from firmware_py.autopilot_identity import ARDUCOPTER_WIRE_MODES
    from firmware_py.commander_types import FlightMode

    taken = {number: mode.name for number, mode in ARDUCOPTER_WIRE_MODES.items()}
    assert {ARDUCOPTER.number(name): name for name in VEHICLE_MODES} == taken
    assert FlightMode.TAKEOFF not in ARDUCOPTER_WIRE_MODES.values()


def test_mode_numbers_name_back_and_unknown_numbers_are_marked():
    assert ARDUCOPTER.name(2) == "ALT_HOLD"
    assert ARDUCOPTER.name(77) == "MODE_77"
    assert ARDUCOPTER.name(None) is None


def test_mode_table_refuses_duplicate_names():
    with pytest.raises(ValueError, match="duplicate"):
        ModeTable.from_mapping({1: "A", 2: "a"})


# ------------------------------------------------------------------ PX4's modes
def test_px4_names_and_numbers_are_pymavlinks():
    from pymavlink import mavutil

    for name, (main, sub) in PX4_MODES.items():
        assert mavutil.px4_map[name][1:] == (main, sub)
        assert mavutil.interpret_px4_mode(0, px4_custom_mode(main, sub)) == name
        assert PX4.name(px4_custom_mode(main, sub)) == name
    assert set(PX4_MODES) == set(mavutil.px4_map)


@pytest.mark.parametrize("name, main, sub", [
    ("ALTCTL", 2, 0), ("posctl", 3, 0), ("RTL", 4, 5), ("MISSION", 4, 4), ("LAND", 4, 6),
    ("LOITER", 4, 3), ("OFFBOARD", 6, 0), ("STABILIZED", 7, 0),
    # ArduCopter's names for the modes the flight controller flies them as
    ("ALT_HOLD", 2, 0), ("POSHOLD", 3, 0), ("AUTO", 4, 4), ("GUIDED", 4, 3),
    ("STABILIZE", 7, 0)])
def test_px4_mode_names_give_the_main_and_sub_mode_do_set_mode_carries(name, main, sub):
    assert PX4.set_mode_params(PX4.number(name)) == (main, sub)
    assert PX4.number(name) == main << 16 | sub << 24  # as the heartbeat reports it


def test_rtl_on_a_px4_vehicle_is_auto_rtl_never_arducopters_6_offboard():
    assert PX4.set_mode_params(PX4.number("RTL")) == (4, 5)
    assert ARDUCOPTER.set_mode_params(ARDUCOPTER.number("RTL")) == (6, 0)


def test_an_alias_covers_each_px4_mode_the_flight_controller_flies_it_as():
    assert PX4.covers("GUIDED", px4_custom_mode(6)) and PX4.covers("guided", px4_custom_mode(4, 3))
    assert PX4.covers("STABILIZE", px4_custom_mode(1)) and PX4.covers("STABILIZE", 7 << 16)
    assert not PX4.covers("GUIDED", px4_custom_mode(4, 5))
    assert not PX4.covers("NOPE", px4_custom_mode(4, 5)) and not PX4.covers("RTL", None)
    assert PX4.aliases_of("LOITER") == ("GUIDED",) and PX4.aliases_of("ALTCTL") == ("ALT_HOLD",)


def test_px4_modes_the_flight_controller_lacks_are_refused_with_the_list():
    with pytest.raises(UnknownModeError) as exc:
        PX4.number("ACRO")
    assert str(exc.value) == (
        "unknown mode 'ACRO' (this vehicle flies: STABILIZED, ALTCTL, POSCTL, "
        "LOITER, MISSION, RTL, LAND, OFFBOARD; also STABILIZE, ALT_HOLD, POSHOLD, GUIDED, "
        "AUTO)")
    assert PX4.name(px4_custom_mode(5)) == "ACRO"  # still named when reported


def test_the_px4_modes_offered_are_those_the_flight_controllers_px4_personality_takes():
    from firmware_py.autopilot_identity import AutopilotIdentity
    from firmware_py.commander_types import FlightMode

    identity = AutopilotIdentity.named("px4")
    for name in (*PX4.offered, *(a for a, _ in PX4.aliases)):
        main, sub = PX4.set_mode_params(PX4.number(name))
        mode = identity.decode_mode(main, sub)
        assert mode is not None, name
        identity.mode_requested(main, sub)  # as the flight controller does when it accepts
        assert PX4.covers(name, identity.custom_mode(mode)), name  # and reports it so
    assert identity.decode_mode(1, 0) is FlightMode.STABILIZE  # MANUAL: not offered, as
    assert "MANUAL" not in PX4.offered  # the vehicle would report STABILIZED
    for main, sub in ((5, 0), (4, 1), (4, 7), (4, 8), (8, 0)):  # PX4's, refused there
        assert identity.decode_mode(main, sub) is None
        assert PX4.name(px4_custom_mode(main, sub)) not in PX4.offered
    assert identity.decode_mode(4, 2) is FlightMode.TAKEOFF  # asked for with NAV_TAKEOFF


# ------------------------------------------------------------------ parameters
@pytest.mark.parametrize("name", ["", "A" * 17, "ALT P", "ALT-P", "ÄLT"])
def test_bad_parameter_names_are_refused(name):
    with pytest.raises(ParamValueError, match="parameter name"):
        check_param_name(name)


def test_parameter_names_are_upper_cased():
    assert check_param_name("alt_p") == "ALT_P"
    assert check_param_name("A" * 16) == "A" * 16


@pytest.mark.parametrize("text, value", [("4.3", 4.3), ("-1e-3", -1e-3), ("7", 7.0),
                                         ("inf", math.inf)])
def test_parameter_values_parse(text, value):
    assert parse_param_value(text) == value


@pytest.mark.parametrize("text", ["abc", "", "nan", "1,5"])
def test_bad_parameter_values_are_refused(text):
    with pytest.raises(ParamValueError, match="not a number"):
        parse_param_value(text)


@pytest.mark.parametrize("ptype, value", [(INT8, -5), (UINT16, 40000), (INT32, -123456)])
def test_bytewise_integer_encoding_puts_the_bytes_in_the_float(ptype, value):
    wire = encode_param_value(value, ptype, bytewise=True)
    fmt = {INT8: "<b", UINT16: "<H", INT32: "<i"}[ptype]
    raw = struct.pack("<f", wire)
    assert struct.unpack(fmt, raw[:struct.calcsize(fmt)])[0] == value
    assert decode_param_value(wire, ptype, bytewise=True) == value


def test_cast_encoding_sends_integers_as_their_float_value():
    assert encode_param_value(42, INT32, bytewise=False) == 42.0
    assert decode_param_value(42.0, INT32, bytewise=False) == 42


@pytest.mark.parametrize("value", [1.5, 300, -1, math.inf])
def test_values_that_do_not_fit_an_integer_type_are_refused(value):
    with pytest.raises(ParamValueError, match="integer parameter"):
        encode_param_value(value, 1, bytewise=True)  # UINT8


def test_real_values_are_sent_as_float32():
    assert encode_param_value(0.1, REAL32, bytewise=True) == struct.unpack(
        "<f", struct.pack("<f", 0.1))[0]


def test_echo_matches_up_to_float32_rounding_only():
    assert echo_matches(0.1, struct.unpack("<f", struct.pack("<f", 0.1))[0], REAL32)
    assert not echo_matches(4.3, 7.0, REAL32)
    assert echo_matches(3, 3.0, INT32) and not echo_matches(3, 4.0, INT32)
    assert echo_matches(math.inf, math.inf, REAL32)


def test_parameter_file_round_trips_including_infinities():
    params = [("ALT_P", 4.3), ("ATT_I", 9e-6), ("OUT_MAX", math.inf), ("SYSID", 1.0)]
    text = format_param_file(params)
    back = dict(parse_param_file(text))
    assert back.keys() == dict(params).keys()
    for name, value in params:
        assert echo_matches(value, back[name], REAL32)


def test_parameter_file_accepts_comments_commas_and_extra_columns():
    text = "# saved\n\nALT_P 4.3  # tuned\nATT_D,0.013,9\n"
    assert parse_param_file(text) == [("ALT_P", 4.3), ("ATT_D", 0.013)]


@pytest.mark.parametrize("text, match", [("ALT_P\n", "line 1: expected NAME VALUE"),
                                         ("ALT_P 1\nALT_I x\n", "line 2: .*not a number"),
                                         ("ALT_P 1\nalt_p 2\n", "line 2: ALT_P already set"),
                                         ("BAD-NAME 1\n", "line 1: parameter name")])
def test_bad_parameter_file_lines_name_the_line(text, match):
    with pytest.raises(ParamFileError, match=match):
        parse_param_file(text)


# ------------------------------------------------------------------ wait
def _state(on_ground=None, landed_name=None, **kw):
    from gcs.state import TelemetryState

    landed = {True: 1, False: 2}.get(on_ground) if landed_name != "IN_AIR" else 2
    return TelemetryState(landed_state=landed, **kw)


def test_altitude_condition_holds_only_within_the_tolerance():
    cond = WaitCondition(alt_m=5.0, within_m=0.2)
    assert cond.met(_state(altitude_m=4.85))
    assert not cond.met(_state(altitude_m=4.7))
    assert cond.unmet(_state(altitude_m=4.7)) == ["altitude 4.70 m, want 5 +- 0.2 m"]
    assert not cond.met(_state())


def test_landed_condition_uses_the_landed_state_else_disarmed():
    cond = WaitCondition(landed=True)
    assert cond.met(_state(on_ground=True))
    assert not cond.met(_state(on_ground=False, landed_name="IN_AIR", armed=False))
    assert cond.met(_state(armed=False))  # a vehicle without EXTENDED_SYS_STATE


def test_all_parts_of_a_condition_must_hold():
    cond = WaitCondition(armed=False, mode="alt_hold", landed=True)
    assert cond.met(_state(armed=False, mode_name="ALT_HOLD", on_ground=True))
    assert cond.unmet(_state(armed=True, mode_name="LAND", on_ground=True)) == [
        "not disarmed", "mode LAND, want ALT_HOLD"]


def test_a_mode_condition_takes_an_arducopter_name_for_the_px4_mode_it_stands_for():
    altctl, offboard = px4_custom_mode(2), px4_custom_mode(6)
    cond = WaitCondition(mode="alt_hold")
    assert cond.met(_state(modes=PX4, custom_mode=altctl, mode_name="ALTCTL"))
    assert not cond.met(_state(modes=PX4, custom_mode=offboard, mode_name="OFFBOARD"))
    assert WaitCondition(mode="guided").met(
        _state(modes=PX4, custom_mode=offboard, mode_name="OFFBOARD"))


@pytest.mark.parametrize("kwargs, match", [({}, "nothing to wait for"),
                                           ({"alt_m": math.nan}, "alt"),
                                           ({"alt_m": 1.0, "within_m": 0.0}, "within")])
def test_bad_wait_conditions_are_refused(kwargs, match):
    with pytest.raises(ValueError, match=match):
        WaitCondition(**kwargs)
