"""The reproductions' statistics against values worked out independently of the code."""

import math

import numpy as np
import pytest

from cgda.stats import bootstrap_median, median_text, rate_text, wilson

# Newcombe (1998), "Two-sided confidence intervals for the single proportion", Statistics in Medicine 17,
# Table I, method 3 (the Wilson score interval without continuity correction), to the 4 decimals printed.
NEWCOMBE = [
    (81, 263, 0.2553, 0.3662),
    (15, 148, 0.0624, 0.1605),
    (0, 20, 0.0000, 0.1611),
    (1, 29, 0.0061, 0.1718),
]


@pytest.mark.parametrize(("successes", "trials", "low", "high"), NEWCOMBE)
def test_wilson_intervals_are_newcombes(successes, trials, low, high):
    rate = wilson(successes, trials)
    assert (round(rate.low, 4), round(rate.high, 4)) == (low, high)


def test_wilson_of_19_in_20_is_the_worked_example():
    # By hand: p = 0.95, z^2/n = 0.19207; centre (0.95 + 0.09604) / 1.19207 = 0.87750;
    # half 1.95996 / 1.19207 * sqrt(0.002375 + 0.0024009) = 0.11363.
    rate = wilson(19, 20)
    assert (round(rate.low, 3), round(rate.high, 3)) == (0.764, 0.991)
    assert rate_text(rate) == "19/20 = 95.0 % [76.4, 99.1]"


def test_wilson_at_the_ends_and_without_trials():
    assert wilson(20, 20).high == 1.0 and wilson(0, 20).low == 0.0
    assert (wilson(0, 0).low, wilson(0, 0).high) == (0.0, 1.0)
    assert wilson(10, 20).low == pytest.approx(1 - wilson(10, 20).high)  # symmetric about a half
    with pytest.raises(ValueError):
        wilson(3, 2)


def _exact_median_quantile(values, q):
    """The q-quantile (inverted CDF) of the median of n draws with replacement from n distinct sorted values:
    the median (n odd) is <= the k-th value when at least (n + 1) / 2 draws are among the k smallest."""
    n = len(values)
    need = (n + 1) // 2
    for k in range(1, n + 1):
        p = k / n
        cdf = sum(math.comb(n, j) * p**j * (1 - p) ** (n - j) for j in range(need, n + 1))
        if cdf >= q:
            return values[k - 1], cdf
    raise AssertionError


def test_the_bootstrap_interval_is_the_exact_bootstrap_distributions():
    values = [3.0, 8.0, 10.0, 15.0, 21.0, 22.0, 30.0, 41.0, 55.0]
    low, low_cdf = _exact_median_quantile(values, 0.025)
    high, high_cdf = _exact_median_quantile(values, 0.975)
    # The exact CDF's steps are far enough from 2.5 % and 97.5 % for 20 000 resamples to land on the same value.
    median = bootstrap_median(values, seed=4, resamples=20_000)
    assert (median.low, median.high) == (low, high) == (8.0, 41.0)
    assert median.median == 21.0 and (median.q1, median.q3) == (10.0, 30.0)


def test_the_bootstrap_is_reproducible_from_its_seed():
    values = np.random.default_rng(1).normal(600, 150, size=20)
    first, again, other = (bootstrap_median(values, seed=s) for s in (7, 7, 8))
    assert first == again
    assert first.low <= first.median <= first.high
    assert bootstrap_median([5.0, 5.0, 5.0]).low == bootstrap_median([5.0, 5.0, 5.0]).high == 5.0
    empty = bootstrap_median([])
    assert empty.n == 0 and empty.median is None and median_text(empty) == "-"
    assert (
        median_text(bootstrap_median([1.0, 2.0, 3.0, 4.0, 5.0], seed=0)) == "3 (IQR 2-4; 95 % CI 1-5)"
    )  # as the exact distribution says


def test_the_cluster_bootstrap_of_two_clusters_is_their_exact_distribution():
    from cgda.stats import cluster_bootstrap_rate

    # Samples of 2 of {0/10, 5/10}: both the first (p 1/4) rate 0, one each (1/2) 0.25, both the second (1/4) 0.5.
    assert cluster_bootstrap_rate([0, 5], [10, 10]) == (0.0, 0.5)
    assert cluster_bootstrap_rate([0, 5], [10, 10], confidence=0.4) == (0.25, 0.25)
    # Clusters alike: every sample has their rate.
    assert cluster_bootstrap_rate([3, 3, 3], [60, 60, 60]) == (0.05, 0.05)


def test_the_cluster_bootstrap_is_wider_than_wilson_where_clusters_differ():
    from cgda.stats import cluster_bootstrap_rate, wilson

    hits, counts = [0] * 17 + [15, 11, 9], [60] * 20
    low, high = cluster_bootstrap_rate(hits, counts, seed=1)
    rate = wilson(sum(hits), sum(counts))
    assert low < rate.value < high and high - low > rate.high - rate.low
    assert cluster_bootstrap_rate(hits, counts, seed=1) == (low, high)
    with pytest.raises(ValueError):
        cluster_bootstrap_rate([2], [1])
