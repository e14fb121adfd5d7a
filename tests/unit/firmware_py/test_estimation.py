"""Tests of firmware_py.estimation against analytic truth.

Truth attitudes and their sensor readings are built with scipy's Rotation (an
independent implementation of the Z-Y-X convention): accel = R^T (0, 0, -g),
mag = R^T m_ned, gyro = the body rate (+ bias + noise).
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from firmware_py.estimation import (
    AltitudeFilter,
    AltitudeFilterParams,
    AttitudeFilter,
    AttitudeFilterParams,
    Estimator,
    EstimatorParams,
    attitude_from_accel_mag,
)
from firmware_py.intake import SensorIntake
from firmware_py.messages import GpsSample

G = 9.80665
DT = 0.004  # 250 Hz
INCLINATION = math.radians(63.3)  # field dips 63.3 deg below the horizon (mid-Europe)
MAG_NED = (0.48 * math.cos(INCLINATION), 0.0, 0.48 * math.sin(INCLINATION))
SEED = 20240611


def rotation(roll_deg: float, pitch_deg: float, yaw_deg: float) -> Rotation:
    return Rotation.from_euler("ZYX", [yaw_deg, pitch_deg, roll_deg], degrees=True)


def readings(rot: Rotation, mag_ned=MAG_NED) -> tuple[np.ndarray, np.ndarray]:
    """Noise-free accel [m/s^2] and mag [gauss] in body FRD for one or many attitudes."""
    inv = rot.inv()
    return inv.apply([0.0, 0.0, -G]), inv.apply(mag_ned)


def error_deg(q_wxyz, truth: Rotation) -> float:
    w, x, y, z = q_wxyz
    return float(np.degrees((Rotation.from_quat([x, y, z, w]).inv() * truth).magnitude()))


def as_q_wxyz(rot: Rotation) -> tuple[float, float, float, float]:
    x, y, z, w = rot.as_quat()
    return (w, x, y, z)


def run(filt: AttitudeFilter, truth: Rotation, gyro: np.ndarray, accel: np.ndarray,
        mag: np.ndarray) -> np.ndarray:
    """Feed per-step arrays; return the attitude error [deg] after every step."""
    errors = np.empty(len(gyro))
    for k in range(len(gyro)):
        filt.update(DT, tuple(gyro[k].tolist()), tuple(accel[k].tolist()),
                    tuple(mag[k].tolist()))
        errors[k] = error_deg(filt.q_wxyz, truth[k])
    return errors


def static_case(rot: Rotation, seconds: float, bias=(0.0, 0.0, 0.0), gyro_noise=0.0,
                accel_noise=0.0, mag_noise=0.0, seed=SEED):
    n = round(seconds / DT)
    rng = np.random.default_rng(seed)
    accel, mag = readings(rot)
    truth = Rotation.concatenate([rot] * n)
    gyro = np.tile(bias, (n, 1)) + rng.normal(0.0, gyro_noise, (n, 3))
    return (truth, gyro, np.tile(accel, (n, 1)) + rng.normal(0.0, accel_noise, (n, 3)),
            np.tile(mag, (n, 1)) + rng.normal(0.0, mag_noise, (n, 3)))


def test_level_and_north_at_rest_gives_zero_angles():
    filt = AttitudeFilter()
    accel, mag = readings(rotation(0, 0, 0))
    for _ in range(250):
        filt.update(DT, (0.0, 0.0, 0.0), tuple(accel), tuple(mag))
    est = filt.estimate(1)
    assert (est.roll_rad, est.pitch_rad, est.yaw_rad) == pytest.approx((0, 0, 0), abs=1e-12)
    assert est.q_wxyz == pytest.approx((1.0, 0.0, 0.0, 0.0), abs=1e-12)


@pytest.mark.parametrize("euler_deg", [
    (30.0, -20.0, 135.0), (-45.0, 10.0, -100.0), (5.0, 60.0, 10.0), (170.0, 0.0, 45.0),
    (0.0, -80.0, -179.0),
])
def test_static_tilted_attitude_is_recovered(euler_deg):
    truth = rotation(*euler_deg)
    accel, mag = readings(truth)
    filt = AttitudeFilter()
    for _ in range(500):
        filt.update(DT, (0.0, 0.0, 0.0), tuple(accel), tuple(mag))
    assert error_deg(filt.q_wxyz, truth) < 1e-6
    assert np.degrees(filt.euler_rad()) == pytest.approx(euler_deg, abs=1e-6)


def test_initial_attitude_includes_the_declination():
    declination = math.radians(10.0)
    truth = rotation(10.0, -5.0, 40.0)
    field = Rotation.from_euler("Z", declination).apply(MAG_NED)  # field 10 deg east
    accel, mag = readings(truth, field)
    q = attitude_from_accel_mag(tuple(accel), tuple(mag), declination)
    assert error_deg(q, truth) < 1e-9



@pytest.mark.parametrize("offset_deg", [(20, 20, 20), (-20, -20, -20), (20, 0, 0),
                                        (0, -20, 0), (0, 0, 20)])
def test_converges_from_20_degree_error_within_3_seconds(offset_deg):
    truth_rot = rotation(0.0, 0.0, 0.0)
    truth, gyro, accel, mag = static_case(truth_rot, 15.0)
    filt = AttitudeFilter()
    filt.reset(as_q_wxyz(truth_rot * rotation(*offset_deg)))
    errors = run(filt, truth, gyro, accel, mag)
    assert errors[0] > 19.0
    assert errors[round(3.0 / DT):].max() < 1.5  # within 1.5 deg after 3 s
    assert errors[round(10.0 / DT):].max() < 0.3
    assert filt.converged


# a heading noise of 3 deg RMS (per-axis field noise over the horizontal field) and an
# accel noise of 0.6 deg: the magnetometer's noise alone is above the 2 deg threshold
NOISY_MAG_GAUSS = MAG_NED[0] * math.radians(3.0)
NOISY = dict(gyro_noise=0.003, accel_noise=0.1, mag_noise=NOISY_MAG_GAUSS)


def converged_at(filt: AttitudeFilter, gyro, accel, mag) -> int | None:
    """Feed the samples; the index of the first one after which ``filt`` is converged."""
    for k in range(len(gyro)):
        filt.update(DT, tuple(gyro[k].tolist()), tuple(accel[k].tolist()),
                    tuple(mag[k].tolist()))
        if filt.converged:
            return k
    return None


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_a_right_attitude_converges_despite_a_noisy_magnetometer(seed):
    # a mean square of the innovations would read the 3 deg of noise as error forever
    truth, gyro, accel, mag = static_case(rotation(4.0, -3.0, 70.0), 8.0, seed=seed, **NOISY)
    k = converged_at(AttitudeFilter(), gyro, accel, mag)
    assert k is not None and k * DT < 7.0


@pytest.mark.parametrize("noise", [{}, NOISY], ids=["noise-free", "noisy"])
@pytest.mark.parametrize("offset_deg", [(0, 0, 25), (0, 0, -30), (10, 0, 0), (0, -10, 0),
                                        (7, 7, 20)])
def test_a_wrong_start_is_not_converged_until_its_error_is_below_the_threshold(
        offset_deg, noise):
    truth_rot = rotation(3.0, 2.0, -40.0)
    truth, gyro, accel, mag = static_case(truth_rot, 15.0, **noise)
    filt = AttitudeFilter()
    filt.reset(as_q_wxyz(truth_rot * rotation(*offset_deg)))
    errors = run(filt, truth, gyro, accel, mag)
    filt = AttitudeFilter()
    filt.reset(as_q_wxyz(truth_rot * rotation(*offset_deg)))
    k = converged_at(filt, gyro, accel, mag)
    threshold_deg = math.degrees(AttitudeFilterParams().converge_innovation_rad)
    assert k is not None
    # the error was well above the threshold for a while before (not declared at once)
    assert errors[: round(1.0 / DT)].max() > 3.0 * threshold_deg
    assert errors[k:].max() < threshold_deg


def test_constant_gyro_bias_is_estimated_and_rejected():
    bias = (0.02, -0.02, 0.02)
    truth, gyro, accel, mag = static_case(rotation(5.0, -3.0, 60.0), 40.0, bias=bias)
    filt = AttitudeFilter()
    converged_at = None
    errors = np.empty(len(gyro))
    for k in range(len(gyro)):
        filt.update(DT, tuple(gyro[k].tolist()), tuple(accel[k].tolist()),
                    tuple(mag[k].tolist()))
        errors[k] = error_deg(filt.q_wxyz, truth[k])
        if converged_at is None and filt.converged:
            converged_at = k
    assert converged_at is not None and converged_at * DT < 10.0
    assert errors.max() < 2.5  # before bias learning starts: ~ bias / initial gain
    assert errors[converged_at:].max() < 0.2
    assert filt.gyro_bias_frd_rad_s == pytest.approx(bias, abs=5e-4)
    assert filt.estimate(0).rates_frd_rad_s == pytest.approx((0, 0, 0), abs=5e-4)


def test_gyro_bias_estimate_is_bounded():
    params = AttitudeFilterParams(gyro_bias_max_rad_s=0.03)
    truth, gyro, accel, mag = static_case(rotation(0, 0, 0), 30.0, bias=(0.1, 0.0, 0.0))
    filt = AttitudeFilter(params)
    run(filt, truth, gyro, accel, mag)
    assert filt.gyro_bias_frd_rad_s[0] == pytest.approx(0.03)


def test_white_noise_keeps_attitude_rms_error_below_half_a_degree():
    truth, gyro, accel, mag = static_case(
        rotation(8.0, -4.0, 30.0), 30.0, gyro_noise=0.005, accel_noise=0.05,
        mag_noise=0.004)
    errors = run(AttitudeFilter(), truth, gyro, accel, mag)
    assert math.sqrt(np.mean(errors ** 2)) < 0.5


@pytest.mark.parametrize(("start_deg", "rate_rad_s"), [
    ((0.0, 0.0, 0.0), (0.0, 0.0, 0.5)),
    ((10.0, -20.0, 30.0), (0.3, -0.2, 0.5)),
    ((0.0, 5.0, 0.0), (1.0, 0.0, 0.0)),
])
def test_constant_rate_rotation_is_tracked(start_deg, rate_rad_s):
    n = round(10.0 / DT)
    times = np.arange(n) * DT
    truth = rotation(*start_deg) * Rotation.from_rotvec(np.outer(times, rate_rad_s))
    accel, mag = readings(truth)
    errors = run(AttitudeFilter(), truth, np.tile(rate_rad_s, (n, 1)), accel, mag)
    assert errors.max() < 0.01


def test_mag_corrects_yaw_without_disturbing_roll_and_pitch():
    truth = rotation(15.0, -10.0, 0.0)
    accel, mag = readings(truth)
    filt = AttitudeFilter()
    filt.reset(as_q_wxyz(rotation(15.0, -10.0, 30.0)))  # 30 deg yaw error only
    for _ in range(round(5.0 / DT)):
        filt.update(DT, (0.0, 0.0, 0.0), tuple(accel), tuple(mag))
        roll, pitch, _ = np.degrees(filt.euler_rad())
        assert (roll, pitch) == pytest.approx((15.0, -10.0), abs=1e-6)
    assert math.degrees(filt.euler_rad()[2]) == pytest.approx(0.0, abs=1.0)


@pytest.mark.parametrize("accel", [(0.0, 0.0, 0.0), (0.0, 6.0, -2.0 * G), (5.0, 0.0, -0.5 * G)])
def test_accel_far_from_one_g_does_not_correct_tilt(accel):
    filt = AttitudeFilter()
    start = as_q_wxyz(rotation(0.0, 0.0, 0.0))
    filt.reset(start)
    _, mag = readings(rotation(0.0, 0.0, 0.0))
    for _ in range(250):
        filt.update(DT, (0.0, 0.0, 0.0), accel, tuple(mag))
    assert filt.q_wxyz == pytest.approx(start, abs=1e-12)
    assert all(math.isfinite(c) for c in filt.q_wxyz)


def test_filter_waits_for_a_mag_sample_to_initialise():
    filt = AttitudeFilter()
    accel, mag = readings(rotation(0, 0, 90))
    filt.update(DT, (0.0, 0.0, 0.0), tuple(accel), None)
    assert not filt.initialised
    filt.update(DT, (0.0, 0.0, 0.0), tuple(accel), tuple(mag))
    assert filt.initialised and math.degrees(filt.euler_rad()[2]) == pytest.approx(90.0)


def test_heading_loop_is_independent_of_the_mag_rate():
    truth, gyro, accel, mag = static_case(rotation(0, 0, 0), 4.0)
    yaws = []
    for every in (1, 5):
        filt = AttitudeFilter()
        filt.reset(as_q_wxyz(rotation(0.0, 0.0, 10.0)))
        for k in range(len(gyro)):
            m = tuple(mag[k].tolist()) if k % every == 0 else None
            filt.update(DT, tuple(gyro[k].tolist()), tuple(accel[k].tolist()), m)
        yaws.append(math.degrees(filt.euler_rad()[2]))
    assert yaws[0] == pytest.approx(yaws[1], abs=0.05)


@pytest.mark.parametrize(("args", "name"), [
    ((0.0, (0, 0, 0), (0, 0, -G)), "dt_s"),
    ((-0.004, (0, 0, 0), (0, 0, -G)), "dt_s"),
    ((math.nan, (0, 0, 0), (0, 0, -G)), "dt_s"),
    ((DT, (0, 0), (0, 0, -G)), "gyro_frd_rad_s"),
    ((DT, (0, math.nan, 0), (0, 0, -G)), "gyro_frd_rad_s"),
    ((DT, (0, 0, 0), (0, 0, math.inf)), "accel_frd_m_s2"),
    ((DT, (0, 0, 0), (0, 0, -G), (0.2, math.nan, 0.4)), "mag_frd_gauss"),
])
def test_attitude_update_rejects_bad_arguments(args, name):
    filt = AttitudeFilter()
    filt.reset((1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=name):
        filt.update(*args)
    assert filt.q_wxyz == (1.0, 0.0, 0.0, 0.0)


@pytest.mark.parametrize("params_cls", [AttitudeFilterParams, AltitudeFilterParams])
def test_every_param_has_a_unit_and_a_doc(params_cls):
    for f in dataclasses.fields(params_cls):
        assert f.metadata["unit"] and f.metadata["doc"], f.name


@pytest.mark.parametrize("change", [
    {"accel_gain_1_s": 0.0}, {"bias_gain_1_s": -0.1}, {"accel_gate_min_g": 1.3},
    {"mag_declination_rad": math.nan}, {"converge_time_s": -1.0},
])
def test_invalid_attitude_params_raise(change):
    with pytest.raises(ValueError):
        AttitudeFilterParams(**change)


def smooth_climb(t: float, start_s=5.0, duration_s=5.0, height_m=5.0):
    """Cosine climb: altitude, climb rate and up acceleration at time t."""
    if t < start_s:
        return 0.0, 0.0, 0.0
    if t > start_s + duration_s:
        return height_m, 0.0, 0.0
    w = math.pi / duration_s
    phase = w * (t - start_s)
    return (0.5 * height_m * (1.0 - math.cos(phase)), 0.5 * height_m * w * math.sin(phase),
            0.5 * height_m * w * w * math.cos(phase))


@pytest.mark.parametrize("baro_every", [1, 5])  # baro at 250 Hz and at 50 Hz
def test_altitude_filter_tracks_a_smooth_climb(baro_every):
    rng = np.random.default_rng(SEED)
    filt = AltitudeFilter()
    errors, rate_errors = [], []
    for k in range(round(20.0 / DT)):
        t = k * DT
        h, v, a = smooth_climb(t)
        baro = h + rng.normal(0.0, 0.1) if k % baro_every == 0 else None
        filt.update(DT, -(a + G) + rng.normal(0.0, 0.05), baro)
        if t > 4.0:  # after the start transient (initialised on one noisy sample)
            errors.append(filt.altitude_m - h)
            rate_errors.append(filt.climb_rate_m_s - v)
    assert math.sqrt(np.mean(np.square(errors))) < 0.05
    assert math.sqrt(np.mean(np.square(rate_errors))) < 0.05
    assert np.abs(rate_errors).max() < 0.15
    assert filt.altitude_m == pytest.approx(5.0, abs=0.1)


def test_altitude_filter_learns_a_vertical_accel_bias():
    filt = AltitudeFilter()
    for _ in range(round(40.0 / DT)):
        filt.update(DT, -G + 0.2, 0.0)  # reads 0.2 m/s^2 too little up-force
    assert filt.accel_bias_m_s2 == pytest.approx(-0.2, abs=1e-3)
    assert filt.altitude_m == pytest.approx(0.0, abs=1e-3)
    assert filt.climb_rate_m_s == pytest.approx(0.0, abs=1e-3)


def test_second_order_altitude_filter_follows_baro_without_bias_state():
    filt = AltitudeFilter(AltitudeFilterParams(estimate_accel_bias=False))
    filt.update(DT, -G, 0.0)
    for _ in range(round(20.0 / DT)):
        filt.update(DT, -G, 2.0)
    assert filt.altitude_m == pytest.approx(2.0, abs=1e-3) and filt.accel_bias_m_s2 == 0.0


def test_altitude_filter_starts_at_the_first_baro_altitude():
    filt = AltitudeFilter()
    filt.update(DT, -G, None)
    assert not filt.initialised
    filt.update(DT, -G, 1.5)
    assert filt.initialised and filt.altitude_m == 1.5 and filt.climb_rate_m_s == 0.0


@pytest.mark.parametrize(("args", "name"), [
    ((0.0, -G, 0.0), "dt_s"), ((DT, math.nan, 0.0), "accel_down_m_s2"),
    ((DT, -G, math.inf), "baro_alt_m"),
])
def test_altitude_update_rejects_bad_arguments(args, name):
    with pytest.raises(ValueError, match=name):
        AltitudeFilter().update(*args)


@dataclasses.dataclass
class HilSensor:
    """Stand-in for a HIL_SENSOR message."""

    time_usec: int
    xacc: float
    yacc: float
    zacc: float
    xgyro: float
    ygyro: float
    zgyro: float
    xmag: float
    ymag: float
    zmag: float
    abs_pressure: float = 954.6
    diff_pressure: float = 0.0
    pressure_alt: float = 500.0
    temperature: float = 15.0
    fields_updated: int = 0x1FFF


def hil_messages(t0_us: int, seconds: float, euler_deg=(0.0, 0.0, 0.0), climb=False,
                 seed=SEED) -> list[HilSensor]:
    """Messages of a vehicle at a fixed attitude, at 500 m AMSL, optionally climbing."""
    rng = np.random.default_rng(seed)
    rot = rotation(*euler_deg)
    msgs = []
    for k in range(round(seconds / DT)):
        h, _, a = smooth_climb(k * DT) if climb else (0.0, 0.0, 0.0)
        accel = rot.inv().apply([0.0, 0.0, -(G + a)]) + rng.normal(0.0, 0.05, 3)
        mag = rot.inv().apply(MAG_NED)
        gyro = rng.normal(0.0, 0.005, 3)
        msgs.append(HilSensor(t0_us + k * 4000, *accel.tolist(), *gyro.tolist(),
                              *mag.tolist(), pressure_alt=500.0 + h + rng.normal(0.0, 0.1)))
    return msgs


def run_chain(msgs) -> list:
    intake, estimator = SensorIntake(), Estimator()
    return [estimator.update(intake.update(m)) for m in msgs]


def test_estimator_at_rest_at_500_m_amsl_reports_zero_altitude_and_level():
    outputs = run_chain(hil_messages(0, 10.0))
    attitude, altitude = outputs[-1]
    assert math.degrees(max(abs(attitude.roll_rad), abs(attitude.pitch_rad),
                            abs(attitude.yaw_rad))) < 0.3
    assert altitude.altitude_m == pytest.approx(0.0, abs=0.1)
    assert altitude.climb_rate_m_s == pytest.approx(0.0, abs=0.05)


def test_estimator_tracks_a_climb_while_tilted():
    msgs = hil_messages(0, 15.0, euler_deg=(10.0, -8.0, 45.0), climb=True)
    outputs = run_chain(msgs)
    errors = [alt.altitude_m - smooth_climb(k * DT)[0]
              for k, (_, alt) in enumerate(outputs) if k * DT > 4.0]
    assert math.sqrt(np.mean(np.square(errors))) < 0.1
    assert outputs[-1][1].altitude_m == pytest.approx(5.0, abs=0.15)
    assert math.degrees(outputs[-1][0].roll_rad) == pytest.approx(10.0, abs=0.5)


def test_unix_epoch_and_zero_time_bases_give_identical_estimates():
    zero = run_chain(hil_messages(0, 3.0))
    epoch = run_chain(hil_messages(1_700_000_000_000_000, 3.0))
    for (att0, alt0), (att1, alt1) in zip(zero, epoch, strict=True):
        assert (att0 is None) == (att1 is None) and (alt0 is None) == (alt1 is None)
        if att0 is not None:
            assert dataclasses.replace(att1, time_us=att0.time_us) == att0
        if alt0 is not None:
            assert dataclasses.replace(alt1, time_us=alt0.time_us) == alt0


def test_estimator_bridges_rejected_imu_samples():
    rate = 0.5
    msgs = []
    for k in range(500):
        truth = rotation(0.0, 0.0, math.degrees(rate * k * DT))
        accel, mag = readings(truth)
        gyro_z = math.nan if k % 10 == 5 else rate  # every 10th gyro sample is corrupt
        msgs.append(HilSensor(k * 4000, *accel.tolist(), 0.0, 0.0, gyro_z, *mag.tolist()))
    attitude, _ = run_chain(msgs)[-1]
    assert math.degrees(attitude.yaw_rad) == pytest.approx(math.degrees(rate * 499 * DT),
                                                           abs=0.01)


def test_estimator_resets_on_the_reset_flag():
    intake, estimator = SensorIntake(), Estimator()
    for m in hil_messages(0, 1.0, euler_deg=(0.0, 0.0, 30.0)):
        estimator.update(intake.update(m))
    after = hil_messages(0, 0.1, euler_deg=(0.0, 0.0, -60.0))
    after[0].fields_updated |= 1 << 31
    attitude, altitude = estimator.update(intake.update(after[0]))
    # re-initialised from this one noisy sample (a 90 deg jump, not a slow convergence)
    assert math.degrees(attitude.yaw_rad) == pytest.approx(-60.0, abs=3.0)
    assert not estimator.attitude_filter.converged
    assert altitude is None  # the baro reference is being taken again


# GPS-velocity-aided tilt ---------------------------------------------------------------
# A coordinated bank: the vehicle rolls to 12 deg and accelerates sideways at g tan(12 deg)
# holding altitude, so its specific force R^T (a - g) points along body -z at every
# instant: an accelerometer-only tilt correction sees "level" throughout.

GPS_DELAY_S = 0.11
GPS_EVERY = 25  # 10 Hz at 250 Hz
GPS_NOISE_M_S = 0.05


def bank_roll(t: float, start_s: float, hold_s: float, bank_deg=12.0, ramp_s=0.5) -> float:
    """Roll [rad]: cosine ramp to bank_deg at start_s, held hold_s, cosine ramp back."""
    bank = math.radians(bank_deg)
    end_s = start_s + ramp_s + hold_s
    if t <= start_s or t >= end_s + ramp_s:
        return 0.0
    if t < start_s + ramp_s:
        return 0.5 * bank * (1.0 - math.cos(math.pi * (t - start_s) / ramp_s))
    if t <= end_s:
        return bank
    return 0.5 * bank * (1.0 + math.cos(math.pi * (t - end_s) / ramp_s))


@dataclasses.dataclass
class Flight:
    """Truth of a banked flight on the IMU grid and its noisy sensor readings."""

    times: np.ndarray
    truth: Rotation
    roll_deg: np.ndarray
    vel_ned: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray
    mag: np.ndarray
    rng: np.random.Generator

    def gps_velocity(self, k: int, delay_s=GPS_DELAY_S) -> tuple[float, float, float]:
        """Noisy GPS velocity output at step k: the truth of delay_s earlier."""
        t = self.times[k] - delay_s
        v = [np.interp(t, self.times, self.vel_ned[:, i]) for i in range(3)]
        return tuple((np.array(v) + self.rng.normal(0.0, GPS_NOISE_M_S, 3)).tolist())


def banked_flight(seconds: float, start_s=8.0, hold_s=3.0, yaw_deg=30.0,
                  gyro_bias=(0.0, 0.0, 0.0), seed=SEED) -> Flight:
    """Hover, then a coordinated 12 deg bank of hold_s towards the body right side.

    Roll only (pitch 0, constant yaw), so the body rate is (roll rate, 0, 0); its value
    over each step is the roll change over that step, which the gyro integration then
    reproduces exactly. The horizontal acceleration is g tan(roll) towards the right
    wing, the velocity its sum over the steps (piecewise-constant acceleration).
    """
    n = round(seconds / DT)
    times = np.arange(n) * DT
    roll = np.array([bank_roll(t, start_s, hold_s) for t in times])
    yaw = math.radians(yaw_deg)
    truth = Rotation.from_euler("ZYX", np.column_stack([np.full(n, yaw), np.zeros(n), roll]))
    right = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    acc_ned = np.outer(G * np.tan(roll), right)
    vel_ned = np.cumsum(acc_ned * DT, axis=0)
    accel = truth.inv().apply(acc_ned - [0.0, 0.0, G])
    rng = np.random.default_rng(seed)
    gyro = np.zeros((n, 3))
    gyro[1:, 0] = np.diff(roll) / DT
    gyro += np.asarray(gyro_bias) + rng.normal(0.0, 0.005, (n, 3))
    return Flight(times, truth, np.degrees(roll), vel_ned, gyro,
                  accel + rng.normal(0.0, 0.05, (n, 3)), truth.inv().apply(MAG_NED), rng)


def gps_sample(time_us: int, vel_ned, fix_type=3) -> GpsSample:
    return GpsSample(time_us, 47.4, 8.5, 500.0, vel_ned, 0.3, 0.5, fix_type, 10)


def fly_chain(flight: Flight, gps_off_s=(math.inf, math.inf), params=None):
    """Intake + estimator as the flight controller runs them (GPS first in a cycle),
    without GPS from gps_off_s[0] to gps_off_s[1].

    Returns the roll error [deg] and whether GPS aided, after every step.
    """
    intake, estimator = SensorIntake(), Estimator(params)
    errors, aided = np.empty(len(flight.times)), np.empty(len(flight.times), dtype=bool)
    for k, t in enumerate(flight.times):
        t_us = round(t * 1e6)
        gps_on = not gps_off_s[0] <= t < gps_off_s[1]
        if k % GPS_EVERY == 0 and gps_on and t > GPS_DELAY_S:
            accepted = intake.update_gps(gps_sample(t_us, flight.gps_velocity(k)))
            if accepted is not None:
                estimator.update_gps(accepted)
        msg = HilSensor(t_us, *flight.accel[k].tolist(), *flight.gyro[k].tolist(),
                        *flight.mag[k].tolist(),
                        pressure_alt=500.0 + flight.rng.normal(0.0, 0.1))
        attitude, _ = estimator.update(intake.update(msg))
        errors[k] = math.degrees(attitude.roll_rad) - flight.roll_deg[k] if attitude else 0.0
        aided[k] = estimator.attitude_filter.gps_aided
    return errors, aided


BANK = slice(round(8.0 / DT), round(13.0 / DT))  # the manoeuvre and 1 s after it


def test_gps_velocity_keeps_roll_within_1_degree_while_accelerating_sideways():
    flight = banked_flight(14.0, gyro_bias=(0.004, -0.003, 0.002))
    errors, aided = fly_chain(flight)
    assert aided[BANK].all()
    assert np.abs(errors[BANK]).max() < 1.0
    assert math.sqrt(np.mean(errors[BANK] ** 2)) < 0.5


def test_without_gps_sideways_acceleration_drags_roll_towards_level():
    flight = banked_flight(14.0, gyro_bias=(0.004, -0.003, 0.002))
    errors, aided = fly_chain(flight, gps_off_s=(0.0, math.inf))
    assert not aided.any()
    assert errors[BANK].min() < -4.0  # the estimate lags the true 12 deg by several deg


def test_gps_loss_mid_manoeuvre_falls_back_to_the_accelerometer_smoothly():
    flight = banked_flight(24.0)
    lost_s, back_s = 9.5, 18.0  # lost 1 s into the bank, back 5.5 s after it
    errors, aided = fly_chain(flight, gps_off_s=(lost_s, back_s))
    timeout = AttitudeFilterParams().gps_timeout_s
    k_lost, k_back = round(lost_s / DT), round(back_s / DT)
    assert aided[round(9.0 / DT):k_lost].all()
    assert not aided[k_lost + round((timeout + 0.1) / DT):k_back].any()
    # no jump at the switch: the error changes no faster than the 0.4/s accel loop allows
    assert np.abs(np.diff(errors[k_lost:k_back])).max() < 0.05
    # then the accel-only behaviour: dragged towards level, never worse than the bank
    assert -12.0 < errors[k_lost:k_back].min() < -1.0
    assert abs(errors[k_back - 1]) < 0.8  # re-levelled by the accelerometer, flying straight
    assert aided[k_back + round(0.5 / DT):].all()  # aiding resumes
    # (the accel-only loop's re-levelling was partly learnt as gyro bias, which the GPS
    # loop now unlearns: a few tenths of a degree, no jump)
    assert np.abs(errors[k_back:]).max() < 1.0


def test_hover_accuracy_with_gps_aiding_matches_the_accelerometer_filter():
    flight = banked_flight(20.0, start_s=math.inf, gyro_bias=(0.004, -0.003, 0.002))
    settled = slice(round(5.0 / DT), None)
    rms = []
    for gps_off_s in ((math.inf, math.inf), (0.0, math.inf)):
        errors, aided = fly_chain(flight, gps_off_s=gps_off_s)
        assert aided[settled].all() == (gps_off_s[0] > 0.0)
        rms.append(math.sqrt(np.mean(errors[settled] ** 2)))
    assert rms[0] < 0.5 and rms[0] < rms[1] + 0.05


def gps_hover_filter(seconds: float, bias_at_5_s=(0.0, 0.0, 0.0), seed=SEED) -> AttitudeFilter:
    """Attitude filter at rest, level, with 10 Hz GPS zero velocity (delayed, noisy);
    the gyro bias steps at 5 s; asserts that GPS aids from convergence on."""
    rng = np.random.default_rng(seed)
    accel, mag = readings(rotation(0.0, 0.0, 0.0))
    filt = AttitudeFilter()
    for k in range(round(seconds / DT)):
        bias = bias_at_5_s if k * DT >= 5.0 else (0.0, 0.0, 0.0)
        gyro = np.asarray(bias) + rng.normal(0.0, 0.005, 3)
        filt.update(DT, tuple(gyro.tolist()),
                    tuple((accel + rng.normal(0.0, 0.05, 3)).tolist()), tuple(mag))
        if k % GPS_EVERY == 0:
            filt.update_velocity(tuple(rng.normal(0.0, GPS_NOISE_M_S, 3).tolist()),
                                 GPS_DELAY_S)
        if k * DT >= 5.0:
            assert filt.gps_aided
    return filt


def test_gyro_bias_is_learnt_while_gps_aided():
    bias = (0.01, -0.01, 0.005)
    filt = gps_hover_filter(50.0, bias_at_5_s=bias)
    assert filt.gyro_bias_frd_rad_s == pytest.approx(bias, abs=1e-3)
    assert error_deg(filt.q_wxyz, rotation(0.0, 0.0, 0.0)) < 0.3


def constant_acceleration_filter(gps_delay_s: float, seconds=15.0, acc_n=1.0):
    """Noise-free: level, at rest 5 s, then accelerating north at acc_n [m/s^2] (the
    accel reads (acc_n, 0, -g)); the GPS delivers the velocity of GPS_DELAY_S ago and
    the filter is told it is gps_delay_s old.

    Returns (filter, final true velocity north, largest attitude error [deg])."""
    filt = AttitudeFilter()
    _, mag = readings(rotation(0.0, 0.0, 0.0))
    vel, worst = [], 0.0
    for k in range(round(seconds / DT)):
        moving = k * DT >= 5.0
        vel.append(vel[-1] + acc_n * DT if moving else 0.0)
        filt.update(DT, (0.0, 0.0, 0.0), (acc_n if moving else 0.0, 0.0, -G), tuple(mag))
        if k % GPS_EVERY == 0:
            delayed = float(np.interp((k - GPS_DELAY_S / DT), np.arange(k + 1), vel))
            filt.update_velocity((delayed, 0.0, 0.0), gps_delay_s)
        worst = max(worst, error_deg(filt.q_wxyz, rotation(0.0, 0.0, 0.0)))
    return filt, vel[-1], worst


def test_delayed_gps_velocity_is_compared_at_its_time_of_validity():
    filt, v_true, worst_deg = constant_acceleration_filter(GPS_DELAY_S)
    assert filt.gps_aided
    assert filt.velocity_ne_m_s == pytest.approx((v_true, 0.0), abs=1e-6)
    assert worst_deg < 1e-4


def test_ignoring_the_gps_delay_tilts_the_estimate():
    filt, v_true, worst_deg = constant_acceleration_filter(0.0)
    # the GPS seems to lag by a*delay = 0.11 m/s: while that lag builds up the filter
    # takes it for a tilt error, then it settles with the velocity lagging
    assert filt.velocity_ne_m_s[0] == pytest.approx(v_true - 1.0 * GPS_DELAY_S, abs=0.01)
    assert worst_deg > 0.1


@pytest.mark.parametrize(("fix_type", "aided"), [(2, False), (3, True)])
def test_estimator_aids_only_with_a_3d_fix(fix_type, aided):
    intake, estimator = SensorIntake(), Estimator()
    for k, msg in enumerate(hil_messages(0, 8.0)):
        if k % GPS_EVERY == 0:
            estimator.update_gps(gps_sample(msg.time_usec, (0.0, 0.0, 0.0), fix_type))
        estimator.update(intake.update(msg))
    assert estimator.attitude_filter.converged
    assert estimator.attitude_filter.gps_aided is aided


@pytest.mark.parametrize(("args", "name"), [
    (((0.0, math.nan, 0.0), 0.1), "vel_ned_m_s"), (((0.0, 0.0), 0.1), "vel_ned_m_s"),
    (((0.0, 0.0, 0.0), math.inf), "age_s"),
])
def test_update_velocity_rejects_bad_arguments(args, name):
    filt = AttitudeFilter()
    filt.reset((1.0, 0.0, 0.0, 0.0))
    with pytest.raises(ValueError, match=name):
        filt.update_velocity(*args)


def test_gps_velocity_older_than_the_history_is_ignored():
    filt = AttitudeFilter()
    filt.reset((1.0, 0.0, 0.0, 0.0))
    for _ in range(10):
        filt.update(DT, (0.0, 0.0, 0.0), (0.0, 0.0, -G))
    assert not filt.update_velocity((0.0, 0.0, 0.0), 10 * DT + 0.01)
    assert filt.update_velocity((0.0, 0.0, 0.0), 5 * DT)
    assert filt.velocity_ne_m_s == (0.0, 0.0)


@pytest.mark.parametrize("change", [
    {"gps_vel_gain_1_s": 0.0}, {"gps_tilt_gain_1_s2": -1.0}, {"gps_accel_gain_1_s": -0.1},
    {"gps_timeout_s": math.nan}, {"velocity_buffer_len": 1}, {"velocity_buffer_len": 2.5},
])
def test_invalid_gps_aiding_params_raise(change):
    with pytest.raises(ValueError):
        AttitudeFilterParams(**change)


def test_negative_gps_delay_raises():
    with pytest.raises(ValueError, match="gps_delay_s"):
        EstimatorParams(gps_delay_s=-0.1)


def test_estimator_rejects_a_gps_sample_with_a_non_finite_velocity():
    with pytest.raises(ValueError, match="vel_ned_m_s"):
        Estimator().update_gps(gps_sample(0, (0.0, math.inf, 0.0)))


def _descending_filter(seconds_without_baro: float) -> AltitudeFilter:
    """A filter that believes it descends at 0.5 m/s (it saw the vehicle accelerate
    down), then has had no baro sample for ``seconds_without_baro``."""
    filt = AltitudeFilter()
    filt.update(0.004, -G, 0.0)
    for _ in range(125):  # 0.5 s at 1 m/s^2 down: -0.5 m/s
        filt.update(0.004, -G + 1.0)
    for _ in range(round(seconds_without_baro / 0.004)):
        filt.update(0.004, -G)
    return filt


def test_gps_climb_rate_is_not_used_while_the_baro_reports():
    filt = _descending_filter(0.1)
    filt.update(0.004, -G, filt.altitude_m)  # a baro sample (that agrees)
    assert not filt.baro_fallback
    assert not filt.update_gps_climb(0.0)
    assert filt.climb_rate_m_s == pytest.approx(-0.5, abs=0.01)


def test_without_baro_the_gps_climb_rate_sees_a_touchdown():
    """The accelerometer does not see a soft stop; the GPS vertical velocity does."""
    filt = _descending_filter(1.0)
    assert filt.baro_fallback and filt.climb_rate_m_s == pytest.approx(-0.5, abs=0.01)
    for _ in range(30):  # 3 s of GPS at 10 Hz saying "standing still"
        for _ in range(25):
            filt.update(0.004, -G)
        assert filt.update_gps_climb(0.0)
    assert abs(filt.climb_rate_m_s) < 0.05


def test_a_non_finite_gps_climb_rate_is_refused():
    with pytest.raises(ValueError, match="climb_rate_m_s must be finite"):
        _descending_filter(1.0).update_gps_climb(math.nan)
