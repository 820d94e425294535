"""teach: the taught set of (task, seed, ``[teach]``), one job per demonstration; or recorded demonstrations
(``[demonstrations] from``) read as a taught set.

Key: the task, the seed, the ``[teach]`` settings (and the task's ``[world]`` values, where they are not its
defaults: the person teaches in the world the robot acts in); for recorded demonstrations, how they are read and the
content of every file they are read from. Files: ``demo-01.csv`` ..., ``demonstrations.json``, ``truth/``.
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from functools import partial
from hashlib import sha256
from pathlib import Path
from typing import Any

from cgda._io import atomic_write
from cgda.demonstrations import (
    Demonstration,
    DemonstrationSet,
    load_demonstrations,
    name_problem,
    read_demonstrations,
    save_demonstrations,
)
from cgda.errors import SettingsError
from cgda.runner.cache import Files, folder_files, step_key, write_files
from cgda.runner.config import TeachSection
from cgda.runner.frames import in_frames, needs_start
from cgda.runner.steps.base import STEPS, Cell, Hooks, Inputs, Job, Parts, Published, Say
from cgda.runner.world import cell_world
from cgda.tasks import Task, get_task

# 2: each demonstration recorded in a world of its own.
VERSION = 2


@dataclass(frozen=True)
class Taught:
    """A taught (or recorded) set: its demonstrations, and its files as the task wrote them."""

    demonstrations: DemonstrationSet
    files: Files

    @classmethod
    def from_files(cls, files: Files) -> Taught:
        """The set the files hold (read as the cache reads them: their numbers round-trip exactly)."""
        with tempfile.TemporaryDirectory() as scratch:
            write_files(scratch, files)
            return cls(load_demonstrations(scratch), dict(files))

    @property
    def incorrect(self) -> list[str]:
        """The demonstrations taught wrong on purpose (the ground truth of a taught set)."""
        described = self.demonstrations.metadata.get("demonstrations", [])
        return [d["name"] for d in described if d.get("incorrect")]


def teach_demonstration(task: str, seed: int, settings: TeachSection, index: int, world: dict | None = None) -> object:
    """Demonstration ``index`` (from 0) of the taught set of (task, seed, ``[teach]`` settings), recorded in a
    world of its own (of the task's ``world`` values; None: its defaults): one job."""
    # A task whose world is its default is called as one without a world schema is (no ``world`` argument).
    extra: dict[str, Any] = {} if world is None else {"world": world}
    return get_task(task).record_demonstration(
        index,
        demos=settings.demos,
        incorrect=settings.incorrect,
        seed=seed,
        width=settings.width,
        height=settings.height,
        robot=settings.robot,
        **extra,
    )


def taught_set(task: str, seed: int, recorded: list) -> Taught:
    """The taught set from its recorded demonstrations, in order, as the task saves it."""
    with tempfile.TemporaryDirectory() as scratch:
        return Taught.from_files(
            folder_files(get_task(task).save_taught(recorded, seed=seed, out=Path(scratch) / "taught"))
        )


def teach_parts(task: str, seed: int, settings: TeachSection, world: dict | None = None) -> Parts:
    """Teaching as one job per demonstration (each records in a world of its own, one simulation)."""
    demos = settings.demos
    return Parts(
        # A default world is no argument: the jobs are those of a task without a world schema.
        tuple(
            (teach_demonstration, task, seed, settings, index, *(() if world is None else (world,)))
            for index in range(demos)
        ),
        partial(taught_set, task, seed),
        tuple(f"demo-{index + 1:02d}" for index in range(demos)),
        lambda done, total: f"teach {task}: {done}/{total} demonstrations recorded",
    )


def recorded_set(settings: dict, start: dict | None = None) -> Taught:
    """Recorded demonstrations (``[demonstrations] from``) as a taught set, their features renamed if asked and
    put into the task's frames (``frames``, :mod:`cgda.runner.frames`; ``start``: the task's start values it
    re-bases onto, :func:`start_of`)."""
    joined = read_demonstrations(
        settings["from"],
        offsets=settings.get("offsets"),
        time_column=settings["time_column"],
        first_feature_column=settings["first_feature_column"],
    )
    demonstrations = joined.demonstrations
    if joined.warnings:
        demonstrations = DemonstrationSet(
            demonstrations.demonstrations,
            {**demonstrations.metadata, "join_warnings": list(joined.warnings)},
            demonstrations.file_format,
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
    if settings.get("frames") is not None:
        demonstrations = in_frames(demonstrations, settings["frames"], start or {})
    with tempfile.TemporaryDirectory() as folder:
        save_demonstrations(demonstrations, folder, file_format="csv")
        return Taught.from_files(folder_files(folder))


def start_of(cell: Cell, recorded: dict) -> dict | None:
    """The task's start values (:meth:`cgda.tasks.Task.start_features`, of the executing robot in the cell's world)
    where ``[demonstrations] frames`` re-bases onto them; None where it does not."""
    if not needs_start(recorded.get("frames")):
        return None
    world = cell_world(cell.config)
    start = get_task(cell.task).start_features(robot=cell.config.execute.robot, world=world)
    return {name: float(value) for name, value in start.items()}


def recorded_settings(cell: Cell) -> dict | None:
    """``[demonstrations]`` if it names recorded demonstrations (its key ``from`` is a Python keyword)."""
    settings = cell.config.demonstrations.model_dump()
    return settings if settings["from"] is not None else None


def teach_key(cell: Cell) -> str:
    world = cell_world(cell.config)
    return step_key(
        "teach",
        VERSION,
        task=cell.task,
        seed=cell.seed,
        settings=cell.config.teach.model_dump(),
        **({} if world is None else {"world": world}),
    )


def recorded_key(settings: dict, start: dict | None = None) -> str:
    """The key of recorded demonstrations: how they are read (and put into the task's frames: onto ``start``), and
    the content of every file they are read from."""
    sources = settings["from"] if isinstance(settings["from"], list) else [settings["from"]]
    digest = sha256()
    for number, source in enumerate(map(Path, sources)):
        if number:  # a joined folder's files apart from the first's (one folder: the key as before joins existed)
            digest.update(f"\0folder {number}\0".encode())
        files = [source] if source.is_file() else sorted(p for p in source.iterdir() if p.is_file())
        for path in files:
            digest.update(path.name.encode() + b"\0" + path.read_bytes() + b"\0")
    # Without offsets or frames, the key is the one of a set read before they existed.
    recorded = {k: v for k, v in settings.items() if k != "from" and not (k in ("offsets", "frames") and v is None)}
    extra = {} if start is None else {"start": start}
    return step_key("teach", VERSION, recorded=recorded, content=digest.hexdigest(), **extra)


class TeachStep:
    name = "teach"
    version = VERSION
    inputs: tuple[str, ...] = ()

    def key(self, cell: Cell, inputs: Inputs) -> str:
        recorded = recorded_settings(cell)
        return teach_key(cell) if recorded is None else recorded_key(recorded, start_of(cell, recorded))

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        recorded = recorded_settings(cell)
        if recorded is not None:
            return Job(recorded_set, (recorded, start_of(cell, recorded)))
        return teach_parts(cell.task, cell.seed, cell.config.teach, cell_world(cell.config))

    def store(self, result: Taught) -> Files:
        return result.files

    def load(self, folder: Path) -> Taught:
        return Taught(load_demonstrations(folder), {k: v for k, v in folder_files(folder).items() if k != "step.json"})

    def publish(self, result: Taught, where: Published) -> None:
        """``demonstrations/`` (a taught set's files: a resumed run rewrites only those that differ) and the
        task's figures of the set (:meth:`cgda.tasks.Task.figures`)."""
        recorded = recorded_settings(where.cell)
        if recorded is None:
            for name, content in result.files.items():
                _write_unless_same(where.out / "demonstrations" / name, content)
        else:
            sources = recorded["from"] if isinstance(recorded["from"], list) else [recorded["from"]]
            joined = f" (joined from {len(sources)} folders)" if len(sources) > 1 else ""
            where.say.line(f"demonstrations: {len(result.demonstrations)} recorded in {', '.join(sources)}{joined}")
            if recorded.get("frames") is not None:
                frames = recorded["frames"]
                rebased = [*frames.get("rebase", []), *(frames.get("rebase_rotation") or [])]
                where.say.line(
                    f"demonstrations: in the task's frames: axes {frames.get('axes') or 'as recorded'}; "
                    f"re-based onto its start: {', '.join(rebased) or 'none'}"
                )
            for warning in result.demonstrations.metadata.get("join_warnings", []):
                where.say.line(f"warning: {warning}")
        for name, figure in task_figures(where.cell.task, result).items():
            atomic_write(where.out / name, figure)

    def summary(self, cell: Cell, result: Taught, say: Say) -> None:
        """Nothing: the run says what it teaches before it starts."""

    def record(self, result: Taught, inputs: Inputs, task: Task) -> dict:
        """Nothing of its own: the selection scores itself against the taught set's incorrect demonstrations."""
        return {}


def task_figures(task: str, taught: Taught) -> dict[str, bytes]:
    """The task's figures of the set, the incorrect demonstrations highlighted: ``{file name: PNG bytes}``.

    Raises
    ------
    SettingsError
        For a name that is not a plain file name ending ``.png`` (it would be written outside the run folder,
        or as a file of another kind).
    """
    figures = get_task(task).figures(taught.demonstrations, incorrect=taught.incorrect)
    for name in figures:
        problem = name_problem(name) or (None if str(name).endswith(".png") else "does not end with .png")
        if problem is not None:
            raise SettingsError(f"task {task!r}: the figure name {name!r} {problem}")
    return figures


def _write_unless_same(path: Path, content: bytes) -> None:
    if not (path.is_file() and path.read_bytes() == content):
        atomic_write(path, content)


STEPS.register("teach")(TeachStep())
