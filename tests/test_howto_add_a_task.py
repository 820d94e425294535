"""The worked example of docs/howto/add-a-task.md runs as the page gives it: its files, written out, make a task
that keeps the task contract (tests/test_tasks.py's checks) without being registered."""

from __future__ import annotations

import importlib
import re
import sys
from pathlib import Path

import numpy as np
import pytest

from cgda.demonstrations import load_demonstrations
from cgda.execution import Environment
from cgda.tasks import Task

PAGE = Path(__file__).resolve().parents[1] / "docs" / "howto" / "add-a-task.md"
FILE = re.compile(r"^### `(my_tasks/lift/[a-z_]+\.py)`\n\n```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)


def example_files() -> dict[str, str]:
    """The page's files of the example package, by their path."""
    return dict(FILE.findall(PAGE.read_text(encoding="utf-8")))


@pytest.fixture
def lift(tmp_path, monkeypatch):
    """The example's task, imported from the page's files written into ``tmp_path``."""
    for path, text in example_files().items():
        (tmp_path / path).parent.mkdir(parents=True, exist_ok=True)
        (tmp_path / path).write_text(text, encoding="utf-8")
    (tmp_path / "my_tasks" / "__init__.py").write_text("", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    try:
        yield importlib.import_module("my_tasks.lift").Lift()
    finally:
        for name in [name for name in sys.modules if name == "my_tasks" or name.startswith("my_tasks.")]:
            del sys.modules[name]


def test_the_page_gives_every_file_of_the_package_it_lists():
    names = {Path(path).name for path in example_files()}
    assert names == {
        "__init__.py",
        "scene.py",
        "teacher.py",
        "perception.py",
        "features.py",
        "prediction.py",
        "world.py",
        "task.py",
    }


def test_the_example_describes_its_features_limits_and_success(lift):
    assert isinstance(lift, Task) and lift.name == "lift"
    assert set(lift.physical_limits) == set(lift.feature_names) == set(lift.units)
    assert all(lo < hi for lo, hi in lift.physical_limits.values())
    assert lift.success_criterion and "\n" not in lift.success_criterion


def test_the_example_predicts_the_held_cube_where_it_starts_and_lifted(lift):
    kinematic, _ = lift.environments(seed=0, width=160, height=120)
    assert isinstance(kinematic, Environment)
    still = np.repeat(kinematic.start[None], 4, axis=0)
    predicted = kinematic.rollout(still[None])[0]
    assert predicted.shape == (4, 3)
    start = kinematic.setup.held_start
    np.testing.assert_allclose(predicted[0], start, atol=1e-5)
    # The table stops a cube pushed down into it.
    pushed = lift.kinematic_features(kinematic.setup.scene, start[None] - [0.0, 0.0, 0.1])
    assert pushed[0, 2] == pytest.approx(kinematic.setup.scene.rest[2])


@pytest.mark.slow
def test_the_example_teaches_and_verifies_under_physics(lift, tmp_path):
    taught = load_demonstrations(lift.teach(demos=2, incorrect=1, seed=0, out=tmp_path / "taught", progress=False))
    lifted = {demonstration.name: demonstration.values[-1, 2] - demonstration.values[0, 2] for demonstration in taught}
    incorrect = {item["name"] for item in taught.metadata["demonstrations"] if item["incorrect"]}
    for name, rise in lifted.items():
        assert (rise < 0.01) if name in incorrect else (0.07 < rise < 0.13), (name, rise)
    kinematic, sensed = lift.environments(seed=0, width=160, height=120)
    still = np.repeat(kinematic.start[None], 6, axis=0)
    with sensed:
        verification = sensed.verify(still)
    np.testing.assert_allclose(verification.perceived[-1], kinematic.setup.held_start, atol=0.005)
    assert not lift.success(verification.outcome) and abs(verification.outcome["true_lift_m"]) < 0.005
