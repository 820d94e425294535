"""A whole experiment: teach -> select -> generalize -> execute -> verify, and its report (``cgda run``).

The steps are :mod:`cgda.runner.steps`'s, as a sweep's cells run them: each result is stored in a cache under
a key of its inputs, so a step another run (or a sweep) did with the same inputs is not done again. This
module runs them for one experiment and writes its folder from their results.

The output folder holds::

    config.toml            the configuration used, command-line overrides applied
    cache/                 the steps' results by key (unless --cache names another): what --resume reuses
    demonstrations/        the taught demonstrations (and the simulator's ground truth); none when
                           [demonstrations] from names recorded ones
    selection.json         the cgda select JSON;  zscores-*.png  its plots
    goal.json, goal.csv    the generalized goal (kept features)
    motion.csv             the best motion: time [s] and joint angles [rad]
    checkpoint.npz         the executor's state, from which a run resumes (data only: arrays and JSON)
    perceived/             the features the head camera perceived during the replay
    report.json            the summary (see :func:`run_experiment`)
    *.png                  trajectories, goal against executed and perceived features, fitness, and the
                           head camera's last look once the robot has let go and withdrawn its arm
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from cgda._io import assembled_folder, atomic_write, check_output_folder, read_json_object, resumed_folder
from cgda.demonstrations import METADATA_FILE
from cgda.errors import InputError, SettingsError
from cgda.progress import ProgressLine
from cgda.report import json_text
from cgda.runner.cache import Cache
from cgda.runner.checkpoint import FileCheckpoint
from cgda.runner.config import Experiment, config_text
from cgda.runner.engines import Engine, check_engine, make_engine
from cgda.runner.pipeline import Done, Stored, inputs_of, run_cell
from cgda.runner.steps import STEPS, Cell, Hooks, Say, ordered
from cgda.runner.steps.base import Published
from cgda.runner.steps.verify import judged_success, perturbation_report, seen_report
from cgda.runner.world import world_report
from cgda.tasks import get_task


def run_experiment(
    config: Experiment | dict,
    out: str | Path,
    *,
    progress: bool = True,
    resume: bool = False,
    cache: str | Path | None = None,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
) -> dict:
    """Run one experiment into ``out`` and return its report (also written to ``out/report.json``).

    The folder is assembled aside and moved into place when the run completes (:func:`assembled_folder`):
    an interrupted run leaves ``out`` as it was, its own files aside for ``resume``.

    The report holds ``selection`` (the ``cgda select`` JSON), ``goal``, ``execution`` (strategy,
    evaluations, best_fitness: the kinematic prediction's DTW to the goal, perceived_error: the DTW of
    what the camera perceived in the replay to the goal, and the task's own outcome as perceived, true and
    predicted, such as final_painted_percent), ``verification`` (the physical run: time_step,
    tracking_error_rad, contacts, settled, simulated_s; success by the task's criterion; the gaps between
    prediction, simulated truth and perception per feature; ``seen``, the fraction of frames that saw each
    object, and ``perceived_unknown``, why the camera did not see the outcome, or None), ``world`` (the task's ``[world]`` values the run
    was in, the randomized ones drawn from its seed, and the ranges drawn from; None for a task without a
    world), ``timing`` [s] per step (as spent in this run) and ``cached`` (the steps whose
    results were stored already). With ``resume``, the run continues in its folder's cache, and an
    interrupted execution from ``out/checkpoint.npz``; otherwise it starts afresh. ``cache`` names a
    cache to use instead of the one in the run folder (to share results between runs).

    The demonstrations are recorded in parallel, one job each (one simulation each) on the engine ``engine``
    (:func:`cgda.runner.engines.make_engine`: ``workers`` processes, every core by default but no more than
    there are demonstrations; Ray at ``address``); the taught set is the same on any engine.
    """
    workers = check_engine(engine, workers, address)
    experiment = config if isinstance(config, Experiment) else Experiment.model_validate(config)
    check_output_folder(out, "the run folder")
    if resume:
        _check_taught(experiment, resumed_folder(out) / "demonstrations")
    with assembled_folder(out, resume=resume, keep_partial=True, option="the run folder") as folder:
        return _run_into(
            experiment,
            folder,
            progress,
            resume,
            None if cache is None else Path(cache),
            lambda: make_engine(engine, min(workers, experiment.teach.demos), address=address),
        )


def _check_taught(config: Experiment, folder: Path) -> None:
    """A resumed run reuses its taught demonstrations: refuse them if [teach] now asks for others."""
    if not (folder / METADATA_FILE).exists():
        return
    taught = read_json_object(folder / METADATA_FILE)
    described = taught["demonstrations"] if isinstance(taught.get("demonstrations"), list) else []
    camera = taught["camera"] if isinstance(taught.get("camera"), dict) else {}
    found = {
        "task": taught.get("task"),
        "demos": len(described),
        "incorrect": sum(bool(d.get("incorrect")) for d in described if isinstance(d, dict)),
        "width": camera.get("width"),
        "height": camera.get("height"),
    }
    teach = config.teach
    wanted = {"task": teach.task, "demos": teach.demos, "incorrect": teach.incorrect}
    wanted.update(width=teach.width, height=teach.height, seed=config.experiment.seed)
    found["seed"] = taught.get("seed")
    changed = [f"{key} {wanted[key]!r} (taught: {found[key]!r})" for key in wanted if wanted[key] != found[key]]
    if changed:
        raise SettingsError(
            f"--resume: [teach] differs from the demonstrations taught in {folder}: "
            f"{', '.join(changed)}; run without --resume, or into another folder"
        )


def _run_into(
    config: Experiment, out: Path, progress: bool, resume: bool, cache: Path | None, parts_engine: Callable[[], Engine]
) -> dict:
    """The steps (:func:`cgda.runner.pipeline.run_cell`, over the cache), then the run folder: each step's
    ``publish``, and the report."""
    checkpoint = _checkpoint(out, resume)
    atomic_write(out / "config.toml", config_text(config.model_dump()))
    cell = Cell(config, verify="camera")
    store = Cache(cache or out / "cache")
    say = Say(progress)
    teach = cell.config.teach
    if getattr(cell.config.demonstrations, "from") is None:
        say.line(f"teach: {teach.demos} demonstrations of {teach.task} ({teach.incorrect} incorrect)")

    def step_done(done: Done, step: str, cached: bool, result: Any) -> None:
        if cached:
            say.line(f"{step}: stored already, with these inputs ({store.path(step, done.keys[step])})")
        STEPS[step].summary(cell, result, say)

    hooks = Hooks(ProgressLine(progress, sys.stderr).show, checkpoint, n_jobs=-1)
    parts_line = ProgressLine(progress, sys.stderr)
    try:
        done, stored = run_cell(
            cell, store, hooks=hooks, progress=parts_line.show, parts_engine=parts_engine, step_done=step_done
        )
    finally:
        parts_line.end()
    for step in ordered():
        where = Published(out, cell, inputs_of(step, done, stored), say)
        step.publish(stored.result(step.name, done.keys[step.name]), where)
    report = _report(cell, done, stored)
    atomic_write(out / "report.json", json_text(report))
    return report


def _checkpoint(out: Path, resume: bool) -> FileCheckpoint:
    """The run's execution checkpoint, read and checked now when resuming (before any work); afresh, none."""
    # cgda before the data-only checkpoint pickled its search: such a file is never opened, as it could run code.
    pickled = out / "checkpoint.pkl"
    if resume and pickled.exists():
        raise InputError(pickled, "a pickled checkpoint of an older cgda, never loaded (it could run code); delete it")
    if not resume:
        (out / "checkpoint.npz").unlink(missing_ok=True)
    return FileCheckpoint(out / "checkpoint.npz", resume)


