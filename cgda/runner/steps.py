"""An experiment as steps: teach -> select -> generalize -> execute -> verify.

Each step is a function of its inputs that returns its result as files ({relative path: bytes}); the
:class:`Pipeline` stores each result in the :class:`~cgda.runner.cache.Cache` under a key made from those
inputs (the settings that matter to the step and the keys of the results it reads), and runs a step only
where its key is not stored yet. So cells that teach the same (task, seed, teach settings) share one taught
set, and cells whose selections keep the same demonstrations and features share one goal, one execution and
one verification. The step functions run in the engine's workers (teaching as one job per demonstration);
the pipeline, in the caller's process, only hashes, stores, loads and puts a step's parts together.

The key of a step:

- teach: the task, the seed, the ``[teach]`` settings;
- select: the taught set's key, the ``[select]`` settings, the physical limits (where they are used);
- generalize: the taught set's key, the names of the kept demonstrations and features, ``[generalize]``;
- execute: the goal's key, the task, the seed, ``[execute]``; for OET, which executes in the sensed world
  itself, also ``[verify]`` and ``[perturb]``;
- verify: the execution's key, the mode (``kinematic``: the search's own prediction, or ``camera``: a replay
  in PyBullet sensed by the head camera; for OET the online run itself) and, for ``camera``, ``[verify]`` and
  ``[perturb]`` (a world that changes under the robot: the executor is not told).
"""

from __future__ import annotations

import heapq
import itertools
import json
import sys
import tempfile
import time
from collections.abc import Callable, Mapping
from concurrent.futures import FIRST_COMPLETED, Future, as_completed, wait
from contextlib import nullcontext
from dataclasses import dataclass, field
from functools import lru_cache, partial
from hashlib import sha256
from pathlib import Path

import numpy as np

from cgda._io import read_json_object
from cgda.demonstrations import (
    Demonstration,
    DemonstrationSet,
    demonstration_text,
    load_demonstrations,
    save_demonstrations,
)
from cgda.dtw import dtw_cost
from cgda.errors import SettingsError
from cgda.execution import ONLINE_STRATEGIES, ExecutionResult, execute, execute_online
from cgda.generalization import GoalTrajectory, generalize
from cgda.progress import ProgressLine
from cgda.report import json_text, png_image
from cgda.runner.cache import Cache, Files, folder_files, step_key
from cgda.runner.engines import Engine
from cgda.selection import dmf
from cgda.tasks import get_task

STEPS = ("teach", "select", "generalize", "execute", "verify")
# Raised when a step's code changes what it computes, so that older results are not taken for new ones
# (teach 2: each demonstration recorded in a world of its own; execute 3 (OET senses online), verify 2: the
# robot's sensing knows a turned block and where something in front cuts its view off; teaching's is unchanged).
VERSIONS = {"teach": 2, "select": 1, "generalize": 1, "execute": 3, "verify": 2}
VERIFY_MODES = ("kinematic", "camera")
# Seconds per motion sample when a motion is written out or replayed (the lab's 40 ms loop).
SAMPLE_PERIOD = 0.04
SELECT_KEYS = (
    "demonstration_selection",
    "feature_selection",
    "normalization",
    "reduction",
    "dissimilarity",
    "mapping",
    "filter",
    "alpha",
    "band",
)


# ----------------------------------------------------------------------------------- the step functions


def teach_demonstration(task: str, seed: int, settings: Mapping, index: int) -> object:
    """Demonstration ``index`` (from 0) of the taught set of (task, seed, ``[teach]`` settings), recorded in a
    world of its own: one job."""
    return get_task(task).record_demonstration(
        index,
        demos=settings["demos"],
        incorrect=settings["incorrect"],
        seed=seed,
        width=settings["width"],
        height=settings["height"],
        robot=settings["robot"],
    )


