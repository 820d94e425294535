"""A task of one's own, installed through the ``cgda.tasks`` entry-point group, runs through every command.

The task is docs/howto/add-a-task.md's ``lift``: its files are written out of the page into a folder, beside a
distribution's metadata (``lift_tasks-1.0.dist-info/entry_points.txt``) that declares it in the group, as
``pip install`` would; the folder is put on the import path of this process and of the workers. Nothing in
cgda names the task or its keys: its ``[world]`` (table height, cube size and mass) is its own schema's, and a
sweep ranks it by its own outcome number (``lift_m``, higher is better).
"""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.errors import InputError
from cgda.runner.config import load_config
from cgda.tasks import TASKS
from tests.test_howto_add_a_task import example_files

EXPERIMENT = """
[experiment]
name = "lift"
seed = 0

[teach]
task = "lift"
demos = 2
incorrect = 0
width = 64
height = 48

[select]
normalization = "none"
reduction = "none"
feature_selection = false

[generalize]
method = "lab"
n_intervals = 8

[execute]
strategy = "fte"
n_waypoints = 2
steps_per_segment = 10
population = 8
max_evaluations = 160

[verify]
width = 64
height = 48

[world]
mass = 0.2
"""


@pytest.fixture
def installed(tmp_path, monkeypatch):
    """The page's ``lift`` package and an installed distribution's entry point naming it, on the import path."""
    site = tmp_path / "site"
    for path, text in example_files().items():
        (site / path).parent.mkdir(parents=True, exist_ok=True)
        (site / path).write_text(text, encoding="utf-8")
    (site / "my_tasks" / "__init__.py").write_text("", encoding="utf-8")
    info = site / "lift_tasks-1.0.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: lift-tasks\nVersion: 1.0\n", encoding="utf-8")
    (info / "entry_points.txt").write_text("[cgda.tasks]\nlift = my_tasks.lift:Lift\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(site))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join(filter(None, [str(site), os.environ.get("PYTHONPATH")])))
    TASKS._points = None  # the group as installed now
    try:
        yield tmp_path
    finally:
        TASKS._points = None
        TASKS._members.pop("lift", None)
        for name in [name for name in sys.modules if name == "my_tasks" or name.startswith("my_tasks.")]:
            del sys.modules[name]


def test_the_installed_task_declares_its_world_and_refuses_other_keys(installed):
    assert "lift" in TASKS and TASKS.choose("lift").world_schema is not None
    experiment = installed / "lift.toml"
    experiment.write_text(EXPERIMENT + "\n[world.randomize]\ntable_top = [-0.13, -0.11]\n", encoding="utf-8")
    config = load_config(experiment)
    assert config["world"]["mass"] == 0.2 and config["world"]["randomize"] == {"table_top": [-0.13, -0.11]}
    for bad, said in (
        ("friction = 0.5", "[world] unknown key 'friction' (valid: randomize, table_top, size, mass)"),
        ("mass = -1.0", "[world] mass: -1.0 is too small (valid: a mass > 0 and <= 5 [kg])"),
        ('mass = "heavy"', "[world] mass: 'heavy' is not a number (valid: a mass > 0 and <= 5 [kg])"),
        (
            "[world.randomize]\nmass = [0.1]",
            "[world.randomize] mass: [0.1] is not a range (valid: [lo, hi], two finite numbers, lo <= hi)",
        ),
        (
            "[world.randomize]\nmass = [0.1, 9.0]",
            "[world.randomize] mass: 9.0 is out of the world's range (valid: a mass > 0 and <= 5 [kg])",
        ),
        (
            "[world.randomize]\ncolour = [0.1, 0.2]",
            "[world.randomize] colour: not a number of the task's world (valid: table_top, size, mass)",
        ),
        (
            "[perturb]\ndisplacement = 0.06",
            "[perturb] unknown key 'displacement' (valid: enabled, at; the task has no others)",
        ),
    ):
        experiment.write_text(EXPERIMENT.replace("mass = 0.2", bad), encoding="utf-8")
        with pytest.raises(InputError) as error:
            load_config(experiment)
        assert str(error.value) == f"{experiment}: {said}"


@pytest.mark.slow
def test_the_installed_task_teaches_selects_runs_and_sweeps(installed, capsys):
    experiment = installed / "lift.toml"
    experiment.write_text(EXPERIMENT, encoding="utf-8")
    taught = installed / "taught"
    common = ["--quiet", "--workers", "1"]
    argv = ["teach", "lift", "--demos", "2", "--incorrect", "0", "--width", "64", "--height", "48"]
    assert main([*argv, "--out", str(taught), *common]) == 0
    assert json.loads((taught / "demonstrations.json").read_text())["task"] == "lift"
    assert main(["select", str(taught), "--no-feature-selection", "--json", str(installed / "selection.json")]) == 0
    assert len(json.loads((installed / "selection.json").read_text())["demonstrations"]["kept"]) >= 1

    run = installed / "run"
    assert main(["run", str(experiment), "--out", str(run), *common]) == 0
    report = json.loads((run / "report.json").read_text())
    assert report["world"]["values"] == {"table_top": -0.12, "size": 0.05, "mass": 0.2}
    assert {"lift_m", "true_lift_m", "predicted_lift_m"} <= set(report["execution"])

    sweep = installed / "sweep.toml"
    sweep.write_text(
        'base = "lift.toml"\n\n[sweep]\nseeds = [0]\nverify = "camera"\n\n[sweep.grid]\n"world.mass" = [0.3]\n',
        encoding="utf-8",
    )
    out = installed / "swept"
    assert main(["sweep", str(sweep), "--out", str(out), *common]) == 0
    (record,) = [json.loads(line) for line in (out / "results.jsonl").read_text().splitlines()]
    assert record["error"] is None and record["settings"] == {"world.mass": 0.3}
    assert record["world"]["values"]["mass"] == 0.3
    assert record["score"]["key"] == "lift_m" and record["score"]["better"] == "higher"
    assert record["score"]["value"] == record["outcome"]["perceived"]["lift_m"]
    summary = (out / "summary.md").read_text()
    assert "mean lift_m (higher is better)" in summary and "Success rate over every cell: " in summary
    assert Path(out / "results.csv").exists()
