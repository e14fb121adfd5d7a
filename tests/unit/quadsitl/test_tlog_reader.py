"""Tests of quadsitl.identify.tlog_reader: tlogs written with pymavlink, read back as a
flight record (units, PWM mapping, time alignment, whose messages, bad logs)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest
from pymavlink.dialects.v20 import common as mavlink

from quadsitl.identify.record import IdentificationError
from quadsitl.identify.tlog_reader import read_tlog

M = mavlink
G = 9.80665
WALL0 = 1_700_000_000.0
BOOT0_S = 100.0  # the vehicle's time since boot at the log's first message
ARMED = M.MAV_MODE_FLAG_SAFETY_ARMED | M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


class TlogWriter:
    """A .tlog as a ground station writes it: an 8-byte big-endian time stamp [us] before
    each packet; each sender packs with its own ids."""

    def __init__(self) -> None:
        self.frames: list[bytes] = []
        self._mavs: dict[tuple[int, int], mavlink.MAVLink] = {}

    def put(self, wall_s: float, msg, system: int = 1, component: int = 1) -> None:
        mav = self._mavs.setdefault((system, component), mavlink.MAVLink(
            None, srcSystem=system, srcComponent=component))
        self.frames.append(struct.pack(">Q", round((WALL0 + wall_s) * 1e6)) + msg.pack(mav))

    def write(self, path) -> None:
        """In time-stamp order (a recorder's), the order of putting among equal ones."""
        path.write_bytes(b"".join(sorted(self.frames, key=lambda f: f[:8])))


def heartbeat(armed: bool = True, mav_type: int = M.MAV_TYPE_QUADROTOR):
    return M.MAVLink_heartbeat_message(mav_type, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                       ARMED if armed else 0, 2, 4, 3)


def raw_imu(t_s: float, acc_mg=(0, 0, -1000), gyro_mrad_s=(0, 0, 0)):
    return M.MAVLink_raw_imu_message(round(t_s * 1e6), *acc_mg, *gyro_mrad_s, 0, 0, 0)


def servo(t_s: float, pwm=(1500, 1500, 1500, 1500)):
    return M.MAVLink_servo_output_raw_message(round(t_s * 1e6) & 0xFFFFFFFF, 0, *pwm,
                                              *([0] * (16 - len(pwm))))


def hover_log(seconds: float = 4.0, rate_hz: float = 50.0, *, speed: float = 1.0,
              imu=raw_imu, outputs=True, pwm=(1500, 1600, 1400, 1250)) -> TlogWriter:
    """A vehicle streaming the IMU, outputs and estimates at ``rate_hz`` of its own time;
    the log's stamps advance ``1 / speed`` as fast (a lockstep run at ``speed`` x)."""
    log = TlogWriter()
    n = round(seconds * rate_hz)
    for k in range(n):
        t = BOOT0_S + k / rate_hz
        wall = (t - BOOT0_S) / speed
        if k % round(rate_hz) == 0:
            log.put(wall, heartbeat())
            log.put(wall, M.MAVLink_sys_status_message(0, 0, 0, 0, 11_100, -1, -1, 0, 0, 0,
                                                       0, 0, 0, 0))
        log.put(wall, imu(t))
        if outputs:
            log.put(wall, servo(t, pwm))
        log.put(wall, M.MAVLink_attitude_message(round(t * 1000), 0.1, -0.2, 0.3, 0, 0, 0))
        log.put(wall, M.MAVLink_local_position_ned_message(round(t * 1000), 1.0, 2.0, -3.0,
                                                           0.5, -0.25, -0.1))
    return log


def read(log: TlogWriter, tmp_path, **kwargs):
    path = tmp_path / "flight.tlog"
    log.write(path)
    return read_tlog(path, **kwargs)


# Units and values --------------------------------------------------------------------
def test_raw_imu_milli_g_and_mrad_s_become_si_units(tmp_path):
    log = hover_log(imu=lambda t: raw_imu(t, (10, -20, -1000), (100, -200, 300)))
    rec = read(log, tmp_path)
    assert rec.accel_frd_m_s2[0] == pytest.approx([0.01 * G, -0.02 * G, -G])
    assert rec.gyro_frd_rad_s[0] == pytest.approx([0.1, -0.2, 0.3])
    assert rec.meta["imu_message"] == "RAW_IMU"
    assert rec.sample_rate_hz == pytest.approx(50.0, rel=1e-3)


def test_one_row_per_imu_message_on_the_vehicle_clock(tmp_path):
    rec = read(hover_log(seconds=4.0), tmp_path)
    assert len(rec) == 200
    assert rec.time_s[0] == pytest.approx(BOOT0_S)
    assert rec.duration_s == pytest.approx(199 / 50.0)


def test_highres_imu_is_read_in_si_units_and_preferred(tmp_path):
    def both(t):  # a PX4-style message beside an ArduPilot one, in other units
        return M.MAVLink_highres_imu_message(round(t * 1e6), 0.5, -0.25, -9.7, 0.01, 0.02,
                                             -0.03, 0, 0, 0, 0, 0, 0, 0, 0x3F)
    log = hover_log(imu=both)
    for k in range(200):
        log.put(k / 50.0, raw_imu(BOOT0_S + k / 50.0, (0, 0, -900)))
    rec = read(log, tmp_path)
    assert rec.meta["imu_message"] == "HIGHRES_IMU"
    assert rec.accel_frd_m_s2[5] == pytest.approx([0.5, -0.25, -9.7], abs=1e-6)
    assert rec.gyro_frd_rad_s[5] == pytest.approx([0.01, 0.02, -0.03], abs=1e-7)


def test_the_imu_message_the_log_has_most_of_is_read(tmp_path):
    log = hover_log(imu=lambda t: raw_imu(t, (0, 0, -1000), (7, 0, 0)))  # 50 Hz
    for k in range(8):  # a few HIGHRES_IMU, asked for once
        log.put(k * 0.5, M.MAVLink_highres_imu_message(
            round((BOOT0_S + k * 0.5) * 1e6) + 1, 0, 0, -G, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0x3F))
    rec = read(log, tmp_path)
    assert rec.meta["imu_message"] == "RAW_IMU" and len(rec) == 200


def test_imu_rows_with_non_finite_values_are_left_out(tmp_path):
    def highres(t):
        gz = math.nan if round((t - BOOT0_S) * 50) % 10 == 3 else 0.0
        return M.MAVLink_highres_imu_message(round(t * 1e6), 0, 0, -G, 0, 0, gz, 0, 0, 0,
                                             0, 0, 0, 0, 0x3F)
    rec = read(hover_log(imu=highres), tmp_path)
    assert len(rec) == 180
    assert np.isfinite(rec.gyro_frd_rad_s).all()


@pytest.mark.parametrize("values, expected", [
    ((1500.0, 1600.0, 1400.0, 1250.0), [0.5, 0.6, 0.4, 0.25]),  # PWM [us]
    ((0.5, 0.6, 0.4, 0.25), [0.5, 0.6, 0.4, 0.25]),  # commands already
])
def test_actuator_output_status_is_read_as_pwm_or_as_commands(tmp_path, values, expected):
    log = hover_log(outputs=False)
    for k in range(200):
        t = BOOT0_S + k / 50.0
        log.put(k / 50.0, M.MAVLink_actuator_output_status_message(
            round(t * 1e6), 0x0F, list(values) + [math.nan] * 28))
    rec = read(log, tmp_path)
    assert rec.meta["output_message"] == "ACTUATOR_OUTPUT_STATUS"
    assert rec.motor_commands[10] == pytest.approx(expected, abs=1e-6)


def test_servo_pwm_maps_linearly_onto_commands_in_esc_order(tmp_path):
    rec = read(hover_log(pwm=(1500, 1600, 1400, 1250)), tmp_path)
    assert rec.n_rotors == 4
    assert rec.motor_commands[10] == pytest.approx([0.5, 0.6, 0.4, 0.25])


def test_a_pwm_range_of_1100_to_1900_maps_its_ends_and_clips_outside(tmp_path):
    rec = read(hover_log(pwm=(1100, 1500, 1900, 1000)), tmp_path, pwm_min_us=1100,
               pwm_max_us=1900)
    assert rec.motor_commands[0] == pytest.approx([0.0, 0.5, 1.0, 0.0])


def test_armed_attitude_velocity_altitude_and_battery_come_from_the_estimates(tmp_path):
    rec = read(hover_log(), tmp_path)
    assert rec.armed.all()
    assert rec.attitude_rad[20] == pytest.approx([0.1, -0.2, 0.3], abs=1e-6)
    assert rec.velocity_ned_m_s[20] == pytest.approx([0.5, -0.25, -0.1], abs=1e-6)
    assert rec.altitude_m[20] == pytest.approx(3.0)
    assert rec.battery_v[-1] == pytest.approx(11.1)


def test_battery_status_cells_are_summed_without_sys_status(tmp_path):
    log = hover_log()
    log.frames = [f for f in log.frames if mavlink.MAVLink(None).parse_buffer(f[8:])[0]
                  .get_type() != "SYS_STATUS"]
    cells = [4100, 4050, 4000] + [65535] * 7
    log.put(0.5, M.MAVLink_battery_status_message(0, 0, 0, 0, cells, -1, -1, -1, -1))
    rec = read(log, tmp_path)
    assert rec.battery_v[-1] == pytest.approx(12.15)
    assert math.isnan(rec.battery_v[0])  # before the first reading


# Time alignment -----------------------------------------------------------------------
def test_slower_commands_are_interpolated_onto_the_imu_times_or_held(tmp_path):
    log = TlogWriter()
    log.put(0.0, heartbeat())
    for k in range(400):  # IMU at 100 Hz, commands at 25 Hz ramping 0.2 -> 0.6
        t = BOOT0_S + k / 100.0
        log.put(k / 100.0, raw_imu(t))
        if k % 4 == 0:
            pwm = round(1200 + 100 * (t - BOOT0_S))
            log.put(k / 100.0, servo(t, (pwm,) * 4))
    rec = read(log, tmp_path)
    expected = 0.2 + 0.1 * (rec.time_s - BOOT0_S)
    assert rec.motor_commands[:, 0] == pytest.approx(expected, abs=1e-3)
    assert rec.time_s[-1] == pytest.approx(BOOT0_S + 3.96)  # none beyond the last command
    held = read(log, tmp_path, commands="hold")
    step = 0.2 + 0.1 * (np.floor((held.time_s - BOOT0_S) * 25 + 1e-6) / 25)
    assert held.motor_commands[:, 0] == pytest.approx(step, abs=1e-3)


def test_messages_without_a_time_are_placed_on_the_vehicle_clock_of_a_fast_run(tmp_path):
    """A lockstep run at 10x: the disarm is where the vehicle's clock says, not the log's."""
    log = hover_log(seconds=6.0, speed=10.0)
    log.put(0.4, heartbeat(armed=False))  # after the message of vehicle time 104.0
    rec = read(log, tmp_path)
    first_disarmed = rec.time_s[~rec.armed][0]
    assert first_disarmed == pytest.approx(BOOT0_S + 4.0, abs=0.05)
    assert rec.armed[rec.time_s > BOOT0_S + 5.0].all()  # the next heartbeat arms again


def test_imu_rows_inside_a_gap_of_the_command_stream_are_left_out_and_gaps_counted(tmp_path):
    log = TlogWriter()
    log.put(0.0, heartbeat())
    for k in range(300):  # 6 s at 50 Hz; the outputs pause from 2 s to 3 s
        t = BOOT0_S + k / 50.0
        log.put(k / 50.0, raw_imu(t))
        if not 2.0 < t - BOOT0_S < 3.0:
            log.put(k / 50.0, servo(t))
    rec = read(log, tmp_path)
    assert len(rec) == 300 - 49
    assert not ((rec.time_s > BOOT0_S + 2.0) & (rec.time_s < BOOT0_S + 3.0)).any()
    assert rec.meta["gaps_over_max_s"] == 1


def test_servo_time_wrapping_at_32_bits_is_unwrapped(tmp_path):
    boot = (1 << 32) * 1e-6 - 2.0  # SERVO_OUTPUT_RAW's uint32 wraps 2 s into the log
    log = TlogWriter()
    log.put(0.0, heartbeat())
    for k in range(250):
        t = boot + k / 50.0
        log.put(k / 50.0, raw_imu(t))
        log.put(k / 50.0, servo(t, (1000 + 4 * k,) * 4))
    rec = read(log, tmp_path)
    assert len(rec) == 250
    assert rec.motor_commands[:, 0] == pytest.approx(0.004 * np.arange(250), abs=1e-6)


def test_repeated_imu_messages_are_read_once(tmp_path):
    log = hover_log()
    log.put(4.0, raw_imu(BOOT0_S + 3.98))  # a repeat (a second tap of the same sample)
    assert len(read(log, tmp_path)) == 200


# Whose messages --------------------------------------------------------------------------
def test_ground_station_and_other_component_messages_are_ignored(tmp_path):
    log = hover_log()
    gcs_heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID,
                                                0, 0, 0, 3)
    for k in range(100):
        t = BOOT0_S + k / 25.0 + 0.001
        log.put(k / 25.0, gcs_heartbeat, 255, 190)
        log.put(k / 25.0, raw_imu(t, (500, 500, 500), (9000, 9000, 9000)), 1, 154)
        log.put(k / 25.0, servo(t, (2000,) * 4), 1, 154)
    rec = read(log, tmp_path)
    assert len(rec) == 200
    assert np.abs(rec.gyro_frd_rad_s).max() == 0.0
    assert rec.motor_commands.max() == pytest.approx(0.6)
    assert rec.meta["system_id"] == 1 and rec.meta["component_id"] == 1


