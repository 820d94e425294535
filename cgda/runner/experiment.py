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
    checkpoint.pkl         the executor's state, from which a run resumes
    perceived/             the features the head camera perceived during the replay
    report.json            the summary (see :func:`run_experiment`)
    *.png                  trajectories, goal against executed and perceived features, fitness, and the
                           head camera's last look once the robot has let go and withdrawn its arm
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path

from cgda._io import assembled_folder, atomic_write, check_output_folder, read_json_object, resumed_folder
from cgda.demonstrations import METADATA_FILE, DemonstrationSet, load_demonstrations, save_demonstrations
from cgda.errors import SettingsError
from cgda.execution import ONLINE_STRATEGIES
from cgda.report import json_text, plot_fitness, plot_goal_comparison, plot_selection_block, plot_trajectories
from cgda.runner.cache import Cache
from cgda.runner.config import config_text
from cgda.runner.engines import Engine, check_engine, make_engine
from cgda.runner.steps import SAMPLE_PERIOD, Cell, Stored, perturbation_settings, run_cell
from cgda.tasks import get_task


def _say(message: str, progress: bool) -> None:
    if progress:
        print(message, file=sys.stderr, flush=True)


def _write_block_figures(out: Path, demonstrations: DemonstrationSet, incorrect: list[str]) -> None:
    for colour, names in (("red", ("x1", "y1", "z1")), ("green", ("x2", "y2", "z2"))):
        if set(names) <= set(demonstrations.feature_names):
            atomic_write(
                out / f"trajectories-{colour}.png",
                plot_trajectories(
                    demonstrations, names, f"{colour.capitalize()} block centroid [m]", highlight=incorrect
                ),
            )


