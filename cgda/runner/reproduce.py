"""``cgda reproduce NAME``: a published result made again, on seeds development never used, with its uncertainty.

A reproduction is one or more sweep files under ``experiments/reproduce/`` (its *parts*), each run by
:func:`cgda.runner.sweep.run_sweep` (the same cache, engines and ``--resume``) into ``OUT/<part>/``, then its
figures, made from the parts' ``results.jsonl`` alone (:mod:`cgda.runner.reproductions`): every rate with its
95 % Wilson interval, every median with its quartiles and bootstrap interval, the paper's values beside them.
``OUT/results.json`` holds the figures and how they were made (the seeds, the commit, the machine, the wall
time); ``OUT/results.md`` is written from it, with the figures it cites beside it.

The parts of a reproduction share one step cache (``OUT/cache`` unless ``--cache`` names another): taught sets
are taught once per seed, whichever part asks; one cache given to several reproductions shares them across.
"""

from __future__ import annotations

import dataclasses
import json
import os
import platform
import subprocess
import sys
import time
from collections.abc import Mapping, Sequence
from datetime import datetime, timezone
from pathlib import Path

from cgda._io import OUTPUT_MARK, atomic_write, check_output_folder, output_lock, read_json_object
from cgda.errors import SettingsError
from cgda.runner import reproductions  # noqa: F401  (registers cgda's own reproductions)
from cgda.runner.reproduction import FOLDER, REPRODUCTIONS, Reproduction, Trials, seed_text
from cgda.runner.sweep import RESULTS, Sweep, load_sweep, read_results, run_sweep

# The reproductions' seeds: 20 that no test, documented figure or tuning uses (those take 0-199). A
# reproduction's --seeds N takes the first N of them.
SEEDS: tuple[int, ...] = tuple(range(1000, 1020))
RESULTS_JSON = "results.json"
RESULTS_MD = "results.md"
WALL = "wall.json"


def get_reproduction(name: str) -> Reproduction:
    """The reproduction of that name; UnknownChoiceError listing the valid ones."""
    return REPRODUCTIONS.choose(name)


def seeds_of(n: int | None) -> tuple[int, ...]:
    """The first ``n`` of :data:`SEEDS` (all of them for None)."""
    if n is None:
        return SEEDS
    if not 1 <= n <= len(SEEDS):
        raise SettingsError(
            f"--seeds {n}: from 1 to {len(SEEDS)} (the reproductions' seeds are {SEEDS[0]}-{SEEDS[-1]})"
        )
    return SEEDS[:n]


def with_seeds(sweep: Sweep, seeds: Sequence[int]) -> Sweep:
    """``sweep`` with the cells of ``seeds`` only (each one of its own seeds).

    Its resolved form (``sweep.json``) keeps all its seeds, so that a reproduction run on a few seeds is
    continued on more with ``--resume``; the figures are made from the chosen seeds' records only.
    """
    missing = sorted(set(seeds) - set(sweep.seeds))
    if missing:
        raise SettingsError(f"{sweep.path}: seed {missing[0]} is not among the sweep's seeds")
    return dataclasses.replace(sweep, checked=tuple(cell for cell in sweep.checked if cell[1] in seeds))


def run_reproduction(
    name: str,
    out: str | os.PathLike,
    *,
    seeds: int | None = None,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    cache: str | os.PathLike | None = None,
    progress: bool = True,
    folder: Path = FOLDER,
) -> dict:
    """Run every part of reproduction ``name`` on its first ``seeds`` seeds into ``out``; write its results.

    Returns the content of ``out/results.json``. Each part's sweep goes into ``out/<part>/`` and keeps its own
    reports (:func:`cgda.runner.sweep_report.write_reports`); ``resume`` continues each part's
    ``results.jsonl``. The parts' sweep files are read from ``folder``. The wall time is summed over the runs
    that made the results (``out/wall.json``). One run at a time writes into ``out`` (a lock beside it).
    """
    reproduction = get_reproduction(name)
    chosen = seeds_of(seeds)
    sweeps = {
        part: with_seeds(load_sweep(reproduction.sweep_file(part, folder)), chosen) for part in reproduction.parts
    }
    out = Path(out)
    options = {"engine": engine, "workers": workers, "address": address}
    with output_lock(out, "the reproduction folder"):
        check_output_folder(out)
        if not resume and any((out / part / RESULTS).exists() for part in [*sweeps, *reproduction.trials]):
            raise SettingsError(f"{out} holds a reproduction's results: --resume continues it, or choose another --out")
        out.mkdir(parents=True, exist_ok=True)
        (out / OUTPUT_MARK).write_text("a reproduction's folder, written by cgda\n")
        start, started, load = time.monotonic(), datetime.now(timezone.utc), os.getloadavg()[0]
        parts = [*sweeps, *reproduction.trials]
        recorded = _recorded(out, parts)
        try:
            _run_parts(
                reproduction, sweeps, chosen, out, Path(cache) if cache else out / "cache", resume, progress, options
            )
        except BaseException:
            # Ctrl-C, SIGTERM (the CLI raises it) or a failure: the time it ran still went into the results.
            _add_wall(
                out, started, time.monotonic() - start, load, engine, workers, _recorded(out, parts) - recorded, True
            )
            raise
        wall = _add_wall(
            out, started, time.monotonic() - start, load, engine, workers, _recorded(out, parts) - recorded
        )
        records = {
            part: [r for r in read_results(out / part / RESULTS) if r["seed"] in chosen]
            for part in [*sweeps, *reproduction.trials]
        }
        results = {
            "name": name,
            "title": reproduction.title,
            "source": reproduction.source,
            "seeds": list(chosen),
            "parts": {part: _part_summary(_sweep_name(part, sweeps), records[part]) for part in records},
            "provenance": {**provenance(), "runs": wall},
            "figures": reproduction.analyse(records),
        }
        write_results(out, reproduction, results, reproduction.files(records))
    return results


