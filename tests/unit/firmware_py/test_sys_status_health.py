"""SYS_STATUS shows what the flight controller finds unhealthy, and recovery: the real
plant and flight controller in process, the ground-station link building SYS_STATUS as a
ground station receives it, and quad-gcs's status view of it."""

from __future__ import annotations

import dataclasses
import math

import pytest
from helpers.flying_vehicle import Flight, garbled, hovering, without
from pymavlink.dialects.v20 import common as mavlink

from firmware_py.commander import FlightMode
from firmware_py.control import Setpoint
from firmware_py.failure_detector import Detection, DetectorStatus, FailureKind
from firmware_py.gcs_link import GcsLink
from firmware_py.health import vehicle_health
from firmware_py.messages import SensorHealth, SensorStatus
from gcs.display import status_lines
from gcs.state import TelemetryState
from quadbase.faults import fault_from_dict
from quadbase.hil_messages import BITS_BARO

M = mavlink
SENSORS = {  # SYS_STATUS bit: what quad-gcs calls it
    M.MAV_SYS_STATUS_SENSOR_3D_GYRO: "gyro", M.MAV_SYS_STATUS_SENSOR_3D_ACCEL: "accel",
    M.MAV_SYS_STATUS_SENSOR_3D_MAG: "mag", M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE: "baro",
    M.MAV_SYS_STATUS_SENSOR_GPS: "GPS", M.MAV_SYS_STATUS_AHRS: "AHRS",
}
MOTORS = M.MAV_SYS_STATUS_SENSOR_MOTOR_OUTPUTS
CONTROL = (M.MAV_SYS_STATUS_SENSOR_ATTITUDE_STABILIZATION,
           M.MAV_SYS_STATUS_SENSOR_ANGULAR_RATE_CONTROL)
PREARM = M.MAV_SYS_STATUS_PREARM_CHECK


def _with_link(f: Flight) -> GcsLink:
    """A ground-station link on the flight's FC that also gets its GPS samples (as the
    process's link does: GPS present in SYS_STATUS)."""
    link = GcsLink(f.fc, destinations=(), clock=lambda: 0.0)
    f.links.append(link)
    real = f.fc.handle_gps

    def handle_gps(sample):
        real(sample)
        link.handle_gps(sample, forward=False)

    f.fc.handle_gps = handle_gps  # type: ignore[method-assign]
    f.run(0.2)  # a GPS sample (10 Hz) or two
    return link


def _sys_status(link: GcsLink):
    return link.build(M.MAVLINK_MSG_ID_SYS_STATUS)


def _healthy(link: GcsLink, bit: int) -> bool:
    s = _sys_status(link)
    assert s.onboard_control_sensors_present & bit, "the part is reported present"
    return bool(s.onboard_control_sensors_health & bit)


def _unhealthy_bits(link: GcsLink) -> set[int]:
    s = _sys_status(link)
    bad = (s.onboard_control_sensors_present & s.onboard_control_sensors_enabled
           & ~s.onboard_control_sensors_health)
    return {1 << b for b in range(32) if bad >> b & 1}


def _gcs_view(link: GcsLink) -> list[str]:
    """quad-gcs status of this SYS_STATUS."""
    state = TelemetryState().updated("SYS_STATUS", _sys_status(link), 0.0)
    return status_lines(state, 0.0)


@pytest.fixture(scope="module")
def _hover_link():
    f = hovering(3.0)
    return f, _with_link(f)


def test_a_hovering_vehicle_reports_every_sensor_and_controller_healthy(_hover_link):
    f, link = _hover_link
    assert _unhealthy_bits(link) == set()
    s = _sys_status(link)
    for bit in (*SENSORS, MOTORS, *CONTROL):
        assert s.onboard_control_sensors_present & bit and s.onboard_control_sensors_health & bit
    assert "health: all OK" in _gcs_view(link)


def test_a_silent_barometer_clears_its_bit_and_its_return_sets_it_again():
    f = hovering(3.0)
    link = _with_link(f)
    f.fault = without(BITS_BARO)
    f.run(f.fc.intake.params.baro_timeout_s + 0.1)
    assert _unhealthy_bits(link) == {M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE}
    assert "health: unhealthy baro" in _gcs_view(link)
    f.fault = None
    f.run(0.5)
    assert _healthy(link, M.MAV_SYS_STATUS_SENSOR_ABSOLUTE_PRESSURE)


def test_a_garbled_magnetometer_clears_the_mag_bit_until_it_reads_again():
    f = hovering(3.0)
    link = _with_link(f)
    f.fault = garbled(xmag=math.nan)
    f.run(0.1)
    assert _unhealthy_bits(link) == {M.MAV_SYS_STATUS_SENSOR_3D_MAG}
    f.fault = None
    f.run(0.5)
    assert _unhealthy_bits(link) == set()


def test_a_rejected_gyro_clears_the_gyro_and_ahrs_bits_and_recovery_sets_them():
    f = hovering(3.0)
    link = _with_link(f)
    f.fault = garbled(xgyro=math.nan)
    f.run(0.2)  # shorter than the IMU failsafe: still flying
    assert f.fc.output.armed
    assert _unhealthy_bits(link) == {M.MAV_SYS_STATUS_SENSOR_3D_GYRO, M.MAV_SYS_STATUS_AHRS}
    assert "health: unhealthy gyro, AHRS" in _gcs_view(link)
    f.fault = None
    f.run(0.2)
    assert _unhealthy_bits(link) == set()


