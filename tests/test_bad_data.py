"""Data that cannot be right is refused with one line (exit 2), data that is right but odd is read."""

from __future__ import annotations

import io
import json
import os
import zipfile

import numpy as np
import pytest

from cgda.cli import main
from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations, save_archive, save_demonstrations
from cgda.errors import InputError


def ramps(n_demos=4, scale=1.0):
    t = np.linspace(0, 1, 20)
    return DemonstrationSet(
        tuple(
            Demonstration(
                f"demo-{r + 1}",
                t,
                scale * np.column_stack([t * (1 + r / 10), np.cos(t) + r / 7, t * t]),
                ("a", "b", "c"),
            )
            for r in range(n_demos)
        )
    )


def select(argv, capsys):
    try:
        status = main(["select", *map(str, argv)])
    except SystemExit as exit_info:
        status = exit_info.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


def refused(argv, capsys, fragment):
    status, out, error = select(argv, capsys)
    assert status == 2 and error.count("\n") == 1 and fragment in error, error
    assert error.startswith("cgda select: error: ") and out == ""


CSV = "time,a,b\n0,1,2\n1,2,3\n"


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("time,a,a\n0,1,2\n1,2,3\n", "demo-1.csv:1: column 'a' appears twice"),
        ("time,Time,a\n0,1,2\n1,2,3\n", "demo-1.csv:1: the header has 2 'time' columns"),
        ("id,time,id,a\n0,0,1,2\n1,1,2,3\n", "the header has 2 'id' columns"),
        ("time,a,b\n0,1,2\n1,2+1j,3\n", "demo-1.csv:3: column 1: not a number: '2+1j'"),
        ("time\n0\n1\n", "demo-1.csv: no feature columns"),
    ],
)
def test_bad_headers_and_cells(tmp_path, capsys, text, fragment):
    (tmp_path / "demo-1.csv").write_text(text)
    (tmp_path / "demo-2.csv").write_text(CSV)
    refused([tmp_path, "--json", "-"], capsys, fragment)


def test_duplicate_feature_names_in_the_metadata(tmp_path, capsys):
    save_demonstrations(ramps(), tmp_path, file_format="lab")
    (tmp_path / "demonstrations.json").write_text(json.dumps({"features": ["a", "b", "a"]}))
    refused([tmp_path], capsys, "demonstrations.json: feature name 'a' appears twice")


def test_two_files_of_one_demonstration(tmp_path, capsys):
    save_demonstrations(ramps(), tmp_path, file_format="csv")
    save_demonstrations(ramps(1), tmp_path / "npz", file_format="npz")
    os.rename(tmp_path / "npz" / "demo-1.npz", tmp_path / "demo-1.npz")
    refused([tmp_path], capsys, "demo-1.npz: a second demonstration named 'demo-1' (also demo-1.csv)")


def test_duplicate_names_in_an_archive(tmp_path, capsys):
    path = save_archive(ramps(), tmp_path / "set.npz")
    with np.load(path) as archive:
        arrays = dict(archive)
    arrays["names"] = np.array(["demo-1", "demo-2", "demo-1", "demo-4"])
    np.savez(path, **arrays)
    refused([path], capsys, "set.npz: demonstration name 'demo-1' appears twice")
    arrays["names"], arrays["feature_names"] = np.array(["w", "x", "y", "z"]), np.array(["a", "a", "c"])
    np.savez(path, **arrays)
    refused([path], capsys, "set.npz: feature name 'a' appears twice")


def test_complex_boolean_and_text_arrays_are_refused(tmp_path, capsys):
    t = np.linspace(0, 1, 5)
    for values, kind in (
        (np.ones((5, 2)) * (1 + 2j), "complex128"),
        (np.ones((5, 2), bool), "bool"),
        (np.full((5, 2), "1.0"), "<U3"),
    ):
        np.savez(tmp_path / "demo-1.npz", times=t, values=values, feature_names=np.array(["a", "b"]))
        refused([tmp_path / "demo-1.npz"], capsys, f"demo-1.npz: 'values' holds {kind} values, not real numbers")


@pytest.mark.parametrize("cut", [10, 100, 0.5, -20])
def test_truncated_archives(tmp_path, capsys, cut):
    path = save_archive(ramps(), tmp_path / "set.npz")
    data = path.read_bytes()
    path.write_bytes(data[: int(cut * len(data)) if isinstance(cut, float) else cut])
    refused([path], capsys, "set.npz: not a readable .npz archive")


def test_an_archive_with_a_bad_member(tmp_path, capsys):
    path = save_archive(ramps(), tmp_path / "set.npz")
    buffer = io.BytesIO()
    with zipfile.ZipFile(path) as source, zipfile.ZipFile(buffer, "w") as target:
        for item in source.infolist():
            target.writestr(item, source.read(item)[:40] if item.filename == "values_1.npy" else source.read(item))
    path.write_bytes(buffer.getvalue())
    refused([path], capsys, "set.npz: not a readable .npz archive")


def test_archive_metadata_that_is_not_json(tmp_path, capsys):
    path = save_archive(ramps(), tmp_path / "set.npz")
    with np.load(path) as archive:
        arrays = dict(archive)
    arrays["metadata"] = np.array("{not json")
    np.savez(path, **arrays)
    refused([path], capsys, "set.npz: 'metadata' is not a JSON text")


