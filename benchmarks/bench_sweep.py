"""Sweep throughput: cells per minute with 1 and 2 workers (the scaling efficiency), the local engine against
Ray, on the same sweep in the same run.

The sweep: the block task taught at 160 x 120 (6 demonstrations, 1 incorrect), seeds 0 and 1, a grid of
three normalizations x two CMA-ES step sizes x three populations (36 cells, most with an execution of their
own, 4000 evaluations each). The taught sets are made once, before any timing (teaching is the same work
on every engine); each timed run starts from a cache holding only them, so it selects, generalizes,
executes and verifies every cell afresh.

Timed, each from its own fresh cache:

- **local x 1**: the default engine with one worker process (the anchor);
- **local x 2**: two worker processes; the scaling efficiency is its speed-up over local x 1, divided by 2;
- **ray x 2**: Ray tasks on a local Ray of 2 CPUs, started before the timer (as a cluster would be running
  already; its start-up is printed apart); Ray's overhead is its time over local x 2's.

The worker processes' start-up (importing cgda, loading the robot's model, numba's cached code) is inside
every timing, as a user of the sweep pays it. Goal: local x 2 >= 1.8 x local x 1; Ray's overhead <= 10 %.
The machine is shared: take the best of ``--repeat`` runs.

    .venv/bin/python benchmarks/bench_sweep.py [--repeat 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

from cgda.runner.sweep import load_sweep, run_sweep

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"

SWEEP = f"""
base = "{(EXPERIMENTS / 'block_moving.toml').as_posix()}"
[teach]
demos = 6
incorrect = 1
width = 160
height = 120
[sweep]
seeds = [0, 1]
[sweep.grid]
"select.normalization" = ["none", "minmax", "whole-experiment"]
"execute.sigma0" = [0.25, 0.35]
"execute.population" = [12, 16, 20]
"""


def timed_sweep(folder: Path, taught: Path, name: str, engine: str, workers: int) -> tuple[float, dict]:
    """Seconds for the whole sweep from a cache of only the taught sets, and its counts."""
    cache = folder / name / "cache"
    shutil.copytree(taught, cache / "teach")
    sweep = load_sweep(folder / "sweep.toml")
    start = time.perf_counter()
    counts = run_sweep(sweep, folder / name / "out", engine=engine, workers=workers, cache=cache, progress=False)
    return time.perf_counter() - start, counts


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs of each configuration; the best counts")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import ray

    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        (folder / "sweep.toml").write_text(SWEEP)
        print("teaching the sweep's taught sets once (not timed) ...", file=sys.stderr)
        counts = run_sweep(load_sweep(folder / "sweep.toml"), folder / "teach", workers=args.workers,
                           progress=False)
        taught = folder / "teach" / "cache" / "teach"
        cells, executions = counts["cells"], counts["computed"]["execute"]
        print(f"sweep: {cells} cells; {executions} distinct executions; {counts['computed']['teach']} taught sets")
        runs: dict[str, list[float]] = {"local x 1": [], f"local x {args.workers}": [], f"ray x {args.workers}": []}
        for attempt in range(args.repeat):
            seconds, _ = timed_sweep(folder, taught, f"local1-{attempt}", "local", 1)
            runs["local x 1"].append(seconds)
            seconds, _ = timed_sweep(folder, taught, f"local{args.workers}-{attempt}", "local", args.workers)
            runs[f"local x {args.workers}"].append(seconds)
            start = time.perf_counter()
            ray.init(num_cpus=args.workers, include_dashboard=False, log_to_driver=False)
            started = time.perf_counter() - start
            try:
                seconds, _ = timed_sweep(folder, taught, f"ray-{attempt}", "ray", args.workers)
            finally:
                ray.shutdown()
            runs[f"ray x {args.workers}"].append(seconds)
            print(f"  (ray start-up {started:.1f} s, not timed)", file=sys.stderr)
    best = {name: min(times) for name, times in runs.items()}
    # On a shared machine the others' load decides much: say what it was.
    print(f"load average over the last 15 minutes: {os.getloadavg()[2]:.1f} on {os.cpu_count()} cores")
    anchor = best["local x 1"]
    print(f"{'engine':<12} {'seconds':>8} {'cells/min':>10} {'vs local x 1':>13}")
    for name, seconds in best.items():
        print(f"{name:<12} {seconds:8.1f} {60 * cells / seconds:10.1f} {anchor / seconds:12.2f}x")
    parallel = best[f"local x {args.workers}"]
    print(f"scaling: local x {args.workers} is {anchor / parallel:.2f}x local x 1 "
          f"(efficiency {anchor / parallel / args.workers:.0%}; goal >= 1.8x for 2 workers)")
    print(f"ray overhead: {best[f'ray x {args.workers}'] / parallel - 1:+.1%} against local x {args.workers} "
          "(goal <= 10 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