def _run_parts(
    reproduction: Reproduction,
    sweeps: Mapping[str, Sweep],
    seeds: Sequence[int],
    out: Path,
    cache: Path,
    resume: bool,
    progress: bool,
    options: Mapping,
) -> None:
    """Each part's sweep (then its reports), then each part's trials."""
    from cgda.runner.sweep_report import write_reports

    for part, sweep in sweeps.items():
        if progress:
            print(f"reproduce {reproduction.name}: {part} ({len(sweep.checked)} cells)", file=sys.stderr, flush=True)
        counts = run_sweep(sweep, out / part, resume=resume, cache=cache, progress=progress, **options)
        write_reports(out / part, counts)
    for part, trials in reproduction.trials.items():
        if progress:
            total = len(trials.settings) * len(trials.seeds_of(seeds))
            print(f"reproduce {reproduction.name}: {part} ({total} trials)", file=sys.stderr, flush=True)
        run_trials(trials, trials.seeds_of(seeds), out / part, **options)


def run_trials(
    trials: Trials,
    seeds: Sequence[int],
    out: Path,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
) -> dict:
    """Run every (settings, seed) trial not yet in ``out/results.jsonl``, one job each; the counts.

    Each record: ``settings``, ``seed``, ``error`` (None, or the job's one line), ``success`` (None: a trial
    judges nothing), ``timing`` (``trial`` [s]) and the trial's figures.
    """
    from concurrent.futures import as_completed

    from cgda.runner.engines import check_engine, make_engine
    from cgda.runner.sweep import cell_id

    workers = check_engine(engine, workers, address)
    with output_lock(out, "the trials' folder"):
        out.mkdir(parents=True, exist_ok=True)
        (out / OUTPUT_MARK).write_text("a reproduction's trials, written by cgda\n")
        finished = {cell_id(r["settings"], r["seed"]) for r in read_results(out / RESULTS)}
        # Seed by seed: a run cut short leaves whole seeds (every setting of its first seeds).
        todo = [(s, seed) for seed in seeds for s in trials.settings if cell_id(s, seed) not in finished]
        counts = {"cells": len(trials.settings) * len(seeds), "resumed": 0, "run": 0, "failed": 0}
        counts["resumed"] = counts["cells"] - len(todo)
        with (
            make_engine(engine, workers, plugins=(), search=(), address=address) as pool,
            open(out / RESULTS, "a", encoding="utf-8") as stream,
        ):
            futures = {pool.submit(trials.function, seed, settings): (settings, seed) for settings, seed in todo}
            for future in as_completed(futures):
                settings, seed = futures[future]
                ok, value, seconds = future.result()
                record = {"settings": settings, "seed": seed, "error": None if ok else str(value), "success": None}
                record.update({**(value if ok else {}), "timing": {"trial": seconds}})
                stream.write(json.dumps(record) + "\n")
                stream.flush()
                os.fsync(stream.fileno())
                counts["run"] += 1
                counts["failed"] += not ok
    return counts


def write_results(out: Path, reproduction: Reproduction, results: Mapping, files: Mapping[str, bytes]) -> None:
    """``results.json``, ``results.md`` (made from it) and the figures it cites, into ``out``."""
    for file_name, content in files.items():
        atomic_write(out / file_name, content)
    atomic_write(out / RESULTS_JSON, json.dumps(results, indent=1, allow_nan=False) + "\n")
    atomic_write(out / RESULTS_MD, results_markdown(reproduction, results))


