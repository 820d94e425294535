"""The uncertainty of a reproduction's figures: Wilson intervals for rates, bootstrap intervals for medians and
for rates pooled over clusters.

Pure functions of counts and numbers: no files, no processes.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

# The two-sided 95 % normal quantile, Phi^-1(0.975).
Z_95 = 1.959963984540054


@dataclass(frozen=True)
class Rate:
    """``successes`` of ``trials``, with its Wilson score interval [``low``, ``high``] at ``confidence``."""

    successes: int
    trials: int
    low: float
    high: float
    confidence: float = 0.95

    @property
    def value(self) -> float | None:
        return self.successes / self.trials if self.trials else None

    def as_dict(self) -> dict:
        return {
            "successes": self.successes,
            "trials": self.trials,
            "rate": self.value,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
        }


@dataclass(frozen=True)
class Median:
    """The median of ``n`` values, its quartiles and its bootstrap percentile interval [``low``, ``high``]."""

    n: int
    median: float | None
    q1: float | None
    q3: float | None
    low: float | None
    high: float | None
    confidence: float = 0.95

    def as_dict(self) -> dict:
        return {
            "n": self.n,
            "median": self.median,
            "q1": self.q1,
            "q3": self.q3,
            "low": self.low,
            "high": self.high,
            "confidence": self.confidence,
        }


def wilson(successes: int, trials: int, z: float = Z_95) -> Rate:
    """The Wilson score interval of a proportion (Wilson 1927; Newcombe 1998, method 3, no continuity correction).

    Unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or n successes. With no
    trials the interval is the whole of [0, 1].
    """
    if not 0 <= successes <= trials:
        raise ValueError(f"successes must be within 0..trials, not {successes} of {trials}")
    if trials == 0:
        return Rate(0, 0, 0.0, 1.0)
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z / denominator * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials))
    # At 0 and n the bounds are exactly 0 and 1; the formula leaves rounding dust there.
    low = 0.0 if successes == 0 else max(0.0, centre - half)
    high = 1.0 if successes == trials else min(1.0, centre + half)
    return Rate(successes, trials, low, high)


def bootstrap_median(
    values: Sequence[float], *, seed: int = 0, resamples: int = 10_000, confidence: float = 0.95
) -> Median:
    """The median of ``values`` (n,), its quartiles, and the percentile bootstrap interval of the median.

    ``resamples`` samples of n drawn with replacement by ``numpy.random.default_rng(seed)``; the interval's ends
    are the (1 - confidence) / 2 and (1 + confidence) / 2 quantiles of their medians, read off the empirical
    distribution (``inverted_cdf``: each end is one of the resampled medians). The same seed gives the same
    interval. No values: every figure None.
    """
    data = np.asarray(values, dtype=float)
    if data.ndim != 1:
        raise ValueError(f"values must be one-dimensional, not of shape {data.shape}")
    if len(data) == 0:
        return Median(0, None, None, None, None, None, confidence)
    rng = np.random.default_rng(seed)
    medians = np.median(data[rng.integers(0, len(data), size=(resamples, len(data)))], axis=1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(medians, [tail, 1 - tail], method="inverted_cdf")
    q1, median, q3 = np.percentile(data, [25, 50, 75])
    return Median(len(data), float(median), float(q1), float(q3), float(low), float(high), confidence)


def cluster_bootstrap_rate(
    successes: Sequence[int], trials: Sequence[int], *, seed: int = 0, resamples: int = 10_000, confidence: float = 0.95
) -> tuple[float, float]:
    """The percentile bootstrap interval of a pooled rate over clusters: cluster k holds ``successes[k]`` of
    ``trials[k]`` (shapes (n,)), and the clusters, not the trials, are drawn with replacement (``resamples``
    samples of n, by ``numpy.random.default_rng(seed)``), each sample's rate sum(successes) / sum(trials).

    For trials that share a cluster (the queries of one library), which a Wilson interval would count as
    independent: where the clusters differ, this interval is the wider. Its ends are read off the resampled
    rates as :func:`bootstrap_median`'s are.
    """
    hits, counts = np.asarray(successes, dtype=float), np.asarray(trials, dtype=float)
    if hits.ndim != 1 or hits.shape != counts.shape or len(hits) == 0:
        raise ValueError(f"successes and trials must be of one shape (n,), n >= 1, not {hits.shape}, {counts.shape}")
    if np.any(hits < 0) or np.any(hits > counts) or not np.any(counts > 0):
        raise ValueError("successes must be within 0..trials per cluster, and some cluster must have trials")
    drawn = np.random.default_rng(seed).integers(0, len(hits), size=(resamples, len(hits)))
    totals = counts[drawn].sum(axis=1)
    # A sample of only empty clusters has no rate: it is left out.
    rates = hits[drawn].sum(axis=1)[totals > 0] / totals[totals > 0]
    tail = (1 - confidence) / 2
    low, high = np.quantile(rates, [tail, 1 - tail], method="inverted_cdf")
    return float(low), float(high)


def percent(value: float | None, digits: int = 1) -> str:
    """``value`` (a fraction) as a percentage: 0.95 -> '95.0 %'; None -> '-'."""
    return "-" if value is None else f"{100 * value:.{digits}f} %"


def rate_text(rate: Rate) -> str:
    """'19/20 = 95.0 % [76.4, 99.1]': the count, the rate and its interval in percent."""
    if rate.trials == 0:
        return "0/0"
    return f"{rate.successes}/{rate.trials} = {percent(rate.value)} [{100 * rate.low:.1f}, {100 * rate.high:.1f}]"


def median_text(median: Median, digits: int = 0) -> str:
    """'652 (IQR 590-780; 95 % CI 600-720)': the median, its quartiles and its bootstrap interval."""
    if median.median is None:
        return "-"

    def f(x: float | None) -> str:
        return f"{x:.{digits}f}"

    return f"{f(median.median)} (IQR {f(median.q1)}-{f(median.q3)}; 95 % CI {f(median.low)}-{f(median.high)})"
