"""Tests of firmware_py.intake: validation, health, time base, baro reference, GPS."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from firmware_py.intake import (
    RESET_BIT,
    IntakeParams,
    SensorIntake,
    gps_sample_from_hil_gps,
)
from firmware_py.messages import BaroSample, GpsSample, ImuSample, IntakeResult, MagSample

G = 9.80665
ALL_BITS = 0x1FFF
IMU_BITS = 0x3F
MAG_BITS = 0x1C0
BARO_BITS = (1 << 9) | (1 << 11) | (1 << 12)
EPOCH_US = 1_700_000_000_000_000  # a Unix-epoch time base (2023) in microseconds


@dataclasses.dataclass
class HilSensor:
    """Stand-in for a HIL_SENSOR message: same field names, vehicle at rest, level."""

    time_usec: int = 0
    xacc: float = 0.0
    yacc: float = 0.0
    zacc: float = -G
    xgyro: float = 0.0
    ygyro: float = 0.0
    zgyro: float = 0.0
    xmag: float = 0.216
    ymag: float = 0.0
    zmag: float = 0.429
    abs_pressure: float = 954.6
    diff_pressure: float = 0.0
    pressure_alt: float = 500.0
    temperature: float = 15.0
    fields_updated: int = ALL_BITS


@dataclasses.dataclass
class HilGps:
    """Stand-in for a HIL_GPS message (raw MAVLink integers)."""

    time_usec: int = 1_000_000
    fix_type: int = 3
    lat: int = 473977420
    lon: int = 85455940
    alt: int = 488000
    eph: int = 120
    epv: int = 250
    vel: int = 50
    vn: int = 30
    ve: int = -40
    vd: int = 5
    cog: int = 0
    satellites_visible: int = 12


def feed(intake: SensorIntake, n: int, t0_us: int = 0, step_us: int = 4000,
         **fields) -> list[IntakeResult]:
    """Feed n messages at a fixed rate; return the results."""
    return [intake.update(HilSensor(time_usec=t0_us + i * step_us, **fields))
            for i in range(n)]


def test_valid_message_gives_typed_samples_in_si_units():
    result = SensorIntake().update(HilSensor(time_usec=4000, xacc=0.1, ygyro=0.02))
    assert isinstance(result.imu, ImuSample)
    assert result.imu.accel_frd_m_s2 == (0.1, 0.0, -G)
    assert result.imu.gyro_frd_rad_s == (0.0, 0.02, 0.0)
    assert isinstance(result.mag, MagSample) and result.mag.field_frd_gauss == (0.216, 0.0, 0.429)
    assert isinstance(result.baro, BaroSample)
    assert (result.baro.pressure_hpa, result.baro.pressure_alt_m,
            result.baro.temperature_degc) == (954.6, 500.0, 15.0)
    assert result.imu.time_us == result.mag.time_us == result.time_us == 4000
    assert result.time_ok and not result.reset


def test_numpy_scalars_become_python_floats():
    result = SensorIntake().update(HilSensor(xacc=np.float32(0.5), zgyro=np.float64(0.1)))
    assert all(type(v) is float for v in result.imu.accel_frd_m_s2 + result.imu.gyro_frd_rad_s)


def test_accepts_a_pymavlink_hil_sensor_message():
    common = pytest.importorskip("pymavlink.dialects.v20.common")
    msg = common.MAVLink_hil_sensor_message(
        EPOCH_US, 0.0, 0.0, -G, 0.01, 0.0, 0.0, 0.216, 0.0, 0.429, 954.6, 0.0, 500.0, 15.0,
        ALL_BITS, 0)
    result = SensorIntake().update(msg)
    assert result.imu.gyro_frd_rad_s == pytest.approx((0.01, 0.0, 0.0))
    assert result.imu.accel_frd_m_s2[2] == pytest.approx(-G, rel=1e-6)  # float32 on the wire
    assert result.mag is not None and result.baro is not None


@pytest.mark.parametrize(("bits", "has_imu", "has_mag", "has_baro"), [
    (ALL_BITS, True, True, True),
    (IMU_BITS, True, False, False),
    (IMU_BITS | MAG_BITS, True, True, False),
    (IMU_BITS | (1 << 9), True, False, True),  # abs_pressure alone updates the baro
    (0x7, False, False, False),  # accel without gyro: no ImuSample
    (MAG_BITS | BARO_BITS, False, True, True),
])
def test_fields_updated_selects_the_sensors_taken(bits, has_imu, has_mag, has_baro):
    result = SensorIntake().update(HilSensor(fields_updated=bits))
    assert (result.imu is not None, result.mag is not None,
            result.baro is not None) == (has_imu, has_mag, has_baro)


def test_sensors_become_healthy_after_recover_samples():
    intake = SensorIntake(IntakeParams(recover_samples=5))
    results = feed(intake, 5)
    assert not results[3].health.accel.healthy
    assert results[3].health.accel.reason == "no data"
    health = results[4].health
    assert health.imu_healthy and health.mag.healthy and health.baro.healthy
    assert health.clock.healthy and not health.gps.healthy


BAD_VALUES = [
    ("xacc", math.nan, "accel", "xacc not finite"),
    ("yacc", math.inf, "accel", "yacc not finite"),
    ("zacc", -16 * G * 1.5 - 1.0, "accel", "|zacc| >"),
    ("xgyro", math.nan, "gyro", "xgyro not finite"),
    ("zgyro", 36.0, "gyro", "|zgyro| >"),
    ("xmag", -math.inf, "mag", "xmag not finite"),
    ("ymag", 4.5, "mag", "|ymag| >"),
    ("abs_pressure", 250.0, "baro", "abs_pressure outside"),
    ("abs_pressure", 1250.0, "baro", "abs_pressure outside"),
    ("abs_pressure", math.nan, "baro", "abs_pressure not finite"),
    ("pressure_alt", math.inf, "baro", "pressure_alt not finite"),
    ("temperature", math.nan, "baro", "temperature not finite"),
]
SAMPLE_OF = {"accel": "imu", "gyro": "imu", "mag": "mag", "baro": "baro"}


@pytest.mark.parametrize(("field", "value", "sensor", "reason"), BAD_VALUES)
def test_bad_value_rejects_only_its_sensor(field, value, sensor, reason):
    intake = SensorIntake()
    feed(intake, 20)
    result = intake.update(HilSensor(time_usec=20 * 4000, **{field: value}))
    status = getattr(result.health, sensor)
    assert not status.healthy and reason in status.reason and status.reject_count == 1
    assert getattr(result, SAMPLE_OF[sensor]) is None
    for other, attr in SAMPLE_OF.items():
        if attr != SAMPLE_OF[sensor]:
            assert getattr(result, attr) is not None
            assert getattr(result.health, other).healthy
    assert result.time_ok


def test_zero_magnetic_field_is_rejected():
    result = SensorIntake().update(HilSensor(xmag=0.0, ymag=0.0, zmag=0.0))
    assert result.mag is None and "|mag| <" in result.health.mag.reason


def test_rejected_sensor_recovers_after_n_good_samples_and_counts_rejections():
    intake = SensorIntake(IntakeParams(recover_samples=10))
    feed(intake, 20)
    for k in range(3):
        intake.update(HilSensor(time_usec=(20 + k) * 4000, xgyro=math.nan))
    results = feed(intake, 10, t0_us=23 * 4000)
    assert all(r.imu is not None for r in results)  # valid samples pass while recovering
    assert not results[8].health.gyro.healthy
    assert results[9].health.gyro.healthy
    assert results[9].health.gyro.reject_count == 3 and results[9].health.gyro.reason == ""


def test_recovering_sensor_is_withheld_when_configured():
    intake = SensorIntake(IntakeParams(recover_samples=4, pass_while_recovering=False))
    results = feed(intake, 6)
    assert [r.mag is not None for r in results] == [False, False, False, True, True, True]


def test_health_record_is_reused_while_nothing_changes():
    results = feed(SensorIntake(), 30)
    assert results[-1].health is results[-2].health


def test_sensor_times_out_without_updates():
    intake = SensorIntake(IntakeParams(mag_timeout_s=0.5))
    feed(intake, 20)
    quiet = feed(intake, 150, t0_us=20 * 4000, fields_updated=IMU_BITS | BARO_BITS)
    assert quiet[100].health.mag.healthy  # 0.4 s without mag
    assert not quiet[-1].health.mag.healthy and quiet[-1].health.mag.reason == "timeout"
    assert quiet[-1].health.baro.healthy and quiet[-1].health.imu_healthy


def test_gps_times_out_when_fixes_stop():
    intake = SensorIntake(IntakeParams(recover_samples=1, gps_timeout_s=2.0))
    intake.update_gps(gps_sample_from_hil_gps(HilGps(time_usec=0)))
    assert intake.health.gps.healthy
    results = feed(intake, 700, t0_us=4000)  # 2.8 s of HIL_SENSOR without HIL_GPS
    assert results[400].health.gps.healthy  # 1.6 s
    assert not results[-1].health.gps.healthy and results[-1].health.gps.reason == "timeout"


def test_baro_altitude_is_referenced_to_the_start():
    rng = np.random.default_rng(7)
    intake = SensorIntake(IntakeParams(baro_ref_samples=20))
    alts = [intake.update(HilSensor(time_usec=i * 4000,
                                    pressure_alt=500.0 + rng.normal(0.0, 0.1))).baro_alt_m
            for i in range(200)]
    assert all(a is None for a in alts[:19])
    assert intake.baro_reference_m == pytest.approx(500.0, abs=0.1)
    assert np.mean(alts[19:]) == pytest.approx(0.0, abs=0.05)  # ~ 0 m above start
    lifted = intake.update(HilSensor(time_usec=200 * 4000, pressure_alt=505.0))
    assert lifted.baro_alt_m == pytest.approx(5.0 - (intake.baro_reference_m - 500.0))


@pytest.mark.parametrize("t0_us", [0, EPOCH_US])
def test_dt_comes_from_consecutive_time_stamps(t0_us):
    results = feed(SensorIntake(), 3, t0_us=t0_us, step_us=2500)
    assert results[0].dt_s == IntakeParams().dt_nominal_s  # nothing to difference yet
    assert results[1].dt_s == pytest.approx(0.0025) and results[2].dt_s == pytest.approx(0.0025)


@pytest.mark.parametrize(("step_us", "expected_s"), [(100, 0.0005), (1_000_000, 0.02)])
def test_dt_is_clamped_and_counted(step_us, expected_s):
    results = feed(SensorIntake(), 3, step_us=step_us)
    assert results[2].dt_s == pytest.approx(expected_s)
    assert results[2].health.dt_clamped_count == 2


@pytest.mark.parametrize("bad_time_us", [40_000, 39_000, 0])
def test_non_increasing_time_stamp_is_skipped_and_flagged(bad_time_us):
    intake = SensorIntake()
    feed(intake, 11)  # last accepted: 40 000 us
    skipped = intake.update(HilSensor(time_usec=bad_time_us))
    assert not skipped.time_ok and skipped.dt_s == 0.0
    assert skipped.imu is None and skipped.mag is None and skipped.baro is None
    assert not skipped.health.clock.healthy and skipped.health.clock.reject_count == 1
    assert "non-increasing" in skipped.health.clock.reason
    after = intake.update(HilSensor(time_usec=44_000))
    assert after.time_ok and after.dt_s == pytest.approx(0.004)  # from the last good stamp


def test_non_finite_time_stamp_is_skipped():
    intake = SensorIntake()
    feed(intake, 3)
    result = intake.update(HilSensor(time_usec=math.nan))
    assert not result.time_ok and result.imu is None
    assert result.health.clock.reason == "time_usec not finite"


def test_persistent_backward_jump_adopts_the_new_time_base():
    intake = SensorIntake(IntakeParams(time_resync_samples=5))
    feed(intake, 10, t0_us=EPOCH_US)
    restarted = feed(intake, 7, t0_us=0)
    assert [r.time_ok for r in restarted] == [False] * 4 + [True] * 3
    assert restarted[4].dt_s == IntakeParams().dt_nominal_s
    assert restarted[5].dt_s == pytest.approx(0.004)


def test_one_stray_time_stamp_far_ahead_does_not_move_the_clock():
    intake = SensorIntake()
    feed(intake, 10)
    stray = intake.update(HilSensor(time_usec=14_061_771_857_530_184_762))
    assert not stray.time_ok and "ahead" in stray.health.clock.reason
    after = feed(intake, 3, t0_us=40_000)
    assert all(r.time_ok and not r.rebased for r in after)
    assert after[0].dt_s == pytest.approx(0.004)


def test_a_persistent_forward_jump_is_adopted_and_flagged_as_a_new_time_base():
    intake = SensorIntake(IntakeParams(time_resync_samples=5))
    feed(intake, 10)
    jumped = feed(intake, 7, t0_us=3_600_000_000)
    assert [r.time_ok for r in jumped] == [False] * 4 + [True] * 3
    assert [r.rebased for r in jumped] == [False] * 4 + [True] + [False] * 2
    assert jumped[5].dt_s == pytest.approx(0.004)


def test_a_restarted_clock_is_flagged_as_a_new_time_base():
    intake = SensorIntake(IntakeParams(time_resync_samples=5))
    feed(intake, 10, t0_us=EPOCH_US)
    restarted = feed(intake, 6, t0_us=0)
    assert [r.rebased for r in restarted] == [False] * 4 + [True, False]
    reset = intake.update(HilSensor(time_usec=0, fields_updated=ALL_BITS | RESET_BIT))
    assert reset.reset and reset.rebased


def test_reset_bit_reanchors_time_and_baro_reference_on_its_rising_edge():
    intake = SensorIntake(IntakeParams(baro_ref_samples=3))
    feed(intake, 10, t0_us=EPOCH_US)
    first = intake.update(HilSensor(time_usec=0, pressure_alt=800.0,
                                    fields_updated=ALL_BITS | RESET_BIT))
    assert first.reset and first.time_ok and first.dt_s == IntakeParams().dt_nominal_s
    assert first.baro_alt_m is None and intake.baro_reference_m is None
    held = feed(intake, 3, t0_us=4000, pressure_alt=800.0, fields_updated=ALL_BITS | RESET_BIT)
    assert not any(r.reset for r in held)  # level, not edge: acted on once
    assert intake.baro_reference_m == pytest.approx(800.0) and held[-1].baro_alt_m == 0.0


def test_gps_sample_from_hil_gps_converts_to_si():
    gps = gps_sample_from_hil_gps(HilGps())
    assert gps.lat_deg == pytest.approx(47.397742) and gps.lon_deg == pytest.approx(8.545594)
    assert gps.alt_amsl_m == pytest.approx(488.0)
    assert gps.vel_ned_m_s == pytest.approx((0.30, -0.40, 0.05))
    assert (gps.eph_m, gps.epv_m) == pytest.approx((1.2, 2.5))
    assert (gps.fix_type, gps.satellites, gps.time_us) == (3, 12, 1_000_000)


def test_gps_unknown_accuracy_and_satellites_are_marked():
    gps = gps_sample_from_hil_gps(HilGps(eph=65535, epv=65535, satellites_visible=255))
    assert gps.eph_m == math.inf and gps.epv_m == math.inf and gps.satellites == -1


def test_gps_valid_samples_pass_and_become_healthy():
    intake = SensorIntake(IntakeParams(recover_samples=3))
    samples = [intake.update_gps(gps_sample_from_hil_gps(HilGps(time_usec=k * 100_000)))
               for k in range(1, 4)]
    assert all(isinstance(s, GpsSample) for s in samples)
    assert intake.health.gps.healthy


@pytest.mark.parametrize(("change", "reason"), [
    ({"lat_deg": math.nan}, "lat_deg not finite"),
    ({"lat_deg": 91.0}, "lat_deg outside"),
    ({"lon_deg": -181.0}, "lon_deg outside"),
    ({"alt_amsl_m": math.inf}, "alt_amsl_m not finite"),
    ({"eph_m": -1.0}, "eph_m outside"),
    ({"vel_ned_m_s": (0.0, math.nan, 0.0)}, "vel_ned_m_s"),
    ({"fix_type": 2}, "fix_type 2 < 3"),
    ({"time_us": 100_000}, "non-increasing"),
])
def test_gps_bad_samples_are_rejected(change, reason):
    intake = SensorIntake()
    good = gps_sample_from_hil_gps(HilGps(time_usec=100_000))
    assert intake.update_gps(good) is not None
    bad = dataclasses.replace(good, time_us=200_000)
    bad = dataclasses.replace(bad, **change)
    assert intake.update_gps(bad) is None
    assert not intake.health.gps.healthy and reason in intake.health.gps.reason


def test_every_param_has_a_unit_and_a_doc():
    for f in dataclasses.fields(IntakeParams):
        assert f.metadata["unit"] and f.metadata["doc"], f.name


@pytest.mark.parametrize("change", [
    {"dt_min_s": 0.0}, {"dt_min_s": 0.03}, {"recover_samples": 0},
    {"pressure_min_hpa": 1300.0}, {"gyro_max_rad_s": math.nan}, {"dt_nominal_s": 0.05},
])
def test_invalid_params_raise(change):
    with pytest.raises(ValueError):
        IntakeParams(**change)
