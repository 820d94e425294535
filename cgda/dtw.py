"""Dynamic Time Warping with DMF's exact semantics, compiled with numba.

- Local cost between two samples: the L1 norm ``sum_k |a_k - b_k|`` (``metric="l1"``, DMF's) or the
  Euclidean norm (``metric="euclidean"``, the lab's recognizer).
- Steps (1,1), (1,0), (0,1), all with weight 1; the path runs from (0,0) to (P-1,Q-1).
- :func:`dtw_cost` returns the accumulated cost of the best path divided by P + Q (DMF's eq. 6) unless
  ``normalize=False``.
- Optional Sakoe-Chiba band of half-width ``band``: cell (i, j) is allowed when ``|i - j| <= max(band, |P - Q|)``
  (widened to the length difference so that a path always exists).

A series is an array of shape ``(n_steps,)`` (univariate) or ``(n_steps, n_dims)`` (multivariate).
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np
from numba import njit, prange

from cgda.errors import SettingsError, UnknownChoiceError

METRICS = {"l1": 0, "euclidean": 1}
_NO_BAND = -1
# Up to this many dimensions the anti-diagonal kernel is the faster (1000 x 1000 on AVX-512: 1-D 0.44 against
# 1.19 ns per cell, 7-D 1.74 against 1.98); from about 9, computing the local costs dimension by dimension along
# a diagonal costs as much as the row kernel's dependency chains (13-D 2.83 against 2.77).
_DIAGONALS_UP_TO_DIMS = 8


@njit(cache=True, nogil=True)
def _local_cost(a, i, b, j, metric):
    total = 0.0
    if metric == 0:
        for k in range(a.shape[1]):
            total += abs(a[i, k] - b[j, k])
        return total
    for k in range(a.shape[1]):
        difference = a[i, k] - b[j, k]
        total += difference * difference
    return np.sqrt(total)


@njit(cache=True, nogil=True)
def _cost_row(a, i, b_t, metric, out):
    """Local costs of sample i of ``a`` (P, d) against every sample of ``b``, given transposed (d, Q).

    The loop over ``b``'s samples is innermost and independent, so it runs in SIMD lanes.
    """
    out[:] = 0.0
    for k in range(b_t.shape[0]):
        x = a[i, k]
        row = b_t[k]
        if metric == 0:
            for j in range(row.shape[0]):
                out[j] += abs(x - row[j])
        else:
            for j in range(row.shape[0]):
                difference = x - row[j]
                out[j] += difference * difference
    if metric == 1:
        for j in range(out.shape[0]):
            out[j] = np.sqrt(out[j])


@njit(cache=True, nogil=True)
def _cost_rows(a, i, b_t, metric, upper, lower):
    """:func:`_cost_row` for samples i and i + 1 at once: each sample of ``b`` is loaded once for both."""
    upper[:] = 0.0
    lower[:] = 0.0
    for k in range(b_t.shape[0]):
        x, y = a[i, k], a[i + 1, k]
        row = b_t[k]
        if metric == 0:
            for j in range(row.shape[0]):
                upper[j] += abs(x - row[j])
                lower[j] += abs(y - row[j])
        else:
            for j in range(row.shape[0]):
                dx, dy = x - row[j], y - row[j]
                upper[j] += dx * dx
                lower[j] += dy * dy
    if metric == 1:
        for j in range(upper.shape[0]):
            upper[j] = np.sqrt(upper[j])
            lower[j] = np.sqrt(lower[j])


@njit(cache=True, nogil=True)
def _accumulated_unbanded(a, b, metric):
    """Unbanded DTW of ``a`` (P, d) and ``b`` (Q, d): the hot loop of DMF.

    Rows are processed two at a time, the lower one a column behind the upper one, so that their two
    dependency chains (each cell waits for its left neighbour) interleave and the CPU overlaps them.
    """
    P, Q = a.shape[0], b.shape[0]
    b_t = np.ascontiguousarray(b.T)
    inf = np.inf
    # Rows are stored shifted by one column: prev[j + 1] = D[i - 1, j] and prev[0] = D[i - 1, -1].
    prev = np.full(Q + 1, inf)
    prev[0] = 0.0
    upper = np.empty(Q + 1)
    lower = np.empty(Q + 1)
    cost_upper = np.empty(Q)
    cost_lower = np.empty(Q)
    upper[0] = inf
    i = 0
    while i + 1 < P:
        lower[0] = inf
        _cost_rows(a, i, b_t, metric, cost_upper, cost_lower)
        left_upper = cost_upper[0] + min(prev[0], prev[1])
        upper[1] = left_upper
        left_lower = inf
        for j in range(1, Q):
            m = prev[j]
            if prev[j + 1] < m:
                m = prev[j + 1]
            if left_upper < m:
                m = left_upper
            # D[i + 1, j - 1] needs D[i, j - 2], D[i, j - 1] and D[i + 1, j - 2], all known by now.
            n = upper[j - 1]
            if upper[j] < n:
                n = upper[j]
            if left_lower < n:
                n = left_lower
            left_upper = cost_upper[j] + m
            upper[j + 1] = left_upper
            left_lower = cost_lower[j - 1] + n
            lower[j] = left_lower
        lower[Q] = cost_lower[Q - 1] + min(upper[Q - 1], upper[Q], left_lower)
        prev, lower = lower, prev
        i += 2
    if i == P:
        return prev[Q]
    _cost_row(a, i, b_t, metric, cost_upper)
    left = inf
    for j in range(Q):
        m = prev[j]
        if prev[j + 1] < m:
            m = prev[j + 1]
        if left < m:
            m = left
        left = cost_upper[j] + m
    return left


@njit(cache=True, nogil=True)
def _accumulated_diagonals(a, b, metric):
    """Unbanded DTW of ``a`` (P, d) and ``b`` (Q, d), one anti-diagonal i + j = s at a time.

    No cell of an anti-diagonal depends on another of it (only on the two diagonals before), so each is one
    loop without a dependency chain, which the CPU runs several lanes wide: about 3x the row kernel in one
    dimension, the same values to the bit (the same additions and minima, in another order of cells). ``a``
    transposed and ``b`` reversed and transposed put both samples of a diagonal's cells at increasing
    addresses. (The local costs are computed here, not in a helper: called, their loop was not vectorized.)
    """
    P, Q = a.shape[0], b.shape[0]
    inf = np.inf
    a_t = np.ascontiguousarray(a.T)
    b_r = np.ascontiguousarray(b[::-1].T)
    # Diagonals indexed by row + 1: index 0 is row -1, the border (inf, but for the origin D[-1, -1] = 0).
    before = np.full(P + 1, inf)  # diagonal s - 2
    last = np.full(P + 1, inf)  # diagonal s - 1
    current = np.full(P + 1, inf)
    before[0] = 0.0
    cost = np.empty(P)
    for s in range(P + Q - 1):
        lo, hi = max(0, s - Q + 1), min(P - 1, s)
        n, offset = hi - lo + 1, Q - 1 - s  # cell (lo + t, s - lo - t) pairs a_t[:, lo + t] and b_r[:, lo + offset + t]
        c = cost[:n]
        c[:] = 0.0
        for k in range(a_t.shape[0]):
            x, y = a_t[k, lo : lo + n], b_r[k, lo + offset : lo + offset + n]
            if metric == 0:
                for t in range(n):
                    c[t] += abs(x[t] - y[t])
            else:
                for t in range(n):
                    difference = x[t] - y[t]
                    c[t] += difference * difference
        if metric == 1:
            for t in range(n):
                c[t] = np.sqrt(c[t])
        # D[i, j] = cost + min(D[i-1, j-1], D[i-1, j], D[i, j-1]): rows i - 1 and i of the two diagonals before.
        diagonal, up, left = before[lo : lo + n], last[lo : lo + n], last[lo + 1 : lo + 1 + n]
        out = current[lo + 1 : lo + 1 + n]
        for t in range(n):
            m = diagonal[t]
            if up[t] < m:
                m = up[t]
            if left[t] < m:
                m = left[t]
            out[t] = c[t] + m
        # The next two diagonals read row -1 and row hi + 1 of this one: outside the matrix.
        current[0] = inf
        if hi + 2 <= P:
            current[hi + 2] = inf
        before, last, current = last, current, before
    return last[P]


@njit(cache=True, nogil=True)
def _accumulated(a, b, band, metric):
    """Accumulated cost of the best warping path of ``a`` (P, d) and ``b`` (Q, d)."""
    P, Q = a.shape[0], b.shape[0]
    if band == _NO_BAND:
        if a.shape[1] <= _DIAGONALS_UP_TO_DIMS:
            return _accumulated_diagonals(a, b, metric)
        return _accumulated_unbanded(a, b, metric)
    width = max(band, abs(P - Q))
    inf = np.inf
    prev = np.full(Q + 1, inf)
    curr = np.full(Q + 1, inf)
    prev[0] = 0.0
    for i in range(P):
        lo = max(0, i - width)
        hi = min(Q, i + width + 1)
        curr[lo] = inf
        left = inf
        for j in range(lo, hi):
            m = prev[j]
            if prev[j + 1] < m:
                m = prev[j + 1]
            if left < m:
                m = left
            left = _local_cost(a, i, b, j, metric) + m
            curr[j + 1] = left
        if hi + 1 <= Q:
            curr[hi + 1] = inf
        prev, curr = curr, prev
    return prev[Q]


@njit(cache=True, parallel=True)
def _pairwise(flat, offsets, first, second, band, metric, normalize, out):
    for k in prange(first.shape[0]):
        i, j = first[k], second[k]
        a = flat[offsets[i] : offsets[i + 1]]
        b = flat[offsets[j] : offsets[j + 1]]
        cost = _accumulated(a, b, band, metric)
        if normalize:
            cost /= a.shape[0] + b.shape[0]
        out[k] = cost


def _as_series(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    if x.ndim != 2 or x.shape[0] == 0:
        raise ValueError(f"a series must have shape (n_steps,) or (n_steps, n_dims) with n_steps >= 1, not {x.shape}")
    return np.ascontiguousarray(x)


def _metric_code(metric: str) -> int:
    if metric not in METRICS:
        raise UnknownChoiceError("metric", metric, METRICS)
    return METRICS[metric]


def _band_code(band: int | None) -> int:
    if band is None:
        return _NO_BAND
    if band < 0:
        raise SettingsError(f"band must be >= 0, not {band}")
    return int(band)


def dtw_cost(
    a: np.ndarray, b: np.ndarray, *, band: int | None = None, metric: str = "l1", normalize: bool = True
) -> float:
    """DTW cost between two series.

    Parameters
    ----------
    a : array, shape (P,) or (P, n_dims)
    b : array, shape (Q,) or (Q, n_dims)
    band : int, optional
        Sakoe-Chiba half-width; None for no window.
    metric : {"l1", "euclidean"}
    normalize : bool
        Divide the accumulated cost by P + Q (DMF's eq. 6).
    """
    a, b = _as_series(a), _as_series(b)
    if a.shape[1] != b.shape[1]:
        raise ValueError(f"series have {a.shape[1]} and {b.shape[1]} dimensions")
    cost = _accumulated(a, b, _band_code(band), _metric_code(metric))
    return cost / (a.shape[0] + b.shape[0]) if normalize else cost


@njit(cache=True, nogil=True)
def _costs_to(batch, b, metric, out):
    for n in range(batch.shape[0]):
        out[n] = _accumulated(batch[n], b, _NO_BAND, metric)


def dtw_costs_to(batch: np.ndarray, b: np.ndarray, *, metric: str = "l1", normalize: bool = True) -> np.ndarray:
    """DTW cost (unbanded) of each series of a batch to one series, in one compiled call.

    Parameters
    ----------
    batch : array, shape (n, P, n_dims)
    b : array, shape (Q, n_dims)

    Returns
    -------
    array, shape (n,): ``dtw_cost(batch[k], b, metric=metric, normalize=normalize)`` for each k.
    """
    batch = np.ascontiguousarray(batch, dtype=float)
    b = _as_series(b)
    if batch.ndim != 3 or batch.shape[1] == 0 or batch.shape[2] != b.shape[1]:
        raise ValueError(f"batch must have shape (n, P >= 1, {b.shape[1]}), not {batch.shape}")
    out = np.empty(batch.shape[0])
    _costs_to(batch, b, _metric_code(metric), out)
    return out / (batch.shape[1] + b.shape[0]) if normalize else out


def distance_matrix(
    series: Sequence[np.ndarray],
    *,
    band: int | None = None,
    metric: str = "l1",
    normalize: bool = True,
    n_jobs: int = -1,
) -> np.ndarray:
    """Symmetric DTW distance matrix of series of different lengths.

    Each unordered pair is computed once, in parallel over pairs.

    Parameters
    ----------
    series : sequence of R arrays, shapes (n_steps_r,) or (n_steps_r, n_dims)
    n_jobs : int
        Threads; -1 for all cores.

    Returns
    -------
    array, shape (R, R), zero diagonal.
    """
    arrays = [_as_series(s) for s in series]
    if len({s.shape[1] for s in arrays}) > 1:
        raise ValueError("all series need the same number of dimensions")
    R = len(arrays)
    matrix = np.zeros((R, R))
    if R < 2:
        return matrix
    offsets = np.zeros(R + 1, dtype=np.int64)
    offsets[1:] = np.cumsum([s.shape[0] for s in arrays])
    flat = np.ascontiguousarray(np.concatenate(arrays))
    first, second = np.triu_indices(R, k=1)
    # Longest pairs first, so the last chunks the threads pick up are short and they finish together.
    work = offsets[first + 1] - offsets[first]
    work = work * (offsets[second + 1] - offsets[second])
    order = np.argsort(-work, kind="stable")
    first, second = first[order].astype(np.int64), second[order].astype(np.int64)
    costs = np.empty(first.shape[0])
    available = int(vars(numba.config)["NUMBA_NUM_THREADS"])  # set when numba is imported; not typed
    threads = available if n_jobs in (-1, None) else max(1, min(int(n_jobs), available))
    previous = numba.get_num_threads()
    numba.set_num_threads(threads)
    try:
        _pairwise(flat, offsets, first, second, _band_code(band), _metric_code(metric), normalize, costs)
    finally:
        numba.set_num_threads(previous)
    matrix[first, second] = costs
    matrix[second, first] = costs
    return matrix


@njit(cache=True)
def _accumulated_matrix(a, b, metric):
    P, Q = a.shape[0], b.shape[0]
    D = np.full((P + 1, Q + 1), np.inf)
    D[0, 0] = 0.0
    for i in range(P):
        for j in range(Q):
            D[i + 1, j + 1] = _local_cost(a, i, b, j, metric) + min(D[i, j], D[i, j + 1], D[i + 1, j])
    return D


def dtw_path(a: np.ndarray, b: np.ndarray, *, metric: str = "l1") -> tuple[np.ndarray, float]:
    """The best warping path and its accumulated (not normalized) cost.

    Returns
    -------
    path : array of int, shape (L, 2)
        Index pairs (i, j) from (0, 0) to (P-1, Q-1).
    cost : float
    """
    a, b = _as_series(a), _as_series(b)
    D = _accumulated_matrix(a, b, _metric_code(metric))
    i, j = a.shape[0], b.shape[0]
    path = [(i - 1, j - 1)]
    while (i, j) != (1, 1):
        steps = ((D[i - 1, j - 1], i - 1, j - 1), (D[i - 1, j], i - 1, j), (D[i, j - 1], i, j - 1))
        _, i, j = min(steps, key=lambda step: step[0])
        path.append((i - 1, j - 1))
    return np.array(path[::-1], dtype=int), float(D[-1, -1])
