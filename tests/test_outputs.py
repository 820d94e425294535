"""Outputs never destroy: devices, FIFOs and links are written through, inputs are never written to, output
folders are replaced whole, interrupted work never looks complete, and every way out is one line."""

from __future__ import annotations

import hashlib
import json
import os
import signal
import stat
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from cgda import _io
from cgda._io import OUTPUT_MARK, assembled_folder, atomic_write
from cgda.cli import main
from cgda.demonstrations import Demonstration, DemonstrationSet, save_demonstrations
from cgda.runner.config import config_text, load_config, override

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


def tree(folder: Path) -> dict:
    """Every file under ``folder`` (hidden ones too) and its bytes' digest; links as links."""
    found = {}
    for path in sorted(folder.rglob("*")):
        key = str(path.relative_to(folder))
        if path.is_symlink():
            found[key] = "-> " + os.readlink(path)
        elif path.is_file():
            found[key] = hashlib.sha256(path.read_bytes()).hexdigest()
    return found


@pytest.fixture
def demos(tmp_path):
    rng = np.random.default_rng(1)
    demonstrations = []
    for r in range(5):
        t = np.linspace(0, 1, 30)
        values = np.column_stack([t, np.sin(t), 0 * t + rng.uniform()]) + rng.normal(0, 0.01, (30, 3))
        if r == 3:
            values[:, :2] += 3.0
        demonstrations.append(Demonstration(f"demo-{r + 1:02d}", t, values, ("a", "b", "c")))
    folder = tmp_path / "demos"
    save_demonstrations(DemonstrationSet(tuple(demonstrations)), folder)
    return folder


def run(argv, capsys):
    try:
        status = main([str(a) for a in argv])
    except SystemExit as exit_info:
        status = exit_info.code
    captured = capsys.readouterr()
    return status, captured.out, captured.err


# ------------------------------------------------------------------------------ targets written through


def test_a_device_node_survives_json_pointed_at_it(demos, tmp_path, capsys):
    node = tmp_path / "null"
    try:
        os.mknod(node, stat.S_IFCHR | 0o666, os.makedev(1, 3))  # a null device of our own, never /dev/null
    except PermissionError:
        pytest.skip("making a device node needs root")
    status, _, error = run(["select", demos, "--json", node], capsys)
    assert status == 0, error
    assert stat.S_ISCHR(node.lstat().st_mode) and node.lstat().st_rdev == os.makedev(1, 3)
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_a_fifo_is_written_into(demos, tmp_path, capsys):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)
    received = []
    reader = threading.Thread(target=lambda: received.append(fifo.read_bytes()), daemon=True)
    reader.start()
    # A FIFO nobody reads is refused (it would block): start the command once the reader waits in its open.
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline and not _waits_on(f"self/task/{reader.native_id}", fifo):
        time.sleep(0.01)
    status, _, error = run(["select", demos, "--json", fifo], capsys)
    reader.join(timeout=30)
    assert status == 0, error
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and received, "the FIFO was replaced, its reader never served"
    assert json.loads(received[0])["demonstrations"]["discarded"]


def test_a_link_stays_a_link_and_its_file_is_replaced(demos, tmp_path, capsys):
    real = tmp_path / "real.json"
    real.write_text("old")
    real.chmod(0o640)
    link = tmp_path / "link.json"
    link.symlink_to(real)
    assert run(["select", demos, "--json", link], capsys)[0] == 0
    assert link.is_symlink() and os.readlink(link) == str(real)
    assert json.loads(real.read_text())["features"] and stat.S_IMODE(real.stat().st_mode) == 0o640


def test_a_link_to_standard_output_is_written_through(demos, tmp_path):
    link = tmp_path / "stdout"
    link.symlink_to("/proc/self/fd/1")  # as /dev/stdout is, but ours to lose
    completed = subprocess.run(
        [sys.executable, "-m", "cgda.cli", "select", str(demos), "--json", str(link)], capture_output=True, text=True
    )
    assert completed.returncode == 0, completed.stderr
    assert link.is_symlink() and json.loads(completed.stdout[: completed.stdout.rindex("}") + 1])


# ----------------------------------------------------------------------------------- inputs never written


@pytest.mark.parametrize(
    "option, where",
    [
        ("--json", "demos/demo-01.csv"),
        ("--json", "demos/selection.json"),
        ("--json", "link/x.json"),
        ("--out", "demos"),
        ("--out", "demos/selected"),
        ("--out", "."),
        ("--out", "link"),
        ("--json", "limits.json"),
    ],
)
def test_an_output_inside_or_over_an_input_is_refused(demos, tmp_path, capsys, option, where):
    (tmp_path / "link").symlink_to(demos)
    limits = tmp_path / "limits.json"
    limits.write_text(json.dumps({"a": [0, 5], "b": [-1, 5], "c": [0, 1]}))
    before = tree(tmp_path)
    status, out, error = run(
        ["select", demos, "--normalization", "physical", "--limits", limits, option, tmp_path / where], capsys
    )
    assert status == 2 and error.count("\n") == 1 and "which is never written to" in error, error
    assert tree(tmp_path) == before and out == ""


