"""Flight log: raw rows to named columns (frames, units, decimation, missing data)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import pytest

from firmware_py.flight_log import (
    COLUMNS,
    NAVIGATION_COLUMNS,
    SENSOR_COLUMNS,
    SETPOINT_COLUMNS,
    VELOCITY_ESTIMATE_COLUMNS,
    FlightLog,
)
from quadbase.rotations import euler_to_quat


@dataclass
class _Att:
    roll_rad: float
    pitch_rad: float
    yaw_rad: float


@dataclass
class _Alt:
    altitude_m: float
    climb_rate_m_s: float


@dataclass
class _Out:
    commands: tuple
    armed: bool


@dataclass
class FakeFC:
    attitude: _Att | None = None
    altitude: _Alt | None = None
    output: _Out = field(default_factory=lambda: _Out((0.1, 0.2, 0.3, 0.4), True))


def _state(roll=0.0, pitch=0.0, yaw=0.0, ned=(1.0, 2.0, -3.0), vel=(0.0, 0.0, -0.5)):
    return (*ned, *vel, *euler_to_quat(roll, pitch, yaw), 0.0, 0.0, 0.0)


def test_true_attitude_altitude_and_climb_follow_the_ned_frd_conventions():
    log = FlightLog(setpoints=False)
    log.add(0.0, _state(math.radians(10), math.radians(-5), math.radians(30)), FakeFC())
    c = log.columns()
    assert list(c) == list(COLUMNS)
    assert c["true_roll_deg"][0] == pytest.approx(10.0)
    assert c["true_pitch_deg"][0] == pytest.approx(-5.0)
    assert c["true_yaw_deg"][0] == pytest.approx(30.0)
    assert c["true_altitude_m"][0] == 3.0 and c["down_m"][0] == -3.0
    assert c["true_climb_m_s"][0] == 0.5
    assert [c[f"esc_{i}"][0] for i in range(4)] == [0.1, 0.2, 0.3, 0.4]


def test_estimate_in_degrees_and_missing_estimate_or_truth_is_nan():
    log = FlightLog(setpoints=False)
    fc = FakeFC(_Att(math.radians(1), math.radians(2), math.radians(3)), _Alt(4.0, 0.5))
    log.add(0.0, _state(), fc)
    log.add(0.004, None, FakeFC())
    c = log.columns()
    assert c["est_roll_deg"][0] == pytest.approx(1.0) and c["est_yaw_deg"][0] == pytest.approx(3)
    assert (c["est_altitude_m"][0], c["est_climb_m_s"][0]) == (4.0, 0.5)
    assert np.isnan(c["est_roll_deg"][1]) and np.isnan(c["north_m"][1])


def test_every_keeps_one_row_in_n_and_setpoints_are_columns():
    log = FlightLog(every=3, setpoints=True)
    for k in range(7):
        log.add(k * 0.004, _state(), FakeFC(),
                {"altitude": float(k), "roll": 1.0, "pitch": 2.0, "yaw": 3.0})
    c = log.columns()
    assert len(log) == 3
    np.testing.assert_array_equal(c["sp_altitude_m"], [0.0, 3.0, 6.0])
    assert set(SETPOINT_COLUMNS) <= set(c)


@pytest.mark.parametrize("every", [0, -1, 1.5, True])
def test_bad_decimation_is_a_value_error(every):
    with pytest.raises(ValueError, match="every"):
        FlightLog(every=every)


@dataclass
class _Pos:
    north_m: float
    east_m: float
    vel_north_m_s: float
    vel_east_m_s: float
    valid: bool = True


@dataclass
class _PosSp:
    north_m: float
    east_m: float


@dataclass
class NavFC(FakeFC):
    position: _Pos | None = None
    position_setpoint: _PosSp | None = None


def test_navigation_columns_hold_truth_velocity_estimate_and_position_setpoint():
    log = FlightLog(setpoints=False, navigation=True)
    log.add(0.0, _state(vel=(1.5, -2.5, 0.0)),
            NavFC(position=_Pos(3.0, 4.0, 0.5, -0.5), position_setpoint=_PosSp(10.0, 20.0)))
    c = log.columns()
    assert list(c) == list(COLUMNS) + list(NAVIGATION_COLUMNS)
    assert (c["true_vel_north_m_s"][0], c["true_vel_east_m_s"][0]) == (1.5, -2.5)
    assert (c["est_north_m"][0], c["est_east_m"][0]) == (3.0, 4.0)
    assert (c["est_vel_north_m_s"][0], c["est_vel_east_m_s"][0]) == (0.5, -0.5)
    assert (c["sp_north_m"][0], c["sp_east_m"][0]) == (10.0, 20.0)


@pytest.mark.parametrize("fc", [FakeFC(), NavFC(), NavFC(position=_Pos(1, 2, 3, 4, False))],
                         ids=["no-such-attributes", "none-yet", "invalid-estimate"])
def test_navigation_columns_are_nan_where_the_controller_has_no_value(fc):
    log = FlightLog(setpoints=False, navigation=True)
    log.add(0.0, _state(), fc)
    c = log.columns()
    assert all(np.isnan(c[name][0]) for name in NAVIGATION_COLUMNS[2:])


def test_other_runs_have_no_navigation_columns():
    log = FlightLog(setpoints=True)
    log.add(0.0, _state(), NavFC(position=_Pos(3.0, 4.0, 0.5, -0.5)),
            {"altitude": 1.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0})
    assert not set(NAVIGATION_COLUMNS) & set(log.columns())


@dataclass
class _Home:
    lat_deg: float
    lon_deg: float
    alt_amsl_m: float
    north_m: float
    east_m: float


@dataclass
class HomeFC(NavFC):
    home: _Home | None = None


def test_estimate_and_setpoint_are_logged_in_the_truth_frame():
    from quadbase.geo import PX4_HOME, LocalProjection

    truth = LocalProjection(*PX4_HOME)
    # the controller's origin is 0.7 m north, 0.3 m west of the truth's: home stands on
    # the truth's (2, 1) and is (1.3, 1.3) in the controller's frame
    lat, lon, alt = truth.to_geodetic(2.0, 1.0, 0.0)
    fc = HomeFC(position=_Pos(1.3, 1.3, 0.5, -0.5), position_setpoint=_PosSp(10.0, 20.0),
                home=_Home(lat, lon, alt, 1.3, 1.3))
    log = FlightLog(setpoints=False, navigation=True, truth_frame=truth)
    log.add(0.0, _state(), fc)
    log.add(0.004, _state(), HomeFC(position=_Pos(1.3, 1.3, 0.5, -0.5)))  # no home yet
    c = log.columns()
    assert (c["est_north_m"][0], c["est_east_m"][0]) == pytest.approx((2.0, 1.0), abs=1e-6)
    assert (c["sp_north_m"][0], c["sp_east_m"][0]) == pytest.approx((10.7, 19.7), abs=1e-6)
    assert (c["est_vel_north_m_s"][0], c["est_vel_east_m_s"][0]) == (0.5, -0.5)
    assert np.isnan(c["est_north_m"][1]) and c["est_vel_north_m_s"][1] == 0.5


@dataclass
class _Sample:
    xgyro: float = 0.1
    ygyro: float = -0.2
    zgyro: float = 0.3
    xacc: float = 0.5
    yacc: float = -0.4
    zacc: float = -9.7


def test_sensor_columns_come_last_with_the_raw_sample_and_the_true_body_rates():
    log = FlightLog(setpoints=True, sensors=True)
    state = (*_state()[:10], 0.7, -0.8, 0.9)
    log.add(0.0, state, FakeFC(), {"altitude": 1.0, "roll": 0.0, "pitch": 0.0, "yaw": 0.0},
            _Sample())
    c = log.columns()
    assert list(c) == [*COLUMNS, *SETPOINT_COLUMNS, *SENSOR_COLUMNS,
                       *VELOCITY_ESTIMATE_COLUMNS]
    assert [c[n][0] for n in SENSOR_COLUMNS[:6]] == [0.1, -0.2, 0.3, 0.5, -0.4, -9.7]
    assert [c[n][0] for n in SENSOR_COLUMNS[7:]] == [0.7, -0.8, 0.9]


def test_battery_voltage_is_the_flight_controllers_reading_else_nan():
    log = FlightLog(setpoints=False, sensors=True)
    log.add(0.0, _state(), FakeFC(), None, _Sample())
    fc = FakeFC()
    fc.battery_voltage_v = 11.1  # type: ignore[attr-defined]
    log.add(0.004, None, fc, None, None)
    c = log.columns()
    assert np.isnan(c["battery_v"][0]) and c["battery_v"][1] == 11.1
    assert np.isnan(c["gyro_x_rad_s"][1]) and np.isnan(c["true_p_rad_s"][1])


def test_sensor_log_has_the_horizontal_velocity_estimate_nan_while_invalid():
    log = FlightLog(setpoints=False, sensors=True)
    log.add(0.0, _state(), NavFC(position=_Pos(3.0, 4.0, 0.5, -0.5)), None, _Sample())
    log.add(0.004, _state(), NavFC(position=_Pos(3.0, 4.0, 0.5, -0.5, False)), None,
            _Sample())
    log.add(0.008, _state(), FakeFC(), None, _Sample())
    c = log.columns()
    assert (c["est_vel_north_m_s"][0], c["est_vel_east_m_s"][0]) == (0.5, -0.5)
    assert np.isnan(c["est_vel_north_m_s"][1:]).all()


def test_navigation_sensor_log_has_each_velocity_column_once():
    log = FlightLog(setpoints=False, navigation=True, sensors=True)
    log.add(0.0, _state(), NavFC(position=_Pos(3.0, 4.0, 0.5, -0.5)), None, _Sample())
    c = log.columns()
    assert list(c) == [*COLUMNS, *NAVIGATION_COLUMNS, *SENSOR_COLUMNS]
    assert c["est_vel_east_m_s"][0] == -0.5


def test_without_sensors_the_columns_are_those_of_before():
    log = FlightLog(setpoints=False)
    log.add(0.0, _state(), FakeFC(), None, _Sample())
    assert list(log.columns()) == list(COLUMNS)