def taught_files(task: str, seed: int, recorded: list) -> Files:
    """The taught set's files from its recorded demonstrations, in order: ``demo-01.csv`` ...,
    ``demonstrations.json``, ``truth/``."""
    with tempfile.TemporaryDirectory() as scratch:
        return folder_files(get_task(task).save_taught(recorded, seed=seed, out=Path(scratch) / "taught"))


@dataclass(frozen=True)
class Parts:
    """A step's work as independent jobs, each ``(function, *args)``, which the engine's workers run side by
    side; ``combine`` makes the step's files from their values (in the jobs' order), in the caller's process.

    ``names`` name the jobs in errors; ``progress`` is a progress line's text, from the jobs done and all.
    """

    jobs: tuple[tuple, ...]
    combine: Callable[[list], Files]
    names: tuple[str, ...]
    progress: Callable[[int, int], str]

    def error(self, index: int, message: object) -> str:
        """Job ``index``'s one-line error as the step's: the job named, then its own line."""
        return f"{self.names[index]}: {message}"


def teach_parts(task: str, seed: int, settings: Mapping) -> Parts:
    """Teaching as one job per demonstration (each records in a world of its own, one simulation)."""
    demos = settings["demos"]
    return Parts(
        tuple((teach_demonstration, task, seed, dict(settings), index) for index in range(demos)),
        partial(taught_files, task, seed),
        tuple(f"demo-{index + 1:02d}" for index in range(demos)),
        lambda done, total: f"teach {task}: {done}/{total} demonstrations recorded",
    )


def run_parts(parts: Parts, engine: Engine | None, progress: bool = False) -> Files:
    """The step's files, its jobs run on ``engine`` (here, one after the other, without one), with a progress
    line of the jobs done and the time left."""
    total = len(parts.jobs)
    values: list[object] = [None] * total
    line = ProgressLine(progress, sys.stderr)
    where = "" if engine is None else f" ({engine.workers} {engine.name} workers)"
    start = time.monotonic()
    try:
        if engine is None:
            outcomes = ((index, (True, function(*args), 0.0)) for index, (function, *args) in enumerate(parts.jobs))
        else:
            jobs = {engine.submit(*job): index for index, job in enumerate(parts.jobs)}
            outcomes = ((jobs[job], job.result()) for job in as_completed(jobs))
        for done, (index, (ok, value, _)) in enumerate(outcomes, 1):
            if not ok:
                raise RuntimeError(parts.error(index, value))
            values[index] = value
            elapsed = time.monotonic() - start
            line.show(
                f"{parts.progress(done, total)}{where}, {elapsed:.0f} s, about "
                f"{elapsed / done * (total - done):.0f} s left",
                final=done == total,
            )
    finally:
        line.end()
    return parts.combine(values)


def recorded_step(settings: Mapping) -> Files:
    """Recorded demonstrations (``[demonstrations] from``) as a taught set, their features renamed if asked."""
    demonstrations = load_demonstrations(
        settings["from"], time_column=settings["time_column"], first_feature_column=settings["first_feature_column"]
    )
    names = settings["feature_names"]
    if names is not None:
        if len(names) != len(demonstrations.feature_names):
            raise SettingsError(
                f"[demonstrations] feature_names names {len(names)} features, but "
                f"{settings['from']} has {len(demonstrations.feature_names)}"
            )
        demonstrations = DemonstrationSet(
            tuple(Demonstration(d.name, d.times, d.values, tuple(names)) for d in demonstrations),
            demonstrations.metadata,
            demonstrations.file_format,
        )
    with tempfile.TemporaryDirectory() as folder:
        save_demonstrations(demonstrations, folder, file_format="csv")
        return folder_files(folder)


def select_step(demonstrations: DemonstrationSet, settings: Mapping, limits: Mapping | None, n_jobs: int = 1) -> Files:
    """DMF on the taught set; its file: ``selection.json`` (the ``cgda select`` JSON)."""
    chosen = {key: settings[key] for key in SELECT_KEYS}
    return {"selection.json": json_text(dmf(demonstrations, **chosen, limits=limits, n_jobs=n_jobs).to_dict()).encode()}


