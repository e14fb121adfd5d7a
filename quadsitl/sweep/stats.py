"""Statistics of a sweep's metrics: intervals, percentiles and rank sensitivity.

Pure functions of lists of numbers (numpy and scipy only). A value that is not a finite
number (``None``, NaN, a string) is *missing*: it is counted as such and otherwise left
out. Every interval is two-sided at :data:`CONFIDENCE`.

Which interval
    Success rate: the Wilson score interval of a binomial proportion (it stays inside
    [0, 1] and is not empty at 0 or n successes, unlike the normal approximation).
    Mean of a metric: Student's t interval, ``mean +- t(0.975, n - 1) s / sqrt(n)``
    (exact for normal samples, and close for others at the tens-to-hundreds of cases a
    sweep has, by the central limit theorem); ``None`` below 2 values.

Sensitivity
    A numeric parameter: Spearman's rank correlation rho of the metric with it (+1: the
    metric grows monotonically with the parameter, -1: it falls, 0: no monotone trend),
    with its two-sided p-value. A parameter with named levels (gain sets, control laws):
    the Kruskal-Wallis test across its levels, with the effect size epsilon squared
    ``H / (n - 1)``: the fraction of the metric's rank variance that the levels explain
    (0: the levels give the same distribution; comparable to rho squared of a numeric
    parameter; two equal halves that separate completely give 0.75), and each level's
    median.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

__all__ = ["CONFIDENCE", "MIN_SENSITIVITY_PAIRS", "finite_number", "level_effect",
           "metric_stats", "rank_correlation", "wilson_interval"]

CONFIDENCE = 0.95
"""Two-sided confidence level of every interval."""

MIN_SENSITIVITY_PAIRS = 5
"""Fewest cases with a value that a sensitivity is computed from."""


def finite_number(value: Any) -> bool:
    """True if ``value`` is an int or float (not a bool) and finite."""
    return (isinstance(value, (int, float, np.integer, np.floating))
            and not isinstance(value, (bool, np.bool_)) and math.isfinite(value))


def _z(confidence: float) -> float:
    from scipy.stats import norm

    return float(norm.ppf(0.5 + confidence / 2.0))


def wilson_interval(successes: int, n: int,
                    confidence: float = CONFIDENCE) -> tuple[float, float] | None:
    """Wilson score interval of a proportion ``successes / n``.

    Parameters
    ----------
    successes, n : int
        Successes and trials, ``0 <= successes <= n``.
    confidence : float
        Two-sided confidence level in (0, 1).

    Returns
    -------
    (float, float) or None
        Lower and upper bound (fractions in [0, 1]); None for ``n == 0``.
    """
    if not 0 <= successes <= n:
        raise ValueError(f"successes: must be in [0, n={n}], got {successes}")
    if n == 0:
        return None
    z = _z(confidence)
    p = successes / n
    denominator = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denominator
    half = z * math.sqrt(p * (1.0 - p) / n + z * z / (4 * n * n)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)


def metric_stats(values: Sequence[Any], confidence: float = CONFIDENCE) -> dict[str, Any]:
    """Count, mean with its t interval, spread and percentiles of one metric.

    Parameters
    ----------
    values : sequence
        One value per case, in the metric's unit; non-finite entries are missing.
    confidence : float
        Two-sided level of the mean's interval.

    Returns
    -------
    dict
        ``count`` (finite values), ``missing``, ``mean``, ``ci`` (``[lo, hi]`` of the
        mean, None below 2 values), ``std`` (sample standard deviation, ddof 1; None
        below 2 values), ``min``, ``p5``, ``p50``, ``p95``, ``max`` (linear
        interpolation between order statistics); None where there is no value.
    """
    x = np.array([float(v) for v in values if finite_number(v)])
    out: dict[str, Any] = {"count": int(x.size), "missing": len(values) - int(x.size),
                           "mean": None, "ci": None, "std": None, "min": None, "p5": None,
                           "p50": None, "p95": None, "max": None}
    if x.size == 0:
        return out
    mean = float(np.mean(x))
    out.update(mean=mean, min=float(np.min(x)), max=float(np.max(x)))
    for key, q in (("p5", 5.0), ("p50", 50.0), ("p95", 95.0)):
        out[key] = float(np.percentile(x, q))
    if x.size >= 2:
        from scipy.stats import t as student_t

        std = float(np.std(x, ddof=1))
        half = float(student_t.ppf(0.5 + confidence / 2.0, x.size - 1)) * std / math.sqrt(x.size)
        out.update(std=std, ci=[mean - half, mean + half])
    return out


def _pairs(parameter: Sequence[Any], metric: Sequence[Any]) -> tuple[list[Any], list[float]]:
    if len(parameter) != len(metric):
        raise ValueError(f"parameter and metric: lengths {len(parameter)} and {len(metric)}")
    keep = [(p, float(m)) for p, m in zip(parameter, metric) if finite_number(m)]
    return [p for p, _ in keep], [m for _, m in keep]


def rank_correlation(parameter: Sequence[Any], metric: Sequence[Any]) -> dict[str, Any] | None:
    """Spearman rank correlation of a metric with a numeric parameter.

    Parameters
    ----------
    parameter, metric : sequence
        One value per case; cases whose metric or parameter is missing are left out.

    Returns
    -------
    dict or None
        ``method`` ("spearman"), ``rho`` in [-1, 1], ``p`` (two-sided), ``n``; None with
        fewer than :data:`MIN_SENSITIVITY_PAIRS` cases or a constant parameter or metric
        (no ranking to correlate).
    """
    p, m = _pairs(parameter, metric)
    keep = [(a, b) for a, b in zip(p, m) if finite_number(a)]
    if len(keep) < MIN_SENSITIVITY_PAIRS:
        return None
    x = np.array([a for a, _ in keep], dtype=float)
    y = np.array([b for _, b in keep])
    if np.all(x == x[0]) or np.all(y == y[0]):
        return None
    from scipy.stats import spearmanr

    result = spearmanr(x, y)
    rho, pvalue = float(result.statistic), float(result.pvalue)
    if not math.isfinite(rho):
        return None
    return {"method": "spearman", "rho": rho,
            "p": pvalue if math.isfinite(pvalue) else None, "n": len(keep)}


def level_effect(parameter: Sequence[Any], metric: Sequence[Any]) -> dict[str, Any] | None:
    """Kruskal-Wallis test of a metric across the levels of a named parameter.

    Parameters
    ----------
    parameter, metric : sequence
        One value per case (levels compared by their string form).

    Returns
    -------
    dict or None
        ``method`` ("kruskal"), ``epsilon2`` (``H / (n - 1)``, in [0, 1]: the fraction of
        the rank variance the levels explain), ``p``, ``n``,
        ``medians`` (level -> median of the metric); None with fewer than
        :data:`MIN_SENSITIVITY_PAIRS` cases, a single level, or a constant metric.
    """
    p, m = _pairs(parameter, metric)
    if len(m) < MIN_SENSITIVITY_PAIRS:
        return None
    groups: dict[str, list[float]] = {}
    for level, value in zip(p, m):
        groups.setdefault(str(level), []).append(value)
    if len(groups) < 2 or all(v == m[0] for v in m):
        return None
    from scipy.stats import kruskal

    result = kruskal(*groups.values())
    h, pvalue = float(result.statistic), float(result.pvalue)
    if not math.isfinite(h):
        return None
    return {"method": "kruskal", "epsilon2": min(1.0, max(0.0, h / (len(m) - 1))),
            "p": pvalue if math.isfinite(pvalue) else None, "n": len(m),
            "medians": {k: float(np.median(v)) for k, v in sorted(groups.items())}}
