"""An example step of one's own, in one file: ``smoothness`` reads the execution and scores its motion by its
largest joint acceleration [rad/s^2] (second differences of the motion (n_steps, J), sampled every 40 ms).
Import it (``--plugin smoothness_step``) and every cell runs it after ``execute``: stored in the cache under
its key, published as ``smoothness.json`` in a run folder, and its peak and joint in each line of a sweep's
``results.jsonl``."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from cgda._io import atomic_write
from cgda.report import json_text
from cgda.runner.cache import Files, step_key
from cgda.runner.steps import SAMPLE_PERIOD, STEPS, Cell, Executed, Hooks, Job, Parts, Say
from cgda.runner.steps.base import Inputs, Published
from cgda.tasks import Task


@dataclass(frozen=True)
class Smoothness:
    """The motion's largest joint acceleration [rad/s^2], and at which joint."""

    peak: float
    joint: int


def smoothness(executed: Executed) -> Smoothness:
    """The largest |second difference| / dt^2 over the motion's samples and joints."""
    acceleration = np.abs(np.diff(executed.execution.best_trajectory, n=2, axis=0)) / SAMPLE_PERIOD**2
    sample, joint = np.unravel_index(int(np.argmax(acceleration)), acceleration.shape)
    return Smoothness(float(acceleration[sample, joint]), int(joint))


class SmoothnessStep:
    name = "smoothness"
    version = 1
    inputs = ("execute",)

    def key(self, cell: Cell, inputs: Inputs) -> str:
        # A function of the execution alone: its key is the execution's (no setting of the cell matters).
        return step_key(self.name, self.version, execution=inputs.key("execute"))

    def work(self, cell: Cell, inputs: Inputs, hooks: Hooks) -> Job | Parts:
        return Job(smoothness, (inputs.result("execute"),))

    def store(self, result: Smoothness) -> Files:
        return {"smoothness.json": json_text({"peak": result.peak, "joint": result.joint}).encode()}

    def load(self, folder: Path) -> Smoothness:
        document = json.loads((folder / "smoothness.json").read_text())
        return Smoothness(document["peak"], document["joint"])

    def publish(self, result: Smoothness, where: Published) -> None:
        atomic_write(where.out / "smoothness.json", self.store(result)["smoothness.json"])

    def summary(self, cell: Cell, result: Smoothness, say: Say) -> None:
        say.line(f"smoothness: peak joint acceleration {result.peak:.3g} rad/s^2 (joint {result.joint})")

    def record(self, result: Smoothness, inputs: Inputs, task: Task) -> dict:
        return {"smoothness": {"peak": result.peak, "joint": result.joint}}


STEPS.register("smoothness")(SmoothnessStep())
