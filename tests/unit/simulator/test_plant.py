"""The plant's rotors, ground, battery and argument checking, against physics."""

from __future__ import annotations

import math

import numpy as np
import pytest

from simulator.airframe import PRESETS
from simulator.plant import Plant, PlantConfig

G = 9.80665
NO_BATTERY = PlantConfig(battery=False)


def _rates_after_bumping(frame_name: str, rotor: int) -> np.ndarray:
    """Body rates 50 ms after rotor ``rotor`` runs 2 % above hover speed."""
    frame = PRESETS[frame_name]
    plant = Plant(frame, NO_BATTERY)
    plant.hover(altitude_m=5.0)
    w = [frame.hover_rotor_speed_rad_s] * 4
    w[rotor] *= 1.02
    plant.advance(0.05, rotor_speed_commands=w)
    return plant.body_rates_frd_rad_s


@pytest.mark.parametrize("frame_name", ["report", "report-plus", "iris"])
@pytest.mark.parametrize("rotor", range(4))
def test_each_rotor_rolls_pitches_and_yaws_the_right_way(frame_name, rotor):
    """More thrust on the left (y < 0) rolls right, at the front pitches up; a faster
    CCW rotor yaws nose-right (its reaction torque)."""
    spec = PRESETS[frame_name].rotors[rotor]
    x, y, _ = spec.position_frd_m
    p, q, r = _rates_after_bumping(frame_name, rotor)
    # A rotor on an axis gives no direct torque about it (only weak gyroscopic coupling).
    if abs(y) > 1e-9:
        assert math.copysign(1.0, p) == -math.copysign(1.0, y)
    else:
        assert abs(p) < 1e-3 * abs(q)
    if abs(x) > 1e-9:
        assert math.copysign(1.0, q) == math.copysign(1.0, x)
    else:
        assert abs(q) < 1e-3 * abs(p)
    assert math.copysign(1.0, r) == spec.spin


def test_plus_frame_follows_report_table_4_2():
    """U2 = b(w4^2 - w2^2) rolls, U3 = b(w1^2 - w3^2) pitches, U4 = d(w1^2-w2^2+w3^2-w4^2)
    yaws, each positive for a positive input (NED/FRD signs)."""
    assert _rates_after_bumping("report-plus", 3)[0] > 0  # motor 4 up: roll right
    assert _rates_after_bumping("report-plus", 1)[0] < 0  # motor 2 up: roll left
    assert _rates_after_bumping("report-plus", 0)[1] > 0  # motor 1 up: pitch up
    assert _rates_after_bumping("report-plus", 2)[1] < 0  # motor 3 up: pitch down
    assert _rates_after_bumping("report-plus", 0)[2] > 0  # motor 1 (CCW) up: yaw right
    assert _rates_after_bumping("report-plus", 1)[2] < 0  # motor 2 (CW) up: yaw left


def test_x_and_plus_roll_torques_differ_by_sin_45():
    """Table 4.3 vs 4.2: the same rotor-speed differential rolls an x frame with
    sin(pi/4) of the '+' frame's lever arm (two rotors per side, half the change each)."""
    def roll_accel(name, bump_rotors):
        frame = PRESETS[name]
        plant = Plant(frame, NO_BATTERY)
        w0 = frame.hover_rotor_speed_rad_s
        speeds = [w0] * 4
        for k, f in bump_rotors.items():
            speeds[k] = w0 * f
        plant.reset(position_ned_m=(0, 0, -5), rotor_speeds_rad_s=speeds)
        plant.step(1e-4, rotor_speed_commands=speeds)
        return plant.body_rates_frd_rad_s[0] / 1e-4

    # '+': motor 4 (left) up by dT; 'x': motors 2, 3 (left) up by dT/2 each.
    plus = roll_accel("report-plus", {3: math.sqrt(1.02)})
    x = roll_accel("report", {1: math.sqrt(1.01), 2: math.sqrt(1.01)})
    assert x / plus == pytest.approx(math.sin(math.pi / 4), rel=1e-3)


