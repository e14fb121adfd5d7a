"""Gyro calibration at rest: the stationary mean is the bias; motion is not."""

from __future__ import annotations

import numpy as np
import pytest

from firmware_py.gyro_cal import GyroCalibration, GyroCalibrationParams

DT = 0.004
G = 9.80665


def _feed(cal, gyro_fn, accel=(0.0, 0.0, -G), seconds=3.0):
    out = None
    for k in range(round(seconds / DT)):
        res = cal.update(DT, gyro_fn(k), accel)
        out = res if res is not None else out
    return out


def test_stationary_mean_is_the_bias_within_the_noise():
    rng = np.random.default_rng(3)
    bias = (0.012, -0.02, 0.007)
    noise = 0.005
    cal = GyroCalibration()
    est = _feed(cal, lambda k: tuple(b + noise * rng.standard_normal() for b in bias))
    n = round(GyroCalibrationParams().duration_s / DT)
    assert est == pytest.approx(bias, abs=5 * noise / np.sqrt(n))
    assert cal.done


def test_a_steady_rotation_is_not_taken_for_a_bias():
    cal = GyroCalibration()
    assert _feed(cal, lambda k: (0.0, 0.0, 0.5)) is None
    assert not cal.done


def test_motion_restarts_the_average():
    cal = GyroCalibration()
    shaken = lambda k: (0.3 if 100 <= k < 110 else 0.01, 0.0, 0.0)  # noqa: E731
    est = _feed(cal, shaken, seconds=4.0)
    assert cal.restarts == 1
    assert est == pytest.approx((0.01, 0.0, 0.0))


def test_not_at_one_g_means_moving():
    cal = GyroCalibration()
    assert _feed(cal, lambda k: (0.01, 0.0, 0.0), accel=(0.0, 0.0, -1.3 * G)) is None


def test_bad_parameters_are_refused():
    with pytest.raises(ValueError, match="duration_s"):
        GyroCalibrationParams(duration_s=0.0)
