"""Issue 23, the cases of trust: a checkpoint cannot run code (7), a plugin's Ctrl-C inside a stage (8), strict
numbers (10) and no process left behind after SIGKILL (11); through the real `cgda` command where one is
involved (the helpers of tests/test_hostile_inputs.py)."""

from __future__ import annotations

import io
import json
import math
import os
import pickle
import signal
import subprocess
import sys
import time
import uuid
from pathlib import Path

import numpy as np
import pytest
from test_hostile_inputs import CGDA, cgda, demonstration_set, refused, sweep_over_recordings, tree

from cgda.demonstrations import load_demonstrations, save_demonstrations
from cgda.errors import CGDAError, InputError
from cgda.runner.checkpoint import FileCheckpoint, checkpoint_bytes, read_checkpoint
from cgda.runner.engines import LocalEngine
from cgda.runner.pipeline import run_parts
from cgda.runner.steps import Parts


@pytest.fixture
def scratch(tmp_path):
    """The scratch folder of tests/test_hostile_inputs.py: ``work``, holding a set of demonstrations ``demos``."""
    work = tmp_path / "work"
    save_demonstrations(demonstration_set(), work / "demos", file_format="csv")
    return work


class Payload:
    """What a planted pickle would run on loading: it makes the file ``marker``."""

    def __init__(self, marker: Path):
        self.marker = marker

    def __reduce__(self):
        return (open, (str(self.marker), "w"))


def _planted(folder: Path) -> dict[str, bytes]:
    """Files a hostile folder could hold in a checkpoint's place, each of which must run nothing."""
    marker = folder / "RAN"
    payload = pickle.dumps({"format": "cgda-execution-checkpoint-3", "state": Payload(marker)})
    in_archive = io.BytesIO()
    np.savez(in_archive, content=np.array([Payload(marker)], dtype=object))
    json_in_archive = io.BytesIO()
    np.savez(json_in_archive, content=np.array('{"state": {"$array": "a0"}}'))
    return {
        "pickle": payload,
        "object array": in_archive.getvalue(),
        "dangling reference": json_in_archive.getvalue(),
        "text": b"not a checkpoint",
        "empty": b"",
    }


# ---------------------------------------------------------------------------------------------- case 7


def test_case_7_a_checkpoint_is_data_and_reads_back_as_it_was(tmp_path):
    content = {
        "format": "f",
        "state": {
            "n": 3,
            "x": -0.1,
            "inf": float("inf"),
            "none": None,
            "flag": True,
            "poses": [np.arange(3.0), np.eye(2)],
            "pair": (1, "a"),
            "by_pair": {("red", "table"): 0.25},
            "$odd": 1,
            "blob": b"\x00\x01",
            "count": np.int64(7),
        },
    }
    path = tmp_path / "c.npz"
    path.write_bytes(checkpoint_bytes(content))
    again = read_checkpoint(path)
    assert again["state"]["by_pair"] == {("red", "table"): 0.25} and again["state"]["pair"] == (1, "a")
    assert again["state"]["blob"] == b"\x00\x01" and again["state"]["count"] == 7 and again["state"]["inf"] == np.inf
    np.testing.assert_array_equal(again["state"]["poses"][1], np.eye(2))
    assert {key: value for key, value in again["state"].items() if key not in ("poses", "by_pair")} == {
        key: value for key, value in content["state"].items() if key not in ("poses", "by_pair")
    }
    with pytest.raises(TypeError, match="data only, not Payload"):
        checkpoint_bytes({"state": Payload(tmp_path / "RAN")})


@pytest.mark.parametrize(
    "kind, fragment",
    [
        ("pickle", "not a readable .npz archive"),
        ("object array", "content.npy: its header declares more than the member holds"),  # an object dtype
        ("dangling reference", "not an execution checkpoint of this version \\('a0'\\)"),
        ("text", "not a readable .npz archive"),
        ("empty", "not a readable .npz archive"),
    ],
)
def test_case_7_a_planted_checkpoint_is_refused_and_runs_nothing(tmp_path, kind, fragment):
    path = tmp_path / "checkpoint.npz"
    path.write_bytes(_planted(tmp_path)[kind])
    with pytest.raises(InputError, match=f"checkpoint.npz: {fragment}") as refusal:
        FileCheckpoint(path, resume=True)
    assert "\n" not in str(refusal.value)
    assert not (tmp_path / "RAN").exists()


