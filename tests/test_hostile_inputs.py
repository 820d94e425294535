"""Issue 23, as a hostile user would try it: each case through the real `cgda` command in a scratch folder.

Every refusal is one line on standard error and exit 2, with nothing written outside the command's outputs
and the inputs unchanged; the bounded cases also within a second of work and under 200 MB of peak memory,
measured as the maximum resident size of the command's process (``getrusage`` of a wrapper's only child).
"""

from __future__ import annotations

import json
import os
import signal
import stat
import subprocess
import sys
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

from cgda._io import output_lock
from cgda.demonstrations import Demonstration, DemonstrationSet, save_archive, save_demonstrations
from cgda.errors import SettingsError

CGDA = Path(sys.executable).parent / "cgda"
# The command's own start (numpy, scipy, numba imported) counts: the limit is on the private memory it holds at
# its peak. Not the resident size: that also counts the pages of shared libraries it maps (llvmlite's 170 MB),
# which depends on the page cache (the same import reads 53 MB in one venv and 107 MB in a fresh one).
MEMORY_LIMIT_MB = 200
# CPU seconds (user and system) of the whole command: its start (Python, numpy, scipy, numba: 1 to 2 s) and
# the refusal, which must add little. CPU time, not wall time: the machine running the tests may be loaded.
SECONDS_LIMIT = 5.0

# Runs argv as its only child, sampling its private (anonymous) resident memory every 5 ms, and writes the
# peak (kB) and the child's CPU seconds to a file. An allocation of the size the cases once made (GB, for
# seconds) cannot slip between two samples.
MEASURE = """
import resource, subprocess, sys, time
child = subprocess.Popen(sys.argv[2:])
peak = 0
while child.poll() is None:
    try:
        with open(f"/proc/{child.pid}/status") as status:
            for line in status:
                if line.startswith("RssAnon:"):
                    peak = max(peak, int(line.split()[1]))
    except (FileNotFoundError, ProcessLookupError, ValueError):
        pass
    time.sleep(0.005)
usage = resource.getrusage(resource.RUSAGE_CHILDREN)
with open(sys.argv[1], "w") as report:
    report.write(f"{peak} {usage.ru_utime + usage.ru_stime}")
sys.exit(child.returncode)
"""


def cgda(*args, cwd: Path, env: dict | None = None, timeout: float = 60):
    """Run the installed `cgda` with ``args`` in ``cwd``: its status, output, error, peak private MB and CPU
    seconds."""
    report = cwd.parent / f".measure-{os.getpid()}-{time.monotonic_ns()}"
    done = subprocess.run(
        [sys.executable, "-c", MEASURE, str(report), str(CGDA), *map(str, args)],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=timeout,
        env={**os.environ, **(env or {})},
    )
    kilobytes, seconds = report.read_text().split()
    report.unlink()
    return done.returncode, done.stdout, done.stderr, int(kilobytes) / 1024, float(seconds)


def refused(result, fragment: str, command: str | None = "select") -> None:
    """One line, exit 2; ``command`` None for what fails before any command is chosen (a plugin)."""
    status, out, error, _, _ = result
    assert status == 2 and error.count("\n") == 1 and fragment in error, (status, error)
    assert error.startswith(f"cgda {command}: error: " if command else "cgda: error: "), error


def tree(folder: Path) -> dict:
    """Every path under ``folder`` (links not followed) with its bytes or kind: a snapshot to compare."""
    snapshot = {}
    for path in sorted(folder.rglob("*")):
        mode = path.lstat().st_mode
        snapshot[str(path.relative_to(folder))] = path.read_bytes() if stat.S_ISREG(mode) else stat.S_IFMT(mode)
    return snapshot


def demonstration_set(n: int = 4, steps: int = 20) -> DemonstrationSet:
    t = np.linspace(0, 2, steps)
    return DemonstrationSet(
        tuple(
            Demonstration(f"demo-{k + 1}", t, np.column_stack([t * (1 + k / 10), np.cos(t) + k / 7]), ("a", "b"))
            for k in range(n)
        )
    )


