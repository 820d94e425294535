"""The whole ``cgda select`` command, as a user runs it, against dtaidistance's distance matrix alone.

50 demonstrations of 1000 steps, one feature (random walks), written as lab files in a scratch folder. The
command is a fresh process each time (interpreter start-up, imports, numba's cached machine code, reading and
validating the 50 files, both DMF selectors, the JSON); the anchor is only ``dtaidistance.dtw.distance_matrix_fast``
(C, OpenMP) on the same series, in this process, imports excluded, with the same DTW: no window, the local cost
|a - b| (``inner_dist="euclidean"`` on 1-D series, DMF's L1). The command's demonstration scores are checked
against the anchor's distances (each score is a row sum of DTW / (P + Q)).

Printed: the best wall time and the best CPU time (all threads; the command's from its process's rusage) of
each, their ratios, and the load average before and after (the machine is shared: the CPU ratio is the steadier).

    python benchmarks/bench_select_command.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from bench_dtw import random_walks  # noqa: E402
from timing import best_time  # noqa: E402

from cgda.demonstrations import Demonstration, DemonstrationSet, save_demonstrations  # noqa: E402


def children_cpu() -> float:
    """CPU seconds [s] of the waited-for child processes so far, user and system."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def load() -> str:
    return " ".join(f"{value:.1f}" for value in os.getloadavg())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    try:
        from dtaidistance import dtw
    except ImportError:
        sys.exit("the anchor needs dtaidistance: pip install -e '.[benchmark]'")
    print(f"load average before: {load()}")
    series = random_walks(50, 1000, 1)
    with tempfile.TemporaryDirectory() as scratch:
        folder, out = Path(scratch) / "demos", Path(scratch) / "s.json"
        save_demonstrations(
            DemonstrationSet(
                tuple(
                    Demonstration(f"demo-{k + 1:02d}", np.arange(1000) * 0.04, s, ("f1",)) for k, s in enumerate(series)
                )
            ),
            folder,
        )
        command = [sys.executable, "-m", "cgda.cli", "select", str(folder), "--json", str(out)]
        subprocess.run(command, check=True, capture_output=True)  # numba's cache filled outside the timing
        walls, cpus = [], []
        for _ in range(args.repeat):
            start, cpu = time.perf_counter(), children_cpu()
            subprocess.run(command, check=True, capture_output=True)
            walls.append(time.perf_counter() - start)
            cpus.append(children_cpu() - cpu)
        scores = np.array(json.loads(out.read_text())["demonstrations"]["scores"])
    flat = [np.ascontiguousarray(s[:, 0]) for s in series]
    matrix = dtw.distance_matrix_fast(flat, parallel=True, inner_dist="euclidean")
    anchor = best_time(lambda: dtw.distance_matrix_fast(flat, parallel=True, inner_dist="euclidean"), args.repeat)
    anchor_cpu = best_time(
        lambda: dtw.distance_matrix_fast(flat, parallel=True, inner_dist="euclidean"),
        args.repeat,
        clock=time.process_time,
    )
    full = np.triu(np.where(np.isfinite(matrix), matrix, 0.0), k=1)
    expected = ((full + full.T) / 2000.0).sum(axis=1)
    whole, whole_cpu = min(walls), min(cpus)
    print(f"scores from dtaidistance's distances: max relative difference {np.max(np.abs(scores / expected - 1)):.1e}")
    print(
        f"cgda select, the whole command on 50 x 1000: {whole:.3f} s wall, {whole_cpu:.3f} s CPU; "
        f"dtaidistance's distance matrix alone: {anchor:.3f} s wall, {anchor_cpu:.3f} s CPU"
    )
    print(f"dtaidistance / cgda select = {anchor / whole:.2f}x wall, {anchor_cpu / whole_cpu:.2f}x CPU")
    print(f"load average after: {load()}")


if __name__ == "__main__":
    main()