def test_of_two_vehicles_the_one_with_an_imu_is_read_or_the_one_named(tmp_path):
    log = hover_log()
    log.put(0.0, heartbeat(), 2, 1)
    assert read(log, tmp_path).meta["system_id"] == 1
    for k in range(200):
        t = BOOT0_S + k / 50.0
        log.put(k / 50.0, raw_imu(t, (0, 0, -1000), (1, 2, 3)), 2, 1)
        log.put(k / 50.0, servo(t), 2, 1)
    with pytest.raises(IdentificationError, match=r"vehicles \[1, 2\]"):
        read(log, tmp_path)
    rec = read(log, tmp_path, system_id=2)
    assert rec.gyro_frd_rad_s[0] == pytest.approx([0.001, 0.002, 0.003])


def test_the_rotor_count_follows_the_heartbeats_vehicle_type(tmp_path):
    log = TlogWriter()
    log.put(0.0, heartbeat(mav_type=M.MAV_TYPE_HEXAROTOR))
    for k in range(200):
        t = BOOT0_S + k / 50.0
        log.put(k / 50.0, raw_imu(t))
        log.put(k / 50.0, servo(t, (1500,) * 6 + (1000, 1000)))
    assert read(log, tmp_path).n_rotors == 6
    assert read(log, tmp_path, n_rotors=8).n_rotors == 8


