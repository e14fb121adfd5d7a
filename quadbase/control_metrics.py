"""Measures of a control signal beyond the step metrics: its high-frequency content.

Chattering (a sliding-mode law's switching, a derivative on noise) shows at the motors
as command variance at frequencies the vehicle cannot follow. :func:`high_frequency`
estimates the power spectral density of a signal by Welch's method
(:func:`scipy.signal.welch`: Hann-windowed, half-overlapping segments, each segment's
mean removed) and splits its variance at a cut-off frequency: the RMS above the cut-off
(in the signal's unit) and its fraction of the whole variance. A pure sine above the
cut-off gives a fraction near 1, one well below it near 0; white noise gives about
``1 - cutoff / nyquist``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike
from scipy import signal as _signal

__all__ = ["DEFAULT_CUTOFF_HZ", "HighFrequency", "high_frequency", "motor_high_frequency"]

DEFAULT_CUTOFF_HZ = 20.0
"""Cut-off [Hz] above which command variance counts as chattering: above the rotors'
and the airframe's response (a 50 ms rotor lag has its corner at 3 Hz)."""


@dataclass(frozen=True)
class HighFrequency:
    """High-frequency content of one signal.

    Attributes
    ----------
    rms : float
        RMS about the mean [signal unit] (from the PSD: its square root of the area).
    rms_high : float
        RMS of the part above the cut-off [signal unit].
    fraction : float
        ``(rms_high / rms)**2``, the fraction of the variance above the cut-off, in
        [0, 1] (0 for a constant signal).
    cutoff_hz : float
    """

    rms: float
    rms_high: float
    fraction: float
    cutoff_hz: float


def high_frequency(x: ArrayLike, sample_rate_hz: float, cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                   segment_s: float = 2.0) -> HighFrequency:
    """Split a signal's variance at ``cutoff_hz`` by its Welch PSD.

    Parameters
    ----------
    x : array_like, shape (n,)
        Uniformly sampled signal, finite, at least 8 samples.
    sample_rate_hz : float
        Sampling rate [Hz], > 0.
    cutoff_hz : float
        Cut-off [Hz], in (0, sample_rate_hz / 2).
    segment_s : float
        Welch segment length [s] (shortened to the signal's length): the frequency
        resolution is about ``1 / segment_s`` (content below it is partly removed
        with the segments' means).

    Returns
    -------
    HighFrequency

    Raises
    ------
    ValueError
        A bad argument (named).
    """
    x = np.asarray(x, dtype=float)
    if x.ndim != 1 or x.size < 8:
        raise ValueError(f"x: expected a 1-D signal of at least 8 samples, got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError("x: must be finite (no NaN or inf)")
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0.0):
        raise ValueError(f"sample_rate_hz: must be > 0, got {sample_rate_hz!r}")
    if not (math.isfinite(cutoff_hz) and 0.0 < cutoff_hz < 0.5 * sample_rate_hz):
        raise ValueError(f"cutoff_hz: must be in (0, {0.5 * sample_rate_hz:g}), got {cutoff_hz!r}")
    if not (math.isfinite(segment_s) and segment_s > 0.0):
        raise ValueError(f"segment_s: must be > 0, got {segment_s!r}")
    nperseg = int(min(x.size, max(8, round(segment_s * sample_rate_hz))))
    f, pxx = _signal.welch(x, fs=sample_rate_hz, nperseg=nperseg, detrend="constant")
    df = f[1] - f[0]
    total = float(np.sum(pxx) * df)
    high = float(np.sum(pxx[f >= cutoff_hz]) * df)
    fraction = high / total if total > 0.0 else 0.0
    return HighFrequency(math.sqrt(total), math.sqrt(high), min(max(fraction, 0.0), 1.0),
                         float(cutoff_hz))


def motor_high_frequency(columns: Mapping[str, ArrayLike], names: Sequence[str],
                         time_column: str = "time_s", cutoff_hz: float = DEFAULT_CUTOFF_HZ,
                         t_from_s: float | None = None,
                         t_to_s: float | None = None) -> HighFrequency:
    """:func:`high_frequency` of several motor commands, combined: the RMS values are
    the root mean square over the motors, the fraction is of their summed variance.

    Parameters
    ----------
    columns : mapping of str to array_like
        Time series with ``time_column`` [s] (uniformly sampled) and the ``names``.
    names : sequence of str
        The motor-command columns (e.g. ``esc_0`` .. ``esc_3``).
    cutoff_hz : float
        As :func:`high_frequency`.
    t_from_s, t_to_s : float, optional
        Only the samples in this time window [s].
    """
    if not names:
        raise ValueError("names: at least one column is required")
    t = np.asarray(columns[time_column], dtype=float)
    keep = np.ones(t.shape, dtype=bool)
    if t_from_s is not None:
        keep &= t >= t_from_s
    if t_to_s is not None:
        keep &= t <= t_to_s
    t = t[keep]
    if t.size < 8:
        raise ValueError("the time window holds fewer than 8 samples")
    dt = float(np.median(np.diff(t)))
    if not dt > 0.0:
        raise ValueError(f"{time_column}: must increase")
    parts = [high_frequency(np.asarray(columns[n], dtype=float)[keep], 1.0 / dt, cutoff_hz)
             for n in names]
    var = float(np.mean([p.rms ** 2 for p in parts]))
    var_high = float(np.mean([p.rms_high ** 2 for p in parts]))
    return HighFrequency(math.sqrt(var), math.sqrt(var_high),
                         var_high / var if var > 0.0 else 0.0, float(cutoff_hz))
