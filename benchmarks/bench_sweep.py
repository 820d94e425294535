"""Sweep throughput: cells per minute with 1 and 2 workers (the scaling efficiency), the local engine against
Ray, on the same sweep in the same run.

The sweep: the block task taught at 160 x 120 (6 demonstrations, 1 incorrect), seeds 0 and 1, a grid of
sixteen CMA-ES step sizes x four populations: 64 cells per seed, 128 in all, each with an execution of its own
(4000 evaluations) and its kinematic verification; the cells of a seed share its selection and goal, as a sweep's
cells do. What is timed is the cells' work: the taught sets, the same work on every engine and recorded once
per (task, seed, teaching) whatever the grid, are made before any timing (not timed), and each timed run
starts from a cache holding only them.

Timed, each from its own fresh cache:

- **local x 1**: the default engine with one worker process (the anchor);
- **local x 2**: two worker processes; the scaling efficiency is its speed-up over local x 1, divided by 2;
- **ray x 2**: Ray tasks on a local Ray of 2 CPUs, started as ``cgda sweep --engine ray`` starts one
  (:func:`~cgda.runner.engines.start_local_ray`: its workers at this process's priority) before the timer, as a
  cluster would be running already (its start-up is printed apart); Ray's overhead is its time over local x 2's.

A worker's start-up (spawning it, importing cgda and robots, loading the robot's model) is inside every
timing, as a user of the sweep pays it; it is measured apart and printed, to show it does not dominate.
Beside the wall-clock times: the CPU seconds per cell, of the workers (and Ray's own processes) and of this
process, so that a loaded machine's lack of cores can be told from work that parallel runs add. Goal: local
x 2 >= 1.8 x local x 1; Ray's overhead <= 10 %. The machine is shared: the load average is printed with each
run; take the best of ``--repeat`` runs.

    .venv/bin/python benchmarks/bench_sweep.py [--repeat 1] [--workers 2]
"""

from __future__ import annotations

import argparse
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

from cgda.runner.engines import LocalEngine, start_local_ray
from cgda.runner.sweep import load_sweep, run_sweep, sweep_text

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
TASK, SEEDS = "block-moving", [0, 1]
TEACH = {"teach": {"demos": 6, "incorrect": 1, "width": 160, "height": 120}}
# 128 cells of about 0.35 CPU s: long enough (a minute on one worker) that a worker's start-up and the machine's
# noise are a few per cent of a timing, not the tenth they were at 64 cells.
GRID = {"execute.sigma0": [round(0.125 + 0.025 * i, 3) for i in range(16)], "execute.population": [12, 16, 20, 24]}


