"""What a task package subclasses: :class:`SimulatedTask`, a :class:`robots.world.TaskWorld` that is the runner's task.

:class:`SimulatedTask` implements the runner's :class:`cgda.tasks.Task` (``teach`` and ``environments``) once,
for every task, with :mod:`robots.teach`, :mod:`robots.kinematic` and :mod:`robots.sensed`; a task package
subclasses it and fills in the hooks of :class:`robots.world.TaskWorld`. Adding a task is one such package (or
module) and one entry point in the ``cgda.tasks`` group (docs/howto/add-a-task.md).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

from cgda.errors import SettingsError
from robots.kinematic import KinematicEnvironment, task_setup
from robots.sensed import SensedEnvironment
from robots.teach import Recorded, record_demonstration, save_taught, teach
from robots.world import Perturbation, TaskWorld


class SimulatedTask(TaskWorld):
    """A task played in the PyBullet world by the humanoid, taught and executed by the shared machinery."""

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
        world: Mapping | None = None,
    ) -> Path:
        return teach(
            self,
            demos=demos,
            incorrect=incorrect,
            seed=seed,
            out=out,
            progress=progress,
            width=width,
            height=height,
            renderer=renderer,
            robot=robot or self.default_robot,
            world=world,
        )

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
        world: Mapping | None = None,
    ) -> Recorded:
        return record_demonstration(
            self,
            index,
            demos=demos,
            incorrect=incorrect,
            seed=seed,
            width=width,
            height=height,
            renderer=renderer,
            robot=robot or self.default_robot,
            world=world,
        )

    def save_taught(self, recorded: Sequence[object], *, seed: int, out: str | Path) -> Path:
        items: list[Recorded] = []
        for item in recorded:
            if not isinstance(item, Recorded):
                raise TypeError(f"task {self.name!r}: a recorded demonstration is a {type(item).__name__}")
            items.append(item)
        return save_taught(self, items, seed=seed, out=out)

    def environments(
        self,
        *,
        seed: int = 0,
        width: int = 640,
        height: int = 480,
        renderer: str = "auto",
        robot: str | None = None,
        perturbation: Mapping | None = None,
        world: Mapping | None = None,
    ) -> tuple[KinematicEnvironment, SensedEnvironment]:
        """The kinematic and the sensed environment, on one shared setup (:func:`robots.kinematic.task_setup`).

        ``perturbation`` (``frame``, ``seed`` and the task's ``[perturb]`` settings) changes the sensed world at
        that sample of every motion it runs (:class:`robots.world.Perturbation`). ``world`` (the task's
        ``[world]`` values, None for its defaults) is the scene both are of (:meth:`world_scene`).
        """
        if width < 16 or height < 16:
            raise SettingsError(f"image size {width} x {height}: both must be >= 16 pixels")
        setup = task_setup(self, seed=seed, robot=robot, world=world)
        change = None
        if perturbation is not None:
            settings = dict(perturbation)
            change = Perturbation(int(settings.pop("frame")), settings, int(settings.pop("seed", seed)))
        return KinematicEnvironment(setup), SensedEnvironment(
            setup, width=width, height=height, renderer=renderer, perturbation=change
        )
