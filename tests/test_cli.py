"""`cgda select`: the JSON contract, the output folder, and one-line errors with exit status 2."""

from __future__ import annotations

import hashlib
import json
import shutil
import subprocess
import sys

import numpy as np
import pytest

from cgda.cli import main
from cgda.demonstrations import Demonstration, DemonstrationSet, load_demonstrations, save_demonstrations


def digest(folder):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in sorted(folder.iterdir())}


@pytest.fixture
def demos(tmp_path):
    rng = np.random.default_rng(0)
    demonstrations = []
    for r in range(6):
        n = int(rng.integers(40, 80))
        t = np.linspace(0, 1, n)
        values = np.column_stack([t, np.cos(t), rng.uniform(-1, 1) + 0 * t]) + rng.normal(0, 0.01, (n, 3))
        if r == 2:
            values[:, :2] += 2.0
        demonstrations.append(Demonstration(f"demo-{r + 1:02d}", t * 4, values, ("a", "b", "c")))
    folder = tmp_path / "demos"
    save_demonstrations(DemonstrationSet(tuple(demonstrations), {"task": "test"}), folder)
    return folder


def test_contract_on_the_labs_recordings(icra2018):
    command = [
        sys.executable,
        "-m",
        "cgda.cli",
        "select",
        str(icra2018 / "paint" / "jr3"),
        "--no-demonstration-selection",
        "--json",
        "-",
    ]
    completed = subprocess.run(command, capture_output=True, text=True, check=True)
    report = json.loads(completed.stdout)
    assert set(report) == {"settings", "features"}
    assert {"normalization": "none", "reduction": "columns", "filter": "zscore", "alpha": 0.5}.items() <= report[
        "settings"
    ].items()
    features = report["features"]
    assert features["names"] == ["f1", "f2", "f3", "f4", "f5", "f6"]
    assert features["discarded"] == ["f3"] and len(features["kept"]) == 5
    assert [round(z, 6) for z in features["zscores"]] == [0.122732, -0.499831, 1.912995, -1.103893, 0.401923, -0.833926]
    assert [round(v, 6) for v in features["scores"]][2] == 47.347618


def test_out_folder(demos, tmp_path, capsys):
    before = digest(demos)
    out = tmp_path / "out"
    assert main(["select", str(demos), "--out", str(out), "--json", str(tmp_path / "s.json")]) == 0
    assert digest(demos) == before
    report = json.loads((out / "selection.json").read_text())
    assert report == json.loads((tmp_path / "s.json").read_text())
    assert report["demonstrations"]["discarded"] == ["demo-03"] and report["features"]["discarded"] == ["c"]
    kept = load_demonstrations(out)
    assert kept.names == tuple(report["demonstrations"]["kept"]) and kept.feature_names == ("a", "b")
    assert (out / "zscores-demonstrations.png").stat().st_size > 1000
    assert (out / "zscores-features.png").read_bytes()[:4] == b"\x89PNG"
    assert "discarded: demo-03" in capsys.readouterr().out


def bad(argv, capsys):
    """Exit status and standard error of a run, whether argparse or the command itself refused it."""
    try:
        status = main(argv)
    except SystemExit as exit_info:
        status = exit_info.code
    return status, capsys.readouterr().err


@pytest.mark.parametrize(
    "text, fragment",
    [
        ("0 0.0 1 2 3\n1 0.1 3\n", "demo-01.csv:2: ragged row"),
        ("0 0.0 1 2 3\n1 0.1 a 2 3\n", "demo-01.csv:2: column 2: not a number"),
        ("0 0.0 1 2 3\n1 0.1 nan 2 3\n", "demo-01.csv:2: column 2: not a finite number"),
        ("", "demo-01.csv: empty file"),
        ("0 0.0 1 2 3\n", "demo-01.csv: 1 data row(s)"),
        ("0 1.0 1 2 3\n1 0.5 1 2 3\n", "demo-01.csv:2: time goes backwards"),
        ("0 0.0 1 2\n1 0.1 1 2\n", "demo-01.csv: 2 features, but"),
    ],
)
def test_bad_input_is_one_line_exit_2_and_nothing_written(demos, tmp_path, capsys, text, fragment):
    (demos / "demo-01.csv").write_text(text)
    before = digest(demos)
    out, report = tmp_path / "out", tmp_path / "s.json"
    status, error = bad(["select", str(demos), "--out", str(out), "--json", str(report)], capsys)
    assert status == 2
    assert error.count("\n") == 1 and fragment in error and error.startswith("cgda select: error: ")
    assert not out.exists() and not report.exists() and digest(demos) == before


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--normalization", "maxmin"], "invalid choice: 'maxmin' (choose from 'none', 'minmax'"),
        (["--reduction", "diagonal"], "invalid choice: 'diagonal'"),
        (["--alpha", "half"], "invalid number value: 'half'"),
        (["--colour", "red"], "unrecognized arguments: --colour red"),
        (["--normalization", "physical"], "needs --limits"),
    ],
)
def test_bad_options(demos, capsys, argv, fragment):
    status, error = bad(["select", str(demos), *argv], capsys)
    assert status == 2 and error.count("\n") == 1 and fragment in error


def test_physical_limits_file(demos, tmp_path, capsys):
    limits = tmp_path / "limits.json"
    limits.write_text(json.dumps({"a": [0, 4], "b": [-1, 4], "c": [1, -1]}))
    status, error = bad(["select", str(demos), "--normalization", "physical", "--limits", str(limits)], capsys)
    assert status == 2 and "limits of 'c': hi -1 <= lo 1" in error
    limits.write_text(json.dumps({"a": [0, 4], "b": [-1, 4], "c": [-1, 1]}))
    assert main(["select", str(demos), "--normalization", "physical", "--limits", str(limits)]) == 0


def test_out_over_the_input_is_refused(demos, capsys):
    before = digest(demos)
    status, error = bad(["select", str(demos), "--out", str(demos)], capsys)
    assert status == 2 and "is the input folder" in error and digest(demos) == before


def test_constant_feature_is_kept_without_nan(demos, tmp_path, capsys):
    copy = tmp_path / "constant"
    shutil.copytree(demos, copy)
    for path in copy.glob("*.csv"):
        rows = [line.split() for line in path.read_text().splitlines()]
        path.write_text("".join(" ".join(row[:4] + ["7.0"]) + "\n" for row in rows))
    assert main(["select", str(copy), "--normalization", "minmax", "--json", "-"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert all(np.isfinite(report["features"]["zscores"]))