# Bad logs -----------------------------------------------------------------------------
def test_a_log_without_imu_messages_says_how_to_record_them(tmp_path):
    log = hover_log(imu=lambda t: M.MAVLink_scaled_pressure_message(round(t * 1000), 954.0,
                                                                     0.0, 1500))
    with pytest.raises(IdentificationError, match=r"no IMU messages \(HIGHRES_IMU, RAW_IMU, "
                       r"SCALED_IMU\).*set streamrate 50.*SET_MESSAGE_INTERVAL"):
        read(log, tmp_path)


def test_a_log_without_motor_outputs_says_how_to_record_them(tmp_path):
    with pytest.raises(IdentificationError, match=r"no motor-output messages "
                       r"\(SERVO_OUTPUT_RAW, ACTUATOR_OUTPUT_STATUS\).*set streamrate"):
        read(hover_log(outputs=False), tmp_path)


def test_a_too_short_log_is_refused_with_its_length(tmp_path):
    with pytest.raises(IdentificationError, match=r"only 1\.0 s \(50 samples\)"):
        read(hover_log(seconds=1.0), tmp_path)


def test_raw_sensor_counts_in_raw_imu_are_refused(tmp_path):
    log = hover_log(imu=lambda t: raw_imu(t, (0, 0, -4096), (3, 2, 1)))  # 4096 LSB per g
    with pytest.raises(IdentificationError, match="raw sensor counts"):
        read(log, tmp_path)


def test_a_reboot_in_the_log_is_refused(tmp_path):
    log = hover_log()
    for k in range(100):
        log.put(4.0 + k / 50.0, raw_imu(1.0 + k / 50.0))
    with pytest.raises(IdentificationError, match="rebooted"):
        read(log, tmp_path)


@pytest.mark.parametrize("content, message", [
    (None, "not found"),
    (b"not a telemetry log at all" * 50, "no vehicle HEARTBEAT"),
])
def test_a_missing_or_foreign_file_is_refused(tmp_path, content, message):
    path = tmp_path / "flight.tlog"
    if content is not None:
        path.write_bytes(content)
    with pytest.raises(IdentificationError, match=message):
        read_tlog(path)
