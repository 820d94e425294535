"""verify: the task's outcome, as the kinematics predict it and, in the ``camera`` mode, as the head camera
perceives it after the motion is run in the physical world (changed under the robot as ``[perturb]`` says;
the executor is not told). An online execution (OET) ran in that world already: its run is its verification.

Key: the execution's key, the mode and, for ``camera``, ``[verify]`` and the perturbation. Files:
``verification.json`` (``mode``; ``predicted``: the outcome from the predicted final features; ``perceived``:
the camera's outcome, or None without the camera; ``perturbation``: what was done to the world, or None); with
``camera`` also ``perceived.csv``, ``truth.csv`` and ``last-look.png``.
"""

from __future__ import annotations

import json
import tempfile
from dataclasses import dataclass
from pathlib import Path

from cgda._io import atomic_write
from cgda.demonstrations import DemonstrationSet, load_demonstrations, save_demonstrations
from cgda.execution import is_online
from cgda.report import json_text, plot_goal_comparison
from cgda.runner.cache import Files, folder_files, step_key, write_files
from cgda.runner.config import VerifySection
from cgda.runner.steps.base import SAMPLE_PERIOD, STEPS, Cell, Hooks, Inputs, Job, Parts, Published, Say
from cgda.runner.steps.camera import World, camera_files, perturbation_settings, world_of
from cgda.runner.steps.execute import Executed
from cgda.runner.world import cell_world
from cgda.tasks import Task, get_task

# 2: the robot's sensing knows a turned block and where something in front cuts its view off.
# 3: what the camera saw (seen, perceived_unknown): an outcome it did not see is unknown.
# 4: the hand grasps with its fingers (a grasp that can fail), the whole robot collides, the report shows failures.
# 5: paint: its verification follows the motions of a new prediction (execute's 5).
# 6: the predicted outcome is taken after the prediction's release (a block let go falls), in both modes.
VERSION = 6


@dataclass(frozen=True)
class Verified:
    """A verification: ``document`` (``verification.json``'s object) and, with the camera, its other files."""

    document: dict
    files: Files

    def table(self, name: str) -> DemonstrationSet:
        """The camera's ``perceived`` or ``truth`` features (one demonstration, (n_steps, F)), read as the cache
        reads them."""
        with tempfile.TemporaryDirectory() as scratch:
            write_files(scratch, {f"{name}.csv": self.files[f"{name}.csv"]})
            return load_demonstrations(Path(scratch) / f"{name}.csv")


def verify_job(task: str, seed: int, robot: str, executed: Executed, mode: str, world: World) -> Verified:
    """The outcome predicted from the motion's final features and, with ``camera``, as perceived."""
    kinematic = world.kinematic(task, seed, robot)
    execution = executed.execution
    # After the prediction's own release, where the environment has one (a block let go falls onto what is
    # under it), as the physical verification takes its outcome; else the motion's last predicted sample.
    released = getattr(kinematic, "released", None)
    final = (
        kinematic.rollout(execution.best_trajectory[None])[0][-1]
        if released is None
        else released(execution.best_trajectory)
    )
    outcome = get_task(task).world_outcome(final, final, final, world.values)
    predicted = {key: value for key, value in outcome.items() if not key.startswith(("true_", "predicted_"))}
    if mode != "camera":
        return Verified({"mode": mode, "predicted": predicted, "perceived": None, "perturbation": None}, {})
    if executed.online:
        files = dict(executed.online)
    else:
        sensed = world.sensed(task, seed, robot)
        with sensed:
            verification = sensed.verify(execution.best_trajectory)
            files = dict(camera_files(verification, execution, executed.goal_values, sensed.perturbed, get_task(task)))
    report = json.loads(files.pop("verification.json"))
    return Verified({"mode": mode, "predicted": predicted, **report}, files)


