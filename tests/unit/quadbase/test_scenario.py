"""Scenario files: shipped scenarios, set-point schedules, events and file validation."""

from __future__ import annotations

import math
import time

import numpy as np
import pytest

from quadbase.scenario import (
    SETPOINT_CHANNELS,
    Event,
    load_scenario,
    parse_scenario,
    shipped_scenarios,
)

REPORT_SCENARIOS = ["hover", "report-altitude-step", "report-altitude-ramp", "report-roll-step",
                    "report-pitch-step", "report-yaw-step", "report-trajectory",
                    "report-altitude-step-30m"]


def test_every_report_scenario_is_shipped():
    assert set(REPORT_SCENARIOS) <= set(shipped_scenarios())


NAVIGATION_SCENARIOS = ["position-hold", "wind-hold", "goto", "mission-square", "rtl",
                        "sysid"]


@pytest.mark.parametrize("name", [n for n in shipped_scenarios()
                                  if n not in NAVIGATION_SCENARIOS])
def test_shipped_scenario_loads_and_is_consistent(name):
    s = load_scenario(name)
    assert s.name == name
    assert s.input == "setpoint" and s.duration_s > 0 and s.description
    assert not s.navigation  # their runs' columns stay as they were
    assert s.channels and set(s.channels) <= set(SETPOINT_CHANNELS)
    t = np.linspace(0.0, s.duration_s, 2001)
    sp = s.setpoints(t)
    assert np.all(sp["altitude"] >= 0.0)
    assert np.all(np.abs(sp["roll"]) <= 15.0) and np.all(np.abs(sp["pitch"]) <= 15.0)
    assert s.events_between(0.0, s.duration_s)[0].action == "arm"


def test_altitude_step_is_5_m_from_the_ground_at_t0():
    s = load_scenario("report-altitude-step")
    assert s.start == "ground" and s.initial_altitude_m == 0.0
    assert 15.0 <= s.duration_s <= 20.0
    assert s.setpoint(0.0)["altitude"] == 5.0
    assert s.setpoint(s.duration_s)["altitude"] == 5.0


def test_altitude_ramp_has_slope_1_5_m_s_then_holds_5_m():
    s = load_scenario("report-altitude-ramp")
    alt = s.track("altitude")
    assert alt.interp == "linear"
    assert (alt.value(2.0) - alt.value(1.0)) == pytest.approx(1.5, abs=1e-12)
    assert alt.value(0.0) == 0.0
    assert alt.value(5.0 / 1.5) == pytest.approx(5.0)
    assert alt.value(10.0) == 5.0


@pytest.mark.parametrize("axis", ["roll", "pitch"])
def test_tilt_step_is_12_deg_at_1_m_then_back_to_zero(axis):
    s = load_scenario(f"report-{axis}-step")
    assert s.start == "hover" and s.initial_altitude_m == 1.0
    assert s.channels == ("altitude", axis)
    values = [s.setpoint(t)[axis] for t in (1.99, 2.0, 4.99, 5.0)]
    assert values == [0.0, 12.0, 12.0, 0.0]
    assert s.setpoint(3.0)["altitude"] == 1.0


def test_yaw_step_is_12_deg_holding_1_m():
    s = load_scenario("report-yaw-step")
    assert s.setpoint(1.0)["yaw"] == 0.0
    assert s.setpoint(s.duration_s)["yaw"] == 12.0
    assert s.setpoint(s.duration_s)["altitude"] == 1.0


def test_trajectory_changes_each_channel_at_different_times():
    s = load_scenario("report-trajectory")
    assert s.channels == SETPOINT_CHANNELS
    assert 20.0 <= s.duration_s <= 30.0
    first_change = {c: s.track(c).times_s[1] for c in s.channels}
    assert len(set(first_change.values())) == 4
    t = np.linspace(0.0, s.duration_s, 5001)
    sp = s.setpoints(t)
    for axis in ("roll", "pitch"):
        assert 5.0 <= np.max(np.abs(sp[axis])) <= 10.0
        assert sp[axis][-1] == 0.0


