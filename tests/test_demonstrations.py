"""Reading and writing demonstrations: formats, round trips and one-line errors naming file and line."""

from __future__ import annotations

import json
import os

import numpy as np
import pytest

from cgda._io import atomic_write
from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations, save_archive, save_demonstrations
from cgda.errors import InputError


def sample_set(n_demos=3, n_features=2, seed=0):
    rng = np.random.default_rng(seed)
    demonstrations = []
    for r in range(n_demos):
        n = int(rng.integers(5, 12))
        demonstrations.append(
            Demonstration(
                f"demo-{r + 1:02d}",
                np.sort(rng.uniform(0, 5, n)),
                rng.normal(size=(n, n_features)),
                tuple(f"x{k}" for k in range(n_features)),
            )
        )
    return DemonstrationSet(tuple(demonstrations), {"task": "test"})


@pytest.mark.parametrize("file_format", ["lab", "csv", "npz"])
def test_round_trip_is_exact(tmp_path, file_format):
    original = sample_set()
    save_demonstrations(original, tmp_path, file_format=file_format)
    loaded = load_demonstrations(tmp_path)
    assert loaded.names == original.names and loaded.feature_names == original.feature_names
    assert loaded.file_format == file_format and loaded.metadata["task"] == "test"
    for a, b in zip(original, loaded):
        assert np.array_equal(a.times, b.times) and np.array_equal(a.values, b.values)


def test_archive_round_trip(tmp_path):
    original = sample_set()
    loaded = load_demonstrations(save_archive(original, tmp_path / "set.npz"))
    assert loaded.names == original.names
    assert all(np.array_equal(a.values, b.values) for a, b in zip(original, loaded))


def test_natural_order_and_ignored_files(tmp_path):
    for k in (10, 2, 1):
        (tmp_path / f"demo-{k}.csv").write_text("0 0.0 1.0\n1 0.1 2.0\n")
    (tmp_path / "NONE.txt").write_text("not a demonstration\n")
    assert load_demonstrations(tmp_path).names == ("demo-1", "demo-2", "demo-10")


def test_columns_of_the_2015_layout(tmp_path):
    (tmp_path / "a.csv").write_text("0.0 5 6\n0.5 7 8\n")
    demonstration = load_demonstrations(tmp_path, time_column=0, first_feature_column=1)[0]
    assert demonstration.times.tolist() == [0.0, 0.5] and demonstration.values.tolist() == [[5, 6], [7, 8]]


def test_feature_names_from_the_metadata_json(tmp_path):
    (tmp_path / "a.csv").write_text("0 0.0 1 2\n1 0.1 3 4\n")
    (tmp_path / "demonstrations.json").write_text(json.dumps({"features": ["left", "right"]}))
    assert load_demonstrations(tmp_path).feature_names == ("left", "right")


def test_header_csv(tmp_path):
    (tmp_path / "a.csv").write_text("id,time,force,torque\n0,0.0,1,2\n1,0.1,3,4\n")
    demonstration = load_demonstrations(tmp_path)[0]
    assert demonstration.feature_names == ("force", "torque") and demonstration.times.tolist() == [0.0, 0.1]


def test_the_labs_recordings_load(icra2018):
    demonstrations = load_demonstrations(icra2018 / "paint" / "jr3")
    assert len(demonstrations) == 4 and demonstrations.values[0].shape == (562, 6)


BAD_FILES = {
    "ragged": ("0 0.0 1 2\n1 0.1 3\n", "a.csv:2: ragged row: 3 columns, expected 4"),
    "non-numeric": ("0 0.0 1 2\n1 0.1 x 4\n", "a.csv:2: column 2: not a number: 'x'"),
    "nan": ("0 0.0 1 2\n1 0.1 nan 4\n", "a.csv:2: column 2: not a finite number: 'nan'"),
    "inf": ("0 0.0 1 2\n1 0.1 3 -inf\n", "a.csv:2: column 3: not a finite number: '-inf'"),
    "empty": ("", "a.csv: empty file"),
    "one row": ("0 0.0 1 2\n", "a.csv: 1 data row(s); a demonstration needs at least 2"),
    "backwards": ("0 0.0 1 2\n1 0.2 1 2\n2 0.1 3 4\n", "a.csv:3: time goes backwards (0.1 after 0.2)"),
    "no time column": ("force,torque\n1,2\n3,4\n", "a.csv:1: the header has no 'time' column"),
}


@pytest.mark.parametrize("case", list(BAD_FILES))
def test_bad_files_name_file_and_line(tmp_path, case):
    text, message = BAD_FILES[case]
    (tmp_path / "a.csv").write_text(text)
    with pytest.raises(InputError) as error:
        load_demonstrations(tmp_path)
    assert str(error.value) == f"{tmp_path}/{message}"


def test_feature_counts_that_differ(tmp_path):
    (tmp_path / "a.csv").write_text("0 0.0 1 2\n1 0.1 3 4\n")
    (tmp_path / "b.csv").write_text("0 0.0 1\n1 0.1 3\n")
    with pytest.raises(InputError, match=r"b\.csv: 1 features, but a\.csv has 2"):
        load_demonstrations(tmp_path)


def test_empty_folder_and_missing_path(tmp_path):
    with pytest.raises(InputError, match="no demonstration files"):
        load_demonstrations(tmp_path)
    with pytest.raises(InputError, match="no such file"):
        load_demonstrations(tmp_path / "missing")


def test_npz_with_nan(tmp_path):
    np.savez(
        tmp_path / "a.npz",
        times=np.array([0.0, 1.0]),
        values=np.array([[1.0], [np.nan]]),
        feature_names=np.array(["x"]),
    )
    with pytest.raises(InputError, match=r"a\.npz: row 1: not a finite number"):
        load_demonstrations(tmp_path)


def test_written_files_get_ordinary_permissions(tmp_path):
    path = tmp_path / "a.txt"
    atomic_write(path, "x")
    umask = os.umask(0)
    os.umask(umask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~umask
    assert path.read_text() == "x" and [p.name for p in tmp_path.iterdir()] == ["a.txt"]
