"""Each step as a command: `cgda generalize`, `cgda recognize`, and experiments on recorded demonstrations."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from cgda import datasets
from cgda.cli import main
from cgda.demonstrations import Demonstration, DemonstrationSet, save_demonstrations
from cgda.errors import InputError
from cgda.generalization import generalize
from cgda.recognition import dmf_library, recognize
from cgda.runner.config import config_text, load_config, override
from cgda.runner.goal_files import load_goal
from robots.tasks.block_moving.actions import ACTIONS, ActionTeacher
from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features
from robots.tasks.block_moving.scene import BlockScene

LAB_OUTPUTS = datasets.path("xgnitive-generalization")
EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def test_generalize_lab_compatible_writes_the_labs_centres(icra2018, tmp_path, capsys):
    out = tmp_path / "goal.csv"
    assert (
        main(
            [
                "generalize",
                str(icra2018 / "paint" / "paintSquaresOnScreen"),
                "--lab-compatible",
                "--interval-seconds",
                "10",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    goal = load_goal(out)
    assert out.read_text().splitlines()[0] == "time,f1"
    np.testing.assert_array_equal(goal.times, np.linspace(0.0, 1.0, 13))
    expected = np.loadtxt(LAB_OUTPUTS / "percentage-painted-centers.txt")
    assert [f"{v:f}" for v in goal.values[:, 0]] == [f"{v:f}" for v in expected]
    assert "13 points" in capsys.readouterr().out


def test_generalize_picks_and_orders_features(icra2018, tmp_path):
    out = tmp_path / "goal.json"
    assert (
        main(
            [
                "generalize",
                str(icra2018 / "iron" / "jr3"),
                "--lab-compatible",
                "--interval-seconds",
                "3",
                "--features",
                "f3,f1,f2",
                "--out",
                str(out),
            ]
        )
        == 0
    )
    goal = load_goal(out)
    assert goal.feature_names == ("f3", "f1", "f2")
    expected = np.loadtxt(LAB_OUTPUTS / "jr3-centers.txt")[:, [2, 0, 1]]
    np.testing.assert_allclose(goal.values, expected, atol=5e-7)


@pytest.mark.parametrize(
    ("argv", "fragment"),
    [
        (["--features", "f9"], "unknown feature 'f9'"),
        (["--method", "dba", "--lab-compatible"], "are for --method lab"),
        (["--method", "dba", "--demonstrated-ends"], "are for --method lab"),
        (["--lab-compatible", "--demonstrated-ends"], "choose one"),
        (["--intervals", "3", "--interval-seconds", "2"], "not allowed with argument"),
        (["--intervals", "500"], "holds no sample"),
    ],
)
def test_generalize_bad_options_are_one_line_and_nothing_written(tmp_path, capsys, argv, fragment):
    folder = tmp_path / "demos"
    save_demonstrations(
        DemonstrationSet(
            tuple(
                Demonstration(
                    f"d{k}", np.linspace(0, 2, 30), np.random.default_rng(k).normal(size=(30, 2)), ("f1", "f2")
                )
                for k in range(3)
            )
        ),
        folder,
    )
    out = tmp_path / "goal.csv"
    with pytest.raises(SystemExit) if "not allowed" in fragment else _no_raise() as exit_info:
        status = main(["generalize", str(folder), *argv, "--out", str(out)])
    status = exit_info.value.code if "not allowed" in fragment else status
    assert status == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and fragment in error
    assert not out.exists()


class _no_raise:
    def __enter__(self):
        return self

    def __exit__(self, *exc):
        return False


# ---------------------------------------------------------------------------------------------- recognition


def _true(teacher: ActionTeacher, action: str, seed: int) -> Demonstration:
    """The features of the simulator's true block positions (no rendering)."""
    motion = teacher.demonstrate(action, np.random.default_rng([ACTIONS.index(action), seed]))
    return Demonstration(
        f"{action}-{seed}", motion.times, block_features(motion.paths["red"], motion.paths["green"]), BLOCK_FEATURES
    )


def _misrecognized(teacher: ActionTeacher, libraries: int, queries: int) -> tuple[float, float, int]:
    """Misrecognition rates over all 13 features (the lab's) and over each action's DMF features."""
    wrong_all = wrong_dmf = total = 0
    for library_index in range(libraries):
        taught = {
            action: DemonstrationSet(tuple(_true(teacher, action, 10 * library_index + k) for k in range(3)))
            for action in ACTIONS
        }
        every = {action: generalize(d, "lab", n_intervals=10) for action, d in taught.items()}
        kept = dmf_library(taught, n_intervals=10)
        for action in ACTIONS:
            for q in range(queries):
                query = _true(teacher, action, 1000 + queries * library_index + q)
                wrong_all += recognize(query, every).action != action
                wrong_dmf += recognize(query, kept).action != action
                total += 1
    return wrong_all / total, wrong_dmf / total, total