@pytest.fixture
def scratch(tmp_path):
    """A scratch folder ``work`` (the command's working folder) with a set of demonstrations ``demos``."""
    work = tmp_path / "work"
    save_demonstrations(demonstration_set(), work / "demos", file_format="csv")
    return work


def archive_with_names(path: Path, names: list[str]) -> None:
    """A set archive as `save_archive` writes it, but with these names (no check on the way out)."""
    t = np.linspace(0, 1, 10)
    arrays = {"names": np.array(names), "feature_names": np.array(["a", "b"])}
    for k in range(len(names)):
        arrays[f"times_{k}"], arrays[f"values_{k}"] = t, np.column_stack([t, t * k])
    np.savez(path, **arrays)


# ---------------------------------------------------------------------------------------------- case 1


@pytest.mark.parametrize(
    "name, fragment",
    [
        ("../../X", "demonstration name '../../X' holds a path separator"),
        ("ABSOLUTE", "holds a path separator"),  # replaced by the archive's own absolute path below
        ("..", "demonstration name '..' is reserved"),
        ("", "demonstration name '' is empty"),
        ("NUL", "demonstration name 'NUL' is reserved"),
        ("demo-1", "demonstration name 'demo-1' appears twice"),
    ],
)
def test_case_1_names_from_an_archive_never_become_paths(scratch, name, fragment):
    archive = scratch / "in" / "set.npz"
    archive.parent.mkdir()
    name = str(archive.with_suffix("")) if name == "ABSOLUTE" else name  # would replace the input itself
    archive_with_names(archive, ["demo-1", name])
    before = tree(scratch.parent)
    result = cgda("select", archive, "--out", "sel", cwd=scratch)
    refused(result, fragment)
    assert tree(scratch.parent) == before  # nothing written anywhere, the archive untouched


def test_case_1_feature_names_that_would_be_other_columns(scratch):
    archive = scratch / "in" / "set.npz"
    archive.parent.mkdir()
    save_archive(demonstration_set(), archive)
    content = dict(np.load(archive))
    for bad, fragment in ((["a", "b,c"], "holds a comma"), (["time", "b"], "'time' is reserved")):
        np.savez(archive, **{**content, "feature_names": np.array(bad)})
        refused(cgda("select", archive, "--out", "sel", cwd=scratch), fragment)
    (scratch / "demos" / "demonstrations.json").write_text(json.dumps({"features": ["a", "../b"]}))
    refused(cgda("select", "demos", "--out", "sel", cwd=scratch), "feature name '../b' holds a path separator")
    assert not (scratch / "sel").exists()


# ---------------------------------------------------------------------------------------------- case 3

MARKER = "import pathlib; pathlib.Path('RAN-{name}').write_text('executed')\n"


def test_case_3_no_code_from_the_working_folder(scratch):
    # Modules that `cgda select` imports (numba for DTW, json for its output) planted where it runs.
    for planted in ("numba", "json", "scipy", "my_stages"):
        (scratch / f"{planted}.py").write_text(MARKER.format(name=planted))
    status, out, error, _, _ = cgda("select", "demos", "--json", "-", cwd=scratch)
    assert status == 0 and json.loads(out)["demonstrations"]["kept"], error
    assert not list(scratch.glob("RAN-*"))
    # A plugin in the working folder is named by its path; by its bare name it is not searched for there.
    refused(
        cgda("select", "demos", "--plugin", "my_stages", cwd=scratch),
        "plugin 'my_stages' does not import: no installed module; the file here is named by its path",
        None,
    )
    assert not list(scratch.glob("RAN-*"))
    assert cgda("select", "demos", "--plugin", "./my_stages.py", "--json", "-", cwd=scratch)[0] == 0
    assert [p.name for p in scratch.glob("RAN-*")] == ["RAN-my_stages"]
    # A file named as an installed module is refused, not run in its place.
    refused(
        cgda("select", "demos", "--plugin", "./numba.py", cwd=scratch),
        "'numba' is the name of an installed module; rename the file",
        None,
    )
    assert not (scratch / "RAN-numba").exists()