def test_a_single_file_input_protects_its_folder(demos, tmp_path, capsys):
    before = tree(demos)
    status, _, error = run(
        ["select", demos / "demo-01.csv", "--no-demonstration-selection", "--json", demos / "demo-02.csv"], capsys
    )
    assert status == 2 and "is inside the input folder" in error and tree(demos) == before


def test_generalize_and_recognize_never_write_into_their_inputs(demos, tmp_path, capsys):
    before = tree(demos)
    status, _, error = run(["generalize", demos, "--out", demos / "goal.csv"], capsys)
    assert status == 2 and "--out" in error and "is inside the input folder" in error
    status, _, error = run(
        ["recognize", demos / "demo-01.csv", "--action", f"a={demos}", "--json", demos / "r.json"], capsys
    )
    assert status == 2 and "--json" in error and "is inside the query folder" in error and tree(demos) == before
    assert run(["generalize", demos, "--out", tmp_path / "goal.csv"], capsys)[0] == 0


def test_a_run_folder_inside_its_recorded_demonstrations_is_refused(demos, tmp_path, capsys):
    config = tmp_path / "from.toml"
    config.write_text(f'[demonstrations]\nfrom = "{demos}"\n')
    before = tree(tmp_path)
    status, _, error = run(["run", config, "--out", demos / "run", "--quiet"], capsys)
    assert status == 2 and "is inside the recorded demonstrations" in error and tree(tmp_path) == before


def test_a_run_folder_holding_its_config_is_refused_unless_resumed(tmp_path, capsys):
    out = tmp_path / "run"
    out.mkdir()
    config = out / "config.toml"
    config.write_text(config_text(load_config(EXPERIMENTS / "paint.toml")))
    before = tree(tmp_path)
    status, _, error = run(["run", config, "--out", out, "--quiet"], capsys)
    assert status == 2 and "holds the config" in error and tree(tmp_path) == before


# -------------------------------------------------------------------------- output folders replaced whole


def test_out_keeps_no_stale_files_of_an_earlier_selection(demos, tmp_path, capsys):
    out = tmp_path / "selected"
    assert run(["select", demos, "--no-demonstration-selection", "--out", out], capsys)[0] == 0
    assert (out / "demo-04.csv").exists()
    assert run(["select", demos, "--out", out], capsys)[0] == 0
    names = {p.name for p in out.iterdir()}
    assert names == {
        OUTPUT_MARK,
        "demo-01.csv",
        "demo-02.csv",
        "demo-03.csv",
        "demo-05.csv",
        "demonstrations.json",
        "selection.json",
        "zscores-demonstrations.png",
        "zscores-features.png",
    }
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".")] == []


def test_out_into_a_folder_cgda_did_not_write_is_refused(demos, tmp_path, capsys):
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    status, _, error = run(["select", demos, "--out", mine], capsys)
    assert status == 2 and "holds files that cgda did not write" in error
    assert tree(mine) == {"thesis.tex": hashlib.sha256(b"precious").hexdigest()}
    assert run(["select", demos, "--out", tmp_path / "empty"], capsys)[0] == 0


def test_an_interrupted_selection_leaves_the_earlier_one_whole(demos, tmp_path, capsys, monkeypatch):
    out = tmp_path / "selected"
    assert run(["select", demos, "--out", out], capsys)[0] == 0
    before = tree(out)

    def interrupted(result, folder):
        (Path(folder) / "demo-01.csv").write_text("half")
        raise KeyboardInterrupt

    monkeypatch.setattr("cgda.report.write_selection", interrupted)
    status, _, error = run(["select", demos, "--no-feature-selection", "--out", out], capsys)
    assert status == 130 and error == "cgda select: interrupted\n"
    assert tree(out) == before and sorted(p.name for p in tmp_path.iterdir()) == ["demos", "selected"]


def test_an_interrupted_run_never_leaves_the_earlier_report_beside_its_files(tmp_path, capsys, monkeypatch):
    config = override(load_config(EXPERIMENTS / "paint.toml"), "teach", "demos", 3)
    path = tmp_path / "paint.toml"
    path.write_text(config_text(config))
    out = tmp_path / "run"
    with assembled_folder(out) as folder:  # an earlier, complete run
        (folder / "report.json").write_text("{}")
        (folder / "motion.csv").write_text("time\n")
    before = tree(out)

    def interrupted(engine, function, *args):  # Ctrl-C while the workers record the demonstrations
        raise KeyboardInterrupt

    monkeypatch.setattr("cgda.runner.engines.LocalEngine.submit", interrupted)
    status, _, error = run(["run", path, "--out", out, "--quiet"], capsys)
    assert status == 130 and error == "cgda run: interrupted\n"
    assert tree(out) == before  # the earlier run, untouched: no new file beside its report
    partial = tmp_path / ".run.partial"
    assert (partial / "config.toml").exists() and not (partial / "report.json").exists()
    # A fresh run removes that partial folder first; a refused one writes nothing at all.
    bad = tmp_path / "bad.toml"
    bad.write_text("[execute]\nsigma0 = -1.0\n")
    assert run(["run", bad, "--out", out, "--quiet"], capsys)[0] == 2 and partial.exists()