def generalize_step(kept: DemonstrationSet, settings: Mapping) -> Files:
    """The goal from the kept demonstrations' kept features; its file: ``goal.json``."""
    if len(kept) == 0 or not kept.feature_names:
        raise SettingsError(
            "the selection kept no demonstrations" if len(kept) == 0 else "the selection kept no features"
        )
    if settings["method"] == "lab":
        goal = generalize(
            kept,
            "lab",
            n_intervals=settings["n_intervals"],
            interval_seconds=settings["interval_seconds"],
            lab_compatible=settings["lab_compatible"],
            demonstrated_ends=settings["demonstrated_ends"],
        )
    else:
        goal = generalize(kept, settings["method"], n_points=settings["n_points"])
    return {"goal.json": _saved(goal.save, "goal.json")}


def execute_step(
    task: str,
    seed: int,
    goal: GoalTrajectory,
    settings: Mapping,
    world: Mapping | None = None,
    progress: bool = False,
    checkpoint: Path | None = None,
    resume: bool = False,
) -> Files:
    """CMA-ES towards the goal; its files: ``execution.json`` (the result and the goal values searched against)
    and ``motion.csv`` (time [s], joint angles [rad]).

    FTE and IET search the task's kinematic environment. OET executes online in the sensed world that
    ``world`` describes (``width``, ``height``, ``perturbation``), so its files also hold that run's
    verification, under ``online/`` (as :func:`verify_step` writes them).
    """
    kinematic, _ = _environments(task, seed, settings["robot"])
    goal_values = goal.values if settings["goal_points"] is None else goal.resample(settings["goal_points"])
    search = {
        key: settings[key]
        for key in ("n_waypoints", "steps_per_segment", "population", "sigma0", "max_evaluations", "target_fitness")
    }
    search.update(seed=seed, progress=progress, checkpoint=checkpoint, resume=resume)
    files: dict[str, bytes] = {}
    if settings["strategy"] in ONLINE_STRATEGIES:
        search.update(restart_after=settings["restart_after"], final_evaluations=settings["final_evaluations"])
        _, sensed = _environments(
            task, seed, settings["robot"], world["width"], world["height"], _hashable(world["perturbation"])
        )
        with sensed:
            online = sensed.online()
            execution = execute_online(online, goal_values, goal.feature_names, **search)
            verification = online.finish(execution.best_trajectory)
            files.update(
                {
                    f"online/{name}": content
                    for name, content in _camera_files(verification, execution, goal_values, sensed.perturbed).items()
                }
            )
    else:
        execution = execute(kinematic, goal_values, goal.feature_names, strategy=settings["strategy"], **search)
    times = np.arange(execution.best_trajectory.shape[0]) * SAMPLE_PERIOD
    motion = Demonstration("motion", times, execution.best_trajectory, kinematic.joint_names)
    return {
        **files,
        "execution.json": json_text({**execution.to_dict(), "goal_values": goal_values.tolist()}).encode(),
        "motion.csv": demonstration_text(motion, "csv").encode(),
    }


