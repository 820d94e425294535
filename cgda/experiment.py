"""A whole experiment: teach -> select -> generalize -> execute -> verify, and its report.

This is the one place that knows both packages: ``robots`` is imported here, lazily, so that the rest of
``cgda`` (and ``cgda select``) works without a simulator.

The output folder holds::

    config.toml            the configuration used, command-line overrides applied
    demonstrations/        the taught demonstrations (and the simulator's ground truth); none when
                           [demonstrations] from names recorded ones
    selection.json         the cgda select JSON;  zscores-*.png  its plots
    goal.json, goal.csv    the generalized goal (kept features)
    motion.csv             the best motion: time [s] and joint angles [rad]
    checkpoint.pkl         the executor's state, from which a run resumes
    perceived.csv          the features the head camera perceived during the replay
    report.json            the summary (see :func:`run_experiment`)
    *.png                  trajectories, goal against executed and perceived features, fitness, and the
                           head camera's last look once the robot has let go and withdrawn its arm
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

from cgda.config import config_text
from cgda._io import assembled_folder, atomic_write, check_output_folder, read_json_object, resumed_folder
from cgda.demonstrations import (METADATA_FILE, Demonstration, DemonstrationSet, demonstration_text,
                                 load_demonstrations, save_demonstrations)
from cgda.dtw import dtw_cost
from cgda.errors import SettingsError
from cgda.execution import execute
from cgda.generalization import GoalTrajectory, generalize
from cgda.report import json_text, plot_fitness, plot_goal_comparison, plot_trajectories, plot_zscores, png_image
from cgda.selection import dmf

# Seconds per motion sample when a motion is written out or replayed (the lab's 40 ms loop).
SAMPLE_PERIOD = 0.04


def _say(message: str, progress: bool) -> None:
    if progress:
        print(message, file=sys.stderr, flush=True)


def _recorded(recorded: dict, progress: bool) -> DemonstrationSet:
    """The recorded demonstrations ``[demonstrations] from`` names, their features renamed if asked."""
    demonstrations = load_demonstrations(recorded["from"], time_column=recorded["time_column"],
                                         first_feature_column=recorded["first_feature_column"])
    names = recorded["feature_names"]
    if names is not None:
        if len(names) != len(demonstrations.feature_names):
            raise SettingsError(f"[demonstrations] feature_names names {len(names)} features, but "
                                f"{recorded['from']} has {len(demonstrations.feature_names)}")
        demonstrations = DemonstrationSet(tuple(Demonstration(d.name, d.times, d.values, tuple(names))
                                                for d in demonstrations), demonstrations.metadata,
                                          demonstrations.file_format)
    _say(f"demonstrations: {len(demonstrations)} recorded in {recorded['from']}", progress)
    return demonstrations


def _goal(kept: DemonstrationSet, settings: dict) -> GoalTrajectory:
    method = settings["method"]
    if method == "lab":
        return generalize(kept, "lab", n_intervals=settings["n_intervals"],
                          interval_seconds=settings["interval_seconds"], lab_compatible=settings["lab_compatible"])
    return generalize(kept, method, n_points=settings["n_points"])


def _write_block_figures(out: Path, demonstrations: DemonstrationSet, incorrect: list[str]) -> None:
    for colour, names in (("red", ("x1", "y1", "z1")), ("green", ("x2", "y2", "z2"))):
        if set(names) <= set(demonstrations.feature_names):
            atomic_write(out / f"trajectories-{colour}.png", plot_trajectories(
                demonstrations, names, f"{colour.capitalize()} block centroid [m]", highlight=incorrect))


def run_experiment(config: dict, out: str | Path, *, progress: bool = True, resume: bool = False) -> dict:
    """Run one experiment into ``out`` and return its report (also written to ``out/report.json``).

    The folder is assembled aside and moved into place when the run completes (:func:`assembled_folder`):
    an interrupted run leaves ``out`` as it was, its own files aside for ``resume``.

    The report holds ``selection`` (the ``cgda select`` JSON), ``goal``, ``execution`` (strategy,
    evaluations, best_fitness: the kinematic prediction's DTW to the goal, perceived_error: the DTW of
    what the camera perceived in the replay to the goal, and the task's own outcome, such as
    final_painted_percent) and ``timing`` [s] per step. With ``resume``, the execution continues from
    ``out/checkpoint.pkl`` (left by an interrupted run with the same configuration); otherwise it starts afresh.
    """
    check_output_folder(out, "the run folder")
    if resume:
        _check_taught(config, resumed_folder(out) / "demonstrations")
    with assembled_folder(out, resume=resume, keep_partial=True, option="the run folder") as folder:
        return _run_into(config, folder, progress, resume)


def _check_taught(config: dict, folder: Path) -> None:
    """A resumed run reuses its taught demonstrations: refuse them if [teach] now asks for others."""
    if not (folder / METADATA_FILE).exists():
        return
    taught = read_json_object(folder / METADATA_FILE)
    described = taught.get("demonstrations") if isinstance(taught.get("demonstrations"), list) else []
    camera = taught.get("camera") if isinstance(taught.get("camera"), dict) else {}
    found = {"task": taught.get("task"), "demos": len(described),
             "incorrect": sum(bool(d.get("incorrect")) for d in described if isinstance(d, dict)),
             "width": camera.get("width"), "height": camera.get("height")}
    wanted = {key: config["teach"][key] for key in found}
    found["seed"], wanted["seed"] = taught.get("seed"), config["experiment"]["seed"]
    changed = [f"{key} {wanted[key]!r} (taught: {found[key]!r})" for key in wanted if wanted[key] != found[key]]
    if changed:
        raise SettingsError(f"--resume: [teach] differs from the demonstrations taught in {folder}: "
                            f"{', '.join(changed)}; run without --resume, or into another folder")


def _run_into(config: dict, out: Path, progress: bool, resume: bool) -> dict:
    from robots.environments import environments
    from robots.teach import teach

    atomic_write(out / "config.toml", config_text(config))
    seed = config["experiment"]["seed"]
    timing: dict[str, float] = {}

    clock = time.perf_counter()
    taught = config["teach"]
    recorded = config["demonstrations"]
    folder = out / "demonstrations"
    if recorded["from"] is not None:
        demonstrations = _recorded(recorded, progress)
    else:
        # A resumed run reuses what it taught: the same configuration teaches the same set.
        if resume and (folder / METADATA_FILE).exists():
            _say(f"teach: reusing the demonstrations in {folder}", progress)
        else:
            _say(f"teach: {taught['demos']} demonstrations of {taught['task']} ({taught['incorrect']} incorrect)",
                 progress)
            teach(taught["task"], demos=taught["demos"], incorrect=taught["incorrect"], seed=seed, out=folder,
                  progress=progress, width=taught["width"], height=taught["height"])
        demonstrations = load_demonstrations(folder)
    timing["teach"] = time.perf_counter() - clock

    clock = time.perf_counter()
    chosen = config["select"]
    selection = dmf(demonstrations, **chosen)
    atomic_write(out / "selection.json", json_text(selection.to_dict()))
    for result in (selection.demonstrations, selection.features):
        if result is not None:
            atomic_write(out / f"zscores-{result.kind}.png", plot_zscores(result))
    incorrect = [d["name"] for d in demonstrations.metadata.get("demonstrations", []) if d.get("incorrect")]
    _write_block_figures(out, demonstrations, incorrect)
    timing["select"] = time.perf_counter() - clock
    _summarize_selection(selection, progress)

    clock = time.perf_counter()
    goal = _goal(selection.kept, config["generalize"])
    goal.save(out / "goal.json")
    goal.save(out / "goal.csv")
    timing["generalize"] = time.perf_counter() - clock

    clock = time.perf_counter()
    executing = config["execute"]
    checkpoint = out / "checkpoint.pkl"
    if not resume:
        checkpoint.unlink(missing_ok=True)
    kinematic, sensed = environments(taught["task"], seed=seed, width=config["verify"]["width"],
                                     height=config["verify"]["height"])
    goal_values = goal.values if executing["goal_points"] is None else goal.resample(executing["goal_points"])
    execution = execute(
        kinematic, goal_values, goal.feature_names, strategy=executing["strategy"],
        n_waypoints=executing["n_waypoints"], steps_per_segment=executing["steps_per_segment"],
        population=executing["population"], sigma0=executing["sigma0"],
        max_evaluations=executing["max_evaluations"], target_fitness=executing["target_fitness"], seed=seed,
        progress=progress, checkpoint=checkpoint, resume=resume)
    timing["execute"] = time.perf_counter() - clock
    motion_times = np.arange(execution.best_trajectory.shape[0]) * SAMPLE_PERIOD
    motion = Demonstration("motion", motion_times, execution.best_trajectory, kinematic.joint_names)
    atomic_write(out / "motion.csv", demonstration_text(motion, "csv"))

    clock = time.perf_counter()
    _say("verify: replaying the best motion in PyBullet, sensed by the head camera", progress)
    with sensed:
        verification = sensed.verify(execution.best_trajectory)
    columns = [list(verification.feature_names).index(name) for name in goal.feature_names]
    perceived = verification.perceived[:, columns]
    predicted = execution.best_features
    save_demonstrations(DemonstrationSet((Demonstration("perceived", motion_times, verification.perceived,
                                                        verification.feature_names),)), out / "perceived",
                        file_format="csv", metadata={"task": taught["task"]})
    timing["verify"] = time.perf_counter() - clock

    atomic_write(out / "goal-vs-executed.png", plot_goal_comparison(
        goal.feature_names, goal_values, {"predicted (kinematics)": predicted, "perceived (camera)": perceived}))
    atomic_write(out / "fitness.png", plot_fitness(execution.history, f"{execution.strategy.upper()} fitness"))
    atomic_write(out / "last-look.png", png_image(verification.last_look))
    report = {
        "experiment": config["experiment"]["name"],
        "seed": seed,
        "selection": selection.to_dict(),
        "goal": {"method": goal.method, "features": list(goal.feature_names), "points": len(goal_values)},
        "execution": {
            "strategy": execution.strategy,
            "evaluations": execution.evaluations,
            "best_fitness": execution.best_fitness,
            "stop_reason": execution.stop_reason,
            "perceived_error": dtw_cost(perceived, goal_values),
            "predicted_vs_perceived": dtw_cost(perceived, predicted),
            **verification.outcome,
        },
        "timing": timing,
    }
    atomic_write(out / "report.json", json_text(report))
    return report


def _summarize_selection(selection, progress: bool) -> None:
    for result in (selection.demonstrations, selection.features):
        if result is not None:
            _say(f"select: {result.kind}: kept {len(result.kept)} of {len(result.names)}, discarded "
                 f"{', '.join(result.discarded) or 'none'}", progress)