def test_30m_step_is_a_30_m_command_from_the_ground():
    s = load_scenario("report-altitude-step-30m")
    assert s.start == "ground" and s.setpoint(0.0)["altitude"] == 30.0


def test_uncommanded_channels_are_neutral():
    s = load_scenario("report-roll-step")
    sp = s.setpoint(3.0)
    assert sp["pitch"] == 0.0 and sp["yaw"] == 0.0
    assert set(sp) == set(SETPOINT_CHANNELS)


@pytest.mark.parametrize("name", ["report-trajectory", "report-altitude-ramp", "hover"])
def test_vectorised_setpoints_match_scalar(name):
    s = load_scenario(name)
    t = np.concatenate([np.linspace(-1.0, s.duration_s + 1.0, 997),
                        [p for tr in s.tracks for p in tr.times_s]])
    vec = s.setpoints(t)
    for k, tk in enumerate(t):
        scalar = s.setpoint(float(tk))
        for channel, value in scalar.items():
            assert vec[channel][k] == pytest.approx(value, abs=1e-12)


def test_setpoint_is_cheap_enough_for_250_hz():
    s = load_scenario("report-trajectory")
    start = time.perf_counter()
    for k in range(2500):
        s.setpoint(k * 0.004)
    per_call = (time.perf_counter() - start) / 2500
    assert per_call < 1e-4


HEADER = 'duration_s = 10.0\n'


def scenario(body: str, header: str = HEADER):
    return parse_scenario(header + body, source="test.toml")


def test_setpoint_columns_use_the_timeseries_names():
    s = load_scenario("report-yaw-step")
    cols = s.setpoint_columns(np.array([0.0, 3.0]))
    assert set(cols) == {"sp_altitude_m", "sp_roll_deg", "sp_pitch_deg", "sp_yaw_deg"}
    assert cols["sp_yaw_deg"].tolist() == [0.0, 12.0]


def test_setpoint_columns_refuse_stick_scenarios():
    s = scenario('input = "sticks"\nmode = "m"\n[channels.throttle]\npoints = [[0.0, 0.5]]\n')
    with pytest.raises(ValueError, match="input"):
        s.setpoint_columns(np.zeros(2))


def test_linear_repeated_time_is_a_jump():
    s = scenario('[channels.altitude]\ninterp = "linear"\n'
                 'points = [[0.0, 0.0], [2.0, 2.0], [2.0, 5.0], [4.0, 1.0]]\n')
    alt = s.track("altitude")
    assert alt.value(1.0) == pytest.approx(1.0)
    assert alt.value(2.0) == 5.0
    assert alt.value(3.0) == pytest.approx(3.0)
    assert alt.values_at(np.array([1.0, 2.0, 3.0])) == pytest.approx([1.0, 5.0, 3.0])


def test_value_before_first_breakpoint_holds_first_value():
    s = scenario('[channels.altitude]\npoints = [[1.0, 3.0]]\n')
    assert s.setpoint(0.0)["altitude"] == 3.0


def test_events_parse_and_fire_once_in_half_open_windows():
    s = scenario('[channels.altitude]\npoints = [[0.0, 1.0]]\n'
                 '[[events]]\nt_s = 0.0\naction = "arm"\n'
                 '[[events]]\nt_s = 1.0\naction = "takeoff"\naltitude_m = 2.5\n'
                 '[[events]]\nt_s = 2.0\naction = "mode"\nname = "althold"\n'
                 '[[events]]\nt_s = 3.0\naction = "fault"\n'
                 '[events.fault]\nkind = "motor"\nindex = 0\nefficiency = 0.5\n'
                 '[[events]]\nt_s = 9.0\naction = "land"\n')
    assert s.events_between(0.0, 1.0) == [Event(0.0, "arm")]
    assert s.events_between(1.0, 2.0) == [Event(1.0, "takeoff", altitude_m=2.5)]
    assert s.events_between(2.0, 2.004)[0].name == "althold"
    assert s.events_between(2.5, 3.5)[0].fault == {"kind": "motor", "index": 0,
                                                   "efficiency": 0.5}
    dt = 0.004
    fired = [e.action for k in range(2500) for e in s.events_between(k * dt, (k + 1) * dt)]
    assert fired == ["arm", "takeoff", "mode", "fault", "land"]