def verify_step(
    task: str,
    seed: int,
    robot: str,
    execution: ExecutionResult,
    goal_values: np.ndarray,
    mode: str,
    settings: Mapping,
    perturbation: Mapping | None = None,
    online: Files | None = None,
) -> Files:
    """The task's outcome: as the kinematics predict it and, with ``camera``, as the head camera perceives
    it after the motion is run in the physical world (changed under the robot as ``perturbation`` says).
    An OET execution ran in that world already: ``online`` (its ``online/`` files) is its verification.

    Files: ``verification.json`` (``predicted``: the outcome from the predicted final features; ``perceived``:
    the outcome as perceived, true and predicted, the DTW of the perceived features to the goal and to the
    prediction, ``physics`` and the largest ``gaps`` per feature between prediction, truth and perception;
    None without ``camera``; ``perturbation``: what was done to the world, and when, or None); with ``camera``
    also ``perceived.csv``, ``truth.csv`` and ``last-look.png``.
    """
    kinematic, sensed = _environments(task, seed, robot, settings["width"], settings["height"], _hashable(perturbation))
    final = kinematic.rollout(execution.best_trajectory[None])[0][-1]
    outcome = get_task(task).outcome(final, final, final)
    predicted = {key: value for key, value in outcome.items() if not key.startswith(("true_", "predicted_"))}
    if mode != "camera":
        return {
            "verification.json": json_text(
                {"mode": mode, "predicted": predicted, "perceived": None, "perturbation": None}
            ).encode()
        }
    if online is not None:
        files = {name.removeprefix("online/"): content for name, content in online.items()}
    else:
        with sensed:
            verification = sensed.verify(execution.best_trajectory)
            files = _camera_files(verification, execution, goal_values, sensed.perturbed)
    report = json.loads(files["verification.json"])
    files["verification.json"] = json_text({"mode": mode, "predicted": predicted, **report}).encode()
    return files


def _camera_files(verification, execution: ExecutionResult, goal_values: np.ndarray, perturbed: dict | None) -> Files:
    """A camera verification's files (see :func:`verify_step`); ``perturbed``: what the world's perturbation did."""
    columns = [list(verification.feature_names).index(name) for name in execution.feature_names]
    perceived = verification.perceived[:, columns]
    predicted = verification.predicted[:, columns]
    report = {
        "perceived": {
            **verification.outcome,
            "perceived_error": dtw_cost(perceived, goal_values),
            "predicted_vs_perceived": dtw_cost(perceived, predicted),
            "physics": verification.physics,
            "gaps": _gaps(verification),
        },
        "perturbation": perturbed,
    }
    times = np.arange(len(verification.perceived)) * SAMPLE_PERIOD
    files = {
        f"{name}.csv": demonstration_text(
            Demonstration(name, times, values, verification.feature_names), "csv"
        ).encode()
        for name, values in (("perceived", verification.perceived), ("truth", verification.truth))
    }
    return {
        **files,
        "last-look.png": png_image(verification.last_look),
        "verification.json": json_text(report).encode(),
    }


def perturbation_settings(config: Mapping) -> dict | None:
    """The sensed world's perturbation (``[perturb]``, None if not enabled): the motion's sample it happens at
    (``at`` of the motion's ``n_waypoints * steps_per_segment``), the seed, and the task's settings."""
    settings = dict(config["perturb"])
    if not settings.pop("enabled"):
        return None
    samples = config["execute"]["n_waypoints"] * config["execute"]["steps_per_segment"]
    return {"frame": max(1, round(settings.pop("at") * samples)), "seed": config["experiment"]["seed"], **settings}


def _hashable(perturbation: Mapping | None) -> tuple | None:
    return None if perturbation is None else tuple(sorted(perturbation.items()))


def _gaps(verification) -> dict:
    """The largest gap per feature, over the motion's samples, between prediction, simulated truth and perception."""
    pairs = {
        "prediction_vs_truth": (verification.predicted, verification.truth),
        "truth_vs_perception": (verification.truth, verification.perceived),
        "prediction_vs_perception": (verification.predicted, verification.perceived),
    }
    return {
        pair: dict(zip(verification.feature_names, np.abs(a - b).max(axis=0).tolist()))
        for pair, (a, b) in pairs.items()
    }


@lru_cache(maxsize=8)
def _environments(
    task: str, seed: int, robot: str, width: int = 640, height: int = 480, perturbation: tuple | None = None
) -> tuple:
    """The task's kinematic and sensed environments (the sensed one perturbed as the items of ``perturbation``
    say), made once per worker process: loading the robot's model costs seconds, a search on it a fraction of
    one."""
    return get_task(task).environments(
        seed=seed,
        width=width,
        height=height,
        robot=robot,
        perturbation=None if perturbation is None else dict(perturbation),
    )


