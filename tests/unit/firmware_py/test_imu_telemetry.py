"""Tests of the IMU and motor-output telemetry a ground station records for identification:
RAW_IMU (ArduPilot's RAW_SENSORS group), HIGHRES_IMU (by interval), SERVO_OUTPUT_RAW,
and what the flight controller's own tlog carries."""

from __future__ import annotations

import pytest
from helpers.gcs_station import QGC, Clock, Gcs, of_type, report_fc
from pymavlink import mavutil
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.gcs_link import GcsLink
from firmware_py.tlog_recorder import TlogRecorder
from quadbase.hil_messages import HilSensor

M = mavlink
G = 9.80665
T0_US = 1_000_000
ACC = (0.3, -0.2, -9.7)  # [m/s^2]
GYRO = (0.05, -0.04, 0.03)  # [rad/s]
MAG = (0.216, 0.01, 0.429)  # [gauss]


def sample(t_us: int) -> HilSensor:
    return HilSensor(t_us, *ACC, *GYRO, *MAG, 954.6, 0.0, 500.0, 15.0, 0x1FFF)


@pytest.fixture
def rig():
    """(flight controller, its ground-station link, a station on it, the wall clock)."""
    clock = Clock()
    fc = report_fc()
    link = GcsLink(fc, clock=clock)
    return fc, link, Gcs(link), clock


def fly(fc, link, n: int, t0_us: int = T0_US) -> None:
    """``n`` control cycles at 250 Hz, as the process runs them (the link after each)."""
    for k in range(n):
        fc.handle_sensor(sample(t0_us + 4000 * k))
        link.after_cycle()


def count(gcs, link, name: str, seconds: float, start: float, step: float = 0.002) -> int:
    """``name`` messages to the station over ``seconds`` of wall time from ``start``."""
    return sum(1 for k in range(round(seconds / step))
               for m, a in gcs.decode(link.periodic(start + k * step))
               if m.get_type() == name and a == gcs.address)


def test_raw_imu_is_off_until_a_ground_station_asks(rig):
    fc, link, gcs, clock = rig
    fly(fc, link, 10)
    assert count(gcs, link, "RAW_IMU", 1.0, clock.t) == 0
    msgs = [m for m, a in gcs.decode(link.periodic(clock.t + 2.0)) if a == QGC]
    assert not of_type(msgs, "RAW_IMU")  # nor to the configured destinations


@pytest.mark.parametrize("stream", [M.MAV_DATA_STREAM_RAW_SENSORS, M.MAV_DATA_STREAM_ALL])
def test_the_raw_sensors_stream_request_sets_the_raw_imu_rate(rig, stream):
    fc, link, gcs, clock = rig
    """What MAVProxy's ``set streamrate 50`` sends (ALL) or QGroundControl's raw-sensor
    rate (RAW_SENSORS)."""
    fly(fc, link, 10)
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, stream, 50, 1))
    assert count(gcs, link, "RAW_IMU", 1.0, clock.t) == 50
    if stream == M.MAV_DATA_STREAM_ALL:  # the outputs come in RC_CHANNELS
        assert count(gcs, link, "SERVO_OUTPUT_RAW", 1.0, clock.t + 1.0) == 50
    clock.t += 2.0
    gcs.send(gcs.mav.request_data_stream_encode(1, 1, stream, 0, 0))
    assert count(gcs, link, "RAW_IMU", 1.0, clock.t) == 0
    assert count(gcs, link, "ATTITUDE", 1.0, clock.t + 1.0) == (
        0 if stream == M.MAV_DATA_STREAM_ALL else 20)  # the peer is still served


def test_raw_imu_carries_the_last_sample_in_milli_g_mrad_s_and_milligauss(rig):
    fc, link, gcs, _ = rig
    fly(fc, link, 10)
    (ack,) = of_type(gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_RAW_IMU),
                     "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    (imu,) = of_type(gcs.command(M.MAV_CMD_REQUEST_MESSAGE, M.MAVLINK_MSG_ID_RAW_IMU),
                     "RAW_IMU")
    assert (imu.xacc, imu.yacc, imu.zacc) == tuple(round(a * 1000 / G) for a in ACC)
    assert (imu.xgyro, imu.ygyro, imu.zgyro) == (50, -40, 30)
    assert (imu.xmag, imu.ymag, imu.zmag) == (216, 10, 429)
    assert imu.time_usec == 9 * 4000  # the last sample's time since boot [us]