def _report(cell: Cell, done: Done, stored: Stored) -> dict:
    """The run's summary (see :func:`run_experiment`), from its steps' results."""
    selection = stored.result("select", done.keys["select"]).document
    goal = stored.result("generalize", done.keys["generalize"])
    executed = stored.result("execute", done.keys["execute"])
    verified = stored.result("verify", done.keys["verify"]).document
    execution, perceived = executed.execution, verified["perceived"]
    task = get_task(cell.task)
    return {
        "experiment": cell.config.experiment.name,
        "seed": cell.seed,
        "selection": selection,
        "goal": {"method": goal.method, "features": list(goal.feature_names), "points": len(executed.goal_values)},
        "execution": {
            "strategy": execution.strategy,
            "evaluations": execution.evaluations,
            "best_fitness": execution.best_fitness,
            "stop_reason": execution.stop_reason,
            **{k: v for k, v in perceived.items() if k not in ("physics", "gaps", "seen")},
            "waypoints": [record.to_dict() for record in execution.waypoint_log],
        },
        "perturbation": perturbation_report(cell, verified["perturbation"]),
        "world": world_report(cell.config),
        "verification": {
            **perceived["physics"],
            "success": judged_success(task, perceived),
            "success_criterion": task.success_criterion,
            "gaps": perceived["gaps"],
            **seen_report(perceived),
        },
        "timing": done.timing,
        "cached": [step.name for step in ordered() if step.name not in done.computed],
    }