def _saved(save: Callable[[Path], object], name: str) -> bytes:
    with tempfile.TemporaryDirectory() as folder:
        save(Path(folder) / name)
        return (Path(folder) / name).read_bytes()


# ------------------------------------------------------------------------------------------ the pipeline


@dataclass(frozen=True)
class Cell:
    """One experiment to run end to end: a configuration (every section, checked) and the verification mode."""

    config: Mapping[str, Mapping]
    verify: str = "kinematic"

    @property
    def task(self) -> str:
        return self.config["teach"]["task"]

    @property
    def seed(self) -> int:
        return self.config["experiment"]["seed"]


@dataclass
class Done:
    """A cell's outcome: the keys of its steps' results (those it reached), or its error.

    ``computed`` names the steps this cell ran itself: the others were stored already, or another cell
    asked for the same result first.
    """

    cell: Cell
    keys: dict[str, str] = field(default_factory=dict)
    computed: set[str] = field(default_factory=set)
    error: str | None = None


class Stored:
    """The results in a cache, read as the objects the steps take (each read once, the last 256 kept)."""

    def __init__(self, cache: Cache):
        self.cache = cache
        self._loaded: dict[tuple[str, str], object] = {}

    def _memo(self, step: str, key: str, load: Callable[[Path], object]) -> object:
        if (step, key) not in self._loaded:
            if len(self._loaded) > 256:
                self._loaded.clear()
            self._loaded[(step, key)] = load(self.cache.path(step, key))
        return self._loaded[(step, key)]

    def taught(self, key: str) -> DemonstrationSet:
        return self._memo("teach", key, load_demonstrations)

    def selection(self, key: str) -> dict:
        return self._memo("select", key, lambda folder: json.loads((folder / "selection.json").read_text()))

    def kept_names(self, teach: str, select: str) -> tuple[list[str], list[str]]:
        """The names of the demonstrations and features the selection kept."""
        selection, taught = self.selection(select), self.taught(teach)
        demonstrations = selection["demonstrations"]["kept"] if "demonstrations" in selection else list(taught.names)
        features = selection["features"]["kept"] if "features" in selection else list(taught.feature_names)
        return demonstrations, features

    def kept(self, teach: str, select: str) -> DemonstrationSet:
        demonstrations, features = self.kept_names(teach, select)
        taught = self.taught(teach)
        return taught.subset([taught.names.index(name) for name in demonstrations]).select_features(features)

    def goal(self, key: str) -> GoalTrajectory:
        return self._memo("generalize", key, lambda folder: GoalTrajectory.load(folder / "goal.json"))

    def execution(self, key: str) -> tuple[ExecutionResult, np.ndarray]:
        """The execution result and the goal values (K, F) it was searched against."""

        def load(folder: Path) -> tuple[ExecutionResult, np.ndarray]:
            stored = json.loads((folder / "execution.json").read_text())
            goal_values = np.array(stored.pop("goal_values"))
            return ExecutionResult.from_dict(stored), goal_values

        return self._memo("execute", key, load)

    def verification(self, key: str) -> dict:
        return self._memo("verify", key, lambda folder: json.loads((folder / "verification.json").read_text()))

    def seconds(self, step: str, key: str) -> float:
        """How long the stored result took to compute [s]."""
        return json.loads(self.cache.read(step, key, "step.json"))["seconds"]


# What each step of a cell needs: its key from the cell and the keys before it, and its job (the function and
# its arguments, read from the stored results only when the job is to run).
Job = Callable[[], tuple]