def test_a_gps_loss_clears_the_gps_bit_until_fixes_return():
    f = hovering(3.0)
    link = _with_link(f)
    f.loop.pending_faults.append(
        fault_from_dict({"kind": "gps_loss", "mode": "no_data", "duration_s": 3.0}))
    f.run(f.fc.intake.params.gps_timeout_s + 0.3)
    assert _unhealthy_bits(link) == {M.MAV_SYS_STATUS_SENSOR_GPS}
    f.run(2.0)  # the loss ended after 3 s
    assert _healthy(link, M.MAV_SYS_STATUS_SENSOR_GPS)


def test_a_failed_motor_clears_the_motor_outputs_bit_until_the_next_flight():
    f = hovering(3.0)
    link = _with_link(f)
    f.loop.pending_faults.append(
        fault_from_dict({"kind": "motor", "index": 0, "efficiency": 0.0}))
    f.run(1.0, until=lambda f: bool(f.fc.failures.detections))
    assert f.fc.failures.first(FailureKind.MOTOR_FAILURE) is not None
    assert f.fc.output.armed
    assert MOTORS in _unhealthy_bits(link)
    assert "motors" in _gcs_view(link)[-2]
    f.run(5.0, until=lambda f: not f.fc.output.armed)  # impact: disarmed
    f.run(0.02)
    assert not f.fc.output.armed
    assert _healthy(link, MOTORS)


def test_a_loss_of_control_clears_the_attitude_and_rate_control_bits_until_disarmed():
    f = hovering(3.0)
    link = _with_link(f)
    # a tilt limit below the bank flown: a loss of control at once
    f.fc.detector.params = dataclasses.replace(f.fc.detector.params, max_tilt_rad=0.1,
                                               tilt_time_s=0.0)
    assert f.fc.set_mode(FlightMode.GUIDED).accepted
    f.fc.set_guided(Setpoint(altitude_m=f.fc.altitude.altitude_m, roll_rad=0.25))
    f.run(0.5)
    assert f.fc.failures.first(FailureKind.LOSS_OF_CONTROL) is not None
    assert set(CONTROL) <= _unhealthy_bits(link)
    assert _healthy(link, MOTORS)
    f.fc.disarm(force=True)
    f.run(0.02)
    assert all(_healthy(link, bit) for bit in CONTROL)


def test_a_lost_plant_clears_the_sensor_bits_and_refuses_arming_until_it_is_back():
    f = Flight()
    f.run(8.0)  # on the ground, the estimator converged: ready to arm
    link = _with_link(f)
    assert _healthy(link, PREARM) and _unhealthy_bits(link) == set()
    f.fc.set_sim_lost(True)
    assert _unhealthy_bits(link) == {*SENSORS, PREARM}
    assert "health: unhealthy gyro, accel, mag, baro, GPS, AHRS, pre-arm checks" in (
        _gcs_view(link))
    refused = f.fc.arm(force=True)
    assert not refused.accepted and "simulator lost" in refused.reason
    assert not f.fc.commander.armed
    f.fc.set_sim_lost(False)
    assert _unhealthy_bits(link) == set()
    assert f.fc.arm().accepted


def test_a_lost_plant_in_flight_clears_the_sensor_bits_only():
    f = hovering(3.0)
    link = _with_link(f)
    f.fc.set_sim_lost(True)
    assert _unhealthy_bits(link) == set(SENSORS)  # armed: no pre-arm, motors and control OK
    f.fc.set_sim_lost(False)
    assert _unhealthy_bits(link) == set()


# The rule itself --------------------------------------------------------------------
_OK = SensorStatus(True, "", 0)
_BAD = SensorStatus(False, "timeout", 1)
_ALL_OK = SensorHealth(0, _OK, _OK, _OK, _OK, _OK, _OK)


@pytest.mark.parametrize("sensor", ["accel", "gyro", "mag", "baro", "gps"])
def test_each_unhealthy_sensor_is_named_alone_except_the_imu_which_takes_the_ahrs(sensor):
    h = vehicle_health(dataclasses.replace(_ALL_OK, **{sensor: _BAD}), ahrs_converged=True,
                       baro_in_use=True, failures=DetectorStatus(), sim_lost=False)
    assert h.unhealthy == ((sensor, "ahrs") if sensor in ("accel", "gyro") else (sensor,))


def test_the_baro_is_unhealthy_while_the_altitude_filter_does_not_use_it():
    h = vehicle_health(_ALL_OK, ahrs_converged=True, baro_in_use=False,
                       failures=DetectorStatus(), sim_lost=False)
    assert h.unhealthy == ("baro",)


def test_an_impact_is_no_motor_or_control_failure():
    impact = DetectorStatus((Detection(FailureKind.IMPACT, 0, 0, None, "bump"),))
    h = vehicle_health(_ALL_OK, ahrs_converged=True, baro_in_use=True, failures=impact,
                       sim_lost=False)
    assert h.unhealthy == ()
