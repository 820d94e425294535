"""generalize: the goal from the kept demonstrations' kept features.

Key: the taught set's key, the names of the kept demonstrations and features, ``[generalize]``. File:
``goal.json``.
"""

from __future__ import annotations

from pathlib import Path

from cgda.errors import SettingsError
from cgda.generalization import GoalTrajectory, generalize
from cgda.runner.cache import Files, step_key
from cgda.runner.config import GeneralizeSection
from cgda.runner.goal_files import goal_from_json, goal_json, save_goal
from cgda.runner.steps.base import STEPS, Cell, Hooks, Inputs, Job, Parts, Published, Say
from cgda.runner.steps.select import Selected
from cgda.runner.steps.teach import Taught
from cgda.tasks import Task

VERSION = 1


def generalize_job(taught: Taught, selected: Selected, settings: GeneralizeSection) -> GoalTrajectory:
    """The goal from the demonstrations and features the selection kept."""
    names, features = selected.kept_names(taught)
    demonstrations = taught.demonstrations
    kept = demonstrations.subset([demonstrations.names.index(name) for name in names]).select_features(features)
    if len(kept) == 0 or not kept.feature_names:
        raise SettingsError(
            "the selection kept no demonstrations" if len(kept) == 0 else "the selection kept no features"
        )
    if settings.method == "lab":
        return generalize(
            kept,
            "lab",
            n_intervals=settings.n_intervals,
            interval_seconds=settings.interval_seconds,
            lab_compatible=settings.lab_compatible,
            demonstrated_ends=settings.demonstrated_ends,
        )
    return generalize(kept, settings.method, n_points=settings.n_points)


class GeneralizeStep:
    name = "generalize"
    version = VERSION
    inputs = ("teach", "select")

    def key(self, cell: Cell, inputs: Inputs) -> str:
        demonstrations, features = inputs.result("select").kept_names(inputs.result("teach"))
        return step_key(
            "generalize",
            VERSION,
            teach=inputs.key("teach"),
            demonstrations=demonstrations,
            features=features,
            settings=cell.config.generalize.model_dump(),
        )

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        return Job(generalize_job, (inputs.result("teach"), inputs.result("select"), cell.config.generalize))

    def store(self, result: GoalTrajectory) -> Files:
        return {"goal.json": goal_json(result).encode()}

    def load(self, folder: Path) -> GoalTrajectory:
        path = folder / "goal.json"
        return goal_from_json(path, path.read_bytes())

    def publish(self, result: GoalTrajectory, where: Published) -> None:
        """``goal.json`` (everything) and ``goal.csv`` (its points)."""
        save_goal(result, where.out / "goal.json")
        save_goal(result, where.out / "goal.csv")

    def summary(self, cell: Cell, result: GoalTrajectory, say: Say) -> None:
        """Nothing: the goal is in the run's report."""

    def record(self, result: GoalTrajectory, inputs: Inputs, task: Task) -> dict:
        """Nothing: a sweep scores the selection before it and the execution after it."""
        return {}


STEPS.register("generalize")(GeneralizeStep())
