"""How often the paint search paints the whole wall in its own model, and what looking ahead costs, over seeds.

The search plans in the kinematic prediction (``KinematicEnvironment``: the Pinocchio arm, the brush the wall
stops, a hand that meets the wall losing the brush); whether it paints the whole wall there decides what physics
can do after. For each goal and each search, the rows give the seeds on which the best motion paints 100 % in the
prediction, the median evaluations, and the CPU seconds per evaluation against FTE's (the anchor, measured in
the same run):

- goals: the taught ones of ``experiments/paint.toml`` (each seed's six demonstrations, from what they truly
  paint: :func:`robots.tasks.paint.teacher.truly_painted_goal`), and the lab's recordings' of
  ``experiments/paint_from_lab.toml`` (DMF and the lab's generalization, as ``cgda run`` makes it);
- searches: FTE, the lab's IET (no lookahead, the last waypoint alone), and IET as the experiment file sets it
  (``lookahead``, ``refine_sigma0``).

Every other setting is the experiment file's. Seeds default to 0-19 (development's; the reproductions' 1000-1019
are never used here).

    .venv/bin/python benchmarks/bench_paint_search.py [--seeds 20] [--first 0]
"""

from __future__ import annotations

import argparse
import statistics
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from cgda.execution import SearchSettings, execute
from cgda.runner.config import load_config
from cgda.runner.steps.generalize import generalize_job
from cgda.runner.steps.select import SELECT_KEYS, Selected
from cgda.runner.steps.teach import recorded_set
from cgda.selection import dmf
from cgda.tasks import get_task
from robots.kinematic import KinematicEnvironment, task_setup
from robots.tasks.paint.teacher import truly_painted_goal

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def lab_goal(config: dict) -> np.ndarray:
    """The goal (K, 1) [%] of paint_from_lab.toml, as its run makes it: the recordings, DMF, the lab's
    generalization, resampled to ``goal_points``."""
    taught = recorded_set(config["demonstrations"])
    select = {key: config["select"][key] for key in SELECT_KEYS}
    selected = Selected(dmf(taught.demonstrations, **select, limits=None).to_dict())
    goal = generalize_job(taught, selected, SimpleNamespace(**config["generalize"]))
    return goal.resample(config["execute"]["goal_points"])


def searches(execute_settings: dict) -> dict[str, dict]:
    """The searches compared: name -> SearchSettings keywords besides the seed."""
    shared = {
        key: execute_settings[key]
        for key in ("n_waypoints", "steps_per_segment", "population", "sigma0", "max_evaluations", "target_fitness")
    }
    iet = {**shared, "strategy": "iet", "final_evaluations": execute_settings.get("final_evaluations")}
    return {
        "FTE": {**shared, "strategy": "fte"},
        "IET, the lab's": iet,
        "IET, the file's": {
            **iet,
            "lookahead": execute_settings.get("lookahead", 1),
            "refine_sigma0": execute_settings.get("refine_sigma0"),
        },
    }


def measure(env: KinematicEnvironment, goals: dict[int, np.ndarray], settings: dict) -> tuple[list[int], list, float]:
    """The seeds painted whole, the evaluations per seed, and the CPU seconds per evaluation."""
    whole, evaluations, seconds = [], [], 0.0
    for seed, goal in goals.items():
        start = time.process_time()
        result = execute(env, goal, ("painted",), SearchSettings(**settings, seed=seed))
        seconds += time.process_time() - start
        evaluations.append(result.evaluations)
        if result.best_features[-1, 0] == 100.0:
            whole.append(seed)
    return whole, evaluations, seconds / sum(evaluations)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first", type=int, default=0)
    args = parser.parse_args()
    seeds = range(args.first, args.first + args.seeds)
    env = KinematicEnvironment(task_setup("paint"))
    scene = get_task("paint").scene()
    taught, from_lab = load_config(EXPERIMENTS / "paint.toml"), load_config(EXPERIMENTS / "paint_from_lab.toml")
    demos, intervals = taught["teach"]["demos"], taught["generalize"]["n_intervals"]
    goal = lab_goal(from_lab)
    # Compiled (numba) before anything is timed.
    execute(env, goal, ("painted",), SearchSettings(n_waypoints=16, steps_per_segment=12, max_evaluations=20))
    cases = {
        "paint.toml (taught)": (taught, {seed: truly_painted_goal(scene, seed, demos, intervals) for seed in seeds}),
        "paint_from_lab.toml": (from_lab, dict.fromkeys(seeds, goal)),
    }
    print(f"seeds {seeds.start}-{seeds.stop - 1}; whole wall in the prediction, evaluations, CPU per evaluation")
    print("| goal | search | whole wall | median evaluations | CPU per evaluation (x FTE) | short on seeds |")
    print("|---|---|---|---|---|---|")
    for case, (config, goals) in cases.items():
        anchor = None
        for name, settings in searches(config["execute"]).items():
            whole, evaluations, per = measure(env, goals, settings)
            anchor = anchor or per
            short = ", ".join(str(seed) for seed in goals if seed not in whole) or "none"
            print(
                f"| {case} | {name} | {len(whole)}/{len(goals)} | {statistics.median(evaluations):.0f} | "
                f"{per * 1e6:.0f} us ({per / anchor:.2f}) | {short} |",
                flush=True,
            )


if __name__ == "__main__":
    main()