def run_experiment(
    config: dict,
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
    prediction, simulated truth and perception per feature), ``timing`` [s] per step (as spent in this run) and ``cached`` (the steps whose
    results were stored already). With ``resume``, the run continues in its folder's cache, and an
    interrupted execution from ``out/checkpoint.pkl``; otherwise it starts afresh. ``cache`` names a
    cache to use instead of the one in the run folder (to share results between runs).

    The demonstrations are recorded in parallel, one job each (one simulation each) on the engine ``engine``
    (:func:`cgda.runner.engines.make_engine`: ``workers`` processes, every core by default but no more than
    there are demonstrations; Ray at ``address``); the taught set is the same on any engine.
    """
    workers = check_engine(engine, workers, address)
    check_output_folder(out, "the run folder")
    if resume:
        _check_taught(config, resumed_folder(out) / "demonstrations")
    with assembled_folder(out, resume=resume, keep_partial=True, option="the run folder") as folder:
        return _run_into(
            config,
            folder,
            progress,
            resume,
            None if cache is None else Path(cache),
            lambda: make_engine(engine, min(workers, config["teach"]["demos"]), address=address),
        )


def _check_taught(config: dict, folder: Path) -> None:
    """A resumed run reuses its taught demonstrations: refuse them if [teach] now asks for others."""
    if not (folder / METADATA_FILE).exists():
        return
    taught = read_json_object(folder / METADATA_FILE)
    described = taught.get("demonstrations") if isinstance(taught.get("demonstrations"), list) else []
    camera = taught.get("camera") if isinstance(taught.get("camera"), dict) else {}
    found = {
        "task": taught.get("task"),
        "demos": len(described),
        "incorrect": sum(bool(d.get("incorrect")) for d in described if isinstance(d, dict)),
        "width": camera.get("width"),
        "height": camera.get("height"),
    }
    wanted = {key: config["teach"][key] for key in found}
    found["seed"], wanted["seed"] = taught.get("seed"), config["experiment"]["seed"]
    changed = [f"{key} {wanted[key]!r} (taught: {found[key]!r})" for key in wanted if wanted[key] != found[key]]
    if changed:
        raise SettingsError(
            f"--resume: [teach] differs from the demonstrations taught in {folder}: "
            f"{', '.join(changed)}; run without --resume, or into another folder"
        )


def _run_into(
    config: dict, out: Path, progress: bool, resume: bool, cache: Path | None, teach_engine: Callable[[], Engine]
) -> dict:
    """The steps (:func:`cgda.runner.steps.run_cell`, over the cache), then the run folder from their results."""
    atomic_write(out / "config.toml", config_text(config))
    checkpoint = out / "checkpoint.pkl"
    if not resume:
        checkpoint.unlink(missing_ok=True)
    cache = Cache(cache or out / "cache")
    if config["demonstrations"]["from"] is None:
        taught = config["teach"]
        _say(f"teach: {taught['demos']} demonstrations of {taught['task']} ({taught['incorrect']} incorrect)", progress)
    stored = Stored(cache)

    def done(step: str, key: str, cached: bool) -> None:
        if cached:
            _say(f"{step}: stored already, with these inputs ({cache.path(step, key)})", progress)
        if step == "select":
            _summarize_selection(stored.selection(key), progress)
        elif step == "execute" and config["execute"]["strategy"] not in ONLINE_STRATEGIES:
            _say("verify: replaying the best motion in PyBullet, sensed by the head camera", progress)

    keys, timing, cached = run_cell(
        Cell(config, verify="camera"),
        cache,
        progress=progress,
        checkpoint=checkpoint,
        resume=resume,
        done=done,
        teach_engine=teach_engine,
    )
    demonstrations = stored.taught(keys["teach"])
    if config["demonstrations"]["from"] is None:
        # A resumed run finds its demonstrations as they were: only files that differ are written again.
        for name, content in cache.files("teach", keys["teach"]).items():
            if name != "step.json":
                _write_unless_same(out / "demonstrations" / name, content)
    else:
        _say(f"demonstrations: {len(demonstrations)} recorded in {config['demonstrations']['from']}", progress)
    selection = stored.selection(keys["select"])
    atomic_write(out / "selection.json", json_text(selection))
    for kind in ("demonstrations", "features"):
        if kind in selection:
            atomic_write(
                out / f"zscores-{kind}.png", plot_selection_block(kind, selection[kind], selection["settings"])
            )
    incorrect = [d["name"] for d in demonstrations.metadata.get("demonstrations", []) if d.get("incorrect")]
    _write_block_figures(out, demonstrations, incorrect)
    goal = stored.goal(keys["generalize"])
    goal.save(out / "goal.json")
    goal.save(out / "goal.csv")
    execution, goal_values = stored.execution(keys["execute"])
    atomic_write(out / "motion.csv", cache.read("execute", keys["execute"], "motion.csv"))
    verified_report = stored.verification(keys["verify"])
    perceived_outcome = verified_report["perceived"]
    task = get_task(config["teach"]["task"])
    verified = cache.path("verify", keys["verify"])
    perceived_all = load_demonstrations(verified / "perceived.csv")
    save_demonstrations(perceived_all, out / "perceived", file_format="csv", metadata={"task": config["teach"]["task"]})
    perceived = perceived_all[0].select_features(goal.feature_names).values
    true = load_demonstrations(verified / "truth.csv")[0].select_features(goal.feature_names).values
    # OET's own features are those it perceived; FTE's and IET's, the kinematic prediction they were planned in.
    curves = {} if execution.strategy in ONLINE_STRATEGIES else {"predicted (kinematics)": execution.best_features}
    perturbation = _perturbation_report(config, verified_report["perturbation"])
    marks = (
        {}
        if not (perturbation or {}).get("happened")
        else {f"{perturbation['kind']} (perturbation)": perturbation["frame"] / (len(perceived) - 1)}
    )
    atomic_write(
        out / "goal-vs-executed.png",
        plot_goal_comparison(
            goal.feature_names,
            goal_values,
            {**curves, "simulated truth": true, "perceived (camera)": perceived},
            marks=marks,
        ),
    )
    atomic_write(out / "fitness.png", plot_fitness(execution.history, f"{execution.strategy.upper()} fitness"))
    atomic_write(out / "last-look.png", (verified / "last-look.png").read_bytes())
    report = {
        "experiment": config["experiment"]["name"],
        "seed": config["experiment"]["seed"],
        "selection": selection,
        "goal": {"method": goal.method, "features": list(goal.feature_names), "points": len(goal_values)},
        "execution": {
            "strategy": execution.strategy,
            "evaluations": execution.evaluations,
            "best_fitness": execution.best_fitness,
            "stop_reason": execution.stop_reason,
            **{k: v for k, v in perceived_outcome.items() if k not in ("physics", "gaps")},
            "waypoints": [record.to_dict() for record in execution.waypoint_log],
        },
        "perturbation": perturbation,
        "verification": {
            **perceived_outcome["physics"],
            "success": task.success(perceived_outcome),
            "success_criterion": task.success_criterion,
            "gaps": perceived_outcome["gaps"],
        },
        "timing": timing,
        "cached": cached,
    }
    atomic_write(out / "report.json", json_text(report))
    return report


def _perturbation_report(config: dict, done: dict | None) -> dict | None:
    """``[perturb]`` as it happened: when (fraction of the motion, sample, seconds) and what was done."""
    planned = perturbation_settings(config)
    if planned is None:
        return None
    return {
        "fraction": config["perturb"]["at"],
        "frame": planned["frame"],
        "time_s": planned["frame"] * SAMPLE_PERIOD,
        "happened": done is not None,
        **(done or {}),
    }


def _write_unless_same(path: Path, content: bytes) -> None:
    if not (path.is_file() and path.read_bytes() == content):
        atomic_write(path, content)


def _summarize_selection(selection: dict, progress: bool) -> None:
    """The selection JSON in a line per selector, and a warning line for a degenerate one."""
    for kind in ("demonstrations", "features"):
        if kind in selection:
            block = selection[kind]
            if block["degenerate"]:
                print(
                    f"select: warning: {kind}: the scores carry no information (all equal to within rounding, "
                    f"{selection['settings']['normalization']} normalization); nothing discarded",
                    file=sys.stderr,
                    flush=True,
                )
            _say(
                f"select: {kind}: kept {len(block['kept'])} of {len(block['names'])}, discarded "
                f"{', '.join(block['discarded']) or 'none'}",
                progress,
            )
