"""DMF's DTW distance matrix against the named anchors, timed in the same run on the same data.

Anchors: dtaidistance's ``distance_matrix_fast`` (C, OpenMP, no window as ours; on 1-D series with
``inner_dist="euclidean"``, |a - b|, which is our L1 cost: the same values, checked; on n-D its default
squared Euclidean, so its values differ, its work per cell does not) and tslearn's ``cdist_dtw`` (numba, joblib), where installed
(``pip install -e ".[benchmark]"``). Workloads: 50 demonstrations of 1000 steps, 1-D and 13-D, and the lab's
icra2018 paint recordings (end-effector, 7-D). Prints ns per DTW cell (cells of the pairs each computes, the
upper triangle) and each anchor's time over ours; checks our values against the plain reference.

    python benchmarks/bench_dtw.py [--repeat 3] [--quick]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tests"))

from reference import reference_dtw  # noqa: E402
from timing import best_time  # noqa: E402

from cgda import datasets  # noqa: E402
from cgda.demonstrations import load_demonstrations  # noqa: E402
from cgda.dtw import distance_matrix  # noqa: E402


def random_walks(n_series: int, n_steps: int, n_dims: int, seed: int = 0) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [rng.normal(size=(n_steps, n_dims)).cumsum(axis=0) for _ in range(n_series)]


def anchors(series: list[np.ndarray]) -> dict:
    """The anchors that are installed, each a zero-argument callable computing the same matrix."""
    found = {}
    univariate = series[0].shape[1] == 1
    try:
        from dtaidistance import dtw, dtw_ndim

        if univariate:
            flat = [np.ascontiguousarray(s[:, 0]) for s in series]
            found["dtaidistance"] = lambda: dtw.distance_matrix_fast(flat, parallel=True, inner_dist="euclidean")
        else:
            found["dtaidistance"] = lambda: dtw_ndim.distance_matrix_fast(series, parallel=True)
    except ImportError:
        pass
    try:
        from tslearn.metrics import cdist_dtw
        from tslearn.utils import to_time_series_dataset

        dataset = to_time_series_dataset(series)
        found["tslearn"] = lambda: cdist_dtw(dataset, n_jobs=-1)
    except ImportError:
        pass
    return found


def check_against_reference(series: list[np.ndarray], matrix: np.ndarray, n_pairs: int) -> float:
    """Largest absolute difference from the plain reference over a few pairs."""
    rng = np.random.default_rng(1)
    worst = 0.0
    for _ in range(n_pairs):
        i, j = rng.choice(len(series), size=2, replace=False)
        worst = max(worst, abs(matrix[i, j] - reference_dtw(series[i], series[j])))
    return worst


def run(name: str, series: list[np.ndarray], repeat: int, n_check: int) -> None:
    lengths = np.array([s.shape[0] for s in series])
    cells = (np.triu(np.outer(lengths, lengths), k=1)).sum()
    distance_matrix(series[:2])  # compile or load the cache outside the timing
    ours = best_time(lambda: distance_matrix(series), repeat)
    ours_cpu = best_time(lambda: distance_matrix(series), repeat, clock=time.process_time)
    matrix = distance_matrix(series)
    error = check_against_reference(series, matrix, n_check)
    print(
        f"\n{name}: {len(series)} series, {series[0].shape[1]}-D, lengths {lengths.min()}..{lengths.max()}, "
        f"{cells / 1e6:.1f} M cells; max |ours - reference| = {error:.1e} over {n_check} pairs"
    )
    print(f"  {'cgda':14s} {ours * 1e3:9.1f} ms {ours / cells * 1e9:7.2f} ns/cell, CPU {ours_cpu * 1e3:9.1f} ms")
    for anchor, function in anchors(series).items():
        theirs = function()
        elapsed = best_time(function, repeat)
        elapsed_cpu = best_time(function, repeat, clock=time.process_time)
        same = ""
        if anchor == "dtaidistance" and series[0].shape[1] == 1:
            first, second = np.triu_indices(len(series), k=1)
            unnormalized = matrix[first, second] * (lengths[first] + lengths[second])
            same = f", max relative difference of the values {np.max(np.abs(theirs[first, second] / unnormalized - 1)):.1e}"
        print(
            f"  {anchor:14s} {elapsed * 1e3:9.1f} ms {elapsed / cells * 1e9:7.2f} ns/cell, CPU {elapsed_cpu * 1e3:9.1f} "
            f"ms; {anchor}/cgda = {elapsed / ours:5.2f}x wall, {elapsed_cpu / ours_cpu:5.2f}x CPU{same}"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--quick", action="store_true", help="20 series of 300 steps instead of 50 of 1000")
    args = parser.parse_args()
    n_series, n_steps = (20, 300) if args.quick else (50, 1000)
    for n_dims in (1, 13):
        run(f"random walks {n_dims}-D", random_walks(n_series, n_steps, n_dims), args.repeat, n_check=2)
    paint = datasets.path("icra2018/paint/teo/leftArm")
    run("icra2018 paint/teo/leftArm", load_demonstrations(paint).values, args.repeat, n_check=1)


if __name__ == "__main__":
    main()
