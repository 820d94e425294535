"""`cgda sweep`: bad files refused up front; the same results on both engines; killed and resumed; a plugin's
stage in the workers; the cache shares what cells have in common."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from cgda.cli import main
from cgda.runner.engines import RayEngine
from cgda.runner.sweep import load_sweep, read_results, run_sweep, sweep_text

EXPERIMENTS = Path(__file__).resolve().parents[1] / "experiments"

# Small: 5 demonstrations (1 incorrect) at 120 x 90, a short search; two seeds.
SMALL_SWEEP = {
    "base": EXPERIMENTS / "block_moving.toml",
    "seeds": [0, 1],
    "sections": {
        "teach": {"demos": 5, "incorrect": 1, "width": 120, "height": 90},
        "execute": {"population": 8, "max_evaluations": 160},
    },
}
SMALL = sweep_text(**SMALL_SWEEP)
GRID = {"select.normalization": ["none", "standardize"], "select.reduction": ["rows", "none"]}
SMALL_GRID = sweep_text(**SMALL_SWEEP, grid=GRID)


def sweep_file(folder: Path, text: str, name: str = "sweep.toml") -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / name
    path.write_text(textwrap.dedent(text))
    return path


def without_timing(records: list[dict]) -> list[dict]:
    """The records in the grid's order, their timings (the one thing that differs run to run) left out."""
    return sorted(
        ({k: v for k, v in r.items() if k != "timing"} for r in records),
        key=lambda r: json.dumps([r["settings"], r["seed"]]),
    )


# --------------------------------------------------------------------------------- refused up front


@pytest.mark.parametrize(
    "text, expected",
    [
        (
            SMALL + '[sweep.grid]\n"select.normalisation" = ["none"]\n',
            "[sweep.grid] \"select.normalisation\": unknown key 'normalisation' in [select]",
        ),
        (SMALL + '[sweep.grid]\n"teach.demos" = [4, 5]\n', '[sweep.grid] "teach.demos": a grid key is section.key'),
        (SMALL + '[sweep.grid]\n"select.alpha" = []\n', '[sweep.grid] "select.alpha": the list is empty'),
        (
            SMALL + '[sweep.grid]\n"select.alpha" = [0.5, "high"]\n',
            "[sweep.grid] \"select.alpha\": 'high': [select] alpha: 'high' is not a number",
        ),
        (
            SMALL + '[sweep.grid]\n"select.filter" = ["zscore", "my-filter"]\n"select.alpha" = [0.5, 1.0]\n',
            "[sweep.grid] \"select.filter\": 'my-filter': [select] filter: unknown filter 'my-filter' (valid: dbscan, "
            "robust-zscore, zscore)",
        ),
        (
            SMALL + '[sweep.grid]\n"select.mapping" = ["sum", "mds"]\n',
            "[sweep.grid] \"select.mapping\": 'mds': [select] mapping: 'mds' applies to demonstration selection only",
        ),
        (SMALL + '[sweep.grid]\n"execute.population" = [8, 400]\n', "[execute] max_evaluations: 160 is less than 400"),
        (SMALL.replace("seeds = [0, 1]", "seeds = []"), "[sweep] seeds: the list is empty"),
        (
            SMALL.replace("seeds = [0, 1]", 'seeds = [0, 1]\nplugins = ["no_such_stages"]'),
            "[sweep] plugins: plugin 'no_such_stages' does not import: ModuleNotFoundError",
        ),
        (
            SMALL.replace("seeds = [0, 1]", 'seeds = [0, 1]\nverify = "eyes"'),
            "[sweep] verify: unknown mode 'eyes' (valid: kinematic, camera)",
        ),
        (SMALL.replace("[sweep]", "[sweep]\nworkers = 2"), "[sweep] unknown key 'workers' (valid: seeds"),
        (
            SMALL.replace(
                "[teach]", '[teach]\nwidth = 8\n[select]\nnormalization = "physical"\nlimits = "x.json"\n[teach]'
            ),
            "not valid TOML",
        ),
        ("[select]\nalpha = 1.0\n", "base: the base experiment is missing"),
        (
            SMALL.replace("seeds = [0, 1]", 'seeds = [0, 1]\n[select]\nlimits = "missing.json"'),
            "[select] limits: 'missing.json': no such file or folder",
        ),
        (SMALL.replace("[teach]", "[teaching]"), "unknown section or key 'teaching'"),
    ],
)
def test_a_bad_sweep_file_is_one_line_and_exit_2(registered, tmp_path, capsys, text, expected):
    path = sweep_file(tmp_path, text)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    error = capsys.readouterr().err
    assert error.count("\n") == 1 and error.startswith(f"cgda sweep: error: {path}: ") and expected in error, error
    assert not out.exists()