def test_sticks_scenario_loads_with_mode():
    s = scenario('input = "sticks"\nmode = "stabilized"\n'
                 '[channels.throttle]\ninterp = "linear"\npoints = [[0.0, 0.0], [2.0, 0.6]]\n'
                 '[channels.roll]\npoints = [[0.0, 0.0], [3.0, -0.5]]\n')
    assert s.mode == "stabilized"
    assert s.setpoint(1.0) == {"throttle": pytest.approx(0.3), "roll": 0.0, "pitch": 0.0,
                               "yaw": 0.0}
    assert s.setpoint(4.0)["roll"] == -0.5


def test_hover_start_sets_initial_altitude_and_neutral_altitude():
    s = scenario('start = "hover"\ninitial_altitude_m = 3.0\n'
                 '[channels.yaw]\npoints = [[0.0, 10.0]]\n')
    assert s.initial_altitude_m == 3.0
    assert s.setpoint(0.0)["altitude"] == 3.0


def test_load_by_path(tmp_path):
    path = tmp_path / "mine.toml"
    path.write_text(HEADER + '[channels.altitude]\npoints = [[0.0, 1.0]]\n')
    s = load_scenario(path)
    assert s.name == "mine" and s.source == str(path)


def test_unknown_name_lists_shipped_scenarios():
    with pytest.raises(ValueError, match="report-altitude-step"):
        load_scenario("no-such-scenario")


ALT = '[channels.altitude]\npoints = [[0.0, 1.0]]\n'


@pytest.mark.parametrize(("text", "field"), [
    ('duration_s = 0.0\n' + ALT, "duration_s"),
    ('duration_s = -3.0\n' + ALT, "duration_s"),
    (ALT, "duration_s"),
    (HEADER + 'colour = "red"\n' + ALT, "colour"),
    (HEADER + '[channels.throttle]\npoints = [[0.0, 0.5]]\n', "channels.throttle"),
    (HEADER + '[channels.altitude]\npoints = [[0.0, 1.0], [3.0, 2.0], [2.0, 1.0]]\n',
     "channels.altitude.points[2]"),
    (HEADER + '[channels.altitude]\npoints = [[0.0, 1.0], [0.0, 2.0]]\n',
     "channels.altitude.points[1]"),
    (HEADER + '[channels.altitude]\npoints = [[0.0, nan]]\n', "channels.altitude.points[0]"),
    (HEADER + '[channels.altitude]\npoints = [[0.0, inf]]\n', "channels.altitude.points[0]"),
    (HEADER + '[channels.altitude]\npoints = [[0.0, -1.0]]\n', "channels.altitude.points[0]"),
    (HEADER + '[channels.altitude]\npoints = [[12.0, 1.0]]\n', "channels.altitude.points[0]"),
    (HEADER + '[channels.roll]\npoints = [[0.0, 61.0]]\n', "channels.roll.points[0]"),
    (HEADER + '[channels.pitch]\npoints = [[0.0, 0.0], [1.0, -75.0]]\n',
     "channels.pitch.points[1]"),
    (HEADER + '[channels.altitude]\ninterp = "cubic"\npoints = [[0.0, 1.0]]\n',
     "channels.altitude.interp"),
    (HEADER + '[channels.altitude]\npoints = []\n', "channels.altitude.points"),
    (HEADER + '[channels.altitude]\npoints = [[0.0]]\n', "channels.altitude.points[0]"),
    (HEADER + 'input = "joystick"\n' + ALT, "input"),
    (HEADER + 'input = "sticks"\n[channels.throttle]\npoints = [[0.0, 0.5]]\n', "mode"),
    (HEADER + 'input = "sticks"\nmode = "m"\n[channels.throttle]\npoints = [[0.0, 1.5]]\n',
     "channels.throttle.points[0]"),
    (HEADER + 'start = "orbit"\n' + ALT, "start"),
    (HEADER + 'start = "hover"\n' + ALT, "initial_altitude_m"),
    (HEADER + ALT + '[[events]]\nt_s = 1.0\naction = "explode"\n', "events[0].action"),
    (HEADER + ALT + '[[events]]\nt_s = 1.0\naction = "takeoff"\n', "events[0].altitude_m"),
    (HEADER + ALT + '[[events]]\nt_s = 1.0\naction = "mode"\n', "events[0].name"),
    (HEADER + ALT + '[[events]]\nt_s = 1.0\naction = "fault"\nfault = 3\n',
     "events[0].fault"),
    (HEADER + ALT + '[[events]]\nt_s = 10.0\naction = "arm"\n', "events[0].t_s"),
    (HEADER + ALT + '[[events]]\nt_s = 2.0\naction = "arm"\n'
     '[[events]]\nt_s = 1.0\naction = "disarm"\n', "events[1].t_s"),
    (HEADER + ALT + '[[events]]\naction = "arm"\n', "events[0].t_s"),
    (HEADER, "channels"),
])
def test_bad_file_error_names_file_and_field(tmp_path, text, field):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ValueError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "bad.toml" in message
    assert field in message