def test_motor_lag_follows_first_order_step_response():
    frame = PRESETS["report"]
    plant = Plant(frame, PlantConfig(battery=False, ground=False))
    plant.reset(position_ned_m=(0, 0, -100))
    plant.advance(0.1, esc_commands=[0.5] * 4)
    w_set = 0.5 * frame.rotor_speed_max_rad_s
    expected = w_set * (1.0 - math.exp(-0.1 / frame.motor_time_constant_s))
    assert plant.rotor_speeds_rad_s == pytest.approx([expected] * 4, rel=1e-12)


def test_esc_mapping_saturates_and_spins_one_way():
    frame = PRESETS["report"]
    plant = Plant(frame, NO_BATTERY)
    plant.reset(position_ned_m=(0, 0, -100))
    plant.advance(2.0, esc_commands=[1.7, -0.5, 0.0, 1.0])
    w = plant.rotor_speeds_rad_s
    assert w[0] == pytest.approx(frame.rotor_speed_max_rad_s, rel=1e-9)
    assert w[1] == pytest.approx(0.0, abs=1e-9) and w[1] >= 0.0
    assert w[2] == pytest.approx(0.0, abs=1e-9)
    assert w[3] == pytest.approx(frame.rotor_speed_max_rad_s, rel=1e-9)
    plant.advance(0.5, rotor_speed_commands=[1e6, 0.0, 10.0, 100.0])
    assert plant.rotor_speeds_rad_s.max() <= frame.rotor_speed_max_rad_s * (1 + 1e-12)


def test_thrust_linear_esc_makes_thrust_proportional_to_command():
    frame = PRESETS["report"].with_changes(thrust_linear_esc=True)
    plant = Plant(frame, NO_BATTERY)
    for c in (0.25, 0.5, 0.9):
        plant.reset(position_ned_m=(0, 0, -100))
        plant.advance(2.0, esc_commands=[c] * 4)
        thrust = frame.thrust_coeff_n_s2 * plant.rotor_speeds_rad_s**2
        assert thrust / (frame.max_thrust_n / 4) == pytest.approx([c] * 4, rel=1e-9)


def test_landed_vehicle_rests_without_sinking_or_sliding():
    plant = Plant(PRESETS["report"], NO_BATTERY)
    plant.reset()
    w = 0.9 * plant.airframe.hover_rotor_speed_rad_s  # thrust below weight
    plant.advance(3.0, rotor_speed_commands=[w] * 4)
    assert plant.landed
    assert np.array_equal(plant.position_ned_m, [0.0, 0.0, 0.0])
    assert np.array_equal(plant.velocity_ned_m_s, [0.0, 0.0, 0.0])
    assert plant.specific_force_frd_m_s2() == pytest.approx((0.0, 0.0, -G))


def test_vehicle_lifts_off_only_when_thrust_exceeds_weight():
    frame = PRESETS["report"]
    plant = Plant(frame, NO_BATTERY)
    plant.reset()
    w_hover = frame.hover_rotor_speed_rad_s
    plant.advance(1.0, rotor_speed_commands=[0.999 * w_hover] * 4)
    assert plant.landed and plant.altitude_m == 0.0
    plant.advance(1.0, rotor_speed_commands=[1.05 * w_hover] * 4)
    assert not plant.landed and plant.altitude_m > 0.1


def test_dropped_vehicle_stops_on_the_ground_without_bouncing():
    frame = PRESETS["report"].with_changes(drag_linear_n_s_m=(0.0, 0.0, 0.0))
    plant = Plant(frame, NO_BATTERY)
    plant.reset(position_ned_m=(0, 0, -2.0), attitude=(0.1, -0.05, 0.7))
    heights = []
    for _ in range(2000):
        plant.step(0.001)
        heights.append(plant.altitude_m)
    assert plant.landed
    assert plant.impact_speed_m_s == pytest.approx(math.sqrt(2 * G * 2.0), rel=2e-3)
    touchdown = next(i for i, h in enumerate(heights) if h == 0.0)
    assert max(heights[touchdown:]) == 0.0
    roll, pitch, yaw = plant.euler_rad
    assert roll == pytest.approx(0.0, abs=1e-12) and pitch == pytest.approx(0.0, abs=1e-12)
    assert yaw == pytest.approx(0.7, abs=1e-6)


def _climb_after(state_of_charge: float, seconds: float = 1.5) -> float:
    frame = PRESETS["report"]
    plant = Plant(frame, PlantConfig(initial_state_of_charge=state_of_charge))
    plant.reset()
    plant.advance(seconds, esc_commands=[1.0] * 4)
    return plant.altitude_m