def test_bad_engine_options_are_one_line_and_exit_2(tmp_path, capsys, monkeypatch):
    path = sweep_file(tmp_path, SMALL_GRID)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_:
        main(["sweep", str(path), "--engine", "spark", "--out", str(out)])
    assert exit_.value.code == 2 and "invalid choice: 'spark' (choose from 'local', 'ray')" in capsys.readouterr().err
    monkeypatch.setitem(sys.modules, "ray", None)  # as if Ray were not installed
    assert main(["sweep", str(path), "--engine", "ray", "--out", str(out)]) == 2
    assert capsys.readouterr().err == (
        'cgda sweep: error: Ray is not installed; install the extra: pip install -e ".[ray]"\n'
    )
    assert main(["sweep", str(path), "--workers", "0", "--out", str(out)]) == 2
    assert "--workers must be at least 1" in capsys.readouterr().err
    assert not out.exists()


def test_a_combination_that_cannot_work_is_that_cells_error(tmp_path):
    grid = '[sweep.grid]\n"select.mapping" = ["sum", "mds"]\n"select.feature_selection" = [true, false]\n'
    sweep = load_sweep(sweep_file(tmp_path, SMALL + grid))
    errors = {(s["select.mapping"], s["select.feature_selection"]): c for s, _, c in sweep.cells()}
    assert isinstance(errors[("mds", True)], str) and "applies to demonstration selection only" in errors[("mds", True)]
    assert not any(isinstance(errors[k], str) for k in [("sum", True), ("sum", False), ("mds", False)])


def test_the_grid_is_a_cross_product_with_seeds_fastest(tmp_path):
    grid = {**GRID, "execute.sigma0": [0.2, 0.4]}
    sweep = load_sweep(sweep_file(tmp_path, sweep_text(**SMALL_SWEEP, grid=grid)))
    cells = sweep.cells()
    assert len(cells) == 2 * 2 * 2 * 2
    assert [
        (s["select.normalization"], s["select.reduction"], s["execute.sigma0"], seed) for s, seed, _ in cells[:3]
    ] == [("none", "rows", 0.2, 0), ("none", "rows", 0.2, 1), ("none", "rows", 0.4, 0)]
    settings, seed, cell = cells[-1]
    assert cell.config.select.normalization == "standardize" and cell.config.execute.sigma0 == 0.4
    assert cell.config.teach.width == 120 and cell.seed == seed == 1


# ------------------------------------------------------------------------------ run end to end (slow)


@pytest.fixture(scope="module")
def taught(tmp_path_factory) -> Path:
    """A cache holding the small sweep's two taught sets, taught once for every test here."""
    folder = tmp_path_factory.mktemp("taught")
    path = sweep_file(folder, SMALL)
    counts = run_sweep(load_sweep(path), folder / "out", workers=2, progress=False)
    assert counts["computed"]["teach"] == 2 and counts["failed"] == 0
    return folder / "out" / "cache"


def taught_cache(taught: Path, folder: Path) -> Path:
    """A fresh cache with only the taught sets in it: every other step is computed again."""
    cache = folder / "cache"
    shutil.copytree(taught / "teach", cache / "teach")
    return cache


@pytest.mark.slow
def test_both_engines_give_the_same_results(taught, tmp_path):
    ray = pytest.importorskip("ray", reason='Ray is an optional extra: pip install -e ".[ray]"')
    path = sweep_file(tmp_path, SMALL_GRID)
    local = run_sweep(
        load_sweep(path), tmp_path / "local", workers=2, cache=taught_cache(taught, tmp_path / "l"), progress=False
    )
    # No address: the engine starts a local Ray of 2 CPUs for the sweep, and stops it after.
    remote = run_sweep(
        load_sweep(path),
        tmp_path / "ray",
        engine="ray",
        workers=2,
        cache=taught_cache(taught, tmp_path / "r"),
        progress=False,
    )
    assert not ray.is_initialized()
    assert local["computed"] == remote["computed"] and local["failed"] == remote["failed"] == 0
    # Every cell taught from the cache; the cells share what they have in common.
    assert local["computed"]["teach"] == 0 and local["computed"]["select"] == 8
    assert local["computed"]["execute"] < 8
    records = without_timing(read_results(tmp_path / "local" / "results.jsonl"))
    assert records == without_timing(read_results(tmp_path / "ray" / "results.jsonl"))
    assert len(records) == 8 and all(r["error"] is None for r in records)
    # standardize + rows: every demonstration's row sums are 0, so the scores are rounding: nothing discarded.
    for record in records:
        degenerate = record["settings"] == {"select.normalization": "standardize", "select.reduction": "rows"}
        assert record["demonstrations"]["degenerate"] is degenerate
        assert (record["demonstrations"]["discarded"] == []) or not degenerate


