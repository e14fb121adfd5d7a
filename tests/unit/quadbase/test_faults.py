"""Fault injection in the plant: each fault against the physics it stands for, the
fault specs' validation, and the MAV_CMD_INJECT_FAILURE mapping."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from quadbase.fault_wire import Unsupported, fault_from_mavlink, fault_to_mavlink
from quadbase.faults import (
    BatterySag,
    ClearFaults,
    GpsLoss,
    MotorFault,
    MotorStuck,
    NoiseBurst,
    SensorBias,
    SensorOff,
    SensorStuck,
    WindGust,
    fault_from_dict,
)
from simulator.airframe import get_airframe
from simulator.environment import Wind, WindParams
from simulator.plant import Plant, PlantConfig
from simulator.sensor_suite import SensorSuite

FRAME = get_airframe("report")


def _plant(sensors: bool = True, wind: bool = True, battery: bool = True) -> Plant:
    return Plant(FRAME, PlantConfig(physics_rate_hz=500, battery=battery),
                 wind=Wind(WindParams(mean_wind_ned_m_s=(2, -1, 0), turbulence="light"), rng=4)
                 if wind else None,
                 sensors=SensorSuite(seed=9) if sensors else None)


def _fly(plant: Plant, steps: int, start: int = 0) -> list:
    """Step with varying ESC commands and sample the sensors; the history."""
    out = []
    for k in range(start, start + steps):
        esc = [0.8 + 0.1 * ((k // 50 + i) % 3 - 1) for i in range(4)] if k % 2 == 0 else None
        plant.step(0.002, esc_commands=esc)
        r = plant.read_sensors(0.002)
        out.append((plant.state, r, plant.battery_state))
    return out


# No fault: nothing changes ----------------------------------------------------------

def test_a_plant_whose_faults_were_cleared_steps_exactly_as_one_that_never_had_any():
    plain, cleared = _plant(), _plant()
    for fault in (MotorFault(0, 0.3), SensorBias("gyro", (0.1, 0, 0)), NoiseBurst("accel", 5),
                  BatterySag(extra_resistance_ohm=0.1), SensorOff("baro"), GpsLoss()):
        cleared.inject_fault(fault)
    cleared.inject_fault(ClearFaults("all"))
    assert not cleared.faults
    assert _fly(plain, 600) == _fly(cleared, 600)


def test_full_efficiency_motors_fly_bit_identically_to_healthy_ones():
    plain, weighted = _plant(), _plant()
    weighted.inject_fault(MotorFault(2, 1.0))  # the efficiency-weighted rotor sums
    assert _fly(plain, 600) == _fly(weighted, 600)


def test_a_fault_with_a_duration_ends_by_itself():
    plant = _plant()
    plant.hover(5.0)
    plant.inject_fault(MotorFault(1, 0.0, duration_s=0.1))
    plant.advance(0.098)
    assert plant.faults
    plant.advance(0.004)
    assert not plant.faults
    assert plant.faults.next_end_s == math.inf


def test_reset_removes_every_fault():
    plant = _plant(wind=False)
    plant.inject_fault(WindGust(5.0, 0.0, 2.0))
    plant.inject_fault(MotorStuck(3))
    plant.reset()
    assert not plant.faults and plant.wind is None


# Motors ----------------------------------------------------------------------------

def _torque_probe(fault) -> tuple[np.ndarray, float, np.ndarray]:
    """Body angular acceleration [rad/s^2], specific force z [m/s^2] and rotor speeds
    after a 0.1 ms step from a hover at rest with the hover speeds commanded."""
    plant = Plant(FRAME, PlantConfig(battery=False))
    w = FRAME.hover_rotor_speed_rad_s
    plant.reset(position_ned_m=(0, 0, -10), rotor_speeds_rad_s=[w] * 4)
    if fault is not None:
        plant.inject_fault(fault)
    dt = 1e-4
    plant.step(dt, rotor_speed_commands=[w] * 4)
    return plant.body_rates_frd_rad_s / dt, plant.specific_force_frd_m_s2()[2], (
        plant.rotor_speeds_rad_s)


def test_a_half_efficient_motor_gives_the_torques_and_thrust_deficit_of_the_rotor_model():
    alpha, fz, _ = _torque_probe(MotorFault(0, 0.5))
    w = FRAME.hover_rotor_speed_rad_s
    b, d = FRAME.thrust_coeff_n_s2, FRAME.torque_coeff_n_m_s2
    rotor = FRAME.rotors[0]  # front right, counter-clockwise
    x, y = rotor.position_frd_m[:2]
    lost_thrust = 0.5 * b * w * w
    ixx, iyy, izz = (FRAME.inertia_kg_m2[i][i] for i in range(3))
    # The front-right corner loses lift: it rolls right (+) and pitches nose down (-);
    # half of a CCW rotor's reaction torque (nose right) is gone: it yaws left (-).
    assert alpha[0] == pytest.approx(lost_thrust * y / ixx, rel=2e-3)
    assert alpha[1] == pytest.approx(-lost_thrust * x / iyy, rel=2e-3)
    assert alpha[2] == pytest.approx(-0.5 * rotor.spin * d * w * w / izz, rel=2e-3)
    assert alpha[0] > 0 and alpha[1] < 0 and alpha[2] < 0
    assert fz == pytest.approx(-(4 * b * w * w - lost_thrust) / FRAME.mass_kg, rel=1e-4)


def test_a_healthy_hover_has_no_torque():
    alpha, fz, _ = _torque_probe(None)
    assert np.abs(alpha).max() < 1e-9
    assert fz == pytest.approx(-FRAME.mass_kg * 9.80665 / FRAME.mass_kg, rel=1e-3)


def test_a_failed_motor_has_no_thrust_at_once_and_spins_down_with_its_time_constant():
    plant = Plant(FRAME, PlantConfig(battery=False))
    w = FRAME.hover_rotor_speed_rad_s
    plant.reset(position_ned_m=(0, 0, -50), rotor_speeds_rad_s=[w] * 4)
    plant.inject_fault(MotorFault(3, 0.0))
    tau = FRAME.motor_time_constant_s
    plant.advance(round(tau * 1000) / 1000, esc_commands=[0.7] * 4)
    speeds = plant.rotor_speeds_rad_s
    assert speeds[3] == pytest.approx(w * math.exp(-round(tau * 1000) / 1000 / tau), rel=1e-9)
    assert speeds[0] > 0.5 * w
    # Thrust: three rotors only (the spinning-down fourth gives none).
    fz = plant.specific_force_frd_m_s2()[2]
    three = FRAME.thrust_coeff_n_s2 * sum(s * s for s in speeds[:3])
    drag_free = -three / FRAME.mass_kg
    assert fz == pytest.approx(drag_free, abs=0.05)


def test_a_stuck_motor_keeps_its_speed_whatever_it_is_commanded():
    plant = _plant(sensors=False, wind=False)
    plant.hover(5.0)
    plant.advance(0.1, esc_commands=[0.6] * 4)
    frozen = plant.rotor_speeds_rad_s[2]
    plant.inject_fault(MotorStuck(2))
    plant.advance(0.2, esc_commands=[1.0, 1.0, 0.05, 1.0])
    speeds = plant.rotor_speeds_rad_s
    assert speeds[2] == frozen
    assert speeds[0] > frozen * 1.2


def test_a_motor_index_the_vehicle_lacks_is_refused_and_changes_nothing():
    plant = _plant()
    with pytest.raises(ValueError, match="motor 4 out of range"):
        plant.inject_fault(MotorFault(4, 0.5))
    assert not plant.faults


# Sensors ---------------------------------------------------------------------------

def _twins(fault, steps: int = 2000, noise_free: bool = False):
    """IMU/mag/baro/GPS histories of two identical hovering plants, one with ``fault``
    injected at time 0."""
    out = []
    for with_fault in (False, True):
        plant = Plant(FRAME, PlantConfig(battery=False),
                      sensors=SensorSuite(seed=3, noise_free=noise_free))
        plant.hover(5.0)
        if with_fault:
            plant.inject_fault(fault)
        rows = []
        for _ in range(steps):
            plant.step(0.004, rotor_speed_commands=[FRAME.hover_rotor_speed_rad_s] * 4)
            rows.append(plant.read_sensors(0.004))
        out.append(rows)
    return out


def test_a_gyro_bias_step_shifts_every_sample_by_exactly_the_bias():
    bias = (0.05, -0.02, 0.01)
    plain, biased = _twins(SensorBias("gyro", bias), steps=500)
    diff = np.array([np.subtract(b.imu.gyro_frd_rad_s, a.imu.gyro_frd_rad_s)
                     for a, b in zip(plain, biased)])
    assert np.allclose(diff, bias, atol=1e-12)
    mean = np.mean([r.imu.gyro_frd_rad_s for r in biased], axis=0)
    assert np.allclose(mean - np.mean([r.imu.gyro_frd_rad_s for r in plain], axis=0), bias)


def test_a_baro_bias_raises_the_pressure_and_lowers_the_pressure_altitude():
    plain, biased = _twins(SensorBias("baro", 1.0), steps=200)
    pairs = [(a.baro, b.baro) for a, b in zip(plain, biased) if a.baro is not None]
    assert pairs
    for a, b in pairs:
        assert b.abs_pressure_hpa - a.abs_pressure_hpa == pytest.approx(1.0, abs=1e-9)
        # dh/dp near 500 m AMSL: about -8.8 m per hPa.
        assert b.pressure_alt_m - a.pressure_alt_m == pytest.approx(-8.8, abs=0.3)


def test_a_noise_burst_multiplies_the_noise_sigma_and_ends_on_time():
    k = 8.0
    plain, noisy = _twins(NoiseBurst("accel", k, duration_s=4.0), steps=1500)
    burst = np.array([r.imu.accel_frd_m_s2 for r in noisy[:990]])
    calm = np.array([r.imu.accel_frd_m_s2 for r in plain[:990]])
    ratio = burst.std(axis=0) / calm.std(axis=0)
    assert np.allclose(ratio, k, rtol=0.1)
    after = [(a.imu.accel_frd_m_s2, b.imu.accel_frd_m_s2) for a, b in zip(plain[1005:],
                                                                        noisy[1005:])]
    assert all(a == b for a, b in after)  # the sensor's own noise stream is untouched


def test_a_noise_burst_leaves_a_noise_free_sensor_noise_free():
    plain, noisy = _twins(NoiseBurst("gyro", 50.0), steps=50, noise_free=True)
    assert [r.imu for r in plain] == [r.imu for r in noisy]


@pytest.mark.parametrize("sensor", ["accel", "gyro", "mag", "baro", "gps"])
def test_a_stuck_sensor_repeats_its_first_value_with_new_time_stamps(sensor):
    _, stuck = _twins(SensorStuck(sensor), steps=300)

    def value(r):
        return {"accel": lambda: r.imu.accel_frd_m_s2, "gyro": lambda: r.imu.gyro_frd_rad_s,
                "mag": lambda: r.mag and r.mag.field_frd_gauss,
                "baro": lambda: r.baro and r.baro.abs_pressure_hpa,
                "gps": lambda: r.gps and (r.gps.lat_deg, r.gps.lon_deg, r.gps.alt_amsl_m)}[
            sensor]()

    values = [value(r) for r in stuck if value(r)]
    assert len(values) >= 5 and len(set(values)) == 1
    other = "gyro" if sensor == "accel" else "accel"
    others = {getattr(r.imu, f"{other}_frd_{'rad_s' if other == 'gyro' else 'm_s2'}")
              for r in stuck}
    assert len(others) > 100  # the other sensors still move


@pytest.mark.parametrize("sensor", ["mag", "baro"])
def test_a_sensor_that_is_off_gives_no_samples_until_the_fault_ends(sensor):
    plant = Plant(FRAME, PlantConfig(battery=False), sensors=SensorSuite(seed=1))
    plant.hover(2.0)
    plant.inject_fault(SensorOff(sensor, duration_s=0.5))
    seen = []
    for _ in range(250):
        plant.step(0.004)
        seen.append((plant.time_s, getattr(plant.read_sensors(0.004), sensor)))
    assert all(s is None for t, s in seen if t < 0.5)
    assert any(s is not None for t, s in seen if t > 0.55)


def test_gps_loss_stops_the_fixes_or_reports_no_fix_and_fixes_resume():
    for mode in ("no_data", "no_fix"):
        plant = Plant(FRAME, PlantConfig(battery=False), sensors=SensorSuite(seed=1))
        plant.hover(2.0)
        plant.inject_fault(GpsLoss(mode, duration_s=1.0))
        fixes = []
        for _ in range(500):
            plant.step(0.004)
            gps = plant.read_sensors(0.004).gps
            if gps is not None:
                fixes.append((plant.time_s, gps.fix_type, gps.satellites_visible))
        during = [f for f in fixes if f[0] < 1.0]
        after = [f for f in fixes if f[0] > 1.01]
        if mode == "no_data":
            assert during == []
        else:
            assert len(during) >= 8 and all(f[1] == 0 and f[2] == 0 for f in during)
        assert len(after) >= 9 and all(f[1] == 3 for f in after)


def test_the_imu_cannot_be_switched_off():
    with pytest.raises(ValueError, match="every HIL_SENSOR carries the IMU"):
        SensorOff("accel")


# Battery and wind ----------------------------------------------------------------------

def test_a_dead_cell_drops_the_open_circuit_voltage_and_the_top_rotor_speed():
    plant = _plant(sensors=False, wind=False)
    plant.hover(20.0)
    full_top = plant.motors.setpoints_from_esc((1.0,) * 4, plant.battery.voltage_ratio)[0]
    voc = plant.battery.open_circuit_v
    plant.inject_fault(BatterySag(voltage_drop_v=3.7))
    assert plant.battery.open_circuit_v == pytest.approx(voc - 3.7)
    plant.advance(0.5, esc_commands=[1.0] * 4)
    sagged_top = plant.rotor_speeds_rad_s[0]
    assert plant.battery_state.voltage_v < voc - 3.7
    assert sagged_top < full_top * (voc - 3.7) / voc * 1.001


def test_extra_internal_resistance_sags_the_voltage_under_load_by_i_r():
    plant = _plant(sensors=False, wind=False)
    plant.hover(20.0)
    plant.advance(0.2, esc_commands=[0.7] * 4)
    before = plant.battery_state
    plant.inject_fault(BatterySag(extra_resistance_ohm=0.2))
    plant.advance(0.004)
    after = plant.battery_state
    assert before.voltage_v - after.voltage_v == pytest.approx(0.2 * after.current_a, rel=0.05)


def test_capacity_loss_takes_that_share_of_the_charge_at_once_and_keeps_it_lost():
    plant = _plant(sensors=False, wind=False)
    soc = plant.battery.state_of_charge
    plant.inject_fault(BatterySag(capacity_loss=0.4, duration_s=0.1))
    assert plant.battery.state_of_charge == pytest.approx(0.6 * soc)
    plant.advance(0.2)
    assert plant.battery.state_of_charge == pytest.approx(0.6 * soc)


def test_a_gust_from_the_west_is_the_closed_form_one_minus_cosine_towards_the_east():
    plant = _plant(sensors=False, wind=False, battery=False)
    plant.hover(30.0)
    amplitude, duration = 6.0, 2.0
    plant.inject_fault(WindGust(amplitude, from_direction_deg=270.0, duration_s=duration))
    for k in range(1, 600):
        plant.step(0.004)
        t = k * 0.004
        n, e, d = plant.wind_ned_m_s
        expected = amplitude * 0.5 * (1 - math.cos(2 * math.pi * t / duration)) if t <= (
            duration + 1e-9) else 0.0
        assert e == pytest.approx(expected, abs=1e-9)
        assert abs(n) < 1e-9 and d == 0.0
    assert plant.velocity_ned_m_s[1] > 0.3  # the drag pushed it east


# Validation and the dict form ------------------------------------------------------------

@pytest.mark.parametrize("data, message", [
    ({"kind": "motor", "index": 0, "efficiency": 1.5}, "efficiency: must be in"),
    ({"kind": "motor", "index": -1}, "index: must be a motor index"),
    ({"kind": "motor", "index": True}, "index: must be a motor index"),
    ({"kind": "motor", "efficiency": float("nan")}, "efficiency: must not be NaN"),
    ({"kind": "motor", "duration_s": 0}, "duration_s: must be > 0"),
    ({"kind": "bias", "sensor": "gyro", "bias": [1, 2]}, "gyro needs 3"),
    ({"kind": "bias", "sensor": "sonar", "bias": [1]}, "sensor: unknown value 'sonar'"),
    ({"kind": "noise_burst", "sensor": "gyro", "sigma_scale": 0.5}, "sigma_scale: must be >= 1"),
    ({"kind": "sensor_off", "sensor": "gps"}, "gps_loss"),
    ({"kind": "gps_loss", "mode": "jammed"}, "mode: unknown value"),
    ({"kind": "battery"}, "give voltage_drop_v"),
    ({"kind": "battery", "capacity_loss": 2}, "capacity_loss: must be in"),
    ({"kind": "gust", "duration_s": float("inf")}, "finite duration"),
    ({"kind": "gust", "shape": "square"}, "shape: unknown value"),
    ({"kind": "clear", "target": "gyro", "index": 1}, "index: only with target = 'motor'"),
    ({"kind": "laser"}, "kind: unknown value 'laser'"),
    ({"kind": "motor", "speed": 3}, r"unknown field\(s\) \['speed'\]"),
])
def test_bad_fault_tables_are_refused_naming_the_field(data, message):
    with pytest.raises(ValueError, match=message):
        fault_from_dict(data)


def test_the_dict_form_builds_the_typed_fault():
    assert fault_from_dict({"kind": "bias", "sensor": "mag", "bias": [0.1, 0, 0]}) == (
        SensorBias("mag", (0.1, 0.0, 0.0)))
    assert fault_from_dict({"kind": "motor", "index": 1, "efficiency": 0.5}) == MotorFault(1, 0.5)


def test_a_sensor_fault_needs_a_sensor_suite_and_a_battery_fault_a_battery():
    plant = Plant(FRAME, PlantConfig(battery=False))
    with pytest.raises(ValueError, match="no sensor suite"):
        plant.inject_fault(SensorStuck("gyro"))
    with pytest.raises(ValueError, match="no battery model"):
        plant.inject_fault(BatterySag(voltage_drop_v=1))
    assert not plant.faults


# MAV_CMD_INJECT_FAILURE -------------------------------------------------------------

def test_the_failure_unit_and_type_numbers_are_mavlinks():
    mavlink = pytest.importorskip("pymavlink.dialects.v20.common")
    from quadbase import fault_wire as faults_mavlink
    names = [n for n in dir(faults_mavlink) if n.startswith(("FAILURE_UNIT_", "FAILURE_TYPE_"))]
    assert len(names) == 15
    for name in names:
        assert getattr(faults_mavlink, name) == getattr(mavlink, name), name
    assert faults_mavlink.MAV_CMD_INJECT_FAILURE == mavlink.MAV_CMD_INJECT_FAILURE


@pytest.mark.parametrize("unit, ftype, instance, expected", [
    (101, 1, 1, (MotorFault(0, 0.0),)),
    (101, 1, 0, tuple(MotorFault(i, 0.0) for i in range(4))),
    (101, 2, 3, (MotorStuck(2),)),
    (101, 4, 2, (MotorFault(1, 0.5),)),
    (101, 0, 2, (ClearFaults("motor", 1),)),
    (0, 2, 0, (SensorStuck("gyro"),)),
    (1, 3, 1, (NoiseBurst("accel", 100.0, math.inf),)),
    (2, 1, 0, (SensorOff("mag"),)),
    (3, 4, 0, (SensorBias("baro", (1.0,)),)),
    (4, 1, 0, (GpsLoss("no_data"),)),
    (4, 0, 0, (ClearFaults("gps"),)),
    (100, 4, 0, (BatterySag(voltage_drop_v=3.7),)),
    (100, 0, 0, (ClearFaults("battery"),)),
])
def test_inject_failure_commands_map_onto_faults(unit, ftype, instance, expected):
    assert fault_from_mavlink(unit, ftype, instance, n_motors=4) == expected


@pytest.mark.parametrize("unit, ftype, instance, reason", [
    (101, 1, 5, "has 4 motors"),
    (0, 1, 0, "every HIL_SENSOR carries the IMU"),
    (0, 5, 0, "SLOW is not simulated"),
    (2, 2, 2, "no instance 2"),
    (105, 1, 0, "FAILURE_UNIT 105"),
    (0, 9, 0, "unknown FAILURE_TYPE 9"),
    (0, 1.5, 0, "must be an integer"),
    (100, 1, 0, "battery failure OFF"),
])
def test_inject_failure_commands_that_cannot_be_simulated_say_why(unit, ftype, instance, reason):
    result = fault_from_mavlink(unit, ftype, instance, n_motors=4)
    assert isinstance(result, Unsupported) and reason in result.reason


def test_mavlink_float_params_are_accepted_as_integers():
    assert fault_from_mavlink(101.0, 1.0, 1.0, n_motors=4) == (MotorFault(0, 0.0),)


@pytest.mark.parametrize("fault", [
    MotorFault(0, 0.0), MotorFault(3, 0.25, duration_s=2.0), MotorStuck(1),
    SensorBias("gyro", (0.0625, -0.125, 0.0)), SensorBias("baro", (2.5,), 3.0),
    NoiseBurst("mag", 20.0, 1.5), SensorStuck("gps"), SensorOff("baro", 4.0),
    GpsLoss("no_fix", 8.0), GpsLoss("no_data"),
    BatterySag(voltage_drop_v=1.5, extra_resistance_ohm=0.25, capacity_loss=0.5),
    ClearFaults("motor", 2), ClearFaults("motor"), ClearFaults("gyro"), ClearFaults("battery"),
])
def test_every_fault_but_a_gust_crosses_a_command_long_and_comes_back_the_same(fault):
    params = fault_to_mavlink(fault)
    f32 = struct.unpack("<7f", struct.pack("<7f", *params))  # COMMAND_LONG's float params
    assert fault_from_mavlink(*f32[:3], n_motors=4, extra=f32[3:]) == (fault,)


def test_a_gust_or_a_clear_all_has_no_mavlink_command():
    assert isinstance(fault_to_mavlink(WindGust()), Unsupported)
    assert isinstance(fault_to_mavlink(ClearFaults("all")), Unsupported)


def test_a_magnitude_out_of_range_in_a_command_is_unsupported_not_an_exception():
    result = fault_from_mavlink(101, 4, 1, n_motors=4, extra=(1.5, 0, 0, 0))
    assert isinstance(result, Unsupported) and "efficiency" in result.reason
