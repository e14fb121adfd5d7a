"""SYSTEMID's core: the chirp sweeps as specified, the amplitude and fades, the doublets,
the all-axes plan, the band watch, and the SID_* parameters' checks."""

from __future__ import annotations

import math
from dataclasses import replace
from types import SimpleNamespace

import numpy as np
import pytest

from firmware_py.build import build_flight_controller
from firmware_py.commander import FlightMode, MavResult, VehicleState
from firmware_py.control import Setpoint
from firmware_py.params import ParamTable
from firmware_py.sysid import (
    SysIdAxis,
    SysIdFlight,
    SysIdParams,
    SysIdPlan,
    SystemIdMode,
    band_violation,
    chirp_frequency_hz,
    chirp_phase_rad,
    doublet,
    fade_gain,
    mixer_scales,
)
from quadsitl.vehicles import vehicle_config_for
from simulator.airframe import get_airframe

F0, F1, T = 0.5, 16.0, 20.0


# Chirp --------------------------------------------------------------------------------
@pytest.mark.parametrize("t_s", [0.0, 5.0, 10.0, 15.0, 20.0])
def test_the_phase_turns_at_the_exponential_sweeps_frequency(t_s):
    """d(phase)/dt / 2 pi = f0 (f1/f0)^(t/T): 0.5 Hz at the start, 16 Hz at the end,
    the geometric mean (2.83 Hz) half way."""
    h = 1e-6
    measured = (chirp_phase_rad(t_s + h, F0, F1, T) - chirp_phase_rad(t_s - h, F0, F1, T)) / (
        2 * h * 2 * math.pi)
    expected = F0 * (F1 / F0) ** (t_s / T)
    assert measured == pytest.approx(expected, rel=1e-6)
    assert chirp_frequency_hz(t_s, F0, F1, T) == pytest.approx(expected)


def test_the_sweep_makes_the_number_of_cycles_the_frequency_integral_gives():
    """Zero crossings of sin(phase) over the sweep: 2 f0 T (k - 1) / ln k, k = f1/f0
    (the integral of the instantaneous frequency), 2 per cycle."""
    t = np.arange(0.0, T, 1e-4)
    s = np.sin([chirp_phase_rad(x, F0, F1, T) for x in t])
    crossings = np.count_nonzero(np.signbit(s[1:]) != np.signbit(s[:-1]))
    k = F1 / F0
    assert crossings == pytest.approx(2 * F0 * T * (k - 1) / math.log(k), abs=2)


def test_equal_start_and_stop_is_a_constant_tone():
    assert chirp_phase_rad(3.0, 2.0, 2.0, 10.0) == pytest.approx(2 * math.pi * 2.0 * 3.0)


def test_each_octave_of_the_sweep_takes_the_same_time():
    """5 octaves from 0.5 to 16 Hz in 20 s: 1 Hz at 4 s, 2 Hz at 8 s, 8 Hz at 16 s."""
    for t_s, f in ((4.0, 1.0), (8.0, 2.0), (16.0, 8.0)):
        assert chirp_frequency_hz(t_s, F0, F1, T) == pytest.approx(f)


# Fades, doublets and the plan -----------------------------------------------------------
def test_the_fade_ramps_in_and_out_linearly():
    assert fade_gain(0.0, 10.0, 2.0, 1.0) == 0.0
    assert fade_gain(1.0, 10.0, 2.0, 1.0) == pytest.approx(0.5)
    assert fade_gain(5.0, 10.0, 2.0, 1.0) == 1.0
    assert fade_gain(9.5, 10.0, 2.0, 1.0) == pytest.approx(0.5)
    assert fade_gain(10.5, 10.0, 2.0, 1.0) == 0.0
    assert fade_gain(0.0, 10.0, 0.0, 0.0) == 1.0


def test_a_doublet_is_one_half_up_one_half_down_then_nothing():
    assert [doublet(t, 0.5) for t in (-0.1, 0.0, 0.49, 0.5, 0.99, 1.0)] == [
        0.0, 1.0, 1.0, -1.0, -1.0, 0.0]