def plan(step: str, cell: Cell, keys: Mapping[str, str], stored: Stored, n_jobs: int = 1) -> tuple[str, Job]:
    """(key, job) of ``step`` for ``cell``, given the keys of its earlier steps."""
    config = cell.config
    if step == "teach":
        if config["demonstrations"]["from"] is not None:
            recorded = dict(config["demonstrations"])
            return recorded_key(recorded), lambda: (recorded_step, recorded)
        return teach_key(cell), lambda: teach_parts(cell.task, cell.seed, config["teach"])
    if step == "select":
        return select_key(cell, keys["teach"]), lambda: (
            select_step,
            stored.taught(keys["teach"]),
            dict(config["select"]),
            _limits_used(cell),
            n_jobs,
        )
    if step == "generalize":
        demonstrations, features = stored.kept_names(keys["teach"], keys["select"])
        key = step_key(
            "generalize",
            VERSIONS["generalize"],
            teach=keys["teach"],
            demonstrations=demonstrations,
            features=features,
            settings=dict(config["generalize"]),
        )
        return key, lambda: (generalize_step, stored.kept(keys["teach"], keys["select"]), dict(config["generalize"]))
    perturbation = perturbation_settings(config)
    online = config["execute"]["strategy"] in ONLINE_STRATEGIES
    if step == "execute":
        # OET executes in the sensed world itself: that world is one of its inputs.
        world = (
            {"width": config["verify"]["width"], "height": config["verify"]["height"], "perturbation": perturbation}
            if online
            else None
        )
        key = step_key(
            "execute",
            VERSIONS["execute"],
            goal=keys["generalize"],
            task=cell.task,
            seed=cell.seed,
            settings=dict(config["execute"]),
            **({"world": world} if online else {}),
        )
        return key, lambda: (
            execute_step,
            cell.task,
            cell.seed,
            stored.goal(keys["generalize"]),
            dict(config["execute"]),
            world,
        )
    settings = dict(config["verify"])
    camera = cell.verify == "camera"
    key = step_key(
        "verify",
        VERSIONS["verify"],
        execution=keys["execute"],
        mode=cell.verify,
        settings=settings if camera else None,
        **({"perturbation": perturbation} if camera else {}),
    )

    def job() -> tuple:
        files = stored.cache.files("execute", keys["execute"])
        ran = {name: content for name, content in files.items() if name.startswith("online/")} if online else None
        return (
            verify_step,
            cell.task,
            cell.seed,
            config["execute"]["robot"],
            *stored.execution(keys["execute"]),
            cell.verify,
            settings,
            perturbation,
            ran,
        )

    return key, job


def run_cell(
    cell: Cell,
    cache: Cache,
    *,
    progress: bool = True,
    checkpoint: Path | None = None,
    resume: bool = False,
    done: Callable[[str, str, bool], None] = lambda step, key, cached: None,
    teach_engine: Callable[[], Engine] | None = None,
) -> tuple[dict, dict, list]:
    """Run one cell's steps, in order, each only where its key is not stored yet (``cgda run``).

    The steps run here, but for teaching with ``teach_engine`` (which makes the engine, only if there is
    teaching to do): its demonstrations are then recorded as jobs on that engine (:func:`run_parts`). The
    steps' own progress is shown (teaching's demonstrations, the search's generations); the
    execution keeps ``checkpoint``, from which ``resume`` continues an interrupted one.
    ``done(step, key, cached)`` is called after each step.

    Returns
    -------
    keys : dict of str to str
        Each step's key.
    timing : dict of str to float
        The seconds each step took here (near 0 where it was stored already).
    cached : list of str
        The steps found stored.
    """
    stored = Stored(cache)
    keys: dict[str, str] = {}
    timing: dict[str, float] = {}
    cached: list[str] = []
    extra = {"execute": {"progress": progress, "checkpoint": checkpoint, "resume": resume}}
    for step in STEPS:
        start = time.perf_counter()
        key, job = plan(step, cell, keys, stored, n_jobs=-1)
        if cache.has(step, key):
            cached.append(step)
        else:
            work = job()
            if isinstance(work, Parts):
                with teach_engine() if teach_engine is not None else nullcontext() as engine:
                    try:
                        files = run_parts(work, engine, progress)
                    except RuntimeError as error:
                        raise RuntimeError(f"{step}: {error}") from None
            else:
                function, *args = work
                files = function(*args, **extra.get(step, {}))
            cache.put(step, key, {**files, "step.json": json_text({"seconds": time.perf_counter() - start}).encode()})
        keys[step] = key
        timing[step] = time.perf_counter() - start
        done(step, key, step in cached)
    return keys, timing, cached