def test_battery_sag_and_depletion_lower_the_climb_rate():
    full, empty = _climb_after(1.0), _climb_after(0.1)
    assert full > empty > 0.0
    ideal = Plant(PRESETS["report"], NO_BATTERY)
    ideal.reset()
    ideal.advance(1.5, esc_commands=[1.0] * 4)
    assert ideal.altitude_m > full  # internal resistance sags even a full pack


def test_battery_discharges_at_the_current_drawn():
    frame = PRESETS["report"]
    plant = Plant(frame)
    plant.hover(altitude_m=10)
    plant.advance(10.0, esc_commands=[0.72] * 4)
    reading = plant.battery_state
    assert 0.0 < reading.current_a < 100.0
    expected_mah = reading.current_a * 10.0 / 3.6
    assert reading.consumed_mah == pytest.approx(expected_mah, rel=0.05)
    assert reading.voltage_v < frame.battery.cells * frame.battery.cell_full_v


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(esc_commands=[0.5, 0.5, 0.5]), "4 values"),
        (dict(esc_commands=[0.5, float("nan"), 0.5, 0.5]), "NaN"),
        (dict(rotor_speed_commands=[1.0, 2.0, float("inf"), 1.0]), "finite"),
        (dict(rotor_speed_commands=[1.0, -2.0, 1.0, 1.0]), "negative"),
        (dict(esc_commands=[0.5] * 4, rotor_speed_commands=[1.0] * 4), "not both"),
    ],
)
def test_bad_commands_raise_a_value_error_saying_what_is_wrong(kwargs, message):
    plant = Plant(PRESETS["report"])
    with pytest.raises(ValueError, match=message):
        plant.step(0.001, **kwargs)


@pytest.mark.parametrize("dt", [0.0, -0.001, float("nan"), float("inf")])
def test_bad_dt_raises(dt):
    with pytest.raises(ValueError, match="dt_s"):
        Plant(PRESETS["report"]).step(dt)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        (dict(position_ned_m=(0.0, 0.0)), "position_ned_m needs 3"),
        (dict(velocity_ned_m_s=(0.0, float("nan"), 0.0)), "velocity_ned_m_s must be finite"),
        (dict(attitude=(0.0, 0.0, 0.0, 0.0)), "quaternion must not be zero"),
        (dict(rotor_speeds_rad_s=[1.0, 1.0]), "rotor_speeds_rad_s needs 4"),
    ],
)
def test_bad_initial_state_raises(kwargs, message):
    with pytest.raises(ValueError, match=message):
        Plant(PRESETS["report"]).reset(**kwargs)


def test_state_is_unchanged_by_a_refused_command():
    plant = Plant(PRESETS["report"], NO_BATTERY)
    plant.hover(3.0)
    before = plant.state
    with pytest.raises(ValueError):
        plant.step(0.001, esc_commands=[float("nan")] * 4)
    assert plant.state == before


def test_euler_angles_are_wrapped_to_pi():
    plant = Plant(PRESETS["report"], PlantConfig(battery=False, ground=False))
    plant.reset(position_ned_m=(0, 0, -100), body_rates_frd_rad_s=(0.0, 0.0, 10.0))
    for _ in range(2000):
        plant.step(0.001)
        assert np.all(np.abs(plant.euler_rad) <= math.pi)


def test_lift_off_instant_does_not_depend_on_the_step_size():
    """Motors spun up from rest on the ground: the flight from the solved lift-off
    instant is the same at 4 ms and at 0.25 ms steps (no step-quantised lift-off)."""
    def altitude_after(dt):
        plant = Plant(PRESETS["report"], NO_BATTERY)
        plant.reset()
        plant.step(dt, esc_commands=[0.8] * 4)
        for _ in range(round(1.0 / dt) - 1):
            plant.step(dt)
        return plant.altitude_m, plant.velocity_ned_m_s[2]

    coarse, fine = altitude_after(0.004), altitude_after(0.00025)
    assert coarse[0] > 0.5  # it flew
    assert coarse[0] == pytest.approx(fine[0], abs=1e-6)
    assert coarse[1] == pytest.approx(fine[1], abs=1e-6)