def _samples(plan: SysIdPlan, t0: float, t1: float, dt: float = 0.002):
    t = np.arange(t0, t1, dt)
    inj = [plan.at(x) for x in t]
    return t, np.array([i.angle_rad for i in inj]), np.array([i.mixer for i in inj])


def test_all_axes_excite_roll_pitch_yaw_and_collective_in_turn_each_alone():
    """SID_AXIS 100: four quarters of the record, each with its chirp on one mixer
    channel (roll, pitch, yaw, collective) at SID_MAGNITUDE, its doublet after it."""
    p = SysIdParams()
    plan = SysIdPlan(p)
    seg = p.segment_s
    assert [s.axis for s in plan.segments] == [SysIdAxis.MIXER_ROLL, SysIdAxis.MIXER_PITCH,
                                               SysIdAxis.MIXER_YAW, SysIdAxis.MIXER_THRUST]
    for k, channel in enumerate((1, 2, 3, 0)):
        _, angle, mixer = _samples(plan, k * seg, k * seg + p.chirp_s - 1e-3)
        assert np.abs(mixer[:, channel]).max() == pytest.approx(p.magnitude, rel=1e-3)
        others = [c for c in range(4) if c != channel]
        assert np.abs(mixer[:, others]).max() == 0.0 and np.abs(angle).max() == 0.0


def test_roll_and_pitch_doublets_tilt_the_set_point_yaw_and_collective_push_the_mixer():
    p = SysIdParams()
    plan = SysIdPlan(p)
    mid = p.chirp_s + 0.5 * p.t_doublet_s  # the doublet's first half
    roll, pitch = plan.at(mid), plan.at(p.segment_s + mid)
    yaw, thrust = plan.at(2 * p.segment_s + mid), plan.at(3 * p.segment_s + mid)
    assert roll.angle_rad == (p.doublet_angle_rad, 0.0, 0.0)
    assert pitch.angle_rad == (0.0, p.doublet_angle_rad, 0.0)
    assert yaw.mixer == (0.0, 0.0, 0.0, p.magnitude)
    assert thrust.mixer == (p.magnitude, 0.0, 0.0, 0.0)
    second = plan.at(mid + p.t_doublet_s)
    assert second.angle_rad[0] == -p.doublet_angle_rad


def test_nothing_is_injected_after_the_record():
    plan = SysIdPlan(SysIdParams())
    assert plan.at(60.0).mixer == (0.0,) * 4 and plan.at(-0.1).angle_rad == (0.0,) * 3


def test_an_angle_axis_chirps_the_angle_set_point_in_radians():
    p = SysIdParams(axis=SysIdAxis.INPUT_PITCH, magnitude=0.1, t_rec_s=20.0)
    _, angle, mixer = _samples(SysIdPlan(p), 0.0, p.chirp_s)
    assert np.abs(angle[:, 1]).max() == pytest.approx(0.1, rel=1e-3)
    assert np.abs(mixer).max() == 0.0


def test_the_chirp_fades_in_over_sid_t_fade_in():
    p = SysIdParams(axis=SysIdAxis.MIXER_THRUST, t_fade_in_s=4.0, t_rec_s=30.0)
    t, _, mixer = _samples(SysIdPlan(p), 0.0, 8.0, 0.001)
    first_s = np.abs(mixer[t < 1.0, 0]).max()
    assert first_s <= 0.25 * p.magnitude + 1e-12  # gain t/4 <= 0.25 in the first second
    assert np.abs(mixer[(t > 4.0) & (t < 8.0), 0]).max() == pytest.approx(p.magnitude,
                                                                          rel=1e-2)


def test_mixer_scales_move_each_rotor_by_its_full_thrust_per_unit():
    """A unit roll injection on an x quad: +-T_max on each rotor, so the torque is
    sum |y_i| T_max; collective n T_max; yaw n k T_max."""
    v = vehicle_config_for(get_airframe("iris"))
    t = v.max_thrust_per_rotor_n
    thrust, roll, pitch, yaw = mixer_scales(v)
    assert thrust == pytest.approx(4 * t)
    assert roll == pytest.approx(sum(abs(r.position_frd_m[1]) for r in v.rotors) * t)
    assert pitch == pytest.approx(sum(abs(r.position_frd_m[0]) for r in v.rotors) * t)
    assert yaw == pytest.approx(4 * v.yaw_moment_per_thrust_m * t)