def test_invalid_toml_names_the_file(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("duration_s = = 3\n")
    with pytest.raises(ValueError, match="broken.toml"):
        load_scenario(path)


def test_missing_file_is_a_value_error(tmp_path):
    with pytest.raises(ValueError, match="not found"):
        load_scenario(tmp_path / "absent.toml")


def test_ramp_slope_matches_report_value_exactly_enough():
    alt = load_scenario("report-altitude-ramp").track("altitude")
    slope = (alt.values[1] - alt.values[0]) / (alt.times_s[1] - alt.times_s[0])
    assert math.isclose(slope, 1.5, rel_tol=1e-12)


def test_measure_at_s_names_the_step_the_metrics_measure():
    s = scenario('[channels.altitude]\npoints = [[0.0, 2.5], [4.0, 5.0]]\nmeasure_at_s = 3.0\n'
                 '[channels.roll]\npoints = [[0.0, 0.0], [2.0, 12.0]]\n')
    assert s.measure_at_s == {"altitude": 3.0}
    assert s.track("roll").measure_at_s is None


@pytest.mark.parametrize(("value", "message"), [
    ("-1.0", "outside"), ("10.0", "outside"), ("5.0", "no set-point change at or after 5"),
    ('"soon"', "measure_at_s"),
])
def test_measure_at_s_without_a_later_change_is_rejected(value, message):
    with pytest.raises(ValueError, match=message):
        scenario(f'[channels.altitude]\npoints = [[0.0, 2.5], [4.0, 5.0]]\n'
                 f'measure_at_s = {value}\n')


def test_demo_mission_measures_its_altitude_step_not_the_take_off():
    s = load_scenario("demo-mission")
    at = s.measure_at_s["altitude"]
    track = s.track("altitude")
    takeoff = [ev.altitude_m for ev in s.events if ev.action == "takeoff"]
    assert track.value(at - 1e-3) == pytest.approx(takeoff[0])  # holding the take-off
    assert track.value(at) == pytest.approx(5.0)  # the 5 m of its description


def test_log_sensors_is_off_unless_the_file_asks_for_it():
    base = 'duration_s = 1.0\n[channels.altitude]\npoints = [[0.0, 1.0]]\n'
    assert not parse_scenario(base).log_sensors
    assert parse_scenario("log_sensors = true\n" + base).log_sensors
    with pytest.raises(ValueError, match="log_sensors: must be true or false"):
        parse_scenario('log_sensors = "yes"\n' + base)


def test_the_sysid_scenario_records_sensors_and_velocity_and_enters_systemid_in_the_air():
    s = load_scenario("sysid")
    assert s.log_sensors and s.navigation  # sensor columns, and the velocity estimate
    assert s.start == "hover" and s.initial_altitude_m >= 5.0
    modes = [ev.name for ev in s.events if ev.action == "mode"]
    assert modes == ["alt_hold", "systemid"]
    entry = [ev.t_s for ev in s.events if ev.name == "systemid"][0]
    assert s.duration_s - entry > 60.0  # the whole 60 s record, then ALT_HOLD
