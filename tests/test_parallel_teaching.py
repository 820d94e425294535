"""`cgda run` teaches its demonstrations in parallel: each one is recorded in a world of its own, so it is the
same recorded alone, among the others, or in another process (a small set at a low resolution); the engine's
options are checked before anything is written."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.demonstrations import demonstration_text
from cgda.runner.engines import LocalEngine
from cgda.runner.steps import teach_demonstration, teach_on, teach_step

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
# Seed 4's demonstrations: when they shared one world, where the earlier ones left the blocks moved the second and
# the third by up to 3.2 and 4.9 mm in this small set (11 mm in the paper's 10 at 96 x 72).
TASK, SEED = "block-moving", 4
SETTINGS = {"demos": 3, "incorrect": 1, "width": 64, "height": 48, "robot": "talos"}


@pytest.fixture(scope="module")
def taught_here():
    """The set taught one demonstration after the other in this process: {relative path: bytes}."""
    return teach_step(TASK, SEED, SETTINGS)


@pytest.mark.slow
def test_a_demonstration_recorded_alone_equals_it_among_the_others(taught_here):
    alone = teach_demonstration(TASK, SEED, SETTINGS, 2)
    assert alone.demonstration.name == "demo-03"
    assert demonstration_text(alone.demonstration, "lab").encode() == taught_here["demo-03.csv"]
    assert demonstration_text(alone.truth, "csv").encode() == taught_here["truth/demo-03.csv"]


@pytest.mark.slow
def test_teaching_on_two_workers_gives_the_files_of_one_process(taught_here, capsys):
    with LocalEngine(2) as engine:
        parallel = teach_on(engine, TASK, SEED, SETTINGS, progress=True)
    assert parallel == taught_here
    assert "3/3 demonstrations recorded (2 local workers)" in capsys.readouterr().err


def test_bad_engine_options_of_cgda_run_are_one_line_before_anything_is_written(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run"
    experiment = str(EXPERIMENTS / "block_moving.toml")
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    for options, expected in ((["--engine", "ray"], 'Ray is not installed; install the extra: pip install -e ".[ray]"'),
                              (["--workers", "0"], "--workers must be at least 1, not 0"),
                              (["--address", "10.0.0.1:6379"], "--address is for --engine ray")):
        assert main(["run", experiment, "--out", str(out), *options]) == 2
        assert capsys.readouterr().err == f"cgda run: error: {expected}\n"
        assert not out.exists()
