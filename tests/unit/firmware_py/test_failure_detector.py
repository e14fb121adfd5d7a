"""The failure detector on synthetic cycles: what it must see, and what it must not."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from firmware_py.control import Setpoint
from firmware_py.failure_detector import (
    DetectorInputs,
    FailureDetector,
    FailureDetectorParams,
    FailureKind,
)
from firmware_py.messages import AltitudeEstimate, AttitudeEstimate

ARM = 0.16
ROTORS = [(ARM, ARM, 0.0), (-ARM, -ARM, 0.0), (ARM, -ARM, 0.0), (-ARM, ARM, 0.0)]  # PX4 quad-X
PERIOD_US = 4000
HOVER = DetectorInputs(time_us=0, armed=True, roll_rad=0.0, pitch_rad=0.0,
                       rates_frd_rad_s=(0.0, 0.0, 0.0), attitude_sp_rad=(0.0, 0.0),
                       motor_commands=(0.7, 0.7, 0.7, 0.7), saturated=False,
                       altitude_m=10.0, climb_rate_m_s=0.0, accel_frd_m_s2=(0.0, 0.0, -9.8))


def _run(detector: FailureDetector, cycles: int, start_us: int = 0, **changes):
    status = detector.status
    for k in range(cycles):
        status = detector.update(replace(HOVER, time_us=start_us + k * PERIOD_US, **changes))
    return status


def _motor_out(roll_deg: float = 20.0, pitch_deg: float = -20.0, cmd0: float = 1.0):
    """Motor 1 (front right) dead: its corner down (roll right, nose down), it at full."""
    return dict(roll_rad=math.radians(roll_deg), pitch_rad=math.radians(pitch_deg),
                motor_commands=(cmd0, 0.4, 0.8, 0.8), saturated=True)


def test_a_steady_hover_raises_nothing():
    assert not _run(FailureDetector(ROTORS), 2500).failed


def test_a_motor_at_full_whose_corner_keeps_sagging_is_named_after_the_confirmation_time():
    det = FailureDetector(ROTORS)
    p = det.params
    n_confirm = math.ceil(p.motor_time_s * 1e6 / PERIOD_US)
    assert not _run(det, n_confirm, **_motor_out()).failed
    status = _run(det, 1, start_us=n_confirm * PERIOD_US, **_motor_out())
    d = status.first(FailureKind.MOTOR_FAILURE)
    assert d is not None and d.motor_index == 0
    assert d.onset_us == 0 and d.detected_us == n_confirm * PERIOD_US
    assert "motor 1" in d.reason


@pytest.mark.parametrize("roll_deg, pitch_deg, motor", [
    (-20, 20, 1),   # rear left down
    (-20, -20, 2),  # front left down
    (20, 20, 3),    # rear right down
])
def test_the_motor_named_is_the_one_under_the_sagging_corner(roll_deg, pitch_deg, motor):
    det = FailureDetector(ROTORS)
    commands = [0.5] * 4
    commands[motor] = 1.0
    status = _run(det, 100, roll_rad=math.radians(roll_deg), pitch_rad=math.radians(pitch_deg),
                  motor_commands=tuple(commands), saturated=True)
    assert status.first(FailureKind.MOTOR_FAILURE).motor_index == motor


def test_motors_at_full_in_a_level_climb_are_no_failure():
    status = _run(FailureDetector(ROTORS), 500, motor_commands=(1.0,) * 4, saturated=True,
                  climb_rate_m_s=4.0)
    assert not status.failed


def test_a_sag_shorter_than_the_confirmation_time_is_no_failure():
    det = FailureDetector(ROTORS)
    _run(det, 30, **_motor_out())  # 0.12 s < 0.15 s
    assert not _run(det, 500, start_us=30 * PERIOD_US).failed


def test_a_corner_sagging_while_its_motor_is_not_at_full_is_no_motor_failure():
    status = _run(FailureDetector(ROTORS), 200, **_motor_out(cmd0=0.8))
    assert status.first(FailureKind.MOTOR_FAILURE) is None


def test_a_tilt_beyond_the_limit_for_the_confirmation_time_is_a_loss_of_control():
    det = FailureDetector(ROTORS)
    status = _run(det, 200, roll_rad=math.radians(70), attitude_sp_rad=None)
    d = status.first(FailureKind.LOSS_OF_CONTROL)
    assert d is not None and "tilt 70 deg" in d.reason
    assert (d.detected_us - d.onset_us) / 1e6 == pytest.approx(det.params.tilt_time_s, abs=0.005)


def test_a_large_attitude_error_counts_only_while_the_mixer_is_saturated():
    angle = math.radians(40)
    assert not _run(FailureDetector(ROTORS), 300, roll_rad=angle).failed
    status = _run(FailureDetector(ROTORS), 300, roll_rad=angle, saturated=True)
    assert "attitude error 40 deg" in status.first(FailureKind.LOSS_OF_CONTROL).reason


def test_a_yaw_spin_is_a_loss_of_control():
    status = _run(FailureDetector(ROTORS), 200, rates_frd_rad_s=(0.0, 0.0, math.radians(400)))
    assert "yaw rate 400 deg/s" in status.first(FailureKind.LOSS_OF_CONTROL).reason


def test_a_commanded_fast_yaw_below_the_limit_is_none():
    status = _run(FailureDetector(ROTORS), 500, rates_frd_rad_s=(0.0, 0.0, math.radians(150)))
    assert not status.failed


@pytest.mark.parametrize("changes, what", [
    (dict(accel_frd_m_s2=(5.0, 0.0, -40.0)), "specific force 40 m/s^2 (4.1 g)"),
    (dict(altitude_m=0.2, climb_rate_m_s=-6.0), "descending at 6.0 m/s at 0.20 m"),
    (dict(altitude_m=0.1, roll_rad=math.radians(80), attitude_sp_rad=None), "tilted 80 deg"),
])
def test_an_impact_is_seen_at_once(changes, what):
    status = _run(FailureDetector(ROTORS), 1, **changes)
    assert what in status.first(FailureKind.IMPACT).reason


G = 9.80665


@pytest.mark.parametrize("altitude_m, climb_m_s", [
    (0.0, 0.0),  # spinning up on the ground
    (0.1, 1.0),  # lifting off
    (5.0, 3.0),  # climbing
    (5.0, -3.0),  # braking a descent
])
def test_full_thrust_of_a_thrust_to_weight_4_vehicle_is_no_impact(altitude_m, climb_m_s):
    # 4 g along body -z (and a little drag) is what its rotors give at full
    status = _run(FailureDetector(ROTORS, max_thrust_accel_m_s2=4.0 * G), 250,
                  accel_frd_m_s2=(0.5, -0.5, -4.0 * G), motor_commands=(1.0, 1.0, 1.0, 1.0),
                  saturated=True, altitude_m=altitude_m, climb_rate_m_s=climb_m_s)
    assert not status.failed


@pytest.mark.parametrize("accel, what", [
    ((4.0 * G, 0.0, -1.0 * G), "specific force 40 m/s^2 (4.1 g)"),  # sideways: a wall
    ((0.0, 0.0, -6.0 * G), "specific force 59 m/s^2 (6.0 g)"),  # beyond full thrust
    ((0.0, 0.0, 3.5 * G), "specific force 34 m/s^2 (3.5 g)"),  # pushed along +z: upside down
])
def test_a_spike_the_rotors_cannot_give_is_an_impact_on_a_powerful_vehicle(accel, what):
    status = _run(FailureDetector(ROTORS, max_thrust_accel_m_s2=4.0 * G), 1,
                  accel_frd_m_s2=accel)
    assert what in status.first(FailureKind.IMPACT).reason


@pytest.mark.parametrize("direction", [(0.0, 0.0, -1.0), (0.0, 0.0, 1.0), (1.0, 0.0, 0.0),
                                       (0.6, 0.0, -0.8), (0.0, -0.8, 0.6)])
@pytest.mark.parametrize("force_g", [3.01, 4.0, 10.0])
def test_below_the_limit_less_the_margin_every_spike_beyond_the_limit_counts(direction,
                                                                            force_g):
    # full thrust 2 g: no specific force beyond 3 g lies within 1 g of what it can give
    accel = tuple(force_g * G * d for d in direction)
    for a_max in (0.0, 2.0 * G):
        status = _run(FailureDetector(ROTORS, max_thrust_accel_m_s2=a_max), 1,
                      accel_frd_m_s2=accel)
        assert status.first(FailureKind.IMPACT) is not None


@pytest.mark.parametrize("a_max", [-1.0, math.nan, math.inf])
def test_a_maximum_thrust_acceleration_that_is_not_a_finite_non_negative_is_refused(a_max):
    with pytest.raises(ValueError, match="max_thrust_accel_m_s2"):
        FailureDetector(ROTORS, max_thrust_accel_m_s2=a_max)


def test_a_gentle_landing_is_no_impact():
    det = FailureDetector(ROTORS)
    for k in range(500):
        alt = max(0.0, 2.0 - 0.7 * k * PERIOD_US / 1e6)
        det.update(replace(HOVER, time_us=k * PERIOD_US, altitude_m=alt,
                           climb_rate_m_s=-0.7 if alt > 0 else 0.0))
    assert not det.status.failed


def test_detections_latch_until_reset_and_nothing_is_watched_while_disarmed():
    det = FailureDetector(ROTORS)
    _run(det, 200, rates_frd_rad_s=(0.0, 0.0, 10.0))
    assert _run(det, 10, start_us=10**6).failed  # back to normal: still latched
    det.reset()
    assert not det.status.failed
    assert not _run(det, 500, armed=False, rates_frd_rad_s=(0.0, 0.0, 10.0)).failed


def test_a_cycle_without_an_accelerometer_sample_still_checks_the_rest():
    status = _run(FailureDetector(ROTORS), 200, accel_frd_m_s2=None,
                  rates_frd_rad_s=(0.0, 0.0, 10.0))
    assert status.first(FailureKind.LOSS_OF_CONTROL) is not None
    assert status.first(FailureKind.IMPACT) is None


def test_non_finite_inputs_are_ignored():
    status = _run(FailureDetector(ROTORS), 300, roll_rad=math.nan,
                  accel_frd_m_s2=(math.inf, 0.0, 0.0))
    assert not status.failed


def test_inputs_from_the_flight_controllers_objects():
    att = AttitudeEstimate(time_us=8, q_wxyz=(1.0, 0.0, 0.0, 0.0), roll_rad=0.1, pitch_rad=-0.2,
                           yaw_rad=0.3, rates_frd_rad_s=(0.0, 0.1, 0.2),
                           gyro_bias_frd_rad_s=(0.0, 0.0, 0.0))
    alt = AltitudeEstimate(time_us=8, altitude_m=4.0, climb_rate_m_s=-1.0)
    u = DetectorInputs.from_cycle(8, True, att, alt, Setpoint(roll_rad=0.05), None,
                                  (0.0, 0.0, -9.8))
    assert (u.roll_rad, u.pitch_rad, u.attitude_sp_rad) == (0.1, -0.2, (0.05, 0.0))
    assert (u.altitude_m, u.climb_rate_m_s, u.motor_commands, u.saturated) == (4.0, -1.0, (),
                                                                               False)


@pytest.mark.parametrize("field, value", [("tilt_time_s", -1.0), ("max_tilt_rad", 4.0),
                                          ("motor_saturated_command", math.nan),
                                          ("impact_accel_m_s2", True)])
def test_parameters_out_of_range_are_refused_naming_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        FailureDetectorParams(**{field: value})


def test_a_rotor_at_the_centre_is_refused():
    with pytest.raises(ValueError, match="rotor_positions_frd_m"):
        FailureDetector([(0.0, 0.0, 0.0)] + ROTORS[1:])