def children_cpu() -> float:
    """CPU seconds of this process's descendants: those finished and reaped (the local engine's workers, at its
    pool's end) and those still running (Ray's processes and workers, which are reaped by Ray's own)."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime + sum(_running_descendants_cpu().values())


def _running_descendants_cpu() -> dict[int, float]:
    """CPU seconds of each running descendant of this process, by pid, from /proc (Linux)."""
    tick = os.sysconf("SC_CLK_TCK")
    parents, cpu = {}, {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):  # not a process, or gone meanwhile
            continue
        parents[int(entry.name)] = int(fields[1])
        cpu[int(entry.name)] = (int(fields[11]) + int(fields[12])) / tick
    ours, found = set(), {os.getpid()}
    while found:  # the children of those found last, until there are none
        ours |= found
        found = {pid for pid, parent in parents.items() if parent in found and pid not in ours}
    return {pid: cpu[pid] for pid in ours - {os.getpid()}}


def timed_sweep(folder: Path, taught: Path, name: str, engine: str, workers: int) -> dict:
    """The whole sweep from a cache of only the taught sets: wall seconds, CPU seconds (workers, here), counts."""
    cache = folder / name / "cache"
    shutil.copytree(taught, cache / "teach")
    sweep = load_sweep(folder / "sweep.toml")
    load = os.getloadavg()[0]
    workers_cpu, here_cpu, start = children_cpu(), time.process_time(), time.perf_counter()
    counts = run_sweep(sweep, folder / name / "out", engine=engine, workers=workers, cache=cache, progress=False)
    seconds = time.perf_counter() - start
    return {"seconds": seconds, "here_cpu": time.process_time() - here_cpu, "workers_cpu": children_cpu() - workers_cpu,
            "counts": counts, "load": (load, os.getloadavg()[0])}


def worker_start_up() -> float:
    """Seconds from a new worker's spawn to the end of its first job: cgda and robots imported, the robot's
    model loaded (what every worker does once per seed before its first execution)."""
    start = time.perf_counter()
    with LocalEngine(1) as engine:
        ok, value, _ = engine.submit(_load_environments, TASK, SEEDS[0]).result()
    if not ok:
        raise RuntimeError(value)
    return time.perf_counter() - start


def _load_environments(task: str, seed: int) -> None:
    from cgda.runner.steps import _environments

    _environments(task, seed, "talos")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=1, help="runs of each configuration; the best counts")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import ray  # the extra: pip install -e ".[ray]"

    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        base = EXPERIMENTS / "block_moving.toml"
        (folder / "sweep.toml").write_text(sweep_text(base, seeds=SEEDS, sections=TEACH, grid=GRID))
        # The same teaching without the grid: one cell per seed, whose taught sets the sweep's cells share.
        (folder / "teach.toml").write_text(sweep_text(base, seeds=SEEDS, sections=TEACH))
        print("teaching the sweep's taught sets once (not timed) ...", file=sys.stderr)
        run_sweep(load_sweep(folder / "teach.toml"), folder / "teach", workers=args.workers, progress=False)
        taught = folder / "teach" / "cache" / "teach"
        cells = len(load_sweep(folder / "sweep.toml").cells())
        print(f"sweep: {cells} cells, {len(SEEDS)} taught sets")
        print(f"a worker's start-up: {worker_start_up():.1f} s (inside every timing, once per worker)")
        names = ["local x 1", f"local x {args.workers}", f"ray x {args.workers}"]
        runs: dict[str, list[dict]] = {name: [] for name in names}
        for attempt in range(args.repeat):
            runs[names[0]].append(timed_sweep(folder, taught, f"local1-{attempt}", "local", 1))
            runs[names[1]].append(timed_sweep(folder, taught, f"local{args.workers}-{attempt}", "local",
                                              args.workers))
            start = time.perf_counter()
            start_local_ray(args.workers)  # as `cgda sweep --engine ray` starts one without an address
            started = time.perf_counter() - start
            try:
                run = timed_sweep(folder, taught, f"ray-{attempt}", "ray", args.workers)
            finally:
                ray.shutdown()
            runs[names[2]].append(run)
            print(f"  (ray start-up {started:.1f} s, not timed)", file=sys.stderr)
    for name, attempts in runs.items():  # each run did every cell's own work, and no teaching
        for run in attempts:
            computed = run["counts"]["computed"]
            if run["counts"]["failed"] or computed["execute"] != cells or computed["teach"] != 0:
                raise SystemExit(f"{name}: {run['counts']}: not the sweep measured")
    best = {name: min(attempts, key=lambda run: run["seconds"]) for name, attempts in runs.items()}
    # On a shared machine the others' load decides much: say what it was.
    print(f"load average over the last 15 minutes: {os.getloadavg()[2]:.1f} on {os.cpu_count()} cores")
    anchor = best[names[0]]["seconds"]
    print(f"{'engine':<12} {'seconds':>8} {'cells/min':>10} {'vs local x 1':>13} {'CPU s/cell: workers':>20} "
          f"{'here':>5} {'load (1 min) at start, end':>28}")
    for name, run in best.items():
        print(f"{name:<12} {run['seconds']:8.1f} {60 * cells / run['seconds']:10.1f} {anchor / run['seconds']:12.2f}x "
              f"{run['workers_cpu'] / cells:20.2f} {run['here_cpu'] / cells:5.2f} "
              f"{run['load'][0]:20.1f}, {run['load'][1]:.1f}")
    parallel = best[names[1]]["seconds"]
    print(f"scaling: local x {args.workers} is {anchor / parallel:.2f}x local x 1 "
          f"(efficiency {anchor / parallel / args.workers:.0%}; goal >= 1.8x for 2 workers)")
    print(f"ray overhead: {best[names[2]]['seconds'] / parallel - 1:+.1%} against local x {args.workers} "
          "(goal <= 10 %)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
