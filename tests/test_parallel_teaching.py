"""`cgda teach`, `cgda run` and `cgda sweep` teach their demonstrations in parallel: each one is recorded in a
world of its own, so it is the same recorded alone, among the others, or in another process (a small set at a
low resolution); a sweep's taught set is one job per demonstration on its workers; the engine's options are
checked before anything is written."""

from __future__ import annotations

import sys
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import pytest

from cgda._io import OUTPUT_MARK
from cgda.cli import main
from cgda.demonstrations import demonstration_text
from cgda.errors import CGDAError
from cgda.runner.cache import Cache, folder_files
from cgda.runner.config import TeachSection, load_config, override
from cgda.runner.engines import Engine, LocalEngine, run_job
from cgda.runner.pipeline import Pipeline, run_parts
from cgda.runner.steps import Cell
from cgda.runner.steps import teach as teach_step
from cgda.runner.steps.teach import teach_demonstration, teach_parts
from cgda.tasks import get_task

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"
# Seed 4's demonstrations: when they shared one world, where the earlier ones left the blocks moved the second and
# the third by up to 3.2 and 4.9 mm in this small set (11 mm in the paper's 10 at 96 x 72).
TASK, SEED = "block-moving", 4
SETTINGS = {"demos": 3, "incorrect": 1, "width": 64, "height": 48, "robot": "talos"}
SECTION = TeachSection(task=TASK, **SETTINGS)


@pytest.fixture(scope="module")
def taught_here(tmp_path_factory):
    """The set taught by the task itself, one demonstration after the other in this process:
    {relative path: bytes}."""
    out = tmp_path_factory.mktemp("taught") / "taught"
    get_task(TASK).teach(seed=SEED, out=out, progress=False, **SETTINGS)
    return folder_files(out)


@pytest.mark.slow
def test_a_demonstration_recorded_alone_equals_it_among_the_others(taught_here):
    alone = teach_demonstration(TASK, SEED, SECTION, 2)
    assert alone.demonstration.name == "demo-03"
    assert demonstration_text(alone.demonstration, "lab").encode() == taught_here["demo-03.csv"]
    assert demonstration_text(alone.truth, "csv").encode() == taught_here["truth/demo-03.csv"]


@pytest.mark.slow
def test_teaching_on_two_workers_gives_the_files_of_one_process(taught_here, capsys):
    with LocalEngine(2) as engine:
        parallel = run_parts(teach_parts(TASK, SEED, SECTION), engine, progress=True).files
    assert parallel == taught_here
    assert "3/3 demonstrations recorded (2 local workers)" in capsys.readouterr().err


@pytest.mark.slow
def test_cgda_teach_on_two_workers_writes_the_files_of_one_process(taught_here, tmp_path, capsys):
    out = tmp_path / "taught"
    assert (
        main(
            [
                "teach",
                TASK,
                "--seed",
                str(SEED),
                "--demos",
                "3",
                "--incorrect",
                "1",
                "--width",
                "64",
                "--height",
                "48",
                "--workers",
                "2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    written = folder_files(out)
    assert written.pop(OUTPUT_MARK) and written == taught_here  # the files, and the mark of a folder cgda made
    assert "3/3 demonstrations recorded (2 local workers)" in capsys.readouterr().err


@pytest.mark.parametrize("command", ["run", "teach"])
def test_bad_engine_options_are_one_line_before_anything_is_written(command, tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    source = [str(EXPERIMENTS / "block_moving.toml")] if command == "run" else [TASK]
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    for options, expected in (
        (["--engine", "ray"], 'Ray is not installed; install the extra: pip install -e ".[ray]"'),
        (["--workers", "0"], "--workers must be at least 1, not 0"),
        (["--address", "10.0.0.1:6379"], "--address is for --engine ray"),
    ):
        assert main([command, *source, "--out", str(out), *options]) == 2
        assert capsys.readouterr().err == f"cgda {command}: error: {expected}\n"
        assert not out.exists()


class Threads(Engine):
    """Jobs on threads of this process, each job's function recorded (by name) as it is sent."""

    name = "threads"

    def __init__(self, workers: int):
        super().__init__(workers)
        self.sent: list[str] = []
        self._pool = ThreadPoolExecutor(workers)

    def submit(self, function, *args) -> Future:
        self.sent.append(function.__name__)
        return self._pool.submit(run_job, (), (), function, args)

    def close(self, abandon: bool = False) -> None:
        self._pool.shutdown(wait=not abandon, cancel_futures=True)


def small_cell() -> Cell:
    config = load_config(EXPERIMENTS / "block_moving.toml")
    for key, value in {**SETTINGS, "seed": SEED}.items():
        config = override(config, "experiment" if key == "seed" else "teach", key, value)
    for key, value in (("population", 8), ("max_evaluations", 160)):
        config = override(config, "execute", key, value)
    return Cell(config)


@pytest.mark.slow
def test_a_sweep_teaches_one_job_per_demonstration_to_the_same_files(taught_here, tmp_path):
    cache, finished = Cache(tmp_path / "cache"), []
    with Threads(2) as engine:
        pipeline = Pipeline(cache, engine)
        pipeline.run([small_cell()], finished.append)
    assert [done.error for done in finished] == [None]
    assert engine.sent[:3] == ["teach_demonstration"] * 3 and "teach_demonstration" not in engine.sent[3:]
    assert pipeline.computed["teach"] == 1
    stored = cache.files("teach", finished[0].keys["teach"])
    assert {name: content for name, content in stored.items() if name != "step.json"} == taught_here


def test_a_demonstration_that_fails_fails_its_taught_set_and_nothing_is_stored(tmp_path, monkeypatch):
    def camera_broke(task, seed, settings, index):
        if index == 1:
            raise CGDAError("the camera broke")
        return "recorded"  # never combined: the set fails as a whole

    monkeypatch.setattr(teach_step, "teach_demonstration", camera_broke)
    cache, finished = Cache(tmp_path / "cache"), []
    with Threads(1) as engine:
        pipeline = Pipeline(cache, engine)
        pipeline.run([small_cell()], finished.append)
    assert [done.error for done in finished] == ["teach: demo-02: the camera broke"]
    assert engine.sent == ["camera_broke", "camera_broke"]  # the third is not sent once the set failed
    assert pipeline.computed["teach"] == 0 and not cache.has("teach", teach_step.teach_key(small_cell()))