class Pipeline:
    """Runs cells' steps on an engine, each distinct step once, its result kept in the cache.

    A step whose job comes as :class:`Parts` (teaching: one job per demonstration) runs its parts side by
    side, on any free worker, and is stored once they are all done.

    Counts, per step: ``requested`` (by cells), ``computed`` (run here), ``cached`` (found stored).
    """

    def __init__(self, cache: Cache, engine: Engine, *, n_jobs: int = 1):
        self.cache, self.engine, self.n_jobs = cache, engine, n_jobs
        self.stored = Stored(cache)
        self.requested = dict.fromkeys(STEPS, 0)
        self.computed = dict.fromkeys(STEPS, 0)
        self.cached = dict.fromkeys(STEPS, 0)
        # A job is (step, key, part): part is None for a step that is one job, else the index of its part.
        self._running: dict[Future, tuple[str, str, int | None]] = {}
        self._jobs: dict[tuple[str, str, int | None], tuple] = {}  # -> (function, *args), while it runs
        self._parts: dict[tuple[str, str], tuple[Parts, list, list]] = {}  # -> (parts, values, seconds)
        self._retried: set[tuple[str, str, int | None]] = set()
        self._waiting: dict[tuple[str, str], list[Callable[[str | None], None]]] = {}
        # Jobs not yet sent, later steps first: cells then finish one by one (each record is written as its
        # cell finishes, so a killed sweep keeps them), not all together once every cell's first steps ran.
        self._queue: list[tuple[int, int, str, str, int | None]] = []
        self._order = itertools.count()

    def run(self, cells: list[Cell], finished: Callable[[Done], None]) -> None:
        """Run every cell to its end; ``finished`` is called once per cell, as each finishes."""
        for cell in cells:
            self._step(Done(cell), 0, finished)
        self._launch()
        while self._running:
            completed, _ = wait(list(self._running), return_when=FIRST_COMPLETED)
            for future in completed:
                job = self._running.pop(future)
                try:
                    outcome = future.result()
                except Exception as error:  # the worker died (a crash in C, killed) and took its jobs along
                    if job not in self._retried:  # an innocent bystander, maybe: once more
                        self._retried.add(job)
                        self._running[self.engine.submit(*self._jobs[job])] = job
                        continue
                    outcome = False, f"the worker stopped: {type(error).__name__}: {error}", 0.0
                del self._jobs[job]
                self._job_done(*job, *outcome)
            self._launch()

    def _job_done(self, step: str, key: str, part: int | None, ok: bool, value: object, seconds: float) -> None:
        """Store a finished step (a one-job step, or the last of a step's parts); on an error, fail it."""
        if part is not None:
            if (step, key) not in self._parts:  # another part of this step failed already
                return
            parts, values, times = self._parts[(step, key)]
            if ok:
                values[part], times[part] = value, seconds
                if None in times:
                    return
                try:
                    value, seconds = parts.combine(values), sum(times)
                except Exception as error:  # the parts' values do not go together: this step fails
                    ok, value = False, f"{type(error).__name__}: {error}"
            else:
                value = parts.error(part, value)
            del self._parts[(step, key)]
        if ok:
            self.cache.put(step, key, {**value, "step.json": json_text({"seconds": seconds}).encode()})
            self.computed[step] += 1
        for then in self._waiting.pop((step, key)):
            then(None if ok else value)

    def _step(self, done: Done, index: int, finished: Callable[[Done], None]) -> None:
        """Start step ``STEPS[index]`` of a cell; when it is stored, the next one (or ``finished``)."""
        step = STEPS[index]
        try:
            key, job = plan(step, done.cell, done.keys, self.stored, self.n_jobs)
        except Exception as error:  # a stored result this step cannot read: the cell fails, the others go on
            done.error = f"{step}: {type(error).__name__}: {error}"
            finished(done)
            return

        def then(error: str | None) -> None:
            if error is not None:
                done.error = f"{step}: {error}"
                finished(done)
                return
            done.keys[step] = key
            if index + 1 < len(STEPS):
                self._step(done, index + 1, finished)
            else:
                finished(done)

        self._need(done, step, key, job, then)

    def _need(self, done: Done, step: str, key: str, job: Job, then: Callable[[str | None], None]) -> None:
        """Call ``then(None)`` once (step, key) is stored (running ``job()``'s work if no one has), or
        ``then(error)`` if it failed."""
        self.requested[step] += 1
        if (step, key) in self._waiting:
            self._waiting[(step, key)].append(then)
        elif self.cache.has(step, key):
            self.cached[step] += 1
            then(None)
        else:
            done.computed.add(step)
            try:
                work = job()
            except Exception as error:  # an input that does not load: this step fails, the others go on
                then(f"{type(error).__name__}: {error}")
                return
            self._waiting[(step, key)] = [then]
            if isinstance(work, Parts):
                self._parts[(step, key)] = (work, [None] * len(work.jobs), [None] * len(work.jobs))
                jobs = {(step, key, part): part_job for part, part_job in enumerate(work.jobs)}
            else:
                jobs = {(step, key, None): work}
            for job_id, function_args in jobs.items():
                self._jobs[job_id] = function_args
                heapq.heappush(self._queue, (-STEPS.index(step), next(self._order), *job_id))

    def _launch(self) -> None:
        """Send queued jobs, later steps first, while fewer than the engine's workers run (a part of a step
        that failed already is dropped)."""
        while self._queue and len(self._running) < self.engine.workers:
            *_, step, key, part = heapq.heappop(self._queue)
            job = (step, key, part)
            if part is not None and (step, key) not in self._parts:
                del self._jobs[job]
                continue
            self._running[self.engine.submit(*self._jobs[job])] = job


