"""DTW against a slow, obvious implementation of DMF.md's definition."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from reference import reference_dtw

from cgda.dtw import (
    METRICS,
    _accumulated_diagonals,
    _accumulated_unbanded,
    distance_matrix,
    dtw_cost,
    dtw_costs_to,
    dtw_path,
)
from cgda.errors import SettingsError, UnknownChoiceError

series_pairs = st.tuples(st.integers(1, 40), st.integers(1, 40), st.integers(1, 5), st.integers(0, 2**32 - 1))


@settings(max_examples=150, deadline=None)
@given(series_pairs, st.one_of(st.none(), st.integers(0, 8)), st.sampled_from(["l1", "euclidean"]))
def test_dtw_equals_reference(shape, band, metric):
    P, Q, d, seed = shape
    rng = np.random.default_rng(seed)
    a, b = rng.normal(size=(P, d)) * 10, rng.normal(size=(Q, d)) * 10
    expected = reference_dtw(a, b, band, metric)
    assert dtw_cost(a, b, band=band, metric=metric) == pytest.approx(expected, abs=1e-12, rel=1e-12)


@pytest.mark.parametrize("metric", ["l1", "euclidean"])
@pytest.mark.parametrize("d", [1, 4, 9, 13])
def test_both_unbanded_kernels_equal_the_reference_and_each_other(d, metric):
    # The anti-diagonal kernel serves up to 8 dimensions, the row kernel beyond: both must give every value
    # to the bit, whichever shapes (one sample, one row longer than the other, odd and even lengths).
    rng = np.random.default_rng(d)
    for P, Q in [(1, 1), (1, 7), (7, 1), (2, 2), (5, 12), (12, 5), (31, 30), (64, 64)]:
        a, b = rng.normal(size=(P, d)) * 10, rng.normal(size=(Q, d)) * 10
        code = METRICS[metric]
        diagonals, rows = _accumulated_diagonals(a, b, code), _accumulated_unbanded(a, b, code)
        assert diagonals == rows
        assert dtw_cost(a, b, metric=metric, normalize=False) == rows
        assert rows == pytest.approx(reference_dtw(a, b, None, metric, normalize=False), rel=1e-12)


@pytest.mark.parametrize("metric", ["l1", "euclidean"])
def test_batch_costs_to_one_series_equal_the_reference(metric):
    rng = np.random.default_rng(4)
    batch, b = rng.normal(size=(6, 13, 3)), rng.normal(size=(9, 3))
    expected = [reference_dtw(a, b, None, metric) for a in batch]
    np.testing.assert_allclose(dtw_costs_to(batch, b, metric=metric), expected, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(
        dtw_costs_to(batch, b, metric=metric, normalize=False), np.array(expected) * (13 + 9), rtol=1e-12
    )
    with pytest.raises(ValueError, match="batch must have shape"):
        dtw_costs_to(batch[..., :2], b)


def test_univariate_input_and_unnormalized_cost():
    rng = np.random.default_rng(1)
    a, b = rng.normal(size=17), rng.normal(size=30)
    assert dtw_cost(a, b) == pytest.approx(reference_dtw(a, b), abs=1e-12)
    assert dtw_cost(a, b, normalize=False) == pytest.approx(reference_dtw(a, b, normalize=False), abs=1e-12)


def test_known_small_case():
    # Path (0,0) (1,1) (2,1): costs 0 + 0 + 1, divided by P + Q = 5.
    assert dtw_cost([0.0, 1.0, 2.0], [0.0, 1.0]) == pytest.approx(1.0 / 5)


@settings(max_examples=40, deadline=None)
@given(st.integers(1, 60), st.integers(1, 4), st.integers(0, 2**32 - 1))
def test_self_distance_is_zero_and_symmetric(n, d, seed):
    rng = np.random.default_rng(seed)
    x, y = rng.normal(size=(n, d)), rng.normal(size=(n + 3, d))
    assert dtw_cost(x, x) == 0.0
    assert dtw_cost(x, y) == pytest.approx(dtw_cost(y, x), abs=1e-12)


@pytest.mark.parametrize("d", [1, 3])
@pytest.mark.parametrize("band", [None, 4])
def test_distance_matrix_matches_pairwise_reference(d, band):
    rng = np.random.default_rng(d)
    series = [rng.normal(size=(int(n), d)) for n in rng.integers(5, 40, size=7)]
    matrix = distance_matrix(series, band=band, n_jobs=2)
    expected = np.array([[reference_dtw(a, b, band) for b in series] for a in series])
    np.testing.assert_allclose(matrix, expected, atol=1e-12, rtol=0)
    assert np.all(np.diag(matrix) == 0) and np.array_equal(matrix, matrix.T)


def test_distance_matrix_single_thread_is_identical():
    rng = np.random.default_rng(5)
    series = [rng.normal(size=int(n)) for n in rng.integers(50, 200, size=9)]
    assert np.array_equal(distance_matrix(series, n_jobs=1), distance_matrix(series, n_jobs=-1))


def test_path_cost_is_the_accumulated_cost():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(12, 2)), rng.normal(size=(20, 2))
    path, cost = dtw_path(a, b)
    assert tuple(path[0]) == (0, 0) and tuple(path[-1]) == (11, 19)
    assert np.all(np.diff(path, axis=0) >= 0) and np.all(np.diff(path, axis=0).sum(axis=1) >= 1)
    assert cost == pytest.approx(np.abs(a[path[:, 0]] - b[path[:, 1]]).sum(), abs=1e-12)
    assert cost == pytest.approx(reference_dtw(a, b, normalize=False), abs=1e-12)


def test_bad_arguments():
    with pytest.raises(UnknownChoiceError, match="valid: euclidean, l1"):
        dtw_cost([1.0], [2.0], metric="cosine")
    with pytest.raises(SettingsError):
        dtw_cost([1.0], [2.0], band=-1)
    with pytest.raises(ValueError, match="dimensions"):
        dtw_cost(np.zeros((3, 2)), np.zeros((3, 1)))