def test_case_3_a_config_folder_plugin_does_not_open_the_folder_to_other_imports(tmp_path, registered):
    from cgda.plugins import load_plugins

    (tmp_path / "my_folder_stages.py").write_text("import cgda.stages\nLOADED = True\n")
    (tmp_path / "numba.py").write_text(MARKER.format(name="numba"))
    path_before = list(sys.path)
    load_plugins(["my_folder_stages"], [tmp_path])
    assert sys.modules["my_folder_stages"].LOADED and sys.path == path_before
    with pytest.raises(Exception, match="'numba' is the name of an installed module"):
        load_plugins(["numba"], [tmp_path])
    assert not (tmp_path / "RAN-numba").exists()


# ---------------------------------------------------------------------------------------------- case 4


def test_case_4_a_second_writer_is_refused_naming_the_first(scratch):
    limits = scratch / "limits"
    os.mkfifo(limits)  # the first command holds its --out lock while it waits to read its limits
    first = subprocess.Popen(
        [CGDA, "select", "demos", "--normalization", "physical", "--limits", limits, "--out", "sel"],
        cwd=scratch,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and not (scratch / ".sel.lock").exists():
            time.sleep(0.05)
        time.sleep(0.2)  # the holder writes its PID right after it takes the lock
        result = cgda("select", "demos", "--out", "sel", cwd=scratch)
        refused(result, f"--out sel is being written by another cgda process (PID {first.pid})")
        assert not (scratch / "sel").exists()
        limits.write_text(json.dumps({"a": [0, 3], "b": [-1, 2]}))
        assert first.wait(timeout=60) == 0, first.stderr.read() if first.stderr else ""
    finally:
        first.kill()
        first.communicate()
    assert (scratch / "sel" / ".cgda-output").exists() and not (scratch / ".sel.lock").exists()
    assert cgda("select", "demos", "--out", "sel", cwd=scratch)[0] == 0  # free again


HOLD = """
import sys, time
from cgda._io import output_lock
with output_lock(sys.argv[1]):
    print("held", flush=True)
    time.sleep(60)
"""


def test_case_4_the_lock_for_run_and_sweep_folders_is_released_on_any_exit(tmp_path):
    folder = tmp_path / "runs" / "k"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        with pytest.raises(SettingsError, match=f"--out {folder} is being written by another cgda process "):
            with output_lock(folder):
                pass
        with pytest.raises(SettingsError, match=f"PID {holder.pid}"):
            with output_lock(folder, "the run folder"):
                pass
        holder.send_signal(signal.SIGKILL)  # no clean-up runs: the kernel releases the lock
        holder.wait(timeout=30)
    finally:
        holder.kill()
        holder.wait()
    with output_lock(folder):
        with output_lock(folder):  # re-entered by its holder: held once
            assert (tmp_path / "runs" / ".k.lock").read_text() == f"{os.getpid()}\n"
    assert not (tmp_path / "runs" / ".k.lock").exists()


# ---------------------------------------------------------------------------------------------- case 5


def test_case_5_every_output_is_checked_before_any_work(scratch):
    blocker = scratch / "file"
    blocker.write_text("not a folder")
    (scratch / "folder").mkdir()
    os.symlink("loop", scratch / "loop")  # a link to itself
    os.mkfifo(scratch / "pipe")  # nobody reads it
    before = tree(scratch)
    for json_path, fragment in [
        ("sel", "--out sel and --json sel are the same place"),
        ("sel/s.json", "one holds the other"),
        ("folder", "--json folder is a folder, not a file to write"),
        ("loop", "--json loop is a link loop"),
        ("file/s.json", "--json file/s.json lies under a file that is not a folder"),
        ("pipe", "--json pipe: a FIFO with no reader; start its reader first"),
    ]:
        result = cgda("select", "demos", "--json", json_path, "--out", "sel", cwd=scratch)
        refused(result, fragment)
        assert result[4] < SECONDS_LIMIT and tree(scratch) == before, json_path  # no sel/, no .sel.partial


# ---------------------------------------------------------------------------------------------- case 6


def bounded(result, fragment: str, command: str = "select") -> None:
    refused(result, fragment, command)
    _, _, _, megabytes, seconds = result
    assert megabytes < MEMORY_LIMIT_MB and seconds < SECONDS_LIMIT, (megabytes, seconds)


def test_case_6_interval_counts_are_bounded(scratch):
    # The command's start alone: the same imports, refused at its first check (the suffix of --out).
    start = cgda("generalize", "demos", "--intervals", 10**9, "--out", "goal.txt", cwd=scratch)
    refused(start, "--out goal.txt: a goal is written as .json or .csv", "generalize")
    first = cgda("generalize", "demos", "--intervals", 10**9, "--out", "goal.csv", cwd=scratch)
    assert first[4] < start[4] + 1.0, (first[4], start[4])  # the refusal adds under a second of CPU
    bounded(
        cgda("generalize", "demos", "--intervals", 10**9, "--out", "goal.csv", cwd=scratch),
        "--intervals 1000000000: more than the 80 samples of the demonstrations",
        "generalize",
    )
    bounded(
        cgda("generalize", "demos", "--method", "dba", "--intervals", 10**9, "--out", "goal.csv", cwd=scratch),
        "--intervals 1000000000: more than the 80 samples",
        "generalize",
    )
    bounded(
        cgda("recognize", "demos/demo-1.csv", "--action", "a=demos", "--intervals", 10**9, cwd=scratch),
        "--intervals (the action 'a') 1000000000: more than the 80 samples",
        "recognize",
    )
    bounded(
        cgda("generalize", "demos", "--interval-seconds", 1e-12, "--out", "goal.csv", cwd=scratch),
        "intervals for 80 samples: some interval holds no sample",
        "generalize",
    )
    assert not (scratch / "goal.csv").exists()


def zip_bomb(path: Path, megabytes: int) -> None:
    """An archive whose ``values_0`` unpacks to ``megabytes`` MB of zeros from a two-hundredth of that (the
    fastest compression; the best makes it a thousandth, but takes 20 s to make)."""
    header = np.lib.format.header_data_from_array_1_0(np.zeros(0))
    header["shape"] = (megabytes * 125_000,)
    with zipfile.ZipFile(path, "w", zipfile.ZIP_DEFLATED, compresslevel=1) as archive:
        archive.writestr("names.npy", _npy(np.array(["demo-1"])))
        archive.writestr("times_0.npy", _npy(np.linspace(0, 1, 10)))
        with archive.open("values_0.npy", "w", force_zip64=True) as member:
            np.lib.format.write_array_header_1_0(member, header)
            zeros = bytes(4_000_000)
            for _ in range(megabytes // 4):
                member.write(zeros)


def _npy(array: np.ndarray) -> bytes:
    import io

    buffer = io.BytesIO()
    np.save(buffer, array)
    return buffer.getvalue()


def test_case_6_a_zip_bomb_is_refused_from_its_directory(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    zip_bomb(work / "bomb.npz", 1600)
    assert (work / "bomb.npz").stat().st_size < 10e6
    bounded(cgda("select", "bomb.npz", cwd=work), "bomb.npz: its arrays declare 1600")


def test_case_6_an_array_header_that_declares_more_than_its_member_holds(tmp_path):
    work = tmp_path / "work"
    work.mkdir()
    header = np.lib.format.header_data_from_array_1_0(np.zeros(0))
    header["shape"] = (10**12,)  # 8 TB
    with zipfile.ZipFile(work / "liar.npz", "w") as archive:
        archive.writestr("names.npy", _npy(np.array(["demo-1"])))
        with archive.open("values_0.npy", "w") as member:
            np.lib.format.write_array_header_1_0(member, header)
            member.write(bytes(800))
    bounded(cgda("select", "liar.npz", cwd=work), "values_0.npy: its header declares more than the member holds")


def test_case_6_a_file_too_large_is_refused_before_it_is_read(scratch):
    with open(scratch / "demos" / "demo-9.csv", "wb") as large:
        large.truncate(240 * 10**6)  # sparse: 240 MB that take no disk
    bounded(cgda("select", "demos", cwd=scratch), "demo-9.csv: 240 MB is more than the 64 MB a file may have")
    with open(scratch / "big.npz", "wb") as large:
        large.truncate(240 * 10**6)
    bounded(cgda("select", "big.npz", cwd=scratch), "big.npz: 240 MB is more than the 64 MB")
    result = cgda("select", "demos", cwd=scratch, env={"CGDA_MAX_FILE_MB": "1e-6"})
    bounded(result, "MB is more than the 1e-06 MB a file may have (set CGDA_MAX_FILE_MB to change the limit)")


def test_case_5_a_device_is_written_through_and_stays_a_device(scratch):
    # A null device of our own (mknod in the scratch folder): what cgda writes there goes nowhere.
    os.mknod(scratch / "null", stat.S_IFCHR | 0o666, os.makedev(1, 3))
    status, _, error, _, _ = cgda("select", "demos", "--json", "null", "--out", "sel", cwd=scratch)
    assert status == 0, error
    assert stat.S_ISCHR((scratch / "null").lstat().st_mode) and (scratch / "sel" / ".cgda-output").exists()


# ------------------------------------------------------------------ case 8, at a plugin's import


def test_case_8_a_plugin_that_exits_or_is_interrupted_while_it_imports(scratch):
    (scratch / "quits.py").write_text("import sys\nsys.exit(0)\n")
    refused(
        cgda("select", "demos", "--plugin", "./quits.py", "--out", "sel", cwd=scratch),
        "plugin 'quits.py' does not import: it called sys.exit(0) while imported",
        None,
    )
    (scratch / "slow_import.py").write_text("import time\nprint('importing', flush=True)\ntime.sleep(60)\n")
    process = subprocess.Popen(
        [CGDA, "select", "demos", "--plugin", "./slow_import.py"],
        cwd=scratch,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert process.stdout is not None and process.stdout.readline() == "importing\n"
    process.send_signal(signal.SIGINT)
    _, error = process.communicate(timeout=30)
    assert process.returncode == 130 and error == "cgda: interrupted\n"
    assert not (scratch / "sel").exists()


# ------------------------------------------------------------ case 8, a stage's output at the registry boundary

GARBAGE = """
import sys
import numpy as np
import cgda.stages as s

@s.register("filter", "integers")
def integers(scores, embedding, alpha):
    z = s.zscores(scores)
    return z, (z > alpha).astype(int)

@s.register("filter", "short")
def short(scores, embedding, alpha):
    z = s.zscores(scores)
    return z, (z > alpha)[:-1]

@s.register("filter", "quits")
def quits(scores, embedding, alpha):
    sys.exit(0)

@s.register("filter", "raises")
def raises(scores, embedding, alpha):
    return {}["no such key"]

@s.register("dissimilarity", "wide")
def wide(series, band=None, n_jobs=-1):
    return np.ones((len(series), len(series) + 1))

@s.register("dissimilarity", "negative")
def negative(series, band=None, n_jobs=-1):
    matrix = np.ones((len(series), len(series)))
    np.fill_diagonal(matrix, 0.0)
    return -matrix

@s.register("dissimilarity", "lopsided")
def lopsided(series, band=None, n_jobs=-1):
    return np.triu(np.ones((len(series), len(series))), 1)

@s.register("dissimilarity", "diagonal")
def diagonal(series, band=None, n_jobs=-1):
    return np.ones((len(series), len(series)))

@s.register("mapping", "nan")
def nan(matrix):
    return np.full(len(matrix), np.nan), None

@s.register("normalization", "drops")
def drops(values, limits=None):
    return list(values)[1:]

@s.register("reduction", "words")
def words(values):
    return np.array([["a"]])
"""


@pytest.mark.parametrize(
    "option, fragment",
    [
        ("--filter=integers", "filter 'integers' (from garbage) returned a discard mask of dtype int64, not"),
        ("--filter=short", "filter 'short' (from garbage) returned a discard mask of shape (3,) for 4 items"),
        ("--filter=quits", "filter 'quits' (from garbage) called sys.exit(0)"),
        ("--filter=raises", "filter 'raises' (from garbage) failed: KeyError: 'no such key'"),
        ("--dissimilarity=wide", "dissimilarity 'wide' (from garbage) returned a dissimilarity matrix of shape (4, 5)"),
        ("--dissimilarity=negative", "returned a dissimilarity matrix with negative entries (smallest -1)"),
        ("--dissimilarity=lopsided", "returned a dissimilarity matrix that is not symmetric"),
        ("--dissimilarity=diagonal", "returned a dissimilarity matrix whose diagonal is not zero"),
        ("--mapping=nan", "mapping 'nan' (from garbage) returned scores with 4 values not finite (NaN or inf)"),
        ("--normalization=drops", "normalization 'drops' (from garbage) returned 3 demonstrations' values for 4"),
        ("--reduction=words", "reduction 'words' (from garbage) returned a series of dtype <U1, not real numbers"),
    ],
)
def test_case_8_a_stages_garbage_is_refused_naming_the_stage(scratch, option, fragment):
    (scratch / "garbage.py").write_text(GARBAGE)
    before = tree(scratch)
    result = cgda(
        "select", "demos", "--plugin", "./garbage.py", option, "--out", "sel", "--json", "s.json", cwd=scratch
    )
    refused(result, fragment)
    assert tree(scratch) == before  # no selection folder, no JSON that keeps and discards the same one


def test_case_4_a_second_sweep_into_a_folder_being_written_is_refused(tmp_path):
    folder = tmp_path / "sweeps" / "s"
    holder = subprocess.Popen([sys.executable, "-c", HOLD, str(folder)], stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout is not None and holder.stdout.readline() == "held\n"
        sweep = Path(__file__).resolve().parents[1] / "experiments" / "sweep_selection.toml"
        result = cgda("sweep", sweep, "--out", folder, cwd=tmp_path)
        refused(
            result, f"the sweep folder {folder} is being written by another cgda process (PID {holder.pid})", "sweep"
        )
        assert not (folder / "results.jsonl").exists()
    finally:
        holder.kill()
        holder.wait()


# ---------------------------------------------------------------------------------------------- case 9

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"


@pytest.mark.parametrize(
    "body, fragment",
    [
        ('[teach]\nrobot = "r2d2"\n', "[teach] robot: unknown robot 'r2d2' (valid: icub, romeo, talos)"),
        ('[execute]\nrobot = "r2d2"\n', "[execute] robot: unknown robot 'r2d2' (valid: icub, romeo, talos)"),
        ('[teach]\ntask = "juggling"\n', "[teach] task: unknown task 'juggling' (valid: "),
        ('[select]\nfilter = "sieve"\n', "[select] filter: unknown filter 'sieve' (valid: "),
        ('[execute]\nstrategy = "guess"\n', "[execute] strategy: unknown strategy 'guess' (valid: "),
        ("[teach]\nwidth = 16\n", "[teach] width: 16 is too small (valid: an integer from 64 to 4096)"),
        ("[verify]\nheight = 24\n", "[verify] height: 24 is too small (valid: an integer from 48 to 4096)"),
        ('[select]\nalpha = "1.0"\n', "[select] alpha: '1.0' is not a number (valid: a finite number > 0)"),
        ("[execute]\npopulation = true\n", "[execute] population: True is not an integer (valid: an integer >= 2)"),
        ("[teach]\ndemos = 4.0\n", "[teach] demos: 4.0 is not an integer (valid: an integer >= 1)"),
    ],
)
def test_case_9_an_experiment_is_refused_when_it_is_loaded(tmp_path, body, fragment):
    (tmp_path / "exp.toml").write_text(body)
    result = cgda("run", "exp.toml", "--out", "k", cwd=tmp_path)
    refused(result, f"exp.toml: {fragment}", "run")
    assert result[4] < SECONDS_LIMIT  # before any teaching
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp.toml"]


@pytest.mark.parametrize(
    "grid, fragment",
    [
        ('"execute.robot" = ["talos", "r2d2"]', "\"execute.robot\": 'r2d2': [execute] robot: unknown robot 'r2d2'"),
        ('"select.alpha" = ["0.5"]', "\"select.alpha\": '0.5': [select] alpha: '0.5' is not a number"),
        ('"execute.population" = [true, 8]', '"execute.population": True: [execute] population: True is not an'),
    ],
)
def test_case_9_a_sweep_grid_value_is_refused_before_any_cell_runs(tmp_path, grid, fragment):
    base = (EXPERIMENTS / "block_moving.toml").resolve()
    (tmp_path / "s.toml").write_text(f'base = "{base}"\n[sweep]\nseeds = [0]\n[sweep.grid]\n{grid}\n')
    result = cgda("sweep", "s.toml", "--out", "lab", cwd=tmp_path)
    refused(result, f"s.toml: [sweep.grid] {fragment}", "sweep")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]


# --------------------------------------------------------------------------------------------- case 10


COLUMNS = ("--time-column", "0", "--first-feature-column", "1")


def write_csvs(folder: Path, rows: dict[int, list[tuple[float, float]]]) -> None:
    """demo-1.csv ... as `cgda generalize` reads them: time, then one feature; ``rows`` replaces a demo's rows."""
    folder.mkdir()
    for k in (1, 2, 3):
        lines = rows.get(k, [(0.1 * t, float(t * k)) for t in range(10)])
        (folder / f"demo-{k}.csv").write_text("".join(f"{t!r},{x!r}\n" for t, x in lines))


@pytest.mark.parametrize("method", ["lab", "dba"])
def test_case_10_values_that_overflow_the_generalization_name_the_input(tmp_path, method):
    write_csvs(tmp_path / "in", {2: [(0.1 * t, 1.7e308 if t > 5 else float(t)) for t in range(10)]})
    result = cgda("generalize", "in", "--out", "goal.json", "--method", method, *COLUMNS, cwd=tmp_path)
    refused(result, f"in: the {method} generalization overflowed: the values (largest |value| 1.7e+308)", "generalize")
    assert "Warning" not in result[2] and not (tmp_path / "goal.json").exists()


def test_case_10_times_whose_span_overflows_and_repeated_features(tmp_path):
    write_csvs(tmp_path / "in", {2: [(t, 1.0) for t in (-1e308, 0.0, 1.0, 1e308)]})
    refused(
        cgda("generalize", "in", "--out", "goal.json", *COLUMNS, cwd=tmp_path),
        "in/demo-2.csv: times from -1e+308 to 1e+308: their span overflows",
        "generalize",
    )
    refused(
        cgda("generalize", "in", "--out", "goal.json", *COLUMNS, "--features", "x0,x0", cwd=tmp_path),
        "--features x0,x0: 'x0' named twice",
        "generalize",
    )
    assert not (tmp_path / "goal.json").exists()


@pytest.mark.parametrize(
    "name, content, fragment",
    [
        ("sweep.json", '{"a": 1\n', "lab/sweep.json: not valid JSON (Expecting ',' delimiter"),
        ("sweep.json", b"\xff\xfe", "lab/sweep.json: not valid JSON ("),
        ("results.jsonl", "[1, 2]\n", "lab/results.jsonl:1: not a cell's record (an object with its settings and"),
        ("results.jsonl", '{"settings": {}, "seed": 1e999}\n', "lab/results.jsonl:1: not a line of JSON"),
        ("results.jsonl", "garbage\n", "lab/results.jsonl:1: not a line of JSON"),
    ],
)
def test_case_10_a_corrupt_sweep_folder_is_refused_on_resume(tmp_path, name, content, fragment):
    base = (EXPERIMENTS / "block_moving.toml").resolve()
    (tmp_path / "s.toml").write_text(f'base = "{base}"\n[sweep]\nseeds = [0]\n')
    (tmp_path / "lab").mkdir()
    (tmp_path / "lab" / ".cgda-output").touch()
    path = tmp_path / "lab" / name
    path.write_bytes(content if isinstance(content, bytes) else content.encode())
    refused(cgda("sweep", "s.toml", "--out", "lab", "--resume", cwd=tmp_path), fragment, "sweep")
    assert path.read_bytes() == (content if isinstance(content, bytes) else content.encode())  # not rewritten


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"values": [[10**400], [1.0]]}, '"times" and "values" hold a number too large for a float (above 1.8e308)'),
        ({"values": [[1e400], [1.0]]}, "goal.json: times and values must be finite numbers"),
        ({"feature_names": ["a", "a"], "values": [[0.0, 1.0], [1.0, 2.0]]}, "'a' appears twice"),
    ],
)
def test_case_10_a_goal_file_with_a_huge_number_or_a_name_twice_is_refused_naming_it(tmp_path, change, fragment):
    from cgda.errors import InputError
    from cgda.runner.goal_files import load_goal

    goal = {"format": "cgda-goal-trajectory", "method": "lab", "feature_names": ["a"], "times": [0.0, 1.0]}
    (tmp_path / "goal.json").write_text(json.dumps({**goal, **change}))
    with pytest.raises(InputError, match="goal.json") as raised:
        load_goal(tmp_path / "goal.json")
    assert fragment in str(raised.value)


