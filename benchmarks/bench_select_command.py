"""The whole ``cgda select`` command, as a user runs it, against dtaidistance's distance matrix alone.

50 demonstrations of 1000 steps, one feature (random walks), written as lab files in a scratch folder. The
command is a fresh process each time (interpreter start-up, imports, numba's cached machine code, reading and
validating the 50 files, both DMF selectors: two 50 x 50 DTW matrices, the JSON); the anchor is only
``dtaidistance.dtw.distance_matrix_fast`` (C, OpenMP) on the same series, in this process, imports excluded.

    python benchmarks/bench_select_command.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(Path(__file__).parent))

from bench_dtw import random_walks  # noqa: E402
from timing import best_time  # noqa: E402

from cgda.demonstrations import Demonstration, DemonstrationSet, save_demonstrations  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    series = random_walks(50, 1000, 1)
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch) / "demos"
        save_demonstrations(DemonstrationSet(tuple(Demonstration(f"demo-{k + 1:02d}", np.arange(1000) * 0.04, s,
                                                                 ("f1",)) for k, s in enumerate(series))), folder)
        command = [sys.executable, "-m", "cgda.cli", "select", str(folder), "--json", str(Path(scratch) / "s.json")]
        subprocess.run(command, check=True, capture_output=True)  # numba's cache filled outside the timing
        whole = best_time(lambda: subprocess.run(command, check=True, capture_output=True), args.repeat)
    try:
        from dtaidistance import dtw
    except ImportError:
        sys.exit("the anchor needs dtaidistance: pip install -e '.[benchmark]'")
    flat = [np.ascontiguousarray(s[:, 0]) for s in series]
    anchor = best_time(lambda: dtw.distance_matrix_fast(flat, parallel=True), args.repeat)
    print(f"cgda select, the whole command on 50 x 1000: {whole:.3f} s; dtaidistance's distance matrix alone: "
          f"{anchor:.3f} s; dtaidistance / cgda select = {anchor / whole:.2f}x")


if __name__ == "__main__":
    main()
