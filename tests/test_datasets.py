"""The data that ship with cgda: found by name, named by experiments as dataset:..., listed by `cgda datasets`,
and carried by a built wheel with the experiments and every module."""

from __future__ import annotations

import importlib.metadata
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

import cgda
from cgda import datasets
from cgda.cli import main
from cgda.errors import InputError, SettingsError
from cgda.runner.config import load_config

ROOT = Path(__file__).resolve().parents[1]


def test_the_lab_recordings_are_all_there():
    icra2018 = datasets.path("icra2018")
    for action in ("iron", "paint"):
        for sensor in ("jr3", "paintSquaresOnScreen", "teo/rightArm", "teo/leftArm"):
            names = {file.name for file in (icra2018 / action / sensor).glob("reduced-data-*.csv")}
            assert names == {f"reduced-data-{k}.csv" for k in range(1, 5)}, (action, sensor)
    saved = {file.name for file in (icra2018 / "paint" / "jr3").glob("*.txt")}
    assert saved == {"NONE.txt", "MINMAX.txt", "STANDARDIZED.txt", "WHOLE-EXPERIMENT.txt"}
    outputs = datasets.path("xgnitive-generalization")
    assert {file.name for file in outputs.glob("*-centers.txt")} == {
        "jr3-centers.txt",
        "percentage-painted-centers.txt",
        "rightArm-centers.txt",
    }


def test_every_dataset_has_its_readme_and_its_notice():
    notice = (datasets.HERE / "NOTICE.md").read_text(encoding="utf-8")
    assert "LGPL-2.1" in notice and "roboticslab-uc3m/xgnitive" in notice
    assert "GNU LESSER GENERAL PUBLIC LICENSE" in (datasets.HERE / "LGPL-2.1.txt").read_text(encoding="utf-8")
    for name, dataset in datasets.DATASETS.items():
        assert (dataset.folder / "README.md").is_file(), name
        assert f"`{name}/`" in notice, name
        assert dataset.licence == "LGPL-2.1" and "roboticslab-uc3m/xgnitive" in dataset.source


def test_path_names_a_file_or_folder_inside_a_dataset():
    assert datasets.path("icra2018/paint/jr3") == datasets.path("icra2018") / "paint" / "jr3"
    assert datasets.path("icra2018/paint/jr3/NONE.txt").is_file()
    with pytest.raises(SettingsError, match=r"unknown dataset 'icra2019' \(valid: icra2018, xgnitive-generalization\)"):
        datasets.path("icra2019/paint")
    with pytest.raises(SettingsError, match="'icra2018/paint/nose': no such file or folder in the dataset icra2018"):
        datasets.path("icra2018/paint/nose")


def test_resolve_reads_the_scheme_and_leaves_other_paths_relative(tmp_path):
    shipped = datasets.resolve("dataset:icra2018/paint/paintSquaresOnScreen", tmp_path)
    assert shipped == datasets.path("icra2018/paint/paintSquaresOnScreen")
    assert datasets.resolve("recorded/demos", tmp_path) == tmp_path / "recorded" / "demos"
    assert datasets.resolve("~/demos", tmp_path) == Path.home() / "demos"


def test_paint_from_lab_finds_the_recordings_from_any_folder(tmp_path):
    # A copy of the experiment far from the repository: its dataset: name does not depend on where it lies.
    copy = tmp_path / "elsewhere" / "paint_from_lab.toml"
    copy.parent.mkdir()
    shutil.copy(ROOT / "experiments" / "paint_from_lab.toml", copy)
    config = load_config(copy)
    assert Path(config["demonstrations"]["from"]) == datasets.path("icra2018/paint/paintSquaresOnScreen")


def test_an_unknown_dataset_in_a_config_names_the_key(tmp_path):
    config = tmp_path / "lab.toml"
    config.write_text('[demonstrations]\nfrom = "dataset:icra2018/paint/nose"\n')
    with pytest.raises(InputError, match=r"\[demonstrations\] from: 'dataset:icra2018/paint/nose': no such file"):
        load_config(config)


def test_cgda_datasets_lists_what_ships_and_prints_a_path(capsys):
    assert main(["datasets"]) == 0
    listing = capsys.readouterr().out
    for name, dataset in datasets.DATASETS.items():
        assert f"{name}: {dataset.description}" in listing
        assert f"{len(dataset.files())} files, {dataset.size() / 1e3:.0f} kB, in {dataset.folder}" in listing
    assert "icra2018" in listing and "source: https://github.com/roboticslab-uc3m/xgnitive" in listing
    assert (
        "block_moving, block_moving_perturbed, block_moving_randomized, iron, iron_from_lab, iron_oet, iron_perturbed, "
        "iron_perturbed_lowered, "
        "paint, paint_from_lab" in listing
    )
    assert main(["datasets", "icra2018/iron/jr3"]) == 0
    assert capsys.readouterr().out == f"{datasets.path('icra2018/iron/jr3')}\n"
    assert main(["datasets", "iron"]) == 2
    assert "cgda datasets: error: unknown dataset 'iron'" in capsys.readouterr().err


def test_a_shipped_experiment_by_its_name(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert datasets.experiment_file(Path("block_moving")) == datasets.EXPERIMENTS / "block_moving.toml"
    assert load_config(datasets.experiment_file(Path("block_moving")))["experiment"]["name"] == "block-moving"
    mine = tmp_path / "block_moving"
    mine.write_text('[experiment]\nname = "mine"\n')
    assert datasets.experiment_file(Path("block_moving")) == Path("block_moving")  # a file given wins
    with pytest.raises(InputError, match="experiments/paint.toml: no such file; 'paint' names the one that ships"):
        datasets.experiment_file(Path("experiments/paint.toml"))
    with pytest.raises(InputError, match=r"painting: no such file, nor the name of one that ships with cgda \(block"):
        datasets.experiment_file(Path("painting"))


def test_the_shipped_experiments_are_the_repositorys():
    assert sorted(datasets.EXPERIMENTS.glob("*.toml")) != []
    assert datasets.experiment_names() == sorted(file.stem for file in (ROOT / "experiments").glob("*.toml"))


def test_the_version_is_the_installed_metadata(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["--version"])
    assert exit_.value.code == 0
    assert capsys.readouterr().out == f"cgda {cgda.__version__}\n"
    assert importlib.metadata.version("cgda") == cgda.__version__


@pytest.mark.slow
def test_the_wheel_carries_the_data_the_experiments_and_every_module(tmp_path):
    subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--quiet", "--no-deps", "-w", tmp_path, ROOT],
        check=True,
        capture_output=True,
    )
    (wheel,) = tmp_path.glob("cgda-*.whl")
    assert wheel.name.startswith(f"cgda-{cgda.__version__}-")
    inside = set(zipfile.ZipFile(wheel).namelist())
    tracked = subprocess.run(
        ["git", "ls-files", "cgda", "robots", "experiments"], cwd=ROOT, capture_output=True, text=True, check=True
    ).stdout.split()
    expected = {name.replace("experiments/", "cgda/experiments/", 1) for name in tracked if name != "cgda/experiments"}
    assert expected - inside == set()
    assert not [name for name in inside if "__pycache__" in name or name.endswith(".pyc")]