def teach_key(cell: Cell) -> str:
    return step_key("teach", VERSIONS["teach"], task=cell.task, seed=cell.seed, settings=dict(cell.config["teach"]))


def recorded_key(settings: Mapping) -> str:
    """The key of recorded demonstrations: how they are read, and the content of every file they are read from."""
    source = Path(settings["from"])
    files = [source] if source.is_file() else sorted(p for p in source.iterdir() if p.is_file())
    digest = sha256()
    for path in files:
        digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    return step_key(
        "teach",
        VERSIONS["teach"],
        recorded={k: v for k, v in settings.items() if k != "from"},
        content=digest.hexdigest(),
    )


def select_key(cell: Cell, teach: str) -> str:
    settings = {key: cell.config["select"][key] for key in SELECT_KEYS}
    return step_key("select", VERSIONS["select"], teach=teach, settings=settings, limits=_limits_used(cell))


def _limits_used(cell: Cell) -> dict | None:
    """The physical limits {feature: [lo, hi]} where the normalization uses them (so they are in the key only
    then): from the file ``[select] limits`` names, else the task's own."""
    select = cell.config["select"]
    if select["normalization"] != "physical":
        return None
    if select["limits"] is not None:
        return read_json_object(Path(select["limits"]), 'a JSON object {"feature": [lo, hi], ...}')
    return {name: [float(lo), float(hi)] for name, (lo, hi) in get_task(cell.task).physical_limits.items()}