@pytest.mark.slow
def test_a_ray_started_for_a_sweep_runs_its_jobs_at_this_process_priority():
    # Ray's default puts its workers 15 below everything else on the machine (the local engine's workers are not).
    pytest.importorskip("ray", reason='Ray is an optional extra: pip install -e ".[ray]"')
    with RayEngine(1) as engine:
        ok, niceness, _ = engine.submit(os.nice, 0).result()
    assert ok and niceness == os.nice(0)


@pytest.mark.slow
def test_a_killed_sweep_resumes_to_the_same_results(taught, tmp_path):
    path = sweep_file(tmp_path, SMALL_GRID)
    whole = tmp_path / "whole"
    assert (
        main(
            [
                "sweep",
                str(path),
                "--out",
                str(whole),
                "--cache",
                str(taught_cache(taught, whole)),
                "--quiet",
                "--workers",
                "2",
            ]
        )
        == 0
    )
    out = tmp_path / "killed"
    cache = taught_cache(taught, out)
    command = [
        sys.executable,
        "-m",
        "cgda.cli",
        "sweep",
        str(path),
        "--out",
        str(out),
        "--cache",
        str(cache),
        "--workers",
        "1",
        "--quiet",
    ]
    sweep = subprocess.Popen(command, start_new_session=True, stderr=subprocess.DEVNULL)
    results = out / "results.jsonl"
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and sweep.poll() is None:
        if results.exists() and results.read_text().count("\n") >= 3:
            break
        time.sleep(0.05)
    os.killpg(sweep.pid, signal.SIGKILL)  # the sweep and its workers, mid-way
    sweep.wait()
    before = read_results(results)
    assert 3 <= len(before) < 8
    counts = run_sweep(load_sweep(path), out, workers=2, cache=cache, resume=True, progress=False)
    assert counts["resumed"] == len(before) and counts["run"] == 8 - len(before)
    after = read_results(results)
    assert after[: len(before)] == before  # what was finished is kept as it was, and not computed again
    assert len({json.dumps([r["settings"], r["seed"]]) for r in after}) == len(after) == 8
    assert without_timing(after) == without_timing(read_results(whole / "results.jsonl"))
    for name in ("results.csv", "summary.md", "success.png", "table-1.md", "table-1.png"):
        assert (whole / name).stat().st_size > 0, name
    assert main(["sweep", str(path), "--out", str(out), "--quiet"]) == 2  # finished results are never overwritten


PLUGIN = """
import os
import numpy as np
import cgda.stages

@cgda.stages.register("filter", "drop-top")
def drop_top(scores, embedding, alpha):
    # Leaves a mark of the process it ran in, so the test can tell it ran in a worker.
    with open(os.environ["CGDA_TEST_MARKS"], "a") as marks:
        marks.write(f"{os.getpid()}\\n")
    return cgda.stages.zscores(scores), np.arange(len(scores)) == int(np.argmax(scores))
"""


@pytest.mark.slow
def test_a_plugin_stage_runs_in_the_workers(registered, taught, tmp_path, monkeypatch):
    folder = tmp_path / "mine"
    sweep_file(folder, PLUGIN, "my_stages.py")
    path = sweep_file(
        folder, sweep_text(**SMALL_SWEEP, plugins=["my_stages"], grid={"select.filter": ["zscore", "drop-top"]})
    )
    marks = tmp_path / "marks.txt"
    monkeypatch.setenv("CGDA_TEST_MARKS", str(marks))
    counts = run_sweep(
        load_sweep(path), tmp_path / "out", workers=2, cache=taught_cache(taught, tmp_path), progress=False
    )
    assert counts["failed"] == 0
    pids = {int(line) for line in marks.read_text().split()}
    assert pids and os.getpid() not in pids
    for record in read_results(tmp_path / "out" / "results.jsonl"):
        if record["settings"]["select.filter"] == "drop-top":
            assert len(record["demonstrations"]["discarded"]) == 1 and len(record["features"]["discarded"]) == 1