# The band ------------------------------------------------------------------------------
def test_leaving_the_band_stops_the_record_in_that_cycle_and_says_why():
    p = SysIdParams()
    mode = SystemIdMode(p)
    mode.start(1_000_000, 10.0, 0.0)
    assert mode.step(1_500_000, 0.1, 0.0, 10.0)
    assert not mode.step(1_504_000, p.max_angle_rad + 0.01, 0.0, 10.0)
    assert mode.injection.mixer == (0.0,) * 4 and mode.injection.angle_rad == (0.0,) * 3
    assert mode.aborted and "roll" in mode.text and "SID_MAX_ANG" in mode.text
    assert "ALT_HOLD" in mode.text and not mode.active


@pytest.mark.parametrize("roll, pitch, alt, word", [
    (0.0, -0.6, 10.0, "pitch"), (0.0, 0.0, 12.6, "altitude"), (0.0, 0.0, 7.4, "altitude"),
    (math.nan, 0.0, 10.0, "roll")])
def test_band_violations_name_the_axis(roll, pitch, alt, word):
    why = band_violation(SysIdParams(), roll, pitch, alt, 10.0)
    assert why is not None and why.startswith(word)


def test_inside_the_band_is_no_violation():
    assert band_violation(SysIdParams(), 0.5, -0.5, 12.4, 10.0) is None


def test_the_record_ends_after_sid_t_rec_s_and_says_so():
    mode = SystemIdMode(SysIdParams(t_rec_s=20.0, t_doublet_s=0.8))
    mode.start(0, 5.0, 0.0)
    assert mode.step(19_996_000, 0.0, 0.0, 5.0)
    assert not mode.step(20_000_000, 0.0, 0.0, 5.0)
    assert not mode.aborted and "done" in mode.text and "ALT_HOLD" in mode.text


class _Commander:
    def __init__(self) -> None:
        self.texts: list[str] = []

    def announce(self, severity, text) -> None:
        self.texts.append(text)


class _FakeFC:
    """What SysIdFlight uses of a flight controller."""

    def __init__(self) -> None:
        self.vehicle = vehicle_config_for(get_airframe("report"))
        self.commander = _Commander()
        self.motor_out = None
        self.modes: list[FlightMode] = []

    def set_mode(self, mode):
        self.modes.append(mode)
        return SimpleNamespace(accepted=True, reason="")


def _status(mode=FlightMode.SYSTEMID, state=VehicleState.FLYING, hold=False):
    return SimpleNamespace(mode=mode, state=state, failsafe_hold=hold, failure_descent=False)


def _att(roll=0.0, yaw=0.3):
    return SimpleNamespace(roll_rad=roll, pitch_rad=0.0, yaw_rad=yaw)


def test_the_cycle_that_leaves_the_band_flies_the_hold_and_asks_for_alt_hold():
    fc, flight = _FakeFC(), SysIdFlight()
    flight.request()
    alt = SimpleNamespace(altitude_m=10.0)
    base = Setpoint(altitude_m=None, climb_rate_m_s=-1.5)
    for k in range(400):  # 1.6 s into the roll chirp
        sp = flight.setpoint(fc, _status(), _att(), alt, base, 1_000_000 + 4000 * k)
    assert flight.active and sp.altitude_m == 10.0 and sp.yaw_rad == 0.3
    assert flight.mix((10.0, 0.0, 0.0, 0.0)) != (10.0, 0.0, 0.0, 0.0)
    sp = flight.setpoint(fc, _status(), _att(roll=0.6), alt, base, 2_604_000)
    assert not flight.active and fc.modes == [FlightMode.ALT_HOLD]
    assert flight.mix((10.0, 0.0, 0.0, 0.0)) == (10.0, 0.0, 0.0, 0.0)
    assert (sp.roll_rad, sp.pitch_rad, sp.altitude_m) == (0.0, 0.0, 10.0)
    assert fc.commander.texts[-1].startswith("SYSTEMID aborted: roll")