def test_a_build_killed_between_its_renames_gets_the_earlier_result_back(tmp_path):
    out = tmp_path / "selected"
    with assembled_folder(out) as folder:
        (folder / "selection.json").write_text("{}")
    os.rename(out, tmp_path / ".selected.old")  # as if killed right after the first rename
    with assembled_folder(out) as folder:
        assert out.is_dir() and (out / "selection.json").exists()
        (folder / "selection.json").write_text('{"new": 1}')
    assert json.loads((out / "selection.json").read_text()) == {"new": 1}
    assert sorted(p.name for p in tmp_path.iterdir()) == ["selected"]


def test_resume_refuses_a_taught_folder_made_with_other_settings(tmp_path, capsys):
    config = load_config(EXPERIMENTS / "block_moving.toml")
    path = tmp_path / "block.toml"
    path.write_text(config_text(config))
    out = tmp_path / "run"
    with assembled_folder(out) as folder:
        taught = {
            "task": "block-moving",
            "seed": 0,
            "camera": {"width": 640, "height": 480},
            "demonstrations": [{"name": f"demo-{k}", "incorrect": k < 2} for k in range(8)],
        }
        (folder / "demonstrations").mkdir()
        (folder / "demonstrations" / "demonstrations.json").write_text(json.dumps(taught))
    before = tree(tmp_path)
    status, _, error = run(["run", path, "--out", out, "--resume", "--quiet"], capsys)
    assert status == 2 and error.count("\n") == 1
    assert "[teach] differs from the demonstrations taught" in error and "demos 10 (taught: 8)" in error
    assert tree(tmp_path) == before


# ----------------------------------------------------------------------------------- temporary files


def test_temporaries_of_killed_writers_are_removed_live_ones_kept(tmp_path):
    target = tmp_path / "s.json"
    dead = subprocess.run(
        [sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True
    ).stdout.strip()
    stale = tmp_path / f".s.json.{dead}.abc123.part"
    live = tmp_path / f".s.json.{os.getppid()}.def456.part"
    stale.write_text("half")
    live.write_text("being written")
    atomic_write(target, "{}")
    assert target.read_text() == "{}" and not stale.exists() and live.exists()


def test_an_interrupted_write_leaves_no_temporary_and_stays_an_interruption(tmp_path, monkeypatch):
    def interrupted(source, target):
        os.unlink(source)  # even when the temporary has gone, the clean-up is quiet
        raise KeyboardInterrupt

    monkeypatch.setattr(_io.os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        atomic_write(tmp_path / "s.json", "{}")
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------------- one line each


def test_unwritable_outputs_are_one_line(demos, tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("")
    status, _, error = run(["select", demos, "--json", blocker / "s.json"], capsys)
    assert status == 2 and error.count("\n") == 1 and "lies under a file that is not a folder" in error
    (tmp_path / "folder").mkdir()
    status, _, error = run(["select", demos, "--json", tmp_path / "folder"], capsys)
    assert status == 2 and error.count("\n") == 1 and "is a folder" in error
    status, _, error = run(["select", demos, "--out", blocker], capsys)
    assert status == 2 and "exists and is not a folder" in error


@pytest.mark.parametrize(
    "signum, status, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")]
)
def test_signals_end_with_one_line(demos, tmp_path, signum, status, word):
    fifo = tmp_path / "pipe"
    os.mkfifo(fifo)  # nobody writes it: the command waits there, reading its limits, until the signal comes
    # A shell that starts the tests in the background ignores SIGINT for them, and children inherit that: give
    # the command the default disposition, as a terminal would.
    process = subprocess.Popen(
        [sys.executable, "-m", "cgda.cli", "select", str(demos), "--normalization", "physical", "--limits", str(fifo)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and not _waits_on(process.pid, fifo):
        time.sleep(0.05)
    process.send_signal(signum)
    _, error = process.communicate(timeout=60)
    assert process.returncode == status and error == f"cgda select: {word}\n"
    assert stat.S_ISFIFO(fifo.lstat().st_mode) and sorted(p.name for p in tmp_path.iterdir()) == ["demos", "pipe"]


def _waits_on(pid: int | str, fifo: Path) -> bool:
    """Whether the process (or ``self/task/TID``, a thread) is blocked opening a FIFO that has no partner yet
    (the kernel's wait for a partner)."""
    try:
        return Path(f"/proc/{pid}/wchan").read_text() == "wait_for_partner"
    except OSError:
        return False
