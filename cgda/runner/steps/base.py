"""What a step is (:class:`Step`), what it is given (a :class:`Cell`, its :class:`Inputs`, :class:`Hooks`) and
what it hands the pipeline to run (a :class:`Job`, or :class:`Parts` that run side by side); the registry of
steps (:data:`STEPS`).

A step's result is a typed object in memory; ``store`` makes it the files the cache keeps, ``load`` reads it
back from them, ``publish`` writes it into a run folder, ``record`` gives its part of a sweep's record. Its
key is made of its name, its version and what its ``key`` method takes from the cell and from the results of
the steps named in ``inputs``.
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, TextIO, runtime_checkable

from cgda.errors import BadInputLine, SettingsError
from cgda.execution.settings import Checkpointer, Progress, no_progress
from cgda.registry import Registry
from cgda.runner.cache import Files
from cgda.runner.config import Experiment
from cgda.tasks import Task

# Seconds per motion sample when a motion is written out or replayed (the lab's 40 ms loop).
SAMPLE_PERIOD = 0.04
# How a cell's outcome is verified: the search's own prediction, or a replay sensed by the head camera.
VERIFY_MODES = ("kinematic", "camera")


@dataclass(frozen=True)
class Cell:
    """One experiment to run end to end: a configuration (every section, checked) and the verification mode.

    ``config`` may be given as the checked dict (:func:`cgda.runner.config.load_config`'s); it is kept as the
    typed :class:`~cgda.runner.config.Experiment`.
    """

    config: Experiment
    verify: str = "kinematic"

    def __post_init__(self) -> None:
        if not isinstance(self.config, Experiment):
            object.__setattr__(self, "config", Experiment.model_validate(self.config))

    @property
    def task(self) -> str:
        return self.config.teach.task

    @property
    def seed(self) -> int:
        return self.config.experiment.seed


@dataclass(frozen=True)
class Job:
    """A step's work as one job: ``function(*args)`` in a worker returns the step's result."""

    function: Callable[..., Any]
    args: tuple = ()


@dataclass(frozen=True)
class Parts:
    """A step's work as independent jobs, each ``(function, *args)``, which the engine's workers run side by
    side; ``combine`` makes the step's result from their values (in the jobs' order), in the caller's process.

    ``names`` name the jobs in errors; ``progress`` is a progress line's text, from the jobs done and all.
    """

    jobs: tuple[tuple, ...]
    combine: Callable[[list], Any]
    names: tuple[str, ...]
    progress: Callable[[int, int], str]

    def error(self, index: int, message: object) -> str:
        """Job ``index``'s one-line error as the step's: the job named, then its own line (still a
        :class:`~cgda.errors.BadInputLine` if it was one)."""
        line = f"{self.names[index]}: {message}"
        return BadInputLine(line) if isinstance(message, BadInputLine) else line


@dataclass(frozen=True)
class Hooks:
    """What the caller hands the steps' work: where progress goes, the execution's checkpoint, and the
    threads a step may use (DTW's: every core, -1, where a step runs alone, as in ``cgda run``)."""

    progress: Progress = no_progress
    checkpoint: Checkpointer | None = None
    n_jobs: int = 1


class Inputs(Protocol):
    """The results of a cell's earlier steps, by step name: their keys, and the results (loaded when asked)."""

    def key(self, step: str) -> str: ...

    def result(self, step: str) -> Any: ...


class Say:
    """Where a step says what it found: ``line`` (a line of progress, shown only with ``progress``) and
    ``warn`` (a warning, always shown), on ``stream`` (standard error)."""

    def __init__(self, progress: bool = False, stream: TextIO | None = None):
        self.progress, self.stream = progress, stream

    def line(self, text: str) -> None:
        if self.progress:
            self.warn(text)

    def warn(self, text: str) -> None:
        print(text, file=self.stream if self.stream is not None else sys.stderr, flush=True)


@dataclass
class Published:
    """Where a step publishes its result: the run folder ``out``, the cell, its inputs, and ``say``."""

    out: Path
    cell: Cell
    inputs: Inputs
    say: Say = field(default_factory=Say)


@runtime_checkable
class Step(Protocol):
    """One step of an experiment.

    Attributes
    ----------
    name : str
        Its registry's key and the cache's folder for its results.
    version : int
        Raised when its code changes what it computes or how it stores it, so that older results are not
        taken for new ones.
    inputs : tuple of str
        The steps whose results it reads (registered before it): their keys are part of its key.
    """

    name: str
    version: int
    inputs: tuple[str, ...]

    def key(self, cell: Cell, inputs: Inputs) -> str:
        """The key of its result for ``cell``, from the cell's settings and its inputs' keys (and results)."""
        ...

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        """What computes its result (called only when the key is not stored yet)."""
        ...

    def store(self, result: Any) -> Files:
        """Its result as files, for the cache."""
        ...

    def load(self, folder: Path) -> Any:
        """Its result read back from the files :meth:`store` gave, in ``folder``."""
        ...

    def publish(self, result: Any, where: Published) -> None:
        """Write its result into a run folder."""
        ...

    def summary(self, cell: Cell, result: Any, say: Say) -> None:
        """Say what the result is, once it is there (computed or found stored)."""
        ...

    def record(self, result: Any, inputs: Inputs, task: Task) -> dict:
        """What it adds to a sweep's record of the cell (its line of ``results.jsonl``), from its result, its
        inputs and the cell's task (the ground truth it is scored against): JSON-ready keys of its own, merged
        into the record in the steps' order; {} for nothing."""
        ...


def _check_step(name: str, step: Step) -> None:
    """A step is a :class:`Step` of that name."""
    if not isinstance(step, Step):
        raise SettingsError(f"step {name!r} is not a cgda.runner.steps.base.Step")
    if step.name != name:
        raise SettingsError(f"step {name!r} is named {step.name!r}")


STEPS: Registry[Step] = Registry("step", "cgda.steps", check=_check_step)


def ordered() -> tuple[Step, ...]:
    """Every registered step, each after the steps it reads (else in their order of registration).

    Raises
    ------
    SettingsError
        For a step that reads a step no one registers, or steps that read each other in a circle.
    """
    steps = {name: STEPS[name] for name in STEPS}
    order: list[Step] = []
    placed: set[str] = set()
    while len(order) < len(steps):
        ready = [s for name, s in steps.items() if name not in placed and placed.issuperset(s.inputs)]
        if not ready:
            left = [s for name, s in steps.items() if name not in placed]
            missing = sorted({i for s in left for i in s.inputs} - set(steps))
            raise SettingsError(
                f"step {left[0].name!r} reads {', '.join(missing)}, which no step gives"
                if missing
                else f"steps {', '.join(s.name for s in left)} read each other in a circle"
            )
        order.append(ready[0])
        placed.add(ready[0].name)
    return tuple(order)
