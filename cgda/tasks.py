"""Tasks by name: what the runner knows of a task, and the registry that finds them.

A task (block moving, paint, ...) is one object implementing :class:`Task`. The runner never imports the
package that implements it by name: tasks are registered under the entry-point group :data:`ENTRY_POINT_GROUP`
(``cgda.tasks``) of any installed distribution, so a user's package adds a task by declaring, in its
``pyproject.toml``::

    [project.entry-points."cgda.tasks"]
    my-task = "my_package.my_module:MyTask"

The entry point names a :class:`Task` subclass (instantiated without arguments) or a ready instance; its
``name`` must equal the entry point's.

Besides its abstract methods a task may declare, each with a default, what the runner checks and reports of it:

- ``perturbation_schema``: its ``[perturb]`` keys (a :class:`TaskSettings` model; the runner adds ``enabled``
  and ``at``), checked when an experiment or sweep file is read;
- ``world_schema``: its ``[world]`` keys (a :class:`TaskSettings` model whose defaults are the task's own
  world), checked at load; ``[world.randomize]`` draws any number of it per seed
  (:func:`cgda.runner.world.drawn_world`), and the values a cell ran in reach :meth:`Task.environments`,
  :meth:`Task.teach`, :meth:`Task.record_demonstration` and :meth:`Task.world_outcome` as ``world``;
- ``outcome_keys`` and ``ranking``: the numbers of its outcome a sweep tabulates, and the one it ranks by;
- ``units`` and :meth:`Task.figures`;
- :meth:`Task.start_features`: its features' values at the start, for recordings re-based onto it.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np
from pydantic import BaseModel, ConfigDict

from cgda.demonstrations import DemonstrationSet
from cgda.errors import SettingsError
from cgda.registry import Registry

ENTRY_POINT_GROUP = "cgda.tasks"


class TaskSettings(BaseModel):
    """What a task's own section of an experiment file (``[perturb]``, ``[world]``) is declared with: a pydantic
    model whose fields are the keys, with their defaults, as strict as the runner's sections (unknown keys
    refused, no "10" for 10, no true for 1, finite numbers only). Declare a field's range with pydantic's
    ``Field(default, gt=..., ge=..., le=..., description="a number > 0")``: the description is what an error
    names as valid. A field may be another :class:`TaskSettings` (a table: ``masses = {green = 0.1}``)."""

    model_config = ConfigDict(extra="forbid", strict=True, allow_inf_nan=False, frozen=True)


@dataclass(frozen=True)
class Ranking:
    """The outcome's number a sweep ranks a task's settings by, after their success rate.

    Attributes
    ----------
    key : str
        A key of :meth:`Task.outcome`'s dict (as perceived; the ``true_`` and ``predicted_`` ones follow it).
    better : {"lower", "higher"}
        Which way is better.
    """

    key: str
    better: Literal["lower", "higher"] = "lower"


class Task(ABC):
    """One task the robot learns: its features, what counts as success, how to teach it and where it runs.

    Attributes
    ----------
    name : str
        The registry's key (``cgda teach NAME``, ``[teach] task = NAME``).
    feature_names : tuple of str
        The features a demonstration holds and the environments produce, in their column order.
    irrelevant_features : tuple of str
        The features a correct feature selection discards (a subset of ``feature_names``; may be empty).
    physical_limits : dict of str to (float, float)
        ``{feature: (lo, hi)}`` for every feature: the range the world allows (for the ``physical``
        normalization).
    success_criterion : str
        One line saying what :meth:`success` checks.
    robots : tuple of str
        The robots that can perform it: the names ``[teach] robot`` and ``[execute] robot`` may take (checked
        when an experiment file is loaded).
    units : dict of str to str
        Every feature's unit (``"m"``, ``"%"``, ``"N"``); empty by default.
    perturbation_schema : type of TaskSettings or None
        The task's ``[perturb]`` keys beside the runner's ``enabled`` and ``at``; None (the default): only those.
        A perturbation reaches :meth:`environments` with these keys filled in.
    world_schema : type of TaskSettings or None
        The task's ``[world]`` keys, their defaults the world as the task builds it without a configuration;
        None (the default): the task's world cannot be varied (only an empty ``[world]`` is valid).
    outcome_keys : tuple of str
        The numbers of :meth:`outcome`'s dict (as perceived) a sweep's results name; empty by default.
    ranking : Ranking or None
        The outcome's number a sweep ranks settings by after their success rate (None: by fitness alone).
    """

    robots: tuple[str, ...] = ()
    units: Mapping[str, str] = {}
    perturbation_schema: ClassVar[type[TaskSettings] | None] = None
    world_schema: ClassVar[type[TaskSettings] | None] = None
    outcome_keys: tuple[str, ...] = ()
    ranking: Ranking | None = None
    name: str
    feature_names: tuple[str, ...]
    irrelevant_features: tuple[str, ...]
    physical_limits: Mapping[str, tuple[float, float]]
    success_criterion: str

    @abstractmethod
    def success(self, outcome: Mapping[str, object]) -> bool:
        """Whether a verification's ``outcome`` (the dict in the report's ``execution``) achieved the task."""

    @abstractmethod
    def teach(
        self,
        *,
        demos: int,
        incorrect: int,
        seed: int,
        out: str | Path,
        progress: bool = True,
        width: int = 640,
        height: int = 480,
        renderer: str = "auto",
        robot: str | None = None,
    ) -> Path:
        """Record ``demos`` demonstrations (``incorrect`` of them done wrong) into the folder ``out``, one after
        the other in this process; return it. The files are those of :meth:`save_taught` over every
        :meth:`record_demonstration`.

        ``robot`` names the demonstrating scene's robot (the task's default if None). A task with a
        :attr:`world_schema` also takes ``world`` (a dict of its values, or None for its defaults): the runner
        passes it only when the world is not the default one.
        """

    @abstractmethod
    def record_demonstration(
        self,
        index: int,
        *,
        demos: int,
        incorrect: int,
        seed: int,
        width: int = 640,
        height: int = 480,
        renderer: str = "auto",
        robot: str | None = None,
    ) -> object:
        """Demonstration ``index`` (from 0) of the set :meth:`teach` records with these arguments, recorded on
        its own: a function of the arguments only (not of the other demonstrations), so that the runner may
        record a set's demonstrations in parallel processes. The result (picklable) goes to :meth:`save_taught`.
        """

    @abstractmethod
    def save_taught(self, recorded: Sequence[object], *, seed: int, out: str | Path) -> Path:
        """Write the demonstrations :meth:`record_demonstration` gave (in their order) as :meth:`teach` writes
        its set, into the folder ``out``; return it."""

    def figures(self, demonstrations: DemonstrationSet, *, incorrect: Sequence[str] = ()) -> dict[str, bytes]:
        """The task's own figures of a taught (or recorded) set, which a run folder shows beside it: ``{file name:
        PNG bytes}``, each name a plain file name ending ``.png`` (none by default).

        ``demonstrations`` hold the set's features (each (n_steps, F)); a recorded set may hold other features
        than :attr:`feature_names`. ``incorrect`` names the demonstrations taught wrong on purpose.
        """
        return {}

    @abstractmethod
    def outcome(self, perceived: Any, true: Any, predicted: Any) -> dict:
        """The task's outcome from the final features (F,) as perceived, as they truly are and as predicted: a
        dict of numbers, its keys for the true and predicted ones prefixed ``true_`` and ``predicted_``."""

    def motion_outcome(
        self,
        feature_names: Sequence[str],
        goal_names: Sequence[str],
        goal_values: np.ndarray,
        perceived: np.ndarray,
        true: np.ndarray,
        predicted: np.ndarray,
    ) -> dict:
        """Figures of a whole verified motion against its goal, beside :meth:`outcome`'s (none by default): a
        JSON-ready dict the report's ``execution`` carries.

        ``perceived``, ``true`` and ``predicted`` (n_steps, F) are the motion's features of ``feature_names`` as
        sensed, as the simulator has them and as the search's prediction had them; ``goal_values`` (K, G) the
        goal, of ``goal_names`` (a subset of ``feature_names``: what the selection kept).
        """
        return {}

    def start_features(self, *, robot: str | None = None, world: Mapping | None = None) -> dict[str, float]:
        """Where every motion of the task starts, as values of its features (``{feature: value}``; those the task
        can say, none by default) on ``robot`` (the task's default if None) in the world of its ``world`` values:
        what a recording from another robot is re-based onto (``[demonstrations] frames``,
        :mod:`cgda.runner.frames`)."""
        return {}

    def world_outcome(self, perceived: Any, true: Any, predicted: Any, world: Mapping | None = None) -> dict:
        """:meth:`outcome` in the world ``world`` (the ``[world]`` values a cell ran in, as
        :attr:`world_schema` dumps them; None for the task's defaults): by default the same, for a task whose
        outcome does not depend on its world."""
        return self.outcome(perceived, true, predicted)

    @abstractmethod
    def environments(
        self,
        *,
        seed: int = 0,
        width: int = 640,
        height: int = 480,
        renderer: str = "auto",
        robot: str | None = None,
        perturbation: Mapping | None = None,
    ) -> tuple[object, object]:
        """The kinematic environment (the search's inner loop) and the sensed one (verification).

        Both implement :class:`cgda.execution.Environment` on the same start and search space; the kinematic one
        may also have ``released(trajectory (n_steps, J)) -> (F,)``, the predicted final features once the robot
        let go of what it held (the verification's predicted outcome; else the last predicted sample); the sensed one
        also has ``verify(trajectory (n_steps, J))`` returning the verification, ``online()`` returning the
        world to drive online (a :class:`cgda.execution.OnlineEnvironment`, at the start), and ``close()``.
        ``perturbation``, if given, changes the sensed world at sample ``perturbation["frame"]`` of a motion
        (the other keys are the experiment's ``[perturb]`` settings and ``seed``); the executor is not told.
        A task with a :attr:`world_schema` also takes ``world`` (its values, as for :meth:`teach`): both
        environments are then of that world, the kinematic prediction of the same geometry as the physical one.
        """


def _instance(name: str, loaded: object) -> Task:
    """What a task's entry point names: a :class:`Task` subclass (made without arguments) or an instance."""
    task = loaded() if isinstance(loaded, type) else loaded
    if not isinstance(task, Task):
        raise SettingsError(f"the entry point {name!r} of {ENTRY_POINT_GROUP} does not give a cgda.tasks.Task")
    return task


def _check(name: str, task: Task) -> None:
    if not isinstance(task, Task):
        raise SettingsError(f"task {name!r} is not a cgda.tasks.Task")
    if task.name != name:
        raise SettingsError(f"the entry point {name!r} gives a task named {task.name!r}")


# Every task: the entry points of ENTRY_POINT_GROUP, and those a plugin registers with TASKS.register(name).
TASKS: Registry[Task] = Registry("task", ENTRY_POINT_GROUP, check=_check, load=_instance)


def task_names() -> tuple[str, ...]:
    """The names of every registered task, sorted."""
    return tuple(sorted(TASKS))


def get_task(name: str) -> Task:
    """The registered task ``name``.

    Raises
    ------
    UnknownChoiceError
        For a name no installed package or plugin registers (the message lists the valid names).
    SettingsError
        For an entry point that does not give a :class:`Task` of that name.
    """
    return TASKS.choose(name)