def test_huge_values_never_reach_the_json_as_nan(tmp_path, capsys):
    save_demonstrations(ramps(scale=1e308), tmp_path, file_format="csv")
    refused([tmp_path, "--json", "-"], capsys, "selection overflowed")
    # Large but summable values are selected as the same data in ordinary units would be.
    save_demonstrations(ramps(scale=1e200), tmp_path / "large", file_format="csv")
    save_demonstrations(ramps(), tmp_path / "plain", file_format="csv")
    reports = []
    for folder in ("large", "plain"):
        status, out, _ = select([tmp_path / folder, "--json", "-"], capsys)
        assert status == 0
        reports.append(json.loads(out, parse_constant=lambda name: pytest.fail(f"{name} in the JSON")))
    for kind in ("demonstrations", "features"):
        assert reports[0][kind]["discarded"] == reports[1][kind]["discarded"]
        assert np.allclose(reports[0][kind]["zscores"], reports[1][kind]["zscores"])


def test_a_selection_that_discards_everything_is_refused(tmp_path, capsys):
    # DBSCAN (eps 1.5 after scaling) finds no cluster in two points of an MDS embedding: both are noise.
    save_demonstrations(ramps(2), tmp_path / "in", file_format="csv")
    out = tmp_path / "out"
    refused(
        [
            tmp_path / "in",
            "--filter",
            "dbscan",
            "--mapping",
            "mds",
            "--no-feature-selection",
            "--out",
            out,
            "--json",
            tmp_path / "s.json",
        ],
        capsys,
        "discarded every one of the 2 demonstrations",
    )
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in"]


def test_a_byte_order_mark_is_accepted(tmp_path, capsys):
    for k in (1, 2, 3):
        (tmp_path / f"demo-{k}.csv").write_bytes(b"\xef\xbb\xbf" + f"time,a,b\n0,1,{k}\n1,2,{k * k}\n2,2,1\n".encode())
    assert load_demonstrations(tmp_path).feature_names == ("a", "b")
    status, out, _ = select([tmp_path, "--json", "-"], capsys)
    assert status == 0 and json.loads(out)["features"]["names"] == ["a", "b"]


@pytest.mark.parametrize(
    "make, fragment",
    [
        (
            lambda folder: (folder / "demo-9.csv").symlink_to(folder / "gone.csv"),
            "demo-9.csv: a link that leads nowhere",
        ),
        (
            lambda folder: (folder / "demo-9.csv").symlink_to(folder / "demo-9.csv"),
            "demo-9.csv: a link that leads nowhere",
        ),
        (lambda folder: os.mkfifo(folder / "demo-9.csv"), "demo-9.csv: not a regular file or folder"),
        (lambda folder: (folder / "demo-9.csv").mkdir(), "demo-9.csv: not a regular file or folder"),
    ],
)
def test_links_to_nothing_and_non_files_are_named_not_skipped(tmp_path, capsys, make, fragment):
    save_demonstrations(ramps(), tmp_path, file_format="csv")
    make(tmp_path)
    refused([tmp_path], capsys, fragment)


def test_a_fifo_as_the_input(tmp_path, capsys):
    os.mkfifo(tmp_path / "demos.csv")
    refused([tmp_path / "demos.csv"], capsys, "demos.csv: not a regular file or folder")


def test_limits_that_are_not_numbers(tmp_path, capsys):
    save_demonstrations(ramps(), tmp_path / "in", file_format="csv")
    limits = tmp_path / "limits.json"
    limits.write_text(json.dumps({"a": "xy", "b": [0, 1], "c": [0, 1]}))
    refused(
        [tmp_path / "in", "--normalization", "physical", "--limits", limits],
        capsys,
        "limits of 'a' must be two finite numbers",
    )


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--alpha", "-1"], "--alpha: -1.0 is too small (valid: a finite number > 0)"),
        (["--alpha", "nan"], "--alpha: nan is not a finite number"),
        (["--band", "-2"], "--band: -2 is too small"),
        (["--time-column", "-1"], "must be >= 0"),
    ],
)
def test_bad_select_options(tmp_path, capsys, argv, fragment):
    save_demonstrations(ramps(), tmp_path, file_format="csv")
    refused([tmp_path, *argv], capsys, fragment)


def test_the_data_classes_refuse_repeated_names():
    t = np.linspace(0, 1, 3)
    with pytest.raises(ValueError, match="feature names repeat"):
        Demonstration("d", t, np.zeros((3, 2)), ("a", "a"))
    one = Demonstration("d", t, np.zeros((3, 1)), ("a",))
    with pytest.raises(ValueError, match="demonstration names repeat"):
        DemonstrationSet((one, one))


def test_errors_name_the_file(tmp_path):
    with pytest.raises(InputError, match="no such file or folder"):
        load_demonstrations(tmp_path / "absent")


def test_huge_distances_embed_without_overflow(tmp_path, capsys):
    """Found by tests/test_malformed_input.py: MDS squared distances of 1e300 into infinity."""
    (tmp_path / "demo-0.csv").write_text("0 0.0 0.0 0.0\n1 0.1 0.0 1e+300\n")
    for k in (1, 2):
        (tmp_path / f"demo-{k}.csv").write_text("0 0.0 1.0 2.0\n1 0.5 1.5 2.5\n2 1.0 1.25 2.0\n")
    status, out, error = select([tmp_path, "--mapping", "mds", "--no-feature-selection", "--json", "-"], capsys)
    assert status == 0, error
    assert json.loads(out)["demonstrations"]["discarded"] == ["demo-0"]
