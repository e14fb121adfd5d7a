"""High-frequency content of a signal by its Welch PSD (quadbase.control_metrics)."""

import math

import numpy as np
import pytest

from quadbase.control_metrics import high_frequency, motor_high_frequency

FS_HZ = 250.0
T_S = np.arange(0.0, 10.0, 1.0 / FS_HZ)


def test_a_pure_50_hz_sine_is_all_above_a_20_hz_cutoff():
    hf = high_frequency(0.3 + 0.1 * np.sin(2 * math.pi * 50.0 * T_S), FS_HZ, 20.0)
    assert hf.fraction > 0.99
    assert hf.rms_high == pytest.approx(0.1 / math.sqrt(2.0), rel=0.02)


def test_a_slow_sine_has_almost_nothing_above_the_cutoff():
    hf = high_frequency(0.5 + 0.2 * np.sin(2 * math.pi * 1.0 * T_S), FS_HZ, 20.0)
    assert hf.fraction < 0.01
    assert hf.rms == pytest.approx(0.2 / math.sqrt(2.0), rel=0.1)


def test_white_noise_splits_its_variance_by_bandwidth():
    x = np.random.default_rng(3).normal(0.0, 0.01, T_S.size)
    hf = high_frequency(x, FS_HZ, 25.0)
    assert hf.fraction == pytest.approx(1.0 - 25.0 / 125.0, abs=0.03)
    assert hf.rms == pytest.approx(0.01, rel=0.05)


def test_the_mixed_signal_fraction_is_the_fast_part_s_share_of_the_variance():
    slow, fast = 0.2 * np.sin(2 * math.pi * 2.0 * T_S), 0.1 * np.sin(2 * math.pi * 60.0 * T_S)
    hf = high_frequency(slow + fast, FS_HZ, 20.0)
    assert hf.fraction == pytest.approx(0.01 / (0.04 + 0.01), abs=0.01)


def test_a_constant_signal_has_no_content():
    hf = high_frequency(np.full(500, 0.4), FS_HZ)
    assert hf.rms == 0.0 and hf.fraction == 0.0


@pytest.mark.parametrize("kwargs, name", [
    ({"x": [0.0] * 5}, "x"),
    ({"x": [0.0, math.nan] * 10}, "x"),
    ({"sample_rate_hz": 0.0}, "sample_rate_hz"),
    ({"cutoff_hz": 125.0}, "cutoff_hz"),
    ({"cutoff_hz": math.nan}, "cutoff_hz"),
])
def test_bad_arguments_are_refused_by_name(kwargs, name):
    args = {"x": np.zeros(100), "sample_rate_hz": FS_HZ, "cutoff_hz": 20.0} | kwargs
    with pytest.raises(ValueError, match=name):
        high_frequency(**args)


def test_motor_columns_combine_and_window():
    slow = 0.5 + 0.1 * np.sin(2 * math.pi * 1.0 * T_S)
    chatter = slow + np.where(T_S >= 5.0, 0.05 * np.sign(np.sin(2 * math.pi * 62.5 * T_S)), 0.0)
    cols = {"time_s": T_S, "esc_0": slow, "esc_1": chatter}
    quiet = motor_high_frequency(cols, ["esc_0", "esc_1"], t_to_s=4.9)
    loud = motor_high_frequency(cols, ["esc_0", "esc_1"], t_from_s=5.0)
    assert quiet.fraction < 0.01
    assert loud.rms_high == pytest.approx(0.05 / math.sqrt(2.0), rel=0.1)  # one motor of two