def _resumable_run(scratch: Path) -> Path:
    """A run folder ``run`` left by an interrupted `cgda run` (its partial folder), with exp.toml to resume."""
    sweep_over_recordings(scratch)
    partial = scratch / ".run.partial"
    partial.mkdir()
    (partial / ".cgda-output").write_text("assembled by cgda, which replaces this folder whole\n")
    return partial


@pytest.mark.parametrize(
    "name, kind, fragment",
    [
        ("checkpoint.pkl", "pickle", "checkpoint.pkl: a pickled checkpoint of an older cgda, never loaded"),
        ("checkpoint.npz", "pickle", "checkpoint.npz: not a readable .npz archive"),
        ("checkpoint.npz", "object array", "checkpoint.npz: content.npy: its header declares more than"),
        ("checkpoint.npz", "dangling reference", "checkpoint.npz: not an execution checkpoint of this version"),
    ],
)
def test_case_7_resume_refuses_a_planted_checkpoint_before_any_work(scratch, name, kind, fragment):
    partial = _resumable_run(scratch)
    (partial / name).write_bytes(_planted(scratch)[kind])
    before = tree(scratch)
    result = cgda("run", "exp.toml", "--out", "run", "--resume", cwd=scratch)
    refused(result, fragment, "run")
    assert not (scratch / "RAN").exists()
    assert tree(scratch) == before  # nothing taught, selected or written


# ---------------------------------------------------------------------------------------------- case 8

STAGES = """
import sys
import cgda.stages as s

@s.register("filter", "interrupted")
def interrupted(scores, embedding, alpha):
    raise KeyboardInterrupt

@s.register("filter", "exits")
def exits(scores, embedding, alpha):
    sys.exit(0)
"""


@pytest.mark.parametrize(
    "stage, status, line",
    [
        ("interrupted", 130, "cgda select: interrupted\n"),
        ("exits", 2, "cgda select: error: filter 'exits' (from stages) called sys.exit(0)"),
    ],
)
def test_case_8_ctrl_c_or_sys_exit_inside_a_stage(scratch, stage, status, line):
    (scratch / "stages.py").write_text(STAGES)
    before = tree(scratch)
    code, out, error, _, _ = cgda(
        "select",
        "demos",
        "--plugin",
        "./stages.py",
        f"--filter={stage}",
        "--out",
        "sel",
        "--json",
        "s.json",
        cwd=scratch,
    )
    assert code == status and error.startswith(line) and error.count("\n") == 1, (code, error)
    assert "Traceback" not in error and out == ""
    assert tree(scratch) == before  # no selection folder, no partial one beside it, no JSON


# --------------------------------------------------------------------------------------------- case 10


@pytest.mark.parametrize(
    "args, fragment",
    [
        (
            ("generalize", "demos", "--intervals", "1_000", "--out", "g.json"),
            "--intervals: invalid integer value: '1_000'",
        ),
        (("generalize", "demos", "--intervals", "١٢", "--out", "g.json"), "--intervals: invalid integer value"),
        (("select", "demos", "--alpha", "1_0.5"), "--alpha: invalid number value: '1_0.5'"),
        (("select", "demos", "--alpha", "1.5 "), "--alpha: invalid number value: '1.5 '"),
        (("select", "demos", "--band", " 3"), "--band: invalid integer value: ' 3'"),
    ],
)
def test_case_10_options_take_plain_numbers_only(scratch, args, fragment):
    before = tree(scratch)
    refused(cgda(*args, cwd=scratch), fragment, args[0])
    assert tree(scratch) == before


def test_case_10_plain_numbers_still_pass(scratch):
    status, _, error, _, _ = cgda(
        "select", "demos", "--alpha", "+1e-1", "--band", "-3", "--json", "s.json", cwd=scratch
    )
    assert status == 2 and "--band" in error  # the band's sign is the selection's to refuse, not the parser's
    status, _, error, _, _ = cgda("select", "demos", "--alpha", "0.75", "--band", "3", "--json", "s.json", cwd=scratch)
    assert status == 0, error
    assert json.loads((scratch / "s.json").read_text())["settings"]["alpha"] == 0.75


@pytest.mark.parametrize("cell", ["1_000", "١", "true"])
def test_case_10_a_csv_cell_is_a_number_as_files_write_them(tmp_path, cell):
    from cgda.demonstrations import load_demonstrations

    (tmp_path / "d.csv").write_text(f"time,x\n0,1\n1,{cell}\n2,3\n")
    with pytest.raises(InputError, match=f"d.csv:3: column 1: not a number: '{cell}'"):
        load_demonstrations(tmp_path / "d.csv")


