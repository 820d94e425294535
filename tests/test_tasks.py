"""The task registry, and the contract every registered task keeps (a new task is checked once registered)."""

from __future__ import annotations

import re

import numpy as np
import pytest

from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations
from cgda.errors import SettingsError, UnknownChoiceError
from cgda.execution import Environment
from cgda.tasks import Task, get_task, task_names

TASKS = task_names()


def test_the_registry_lists_the_tasks_and_names_the_valid_ones():
    assert {"block-moving", "iron", "paint"} <= set(TASKS)
    with pytest.raises(UnknownChoiceError, match="valid: block-moving, iron, paint"):
        get_task("ironing")


def test_cgda_does_not_import_robots_by_name():
    from pathlib import Path

    package = Path(__file__).resolve().parents[1] / "cgda"
    for source in package.glob("*.py"):
        text = source.read_text(encoding="utf-8")
        assert "import robots" not in text and "from robots" not in text, source.name


@pytest.mark.parametrize("name", TASKS)
def test_a_task_describes_its_features_limits_and_success(name):
    task = get_task(name)
    assert isinstance(task, Task) and task.name == name
    features = task.feature_names
    assert features and len(set(features)) == len(features)
    assert set(task.irrelevant_features) < set(features)
    assert set(task.physical_limits) == set(features)
    assert all(lo < hi for lo, hi in task.physical_limits.values())
    assert task.success_criterion and "\n" not in task.success_criterion


def centroids(feature_names: tuple[str, ...]) -> DemonstrationSet:
    """Two demonstrations of ``feature_names``, 10 samples each; demo-02 taught wrong."""
    times = np.linspace(0.0, 1.0, 10)
    values = [np.full((10, len(feature_names)), float(k)) for k in range(2)]
    metadata = {"demonstrations": [{"name": "demo-01"}, {"name": "demo-02", "incorrect": True}]}
    return DemonstrationSet(
        tuple(Demonstration(f"demo-{k + 1:02d}", times, v, feature_names) for k, v in enumerate(values)), metadata
    )


def test_block_moving_draws_each_blocks_centroid_it_has_the_features_of():
    task = get_task("block-moving")
    assert set(task.figures(centroids(task.feature_names))) == {"trajectories-red.png", "trajectories-green.png"}
    assert set(task.figures(centroids(("x1", "y1", "z1", "distance")))) == {"trajectories-red.png"}
    assert get_task("paint").figures(centroids(get_task("paint").feature_names)) == {}


def test_a_run_writes_a_tasks_figures_only_under_plain_png_names(monkeypatch):
    from cgda.runner.steps import Taught
    from cgda.runner.steps.teach import task_figures

    task = get_task("block-moving")
    taught = Taught(centroids(("x1", "y1", "z1")), {})
    drawn = task_figures("block-moving", taught)
    assert list(drawn) == ["trajectories-red.png"]
    assert (
        drawn["trajectories-red.png"]
        == task.figures(taught.demonstrations, incorrect=["demo-02"])["trajectories-red.png"]
    )
    for name, problem in (("../escape.png", "holds a path separator"), ("report.json", "does not end with .png")):
        monkeypatch.setattr(type(task), "figures", lambda self, demonstrations, incorrect=(), name=name: {name: b""})
        with pytest.raises(SettingsError, match=f"task 'block-moving': the figure name '{re.escape(name)}' {problem}"):
            task_figures("block-moving", taught)


@pytest.mark.slow
@pytest.mark.parametrize("name", TASKS)
def test_a_task_teaches_within_its_limits(tmp_path, name):
    task = get_task(name)
    out = task.teach(demos=2, incorrect=1, seed=0, out=tmp_path, progress=False, width=160, height=120)
    taught = load_demonstrations(out)
    assert taught.feature_names == task.feature_names and len(taught) == 2
    lo, hi = np.array([task.physical_limits[f] for f in task.feature_names]).T
    for demonstration in taught:
        values = demonstration.values
        assert np.all(np.isfinite(values))
        # Perception may err by a few millimetres (or percent) past where the world allows.
        slack = 0.01 * (hi - lo)
        assert np.all(values >= lo - slack) and np.all(values <= hi + slack), demonstration.name


@pytest.mark.slow
@pytest.mark.physics
@pytest.mark.parametrize("name", TASKS)
def test_a_task_verifies_a_motion_physically(name):
    task = get_task(name)
    kinematic, sensed = task.environments(seed=0, width=160, height=120)
    assert isinstance(kinematic, Environment) and isinstance(sensed, Environment)
    still = np.repeat(kinematic.start[None], 6, axis=0)  # keep the start pose for 0.2 s
    predicted = kinematic.rollout(still[None])[0]
    with sensed:
        verification = sensed.verify(still)
    assert verification.perceived.shape == verification.truth.shape == predicted.shape
    # At rest on the start pose the world is where the prediction has it (held objects hang in the hand).
    scale = np.array([hi - lo for lo, hi in (task.physical_limits[f] for f in task.feature_names)])
    assert np.all(np.abs(verification.truth[0] - predicted[0]) <= 0.02 * scale)
    assert isinstance(task.success(verification.outcome), bool)
    physics = verification.physics
    assert physics["time_step"] > 0 and 0.0 < physics["tracking_error_phases"]["motion"]["rad"] < 0.05
    assert physics["settled"] in (True, None)
    # The fingers held the object all along, pressing on it: contacts with forces, from the start on.
    assert physics["contacts"] and all(
        set(contact) == {"bodies", "from_s", "to_s", "max_normal_n"} for contact in physics["contacts"]
    )
    fingers = [c for c in physics["contacts"] if task.held_object in c["bodies"] and "gripper" in str(c["bodies"])]
    assert fingers and min(c["from_s"] for c in fingers) <= 0.01 and max(c["max_normal_n"] for c in fingers) > 0.5
    (grasp,) = physics["grasps"]
    assert grasp["held"] and grasp["dropped_s"] is None and grasp["max_load_n"] > 0.0