def test_dmf_features_cut_misrecognition_with_starts_from_all_round():
    teacher = ActionTeacher(BlockScene(), sides=(-np.pi, np.pi))
    before, after, total = _misrecognized(teacher, libraries=3, queries=20)
    print(f"misrecognized over {total} queries: all 13 features {before:.1%}, DMF's features per action {after:.1%}")
    assert total >= 60
    assert before > 0.3 and after < 0.05


def test_recognize_command_with_folders_and_goal_files(tmp_path, capsys):
    teacher = ActionTeacher(BlockScene())
    actions = []
    for action in ACTIONS:
        folder = tmp_path / action
        save_demonstrations(
            DemonstrationSet(tuple(_true(teacher, action, s) for s in range(3))),
            folder,
            metadata={"features": list(BLOCK_FEATURES)},
        )
        actions.append(f"{action}={folder}")
    # One action as a goal file: the same goal cgda generalize would write.
    goal = tmp_path / "onto.json"
    assert main(["generalize", str(tmp_path / ACTIONS[0]), "--intervals", "10", "--out", str(goal)]) == 0
    actions[0] = f"{ACTIONS[0]}={goal}"
    queries = tmp_path / "queries"
    save_demonstrations(
        DemonstrationSet(tuple(_true(teacher, action, 100) for action in ACTIONS)),
        queries,
        metadata={"features": list(BLOCK_FEATURES)},
    )
    capsys.readouterr()
    report = tmp_path / "recognition.json"
    argv = ["recognize", str(queries), "--intervals", "10", "--json", str(report)]
    for action in actions:
        argv += ["--action", action]
    assert main(argv) == 0
    lines = capsys.readouterr().out.splitlines()
    document = json.loads(report.read_text())
    # The folder's files in natural order: beside, onto, pushed.
    assert [(q["name"], q["action"]) for q in document["queries"]] == sorted((f"{a}-100", a) for a in ACTIONS)
    assert len(lines) == 3 and lines[0].startswith("green-beside-red-100: green-beside-red (")
    features = document["actions"][ACTIONS[0]]["features"]
    assert 0 < len(features) < 13 and all(a["features"] == features for a in document["actions"].values())


def test_recognize_bad_action_is_one_line(tmp_path, capsys):
    assert main(["recognize", str(tmp_path), "--action", "nothing"]) == 2
    assert "expected NAME=PATH" in capsys.readouterr().err


# ---------------------------------------------------------------------------------------------- from recordings


def test_demonstrations_from_is_relative_to_the_config(tmp_path):
    (tmp_path / "configs").mkdir()
    (tmp_path / "recorded").mkdir()
    path = tmp_path / "configs" / "c.toml"
    path.write_text('[demonstrations]\nfrom = "../recorded"\nfeature_names = ["painted"]\n')
    config = load_config(path)
    assert config["demonstrations"]["from"] == str((tmp_path / "recorded").resolve())
    saved = tmp_path / "saved.toml"
    saved.write_text(config_text(config))
    assert load_config(saved)["demonstrations"] == config["demonstrations"]
    path.write_text('[demonstrations]\nfeature_names = "painted"\n')
    with pytest.raises(InputError, match=r"\[demonstrations\] feature_names"):
        load_config(path)


@pytest.mark.slow
def test_paint_from_the_labs_recordings(icra2018, tmp_path):
    config = load_config(EXPERIMENTS / "paint_from_lab.toml")
    # The experiment as it ships: its dataset: name is the shipped recordings, from any folder.
    assert config["demonstrations"]["from"] == str(icra2018 / "paint" / "paintSquaresOnScreen")
    for key, value in (("width", 160), ("height", 120)):
        config = override(config, "verify", key, value)
    path = tmp_path / "paint_from_lab.toml"
    path.write_text(config_text(config))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    report = json.loads((out / "report.json").read_text())
    assert not (out / "demonstrations").exists()
    assert report["selection"]["demonstrations"]["names"] == [f"reduced-data-{k}" for k in range(1, 5)]
    goal = load_goal(out / "goal.json")
    # DMF keeps recordings 1 and 3; the goal starts at 0 % and ends at 100 %, as each of them does.
    assert goal.feature_names == ("painted",) and goal.details["demonstrated_ends"]
    assert goal.source_demonstrations == ("reduced-data-1", "reduced-data-3")
    assert (goal.n_points, goal.values[0, 0], goal.values[-1, 0]) == (11, 0.0, 100.0)
    execution = report["execution"]
    assert execution["evaluations"] < 1000
    # The whole wall, as the simulated brush painted it and as the camera sees it.
    assert execution["true_final_painted_percent"] == execution["final_painted_percent"] == 100.0
