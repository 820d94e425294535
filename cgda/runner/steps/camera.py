"""What the execute and verify steps share: the task's environments (made once per worker process), the sensed
world a motion runs in (the head camera's size, the perturbation, the task's ``[world]``), and a camera
verification's files.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from functools import lru_cache
from typing import Any

import numpy as np

from cgda.demonstrations import Demonstration, demonstration_text
from cgda.dtw import dtw_cost
from cgda.execution import ExecutionResult
from cgda.report import json_text, png_image
from cgda.runner.cache import Files
from cgda.runner.config import Experiment
from cgda.runner.steps.base import SAMPLE_PERIOD, Cell
from cgda.runner.world import cell_world
from cgda.tasks import Task, get_task


def perturbation_settings(config: Experiment) -> dict | None:
    """The sensed world's perturbation (``[perturb]``, None if not enabled): the motion's sample it happens at
    (``at`` of the motion's ``n_waypoints * steps_per_segment``), the seed, and the task's settings."""
    settings = config.perturb.model_dump()
    if not settings.pop("enabled"):
        return None
    samples = config.execute.n_waypoints * config.execute.steps_per_segment
    return {"frame": max(1, round(settings.pop("at") * samples)), "seed": config.experiment.seed, **settings}


@dataclass(frozen=True)
class World:
    """The sensed world a motion runs in: the head camera's image size [px], the perturbation (or None) and the
    task's ``[world]`` values (None for its defaults: :func:`cgda.runner.world.cell_world`)."""

    width: int
    height: int
    perturbation: dict | None
    values: dict | None = None

    def describe(self) -> dict:
        """The world as a step's key holds it (``values`` only where they are not the task's defaults)."""
        described = {"width": self.width, "height": self.height, "perturbation": self.perturbation}
        return described if self.values is None else {**described, "values": self.values}

    def sensed(self, task: str, seed: int, robot: str) -> Any:
        """The task's sensed environment in this world (made once per process)."""
        return environments(
            task, seed, robot, self.width, self.height, _hashable(self.perturbation), world_key(self.values)
        )[1]

    def kinematic(self, task: str, seed: int, robot: str) -> Any:
        """The task's kinematic environment of this world's ``values`` (made once per process)."""
        return environments(task, seed, robot, world=world_key(self.values))[0]


def world_of(cell: Cell) -> World:
    """The sensed world of a cell: ``[verify]``'s camera, ``[perturb]`` and ``[world]``."""
    return World(
        cell.config.verify.width, cell.config.verify.height, perturbation_settings(cell.config), cell_world(cell.config)
    )


def world_key(values: dict | None) -> str | None:
    """The task's world values as :func:`environments` takes them (hashable: JSON), or None for the defaults."""
    return None if values is None else json.dumps(values, sort_keys=True)


def _hashable(perturbation: dict | None) -> tuple | None:
    return None if perturbation is None else tuple(sorted(perturbation.items()))


@lru_cache(maxsize=8)
def environments(
    task: str,
    seed: int,
    robot: str,
    width: int = 640,
    height: int = 480,
    perturbation: tuple | None = None,
    world: str | None = None,
) -> tuple[Any, Any]:
    """The task's kinematic and sensed environments (the sensed one perturbed as the items of ``perturbation``
    say; both of the task's world ``world``, :func:`world_key`'s JSON, None for its defaults), made once per
    worker process: loading the robot's model costs seconds, a search on it a fraction of one."""
    extra = {} if world is None else {"world": json.loads(world)}
    return get_task(task).environments(
        seed=seed,
        width=width,
        height=height,
        robot=robot,
        perturbation=None if perturbation is None else dict(perturbation),
        **extra,
    )


def camera_files(
    verification: Any,
    execution: ExecutionResult,
    goal_values: np.ndarray,
    perturbed: dict | None,
    task: Task | None = None,
) -> Files:
    """A camera verification's files: ``verification.json`` (``perceived``: the outcome as perceived, true and
    predicted, the DTW of the perceived features (n_steps, F) to the goal (K, F) and to the prediction, the task's
    :meth:`cgda.tasks.Task.motion_outcome` (with ``task``), ``physics``, the largest ``gaps`` and ``seen``, the
    fraction of frames that saw each object; ``perturbation``: what the world's perturbation did, or None),
    ``perceived.csv``, ``truth.csv`` and ``last-look.png``."""
    columns = [list(verification.feature_names).index(name) for name in execution.feature_names]
    perceived = verification.perceived[:, columns]
    predicted = verification.predicted[:, columns]
    motion = {}
    if task is not None:
        motion = task.motion_outcome(
            verification.feature_names,
            execution.feature_names,
            goal_values,
            verification.perceived,
            verification.truth,
            verification.predicted,
        )
    report = {
        "perceived": {
            **verification.outcome,
            **motion,
            "perceived_error": dtw_cost(perceived, goal_values),
            "predicted_vs_perceived": dtw_cost(perceived, predicted),
            "physics": verification.physics,
            "gaps": _gaps(verification),
            "seen": verification.seen.fractions(),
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


def _gaps(verification: Any) -> dict:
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