def test_a_failsafe_hold_stops_the_record_and_keeps_the_failsafes_set_point():
    fc, flight = _FakeFC(), SysIdFlight()
    flight.request()
    alt = SimpleNamespace(altitude_m=10.0)
    flight.setpoint(fc, _status(), _att(), alt, Setpoint(), 1_000_000)
    held = Setpoint(altitude_m=9.0)
    assert flight.setpoint(fc, _status(hold=True), _att(), alt, held, 1_004_000) is held
    assert not flight.active and fc.modes == []  # no mode change: it would end the hold


def test_another_mode_selected_during_the_record_takes_over():
    fc, flight = _FakeFC(), SysIdFlight()
    flight.request()
    alt = SimpleNamespace(altitude_m=10.0)
    flight.setpoint(fc, _status(), _att(), alt, Setpoint(), 1_000_000)
    sp = Setpoint(altitude_m=3.0)
    assert flight.setpoint(fc, _status(FlightMode.LOITER), _att(), alt, sp, 1_004_000) is sp
    assert not flight.active and "LOITER" in fc.commander.texts[-1]


# Entry and parameters ------------------------------------------------------------------
def test_the_mode_is_refused_on_the_ground():
    fc = build_flight_controller(vehicle_config_for(get_airframe("report")))
    result = fc.set_mode(FlightMode.SYSTEMID)
    assert not result.accepted and result.result is MavResult.TEMPORARILY_REJECTED
    assert "armed and flying" in result.reason
    assert fc.commander.mode is not FlightMode.SYSTEMID


def test_sid_axis_none_refuses_the_mode():
    flight = SysIdFlight()
    flight.params = replace(flight.params, axis=SysIdAxis.NONE)
    refusal = flight.refusal(VehicleState.FLYING)
    assert refusal is not None and "SID_AXIS" in refusal.reason


@pytest.mark.parametrize("name, value, words", [
    ("SID_AXIS", 7, "not one of"),  # ArduCopter's rate roll: not supported
    ("SID_AXIS", 4, "not one of"),
    ("SID_MAGNITUDE", 0.9, "out of range"),
    ("SID_F_STOP_HZ", 100.0, "out of range"),
    ("SID_F_STOP_HZ", 0.1, "below f_start_hz"),
    ("SID_T_REC_S", 8.0, "chirp"),  # 2 s per axis, less the doublets: no chirp left
    ("SID_DBL_ANG", 0.55, "below max_angle_rad"),
    ("SID_MAX_ANG", 0.0, "out of range"),
])
def test_out_of_range_parameters_are_refused_with_the_reason(name, value, words):
    fc = build_flight_controller(vehicle_config_for(get_airframe("report")))
    table = ParamTable.from_flight_controller(fc)
    ok, reason = table.set(name, value)
    assert not ok and words in reason


def test_a_parameter_set_reaches_the_mode():
    fc = build_flight_controller(vehicle_config_for(get_airframe("report")))
    table = ParamTable.from_flight_controller(fc)
    assert table.set("SID_AXIS", 13) == (True, "")
    assert table.set("SID_T_REC", 30.0) == (True, "")  # ArduCopter's name, the same value
    table.apply_to(fc)
    assert fc.sysid.params.axis is SysIdAxis.MIXER_THRUST
    assert fc.sysid.params.t_rec_s == 30.0 and table.get("SID_T_REC_S") == 30.0


def test_parameters_refuse_bad_values_directly():
    with pytest.raises(ValueError, match="axis"):
        SysIdParams(axis=8)
    with pytest.raises(ValueError, match="magnitude"):
        SysIdParams(axis=SysIdAxis.INPUT_ROLL, magnitude=0.5, max_angle_rad=0.4)
    with pytest.raises(ValueError, match="f_start_hz"):
        SysIdParams(f_start_hz=math.nan)
    assert SysIdParams(axis=1).axis is SysIdAxis.INPUT_ROLL
