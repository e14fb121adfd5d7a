"""Quaternion, Euler and rotation-matrix conversions agree with scipy's rotations and
with the physical meaning of each angle (NED world, FRD body, Z-Y-X)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from quadbase.rotations import euler_to_quat, quat_to_euler, quat_to_rotmat


def _wxyz(rot: Rotation) -> tuple[float, ...]:
    x, y, z, w = rot.as_quat()
    return (w, x, y, z)


def test_conversions_match_scipy_on_random_attitudes():
    for rot in Rotation.random(50, random_state=np.random.default_rng(7)):
        yaw, pitch, roll = rot.as_euler("ZYX")
        assert quat_to_euler(_wxyz(rot)) == pytest.approx((roll, pitch, yaw), abs=1e-12)
        q = euler_to_quat(roll, pitch, yaw)
        assert abs(abs(np.dot(q, _wxyz(rot))) - 1.0) < 1e-12  # the same rotation
        assert np.array(quat_to_rotmat(q)) == pytest.approx(rot.as_matrix(), abs=1e-12)


@pytest.mark.parametrize("angles", [(0.1, -0.2, 0.3), (-3.0, 1.2, 3.1), (2.0, -1.5, -2.5)])
def test_euler_round_trip(angles):
    assert quat_to_euler(euler_to_quat(*angles)) == pytest.approx(angles, abs=1e-12)


def test_positive_pitch_raises_the_nose():
    # body x (forward) rotated into NED: nose-up pitch points it upwards (negative down)
    r = quat_to_rotmat(euler_to_quat(0.0, math.radians(30.0), 0.0))
    assert r[2][0] == pytest.approx(-math.sin(math.radians(30.0)))


def test_positive_roll_lowers_the_right_side():
    # body y (right) rotated into NED: right wing down points it downwards (positive down)
    r = quat_to_rotmat(euler_to_quat(math.radians(20.0), 0.0, 0.0))
    assert r[2][1] == pytest.approx(math.sin(math.radians(20.0)))


def test_yaw_90_deg_points_the_nose_east():
    r = quat_to_rotmat(euler_to_quat(0.0, 0.0, math.pi / 2))
    assert (r[0][0], r[1][0]) == pytest.approx((0.0, 1.0), abs=1e-12)


def test_slightly_denormal_quaternion_gives_vertical_pitch_not_an_error():
    s = math.sqrt(0.5) * (1 + 1e-12)
    assert quat_to_euler((s, 0.0, s, 0.0))[1] == pytest.approx(math.pi / 2)