@pytest.mark.parametrize("value", ['"1.0"', "true", '["1"]'])
def test_case_10_a_goal_files_numbers_are_numbers(tmp_path, value):
    from cgda.runner.goal_files import load_goal

    goal = {"format": "cgda-goal-trajectory", "method": "m", "feature_names": ["x"], "times": [0, 1]}
    text = json.dumps(goal)[:-1] + f', "values": [[0.0], [{value}]]}}'
    (tmp_path / "g.json").write_text(text)
    with pytest.raises(InputError, match='g.json: "times" and "values" must be a list and a table of numbers'):
        load_goal(tmp_path / "g.json")


# --------------------------------------------------------------------------------------------- case 11


def _marked(mark: str) -> list[tuple[int, str]]:
    """(pid, command line) of every process whose environment holds ``mark``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            if mark.encode() in (entry / "environ").read_bytes():
                found.append((int(entry.name), (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()[:120]))
        except OSError:  # gone, or not ours to read
            continue
    return found


def test_case_11_no_process_of_a_killed_sweep_stays(scratch, capsys):
    sweep = sweep_over_recordings(scratch)
    sweep.write_text(sweep.read_text() + '[sweep.grid]\n"execute.sigma0" = [0.2, 0.3, 0.4, 0.5]\n')
    value = uuid.uuid4().hex
    mark = f"CGDA_TEST_MARK={value}"
    command = subprocess.Popen(
        [CGDA, "sweep", "s.toml", "--out", "lab", "--workers", "2"],
        cwd=scratch,
        env={**os.environ, "CGDA_TEST_MARK": value},
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        # The command, the resource tracker and two workers; then some time in the cells.
        while len(_marked(mark)) < 4 and time.monotonic() < deadline and command.poll() is None:
            time.sleep(0.2)
        time.sleep(3.0)  # the workers import cgda and start their cells
        before = _marked(mark)
        assert len(before) >= 4 and command.poll() is None, before
        shown = subprocess.run(
            ["ps", "-ww", "-o", "pid,ppid,stat,etime,args", "-p", ",".join(str(p) for p, _ in before)],
            capture_output=True,
            text=True,
        ).stdout
        command.send_signal(signal.SIGKILL)
        command.wait()
        killed = time.monotonic()
        while _marked(mark) and time.monotonic() < killed + 10:
            time.sleep(0.1)
        left, took = _marked(mark), time.monotonic() - killed
    finally:
        command.kill()
    with capsys.disabled():
        print(f"\nbefore SIGKILL:\n{shown}after it: {left or 'none'} ({took:.1f} s after the kill)")
    assert left == []


# ---------------------------------------------------------------------------------------------- case 3


def test_case_3_python_m_cgda_imports_nothing_from_the_working_folder(scratch):
    for planted in ("numba", "json", "argparse", "scipy"):
        (scratch / f"{planted}.py").write_text(f"import pathlib; pathlib.Path('RAN-{planted}').write_text('run')\n")
    done = subprocess.run(
        [sys.executable, "-m", "cgda", "select", "demos", "--json", "-"], cwd=scratch, capture_output=True, text=True
    )
    assert done.returncode == 0 and json.loads(done.stdout)["demonstrations"]["kept"], done.stderr
    assert not list(scratch.glob("RAN-*"))


# ------------------------------------------------------------------------ a worker's bad input, case 10


@pytest.mark.parametrize(
    "job, raised, line",
    [
        ((load_demonstrations, "no-such-folder"), CGDAError, "demo-2: no-such-folder: no such file or folder"),
        ((math.sqrt, -1.0), RuntimeError, "demo-2: ValueError: math domain error"),
    ],
)
def test_a_part_that_fails_in_a_worker_is_bad_input_only_if_it_was_there(job, raised, line):
    # A step's parts (teaching's demonstrations) run in the local engine's workers, where a CGDAError becomes a
    # line: the command still ends with exit 2 for it (cgda run, cgda teach), and 1 for any other failure.
    parts = Parts(((math.sqrt, 4.0), job), list, ("demo-1", "demo-2"), lambda done, total: f"{done}/{total}")
    with LocalEngine(1) as engine, pytest.raises(raised) as failure:
        run_parts(parts, engine)
    assert type(failure.value) is raised and str(failure.value).startswith(line), failure.value