# ---------------------------------------------------------------------------------------------- case 2


def sweep_over_recordings(scratch: Path) -> Path:
    """A sweep of one cell taught from the recordings in ``scratch/demos`` (paint's one feature, named so)."""
    save_demonstrations(
        DemonstrationSet(
            [
                Demonstration(f"d{k}", np.linspace(0, 1, 20), np.linspace(0, 100, 20)[:, None], ("painted",))
                for k in (1, 2, 3)
            ]
        ),
        scratch / "recorded",
        file_format="csv",
    )
    (scratch / "exp.toml").write_text(
        '[experiment]\nname = "e"\n\n[demonstrations]\nfrom = "recorded"\n\n[teach]\ntask = "paint"\n\n'
        "[select]\nfeature_selection = false\n"
    )
    (scratch / "s.toml").write_text('base = "exp.toml"\n\n[sweep]\nseeds = [0]\n')
    return scratch / "s.toml"


def test_case_2_a_sweeps_outputs_are_checked_against_what_it_reads(scratch):
    sweep_over_recordings(scratch)
    before = tree(scratch)
    for args, fragment in [
        (("--out", "recorded/lab"), "--out recorded/lab is inside the recorded demonstrations"),
        (("--out", "lab", "--cache", "recorded/cache"), "--cache recorded/cache is inside the recorded demonstrations"),
        (("--out", "."), "--out . holds the sweep file"),
    ]:
        result = cgda("sweep", "s.toml", *args, cwd=scratch)
        refused(result, fragment, "sweep")
        assert tree(scratch) == before, args
    result = cgda("run", "exp.toml", "--cache", "recorded/cache", cwd=scratch)
    refused(result, "--cache recorded/cache is inside the recorded demonstrations", "run")
    assert tree(scratch) == before


def test_case_2_a_sweep_refuses_a_folder_of_someone_elses_files(scratch):
    sweep_over_recordings(scratch)
    (scratch / "notes").mkdir()
    (scratch / "notes" / "mine.txt").write_text("not cgda's")
    before = tree(scratch)
    result = cgda("sweep", "s.toml", "--out", "notes", cwd=scratch)
    refused(result, "--out notes holds files that cgda did not write", "sweep")
    assert tree(scratch) == before
