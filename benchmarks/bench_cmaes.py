"""End-to-end CMA-ES search speed on block moving, against the inner loop's speed measured in the same run.

The search runs as ``cgda run experiments/block_moving.toml`` runs it: FTE, 3 waypoints of 4 joints, 10 steps
per segment, 4000 evaluations, a checkpoint file kept up to date; the goal is a reference motion's 13
features at 20 points. Rows:

- **inner loop** (the anchor): ``KinematicEnvironment.rollout`` + ``population_fitness`` of one population of
  candidate trajectories, over and over: what a search would cost if CMA-ES were free;
- **cma ask + tell**: the optimizer alone, on a cheap function, as the search drives it;
- **execute**: the whole search, without and with its checkpoint file, in evaluations/s and as a fraction of
  the anchor.

Each population size given is measured (by default 16, and 48: the experiment's). Timings are the best of
``--repeat`` runs, in this process's CPU seconds (all of it is single-threaded): on a machine shared with other
work, wall time measures the others. ``--wall`` times wall-clock seconds instead.

    .venv/bin/python benchmarks/bench_cmaes.py [--repeat 3] [--population 16 32]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
from timing import best_time

from cgda.execution import SearchSettings, execute, genes_to_waypoints, population_fitness, waypoints_to_trajectory
from cgda.execution.search import StageSearch
from cgda.runner.checkpoint import FileCheckpoint
from robots.kinematic import KinematicEnvironment, task_setup

N_WAYPOINTS, STEPS_PER_SEGMENT, EVALUATIONS, GOAL_POINTS = 3, 10, 4000, 20  # experiments/block_moving.toml


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--population", type=int, nargs="+", default=[16, 48])
    parser.add_argument("--wall", action="store_true", help="wall-clock seconds instead of CPU seconds")
    args = parser.parse_args()
    clock = time.perf_counter if args.wall else time.process_time
    setup = task_setup("block-moving")
    env = KinematicEnvironment(setup)
    J = setup.start.shape[0]
    rng = np.random.default_rng(0)

    def trajectories(n: int) -> np.ndarray:
        waypoints = genes_to_waypoints(rng.uniform(size=(n, N_WAYPOINTS * J)), setup.joint_lower, setup.joint_upper)
        return waypoints_to_trajectory(setup.start, waypoints, STEPS_PER_SEGMENT)

    reference = env.rollout(trajectories(1))[0]
    goal = reference[np.linspace(0, reference.shape[0] - 1, GOAL_POINTS).round().astype(int)]
    print(
        f"block moving: {J} joints x {N_WAYPOINTS} waypoints, {N_WAYPOINTS * STEPS_PER_SEGMENT + 1} samples "
        f"per motion, {len(setup.feature_names)} features, goal of {GOAL_POINTS} points, {EVALUATIONS} evaluations"
    )
    print(f"  {'population':>10}  {'what':34} {'evaluations/s':>14} {'of the anchor':>14}")
    with tempfile.TemporaryDirectory() as folder:
        for population in args.population:
            batch = trajectories(population)
            population_fitness(env.rollout(batch), goal)  # load numba's cache outside the timing
            generations = EVALUATIONS // population
            anchor = EVALUATIONS / best_time(
                lambda: [population_fitness(env.rollout(batch), goal) for _ in range(generations)], args.repeat, clock
            )
            print(f"  {population:10d}  {'inner loop (anchor)':34} {anchor:14,.0f} {'1.00':>14}")

            def optimizer_alone() -> None:
                search = StageSearch.start(np.full(N_WAYPOINTS * J, 0.5), 0.3, population, 0, 0)
                for _ in range(generations):
                    search.generation(lambda genes: (np.abs(genes - 0.3).sum(axis=1), genes))

            rate = EVALUATIONS / best_time(optimizer_alone, args.repeat, clock)
            print(f"  {population:10d}  {'cma ask + tell alone':34} {rate:14,.0f} {rate / anchor:14.2f}")
            for checkpoint in (None, Path(folder) / "checkpoint.pkl"):

                def search() -> None:
                    execute(
                        env,
                        goal,
                        setup.feature_names,
                        SearchSettings(
                            n_waypoints=N_WAYPOINTS,
                            steps_per_segment=STEPS_PER_SEGMENT,
                            population=population,
                            max_evaluations=EVALUATIONS,
                        ),
                        checkpoint=None if checkpoint is None else FileCheckpoint(checkpoint),
                    )

                rate = EVALUATIONS / best_time(search, args.repeat, clock)
                what = "execute FTE" + (", with its checkpoint" if checkpoint else "")
                print(f"  {population:10d}  {what:34} {rate:14,.0f} {rate / anchor:14.2f}")


if __name__ == "__main__":
    main()