def test_highres_imu_follows_set_message_interval_in_si_units(rig):
    fc, link, gcs, clock = rig
    fly(fc, link, 10)
    highres = M.MAVLINK_MSG_ID_HIGHRES_IMU
    (answer,) = of_type(gcs.command(M.MAV_CMD_GET_MESSAGE_INTERVAL, highres),
                        "MESSAGE_INTERVAL")
    assert answer.interval_us == -1  # off
    (ack,) = of_type(gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, highres, 20_000),
                     "COMMAND_ACK")
    assert ack.result == M.MAV_RESULT_ACCEPTED
    assert count(gcs, link, "HIGHRES_IMU", 1.0, clock.t) == 50
    (msg,) = of_type([m for m, _ in gcs.decode(link.periodic(clock.t + 1.5))], "HIGHRES_IMU")
    assert (msg.xacc, msg.yacc, msg.zacc) == pytest.approx(ACC, abs=1e-6)
    assert (msg.xgyro, msg.ygyro, msg.zgyro) == pytest.approx(GYRO, abs=1e-7)
    assert msg.fields_updated & 0x3F == 0x3F
    clock.t += 2.0
    gcs.command(M.MAV_CMD_SET_MESSAGE_INTERVAL, highres, 0)  # "default": off again
    assert count(gcs, link, "HIGHRES_IMU", 1.0, clock.t) == 0
    assert count(gcs, link, "ATTITUDE", 1.0, clock.t + 1.0) == 20  # the peer is served


def test_servo_outputs_are_stamped_with_the_cycle_that_computed_them(rig):
    fc, link, gcs, _ = rig
    fly(fc, link, 10)
    gcs.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1, 21196)
    fly(fc, link, 3, t0_us=2_000_000)
    (servo,) = of_type(gcs.command(M.MAV_CMD_REQUEST_MESSAGE,
                                   M.MAVLINK_MSG_ID_SERVO_OUTPUT_RAW), "SERVO_OUTPUT_RAW")
    assert servo.time_usec == fc.output.time_us - T0_US == 1_008_000
    assert servo.servo1_raw == round(1000 + 1000 * fc.output.commands[0])


def record(fc, link, path, seconds: float, **kwargs) -> list[str]:
    """``seconds`` of sensor time recorded by a TlogRecorder; the logged message types."""
    recorder = TlogRecorder(path, link, wall_clock=lambda: 1_700_000_000.0, **kwargs)
    for k in range(round(250 * seconds)):
        t_us = T0_US + 4000 * k
        fc.handle_sensor(sample(t_us))
        link.after_cycle()
        recorder.after_cycle(t_us)
    recorder.close()
    conn = mavutil.mavlink_connection(str(path))
    types = []
    while (m := conn.recv_match()) is not None:
        types.append(m.get_type())
    return types


def test_the_flight_controllers_tlog_carries_imu_and_outputs_at_50_hz(rig, tmp_path):
    fc, link, _, _ = rig
    from quadsitl.identify.tlog_reader import read_tlog

    types = record(fc, link, tmp_path / "fc.tlog", 4.0)
    assert types.count("RAW_IMU") == pytest.approx(200, abs=1)
    assert types.count("SERVO_OUTPUT_RAW") == pytest.approx(200, abs=1)
    rec = read_tlog(tmp_path / "fc.tlog")
    assert rec.sample_rate_hz == pytest.approx(50.0, rel=1e-3)
    assert rec.accel_frd_m_s2.mean(axis=0) == pytest.approx(ACC, abs=0.005)  # 1 mG steps
    assert not rec.armed.any() and rec.motor_commands.max() == 0.0


def test_a_recorder_at_rate_zero_keeps_the_links_rates(rig, tmp_path):
    fc, link, _, _ = rig
    types = record(fc, link, tmp_path / "fc.tlog", 4.0, imu_rate_hz=0.0)
    assert "RAW_IMU" not in types
    assert types.count("SERVO_OUTPUT_RAW") == pytest.approx(8, abs=1)  # its 2 Hz


def test_a_recorder_rate_above_the_links_limit_is_refused():
    with pytest.raises(ValueError, match="imu_rate_hz"):
        TlogRecorder("unused.tlog", None, imu_rate_hz=500.0)