def perturbation_report(cell: Cell, done: dict | None) -> dict | None:
    """``[perturb]`` as it happened: when (fraction of the motion, sample, seconds) and what was done."""
    planned = perturbation_settings(cell.config)
    if planned is None:
        return None
    return {
        "fraction": cell.config.perturb.at,
        "frame": planned["frame"],
        "time_s": planned["frame"] * SAMPLE_PERIOD,
        "happened": done is not None,
        **(done or {}),
    }


class VerifyStep:
    name = "verify"
    version = VERSION
    inputs = ("generalize", "execute")

    def key(self, cell: Cell, inputs: Inputs) -> str:
        camera = cell.verify == "camera"
        settings: VerifySection = cell.config.verify
        return step_key(
            "verify",
            VERSION,
            execution=inputs.key("execute"),
            mode=cell.verify,
            settings=settings.model_dump() if camera else None,
            **({"perturbation": perturbation_settings(cell.config)} if camera else {}),
            **({"world": values} if (values := cell_world(cell.config)) is not None else {}),
        )

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        robot = cell.config.execute.robot
        return Job(verify_job, (cell.task, cell.seed, robot, inputs.result("execute"), cell.verify, world_of(cell)))

    def store(self, result: Verified) -> Files:
        return {**result.files, "verification.json": json_text(result.document).encode()}

    def load(self, folder: Path) -> Verified:
        files = {name: content for name, content in folder_files(folder).items() if name != "step.json"}
        return Verified(json.loads(files.pop("verification.json")), files)

    def publish(self, result: Verified, where: Published) -> None:
        """With the camera: ``perceived/`` (the features it perceived), ``last-look.png`` and
        ``goal-vs-executed.png`` (the goal against the motion's features: predicted, true and perceived)."""
        if result.document["perceived"] is None:
            return
        goal, executed = where.inputs.result("generalize"), where.inputs.result("execute")
        perceived_all = result.table("perceived")
        task = where.cell.task
        save_demonstrations(perceived_all, where.out / "perceived", file_format="csv", metadata={"task": task})
        perceived = perceived_all[0].select_features(goal.feature_names).values
        true = result.table("truth")[0].select_features(goal.feature_names).values
        execution = executed.execution
        # OET's own features are those it perceived; FTE's and IET's, the kinematic prediction they planned in.
        curves = {} if is_online(execution.strategy) else {"predicted (kinematics)": execution.best_features}
        perturbation = perturbation_report(where.cell, result.document["perturbation"])
        marks = (
            {f"{perturbation['kind']} (perturbation)": perturbation["frame"] / (len(perceived) - 1)}
            if perturbation is not None and perturbation["happened"]
            else {}
        )
        curves = {**curves, "simulated truth": true, "perceived (camera)": perceived}
        figure = plot_goal_comparison(goal.feature_names, executed.goal_values, curves, marks=marks)
        atomic_write(where.out / "goal-vs-executed.png", figure)
        atomic_write(where.out / "last-look.png", result.files["last-look.png"])

    def summary(self, cell: Cell, result: Verified, say: Say) -> None:
        """Nothing: the outcome is in the run's report."""

    def record(self, result: Verified, inputs: Inputs, task: Task) -> dict:
        """``outcome`` (predicted; perceived, or None without the camera) and ``success`` by the task's
        criterion, judged on what the camera perceived where it looked (false where it did not see the outcome),
        else on the prediction."""
        document = result.document
        judged = document["perceived"] if document["perceived"] is not None else document["predicted"]
        return {
            "outcome": {"predicted": document["predicted"], "perceived": document["perceived"]},
            "success": judged_success(task, judged),
        }


def seen_report(perceived: dict) -> dict:
    """What the camera saw of a run, for the report: ``seen`` (the fraction of frames that saw each object) and
    ``perceived_unknown`` (why the outcome was not seen, or None)."""
    return {"seen": perceived["seen"], "perceived_unknown": perceived["perceived_unknown"]}


def judged_success(task: Task, outcome: dict) -> bool:
    """Success by the task's criterion; never for an outcome the camera did not see (``perceived_unknown``: why)."""
    return outcome.get("perceived_unknown") is None and bool(task.success(outcome))


STEPS.register("verify")(VerifyStep())