def results_markdown(reproduction: Reproduction, results: Mapping) -> str:
    """``results.md``: the title, the reproduction's own body, then how the figures were made."""
    provenance = results["provenance"]
    runs = provenance["runs"]
    wall = sum(run["wall_s"] for run in runs)
    seeds = results["seeds"]
    lines = [
        f"# {results['title']}",
        "",
        f"Made by `cgda reproduce {results['name']}` (generated: do not edit; `cgda reproduce "
        f"{results['name']} --publish` copies it into the documentation). Beside: {results['source']}.",
        "",
        reproduction.render(results).rstrip(),
        "",
        "## How these figures were made",
        "",
        f"- seeds: {len(seeds)}, {seed_text(seeds)} (cgda.runner.reproduce.SEEDS: never used in development)",
        f"- commit: {provenance['commit']} (the figures' analysis; each run's below)",
        f"- machine: {provenance['machine']}",
        f"- wall time: {_hours(wall)} over {len(runs)} run(s) ({'; '.join(map(_run_text, runs))})",
        "",
        "| part | cells | failed | median seconds per cell by step (as computed; a taught set is shared per seed) |",
        "|---|---|---|---|",
    ]
    for part, summary in results["parts"].items():
        steps = ", ".join(f"{step} {seconds:.1f}" for step, seconds in summary["median_seconds"].items())
        lines.append(f"| {part} | {summary['cells']} | {summary['failed']} | {steps or '-'} |")
    return "\n".join(lines) + "\n"


def _run_text(run: Mapping) -> str:
    workers = "every core" if run["workers"] is None else f"{run['workers']} worker(s)"
    commit = f", commit {run['commit']}" if "commit" in run else ""
    return (
        f"{_hours(run['wall_s'])} from {run['started']}, {run['cells_run']} cells run, {run['engine']} on {workers}, "
        f"load {run['load']:.1f}{commit}{', interrupted' if run.get('interrupted') else ''}"
    )


def _hours(seconds: float) -> str:
    minutes = seconds / 60
    return f"{minutes / 60:.1f} h" if minutes >= 90 else f"{minutes:.1f} min"


def _sweep_name(part: str, sweeps: Mapping[str, Sweep]) -> str:
    return f"experiments/reproduce/{sweeps[part].path.name}" if part in sweeps else f"{part} (trials)"


def _part_summary(sweep: str, records: Sequence[Mapping]) -> dict:
    """A part's sweep file, its cells and failures, and each step's median seconds over its cells."""
    import numpy as np

    steps: dict[str, list[float]] = {}
    for record in records:
        for step, seconds in record.get("timing", {}).items():
            steps.setdefault(step, []).append(seconds)
    return {
        "sweep": sweep,
        "cells": len(records),
        "failed": sum(record["error"] is not None for record in records),
        "median_seconds": {step: float(np.median(values)) for step, values in steps.items()},
    }


def _recorded(out: Path, parts: Sequence[str]) -> int:
    """How many cells (or trials) the parts' ``results.jsonl`` hold."""
    return sum(len(read_results(out / part / RESULTS)) for part in parts if (out / part / RESULTS).exists())


def _add_wall(
    out: Path,
    started: datetime,
    seconds: float,
    load: float,
    engine: str,
    workers: int | None,
    cells_run: int,
    interrupted: bool = False,
) -> list:
    """This run's wall time appended to ``out/wall.json``'s, an interrupted run's too (``interrupted``), so that the
    time a reproduction took is the sum over every run that made its records."""
    path = out / WALL
    runs = read_json_object(path).get("runs", []) if path.exists() else []
    runs.append(
        {
            "started": started.strftime("%Y-%m-%d %H:%M UTC"),
            "wall_s": round(seconds, 1),
            "load": round(load, 2),
            "engine": engine,
            "workers": workers,
            "cells_run": cells_run,
            "commit": provenance()["commit"],
            **({"interrupted": True} if interrupted else {}),
        }
    )
    atomic_write(path, json.dumps({"runs": runs}, indent=1) + "\n")
    return runs


def provenance() -> dict:
    """The commit cgda was run from (``+dirty`` with uncommitted changes; ``unknown`` outside a clone) and the
    machine: its name, processor, cores and Python."""
    root = Path(__file__).resolve().parents[2]
    try:
        commit = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "--short=12", "HEAD"], capture_output=True, text=True, check=True
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        commit += "+dirty" if dirty else ""
    except (OSError, subprocess.CalledProcessError):
        commit = "unknown"
    machine = (
        f"{platform.node()}, {platform.machine()} {platform.processor() or platform.system()}, "
        f"{os.cpu_count()} cores, Python {platform.python_version()}"
    )
    return {"commit": commit, "machine": machine}
