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
process, so that a loaded machine's lack of cores can be told from work that parallel runs add.

**The machine's own scaling** is measured beside them, as the ceiling any engine can reach here: the same
CPU-bound work as a cell's (block-moving searches of the sweep's settings, against a goal of the task's
features), run by one process, then by two at once, in processes started and loaded before the timer; its
speed-up is what the cores give when both are busy (on a VM they share caches and memory, and often a
core's clock), with no engine, start-up or cache in it.

The machine is shared and its speed drifts by 15 % and more from one minute to the next, more than the goals'
margins: the three configurations are timed in ``--repeat`` rounds, in an order turned by one each round, and
the ratios are taken within a round (runs minutes apart) and then their median over the rounds. Goal: local
x 2 >= 1.8 x local x 1; Ray's overhead <= 10 %.

    .venv/bin/python benchmarks/bench_sweep.py [--repeat 3] [--workers 2]
"""

from __future__ import annotations

import argparse
import multiprocessing
import os
import resource
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from cgda.runner.engines import LocalEngine, import_ray, start_local_ray
from cgda.runner.ray_cluster import stop_local_ray
from cgda.runner.sweep import load_sweep, run_sweep, sweep_text

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
TASK, SEEDS = "block-moving", [0, 1]
TEACH = {"teach": {"demos": 6, "incorrect": 1, "width": 160, "height": 120}}
# 128 cells of 0.2-0.5 CPU s (about 1 s on the slower machine they were sized on, where one worker took two
# minutes and a worker's start-up was a few per cent of a timing; twice as fast, 3-4 s of start-up is a tenth to a
# fifth of a 2-worker timing).
# The machine's own scaling: this many searches a process (0.2-1 s each), alone and two at once.
SEARCHES = 8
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
    return {
        "seconds": seconds,
        "here_cpu": time.process_time() - here_cpu,
        "workers_cpu": children_cpu() - workers_cpu,
        "counts": counts,
        "load": (load, os.getloadavg()[0]),
    }


def worker_start_up() -> float:
    """Seconds from a new worker's spawn to the end of its first job: cgda and robots imported, the robot's
    model loaded (what every worker does once per seed before its first execution)."""
    start = time.perf_counter()
    with LocalEngine(1) as engine:
        ok, value, _ = engine.submit(_load_environments, TASK, SEEDS[0]).result()
    if not ok:
        raise RuntimeError(value)
    return time.perf_counter() - start


def machine_scaling(workers: int, searches: int) -> float:
    """The speed-up of ``workers`` processes each doing ``searches`` searches at once over one process doing
    them: the machine's own ceiling for a sweep's scaling (see the module's docstring)."""
    context = multiprocessing.get_context("spawn")
    alone, together = (_searches_at_once(context, count, searches) for count in (1, workers))
    return workers * alone / together


def _searches_at_once(context, processes: int, searches: int) -> float:
    """Wall seconds for ``processes`` processes, loaded and waiting on a barrier, to do ``searches`` each."""
    barrier, results = context.Barrier(processes + 1), context.Queue()
    started = [
        context.Process(target=_searches, args=(barrier, results, searches, index)) for index in range(processes)
    ]
    for process in started:
        process.start()
    barrier.wait()  # every process has loaded the robot and made its goal
    start = time.perf_counter()
    for _ in started:
        results.get()
    seconds = time.perf_counter() - start
    for process in started:
        process.join()
    return seconds


def _searches(barrier, results, searches: int, index: int) -> None:
    """``searches`` block-moving searches of the sweep's cells (its step sizes and populations in turn), after
    the barrier; then a word on ``results``."""
    from threadpoolctl import threadpool_limits

    from cgda.execution import SearchSettings, execute
    from cgda.runner.config import load_config

    settings = load_config(EXPERIMENTS / "block_moving.toml")["execute"]
    environment = _load_environments(TASK, SEEDS[0])
    rng = np.random.default_rng(index)
    n_steps = settings["n_waypoints"] * settings["steps_per_segment"]
    # A goal the arm can reach: the features of a straight motion from the start to a point in the joints' box.
    target = rng.uniform(environment.joint_lower, environment.joint_upper)
    motion = environment.start + np.linspace(0.0, 1.0, n_steps)[:, None] * (target - environment.start)
    goal = environment.rollout(motion[None])[0]
    options = {key: settings[key] for key in ("n_waypoints", "steps_per_segment", "max_evaluations")}
    sigmas, populations = GRID["execute.sigma0"], GRID["execute.population"]
    with threadpool_limits(1):  # as the engines' workers run
        barrier.wait()
        for search in range(searches):  # the grid's cells, in turn
            execute(
                environment,
                goal,
                environment.feature_names,
                SearchSettings(
                    seed=search,
                    **options,
                    sigma0=sigmas[search % len(sigmas)],
                    population=populations[search % len(populations)],
                ),
            )
    results.put(index)


def _load_environments(task: str, seed: int):
    from cgda.runner.steps.camera import environments

    return environments(task, seed, "talos")[0]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="rounds of the three runs; the ratios' median counts")
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    import_ray()  # the extra (pip install -e ".[ray]"), or a line saying so, before anything is taught
    # Each configuration: its name, engine and workers; the first is the anchor.
    configurations = [
        ("local x 1", "local", 1),
        (f"local x {args.workers}", "local", args.workers),
        (f"ray x {args.workers}", "ray", args.workers),
    ]
    names = [name for name, _, _ in configurations]
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        taught, cells = taught_sets(folder, args.workers)
        print(f"sweep: {cells} cells, {len(SEEDS)} taught sets")
        print(f"a worker's start-up: {worker_start_up():.1f} s (inside every timing, once per worker)")
        rounds, ceilings = [], []
        for attempt in range(args.repeat):
            turn = attempt % len(configurations)
            rounds.append(
                {
                    name: timed_run(folder, taught, f"{engine}{workers}-{attempt}", engine, workers)
                    for name, engine, workers in configurations[turn:] + configurations[:turn]
                }
            )
            ceilings.append(machine_scaling(args.workers, SEARCHES))
    for one in rounds:
        for name, run in one.items():  # each run did every cell's own work, and no teaching
            computed = run["counts"]["computed"]
            if run["counts"]["failed"] or computed["execute"] != cells or computed["teach"] != 0:
                raise SystemExit(f"{name}: {run['counts']}: not the sweep measured")
    report(rounds, ceilings, names, cells, args.workers)
    return 0


def taught_sets(folder: Path, workers: int) -> tuple[Path, int]:
    """Write the sweep file and teach its taught sets once (not timed): their folder, and the sweep's cells."""
    base = EXPERIMENTS / "block_moving.toml"
    (folder / "sweep.toml").write_text(sweep_text(base, seeds=SEEDS, sections=TEACH, grid=GRID))
    # The same teaching without the grid: one cell per seed, whose taught sets the sweep's cells share.
    (folder / "teach.toml").write_text(sweep_text(base, seeds=SEEDS, sections=TEACH))
    print("teaching the sweep's taught sets once (not timed) ...", file=sys.stderr)
    run_sweep(load_sweep(folder / "teach.toml"), folder / "teach", workers=workers, progress=False)
    return folder / "teach" / "cache" / "teach", len(load_sweep(folder / "sweep.toml").cells())


def timed_run(folder: Path, taught: Path, label: str, engine: str, workers: int) -> dict:
    """One configuration's timed sweep (in ``folder / label``): the local engine, or a local Ray started first
    as ``cgda sweep --engine ray`` starts one without an address (its start-up not timed, as a cluster's)."""
    if engine == "local":
        return timed_sweep(folder, taught, label, engine, workers)
    start = time.perf_counter()
    ray_folder = start_local_ray(workers)
    print(f"  (ray start-up {time.perf_counter() - start:.1f} s, not timed)", file=sys.stderr)
    try:
        return timed_sweep(folder, taught, label, engine, workers)
    finally:
        stop_local_ray(ray_folder)


def report(rounds: list[dict[str, dict]], ceilings: list[float], names: list[str], cells: int, workers: int) -> None:
    """Each round's times and ratios, then the medians over the rounds (the ratios' medians are the figures);
    ``ceilings``: each round's machine scaling."""
    # On a shared machine the others' load decides much: say what it was.
    print(f"load average over the last 15 minutes: {os.getloadavg()[2]:.1f} on {os.cpu_count()} cores")
    print(
        f"{'round':<6} {'engine':<12} {'seconds':>8} {'cells/min':>10} {'CPU s/cell: workers':>20} {'here':>5} "
        f"{'load (1 min) at start, end':>28}"
    )
    scaling, overhead = [], []
    for number, one in enumerate(rounds, 1):
        for name, run in one.items():  # in the order they ran
            print(
                f"{number:<6} {name:<12} {run['seconds']:8.1f} {60 * cells / run['seconds']:10.1f} "
                f"{run['workers_cpu'] / cells:20.2f} {run['here_cpu'] / cells:5.2f} "
                f"{run['load'][0]:20.1f}, {run['load'][1]:.1f}"
            )
        seconds = [one[name]["seconds"] for name in names]
        scaling.append(seconds[0] / seconds[1])
        overhead.append(seconds[2] / seconds[1] - 1)
        print(
            f"{'':<6} scaling {scaling[-1]:.2f}x (the machine's own {ceilings[number - 1]:.2f}x), "
            f"ray overhead {overhead[-1]:+.1%}"
        )
    for name in names:
        print(f"median {name:<12} {statistics.median(one[name]['seconds'] for one in rounds):8.1f} s")
    print(
        f"scaling: local x {workers} is {statistics.median(scaling):.2f}x local x 1, the median of "
        f"{len(rounds)} rounds (efficiency {statistics.median(scaling) / workers:.0%}; goal >= 1.8x for 2 workers)"
    )
    print(
        f"the machine's own scaling: {statistics.median(ceilings):.2f}x ({workers} processes doing the cells' "
        f"searches at once, against one); the sweep reaches "
        f"{statistics.median(s / c for s, c in zip(scaling, ceilings)):.0%} of it"
    )
    print(
        f"ray overhead: {statistics.median(overhead):+.1%} against local x {workers}, the median of "
        f"{len(rounds)} rounds (goal <= 10 %)"
    )


if __name__ == "__main__":
    sys.exit(main())
