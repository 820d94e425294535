"""`cgda run`: the whole loop, teach -> select -> generalize -> execute -> verify, on the DMF paper's experiment."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.runner.config import config_text, load_config, override

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def small(config: dict, width: int = 320, height: int = 240) -> dict:
    """The same experiment seen through a 320 x 240 camera (half the pixels to render, same geometry)."""
    for section in ("teach", "verify"):
        config = override(config, section, "width", width)
        config = override(config, section, "height", height)
    return config


def test_bad_config_is_one_line_and_exit_2(tmp_path, capsys):
    path = tmp_path / "c.toml"
    path.write_text('[execute]\nstrategy = "fte"\nbudget = 3\n')
    assert main(["run", str(path), "--out", str(tmp_path / "out")]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and "[execute] unknown key 'budget'" in error
    assert not (tmp_path / "out").exists()


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(5))
def test_block_moving_ends_with_green_on_red(tmp_path, seed, capsys):
    config = small(load_config(EXPERIMENTS / "block_moving.toml"))
    path = tmp_path / "block_moving.toml"
    path.write_text(config_text(config))
    out = tmp_path / "run"
    assert main(["run", str(path), "--seed", str(seed), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    taught = json.loads((out / "demonstrations" / "demonstrations.json").read_text())
    incorrect = sorted(d["name"] for d in taught["demonstrations"] if d["incorrect"])
    assert sorted(report["selection"]["demonstrations"]["discarded"]) == incorrect
    assert sorted(report["selection"]["features"]["discarded"]) == ["x1-x2", "x2", "y1-y2", "y2"]
    execution = report["execution"]
    assert execution["green_on_red_error_m"] < 0.02, execution
    assert execution["evaluations"] <= config["execute"]["max_evaluations"]
    assert load_config(out / "config.toml")["experiment"]["seed"] == seed
    for name in (
        "goal.json",
        "motion.csv",
        "selection.json",
        "trajectories-red.png",
        "trajectories-green.png",
        "zscores-demonstrations.png",
        "zscores-features.png",
        "goal-vs-executed.png",
        "fitness.png",
    ):
        assert (out / name).stat().st_size > 0, name


@pytest.mark.slow
def test_resume_reuses_the_teaching_and_finds_the_same_motion(tmp_path):
    config = override(small(load_config(EXPERIMENTS / "block_moving.toml")), "execute", "max_evaluations", 480)
    path = tmp_path / "block_moving.toml"
    path.write_text(config_text(config))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    first = json.loads((out / "report.json").read_text())
    taught = (out / "demonstrations" / "demo-01.csv").stat().st_mtime_ns
    assert main(["run", str(path), "--out", str(out), "--quiet", "--resume"]) == 0
    again = json.loads((out / "report.json").read_text())
    assert (out / "demonstrations" / "demo-01.csv").stat().st_mtime_ns == taught
    assert again["execution"]["best_fitness"] == first["execution"]["best_fitness"]
    assert again["execution"]["evaluations"] == first["execution"]["evaluations"]
    assert again["timing"]["teach"] < 1.0
