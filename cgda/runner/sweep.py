"""``cgda sweep``: selection settings x seeds, each cell an experiment run end to end and scored.

A sweep file names a base experiment and a grid::

    base = "block_moving.toml"       # relative to the sweep file; its sections may be overridden below
    [teach]
    width = 320
    [sweep]
    seeds = [0, 1, 2]
    verify = "kinematic"             # or "camera"
    plugins = ["my_stages"]          # imported first, in every worker (found beside the sweep file too)
    [sweep.grid]                     # the cross product of these lists: any [select], [generalize], [execute] key,
    "select.normalization" = ["none", "minmax"]      # or one of the task's [perturb] and [world] (dotted within
    "select.alpha" = [0.5, 1.0]                      # a table: "world.masses.green")
    [world.randomize]                # the task's world drawn per seed (cgda.runner.world)
    friction = [0.4, 1.0]

Everything is checked before any work starts: a bad file ends with one line naming it and the key.
The output folder holds ``sweep.json`` (the sweep as resolved), ``results.jsonl`` (one line per finished
cell, appended and flushed as each finishes: ``--resume`` computes only the cells missing from it), the
step cache (``cache/``, unless another is named), and the reports of :mod:`cgda.runner.sweep_report`.
"""

from __future__ import annotations

import copy
import itertools
import json
import math
import os
import sys
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from cgda._io import OUTPUT_MARK, atomic_write, check_output_folder, output_lock, refuse_overlap
from cgda.errors import CGDAError, InputError, SettingsError
from cgda.plugins import load_plugins
from cgda.progress import ProgressLine
from cgda.runner.cache import Cache, canonical
from cgda.runner.config import DEFAULTS, MAX_SEED, check, config_text, load_config, read_toml, toml_value
from cgda.runner.engines import check_engine, make_engine
from cgda.runner.pipeline import Done, Pipeline, inputs_of
from cgda.runner.steps import VERIFY_MODES, Cell
from cgda.runner.world import set_dotted, world_report
from cgda.tasks import Task, get_task

GRID_SECTIONS = ("select", "generalize", "execute", "perturb", "world")
# Sections whose keys the task declares (cgda.tasks.Task.perturbation_schema, world_schema): a grid's key there is
# checked in each cell's configuration, against the task's schema.
TASK_SECTIONS = ("perturb", "world")
SWEEP_KEYS = ("seeds", "verify", "plugins", "grid")
RESULTS = "results.jsonl"
RESOLVED = "sweep.json"


@dataclass(frozen=True)
class Sweep:
    """A sweep file, read and checked.

    Attributes
    ----------
    path : Path
    base : dict
        The experiment configuration every cell starts from (the base file, the sweep's inline sections).
    grid : dict of str to list
        Dotted keys (``"select.alpha"``) to the values tried, in the file's order.
    seeds : tuple of int
    verify : {"kinematic", "camera"}
    plugins : tuple of str
    checked : tuple of (dict, int, dict or str)
        Per cell: its settings, its seed, and its whole configuration checked (or why it cannot work).
    """

    path: Path
    base: dict
    grid: dict
    seeds: tuple[int, ...]
    verify: str
    plugins: tuple[str, ...]
    checked: tuple = ()  # (settings, seed, config or error) per cell, from load_sweep
    search: tuple[str, ...] = ()  # where the workers look for plugin modules: the sweep's and the base's folders

    def cells(self) -> list[tuple[dict, int, Cell | str]]:
        """(settings, seed, cell) for every combination of the grid's values (the last key varying fastest) and
        seed (faster still); in place of the cell, the one-line error of a combination that cannot work."""
        return [
            (settings, seed, config if isinstance(config, str) else Cell(config, self.verify))
            for settings, seed, config in self.checked
        ]

    def inputs(self) -> dict[str, Path]:
        """What the sweep reads, which none of its outputs may be, hold or lie in: the sweep file and every set
        of recorded demonstrations a cell is taught from ({what it is: its path})."""
        found = {"the sweep file": self.path}
        sources = {
            Path(source)
            for _, _, config in self.checked
            if not isinstance(config, str) and config.get("demonstrations", {}).get("from") is not None
            # A join reads several folders.
            for source in _as_list(config["demonstrations"]["from"])
        }
        for number, source in enumerate(sorted(sources), 1):
            found["the recorded demonstrations" + (f" #{number}" if len(sources) > 1 else "")] = source
        return found

    def resolved(self) -> dict:
        """What decides the sweep's results, as JSON: a resumed sweep must match it."""
        return {
            "base": self.base,
            "grid": self.grid,
            "seeds": list(self.seeds),
            "verify": self.verify,
            "plugins": list(self.plugins),
        }


def sweep_text(
    base: str | os.PathLike,
    *,
    seeds: Sequence[int],
    grid: Mapping[str, Sequence] | None = None,
    sections: Mapping[str, Mapping] | None = None,
    **sweep: object,
) -> str:
    """A sweep file's text, as :func:`load_sweep` reads it: ``base`` (the base experiment's path), ``sections``
    ({section: {key: value}}) overriding the base's keys, and the [sweep] table: ``seeds``, ``grid``
    ({"section.key": [values]}) and its other keys (``verify``, ``plugins``)."""
    tables = {**(sections or {}), "sweep": {"seeds": list(seeds), **sweep}}
    if grid:
        tables["sweep.grid"] = {key: list(values) for key, values in grid.items()}
    return f"base = {toml_value(Path(base).as_posix())}\n\n" + config_text(tables)


def cell_id(settings: Mapping, seed: int) -> str:
    return canonical({"settings": settings, "seed": seed})


# --------------------------------------------------------------------------------------- reading the file


def load_sweep(path: str | os.PathLike) -> Sweep:
    """Read and check a sweep file, importing its plugins (their stages are then valid names).

    Each grid value is checked in the base experiment (its type, range and registered name, and the rules
    it must meet with the base's other keys); a combination of values that cannot work together is not
    refused here but recorded as that cell's error.

    Raises
    ------
    InputError
        Naming the file and the key: a missing or bad base, an unknown section or key, a grid key that is
        not ``section.key`` of [select], [generalize] or [execute], an empty list, a value that cannot work,
        a plugin that does not import.
    """
    path = Path(path)
    loaded = read_toml(path)
    unknown = sorted(set(loaded) - {"base", "sweep", *DEFAULTS})
    if unknown:
        raise InputError(path, f"unknown section or key {unknown[0]!r} (valid: base, sweep, {', '.join(DEFAULTS)})")
    table = loaded.get("sweep", {})
    if not isinstance(table, Mapping):
        raise InputError(path, "[sweep] must be a table")
    unknown = sorted(set(table) - set(SWEEP_KEYS))
    if unknown:
        raise InputError(path, f"[sweep] unknown key {unknown[0]!r} (valid: {', '.join(SWEEP_KEYS)})")
    # Plugins first: their stages are names the base and the grid may use.
    plugins = _list(path, "plugins", table.get("plugins", []), empty=True)
    if not all(isinstance(name, str) for name in plugins):
        raise InputError(path, f"[sweep] plugins: module names expected, not {plugins!r}")
    try:
        load_plugins(plugins, [path.parent])
    except CGDAError as error:
        raise InputError(path, f"[sweep] plugins: {error}") from None
    base = _base(path, loaded)
    # The base's own plugins are the workers' too.
    plugins = plugins + [name for name in base["experiment"]["plugins"] if name not in plugins]

    seeds = _list(path, "seeds", table.get("seeds", [base["experiment"]["seed"]]))
    if not all(isinstance(seed, int) and not isinstance(seed, bool) and 0 <= seed <= MAX_SEED for seed in seeds):
        raise InputError(path, f"[sweep] seeds: integers from 0 to {MAX_SEED} expected, not {seeds!r}")
    if len(set(seeds)) != len(seeds):
        raise InputError(path, f"[sweep] seeds: a seed is listed twice in {seeds!r}")
    verify = table.get("verify", "kinematic")
    if verify not in VERIFY_MODES:
        raise InputError(path, f"[sweep] verify: unknown mode {verify!r} (valid: {', '.join(VERIFY_MODES)})")
    grid = table.get("grid", {})
    if not isinstance(grid, Mapping):
        raise InputError(path, "[sweep.grid] must be a table")
    grid = {dotted: _grid_values(path, dotted, values) for dotted, values in grid.items()}
    search = tuple(
        dict.fromkeys(str(folder.resolve()) for folder in (path.parent, (path.parent / loaded["base"]).parent))
    )
    return Sweep(
        path, base, grid, tuple(seeds), verify, tuple(plugins), _checked_cells(path, base, grid, seeds), search
    )


def _base(path: Path, loaded: Mapping) -> dict:
    """The base experiment (relative to the sweep file), the sweep's own sections over it, checked."""
    if not isinstance(loaded.get("base"), str):
        raise InputError(
            path, 'base: the base experiment is missing (valid: a file name, for example base = "block_moving.toml")'
        )
    base = load_config(path.parent / loaded["base"])
    for section in DEFAULTS:
        if section in loaded:
            if not isinstance(loaded[section], Mapping):
                raise InputError(path, f"[{section}] must be a table")
            base[section].update(loaded[section])
    # The base's paths are absolute already; the sweep's own are relative to the sweep file.
    return check(base, path, path.parent)


def _list(path: Path, key: str, values: object, empty: bool = False) -> list:
    if not isinstance(values, list):
        raise InputError(path, f"[sweep] {key}: a list expected, not {values!r}")
    if not values and not empty:
        raise InputError(path, f"[sweep] {key}: the list is empty")
    return values


def _grid_values(path: Path, dotted: str, values: object) -> list:
    """The grid's values for ``dotted``: a list, not empty, no value twice."""
    where = f'[sweep.grid] "{dotted}"'
    section, _, key = dotted.partition(".")
    if section not in GRID_SECTIONS or not key:
        raise InputError(path, f"{where}: a grid key is section.key (valid sections: {', '.join(GRID_SECTIONS)})")
    if key not in DEFAULTS[section] and section not in TASK_SECTIONS:
        raise InputError(path, f"{where}: unknown key {key!r} in [{section}] (valid: {', '.join(DEFAULTS[section])})")
    if not isinstance(values, list):
        raise InputError(path, f"{where}: a list of values expected, not {values!r}")
    if not values:
        raise InputError(path, f"{where}: the list is empty")
    if len({canonical(v) for v in values}) != len(values):
        raise InputError(path, f"{where}: a value is listed twice in {values!r}")
    return values


def _checked_cells(path: Path, base: Mapping, grid: Mapping[str, list], seeds: Sequence[int]) -> tuple:
    """(settings, seed, config or one-line error) per cell; an InputError for a grid value that no cell can
    use (every cell with it fails the check: a wrong type, an unknown name, a rule it breaks with the base).

    The blame goes to a value whose error names its own key, where there is one.
    """
    cells: list[tuple[dict, int, dict | str]] = []
    for values in itertools.product(*grid.values()):
        settings = dict(zip(grid, values))
        for seed in seeds:
            config = copy.deepcopy(base)
            config["experiment"]["seed"] = seed
            try:
                for dotted, value in settings.items():
                    section, key = dotted.split(".", 1)
                    set_dotted(config[section], key, value)
                cells.append((settings, seed, check(config, path, path.parent)))
            except InputError as error:
                cells.append((settings, seed, str(error).split(": ", 1)[1]))
            except KeyError:
                cells.append((settings, seed, f"[{section}] {key}: a key inside a value that is not a table"))
    unusable = []
    for dotted, tried in grid.items():
        for value in tried:
            errors = [c for s, _, c in cells if canonical(s[dotted]) == canonical(value)]
            if all(isinstance(c, str) for c in errors):
                section, key = dotted.split(".", 1)
                unusable.append((f"[{section}] {key}" not in str(errors[0]), dotted, value, str(errors[0])))
    if unusable:
        _, dotted, value, first = min(unusable, key=lambda u: u[0])
        raise InputError(path, f'[sweep.grid] "{dotted}": {value!r}: {first}')
    return tuple(cells)


# ------------------------------------------------------------------------------------------- results


def _json_file(path: Path) -> object:
    """A JSON file's content, or an InputError naming it (a folder's ``sweep.json`` someone rewrote)."""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (UnicodeDecodeError, ValueError) as error:  # ValueError: bad JSON, or a number beyond int's digits
        raise InputError(path, f"not valid JSON ({str(error).splitlines()[0]})") from None


def read_results(path: Path) -> list[dict]:
    """The finished cells in ``results.jsonl``; a last line cut short by a kill is dropped (and the file
    rewritten without it, so that appending goes on from whole lines)."""
    if not path.exists():
        return []
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as error:
        raise InputError(path, f"not UTF-8 text ({error.reason} at byte {error.start})") from None
    lines = text.splitlines(keepends=True)
    records = []
    for number, line in enumerate(lines, 1):
        try:
            record = json.loads(line, parse_float=_finite)
        except ValueError:
            if number < len(lines) or line.endswith("\n"):
                raise InputError(path, "not a line of JSON", number) from None
            atomic_write(path, "".join(lines[:-1]))  # a last line cut short by a kill
            continue
        if not _is_record(record):
            raise InputError(path, "not a cell's record (an object with its settings and seed)", number)
        records.append(record)
    return records


def _finite(text: str) -> float:
    """A JSON number as a float; one beyond float's range (1e999) is refused, not read as inf (the records
    write inf as Infinity)."""
    number = float(text)
    if not math.isfinite(number):
        raise ValueError(f"{text} is out of range")
    return number


def _is_record(record: object) -> bool:
    """Whether ``record`` holds what resuming a sweep reads of a finished cell (its settings and seed)."""
    return (
        isinstance(record, dict)
        and isinstance(record.get("settings"), dict)
        and isinstance(record.get("seed"), int)
        and not isinstance(record.get("seed"), bool)
    )


class _Results:
    """``results.jsonl``, opened for appending: each record is written, flushed and synced as it comes."""

    def __init__(self, path: Path):
        self.stream = open(path, "a", encoding="utf-8")

    def append(self, record: dict) -> None:
        self.stream.write(json.dumps(record, allow_nan=True) + "\n")
        self.stream.flush()
        os.fsync(self.stream.fileno())

    def close(self) -> None:
        self.stream.close()


def cell_record(settings: Mapping, seed: int, done: Done, pipeline: Pipeline, truth: Task) -> dict:
    """One line of ``results.jsonl``: the cell's settings (the grid's), seed, ``error`` (None, or one line),
    ``success`` (None until a step judges it), what each step the cell reached adds (:meth:`Step.record`, in
    the steps' order: the selection's settings and its scores against ``truth``, the execution, the outcome),
    ``score`` (the task's ranking number, :func:`task_score`), ``world`` (the task's world values the cell ran
    in, :func:`cgda.runner.world.world_report`) and ``timing`` [s] of each of its steps."""
    record: dict = {"settings": dict(settings), "seed": seed, "error": done.error, "success": None}
    for step in pipeline.steps:
        if step.name in done.keys:
            result = pipeline.stored.result(step.name, done.keys[step.name])
            record.update(step.record(result, inputs_of(step, done, pipeline.stored), truth))
    record["score"] = task_score(truth, record.get("outcome"))
    record["world"] = world_report(done.cell.config)
    record["timing"] = {step: pipeline.stored.seconds(step, key) for step, key in done.keys.items()}
    return record


def task_score(task: Task, outcome: Mapping | None) -> dict | None:
    """The number ``task`` ranks settings by (:attr:`cgda.tasks.Task.ranking`) in a cell's ``outcome``, as
    ``{"key", "better", "value"}``: the perceived one where the camera looked, else the prediction's; None for
    a task without a ranking or a cell without an outcome."""
    judged = (outcome or {}).get("perceived") or (outcome or {}).get("predicted") or {}
    if task.ranking is None or task.ranking.key not in judged:
        return None
    return {"key": task.ranking.key, "better": task.ranking.better, "value": judged[task.ranking.key]}


# ------------------------------------------------------------------------------------------ the sweep


def prepare_output(sweep: Sweep, out: Path, resume: bool, cache: Path | None = None) -> list[dict]:
    """Check the output folder (and ``cache``) against the sweep before anything is written; the records to
    keep. A sweep's folder is cgda's own (it holds :data:`~cgda._io.OUTPUT_MARK`, or an earlier sweep's
    results): a folder with other files is refused, so a sweep never writes among a user's files."""
    refuse_overlap({"--out": out, "--cache": cache}, sweep.inputs())
    results = out / RESULTS
    if not results.exists():  # a sweep's results (of a cgda before OUTPUT_MARK) make the folder cgda's
        check_output_folder(out, except_for=cache)
    if not resume:
        if results.exists():
            raise SettingsError(
                f"{out} holds a sweep's results already: --resume continues it, or choose another --out"
            )
        return []
    resolved = out / RESOLVED
    if resolved.exists() and _json_file(resolved) != json.loads(json.dumps(sweep.resolved())):
        raise SettingsError(f"{out} holds the results of another sweep ({RESOLVED} differs); choose another --out")
    return read_results(results)


def run_sweep(
    sweep: Sweep,
    out: str | os.PathLike,
    *,
    engine: str = "local",
    workers: int | None = None,
    address: str | None = None,
    resume: bool = False,
    cache: str | os.PathLike | None = None,
    progress: bool = True,
    truth: Callable[[str], Task] | None = None,
) -> dict:
    """Run every cell not yet in ``out/results.jsonl``; return the counts of what was requested and done.

    The counts: ``cells`` (all), ``resumed`` (already in results.jsonl), ``run``, ``failed``, and per
    step ``requested`` (by the cells run), ``computed``, ``cached`` (found stored).
    """
    workers = check_engine(engine, workers, address)
    out = Path(out)
    # One writer: a second sweep into the same folder would record every cell twice.
    with output_lock(out, "the sweep folder"):
        previous = prepare_output(sweep, out, resume, None if cache is None else Path(cache))
        finished = {cell_id(r["settings"], r["seed"]) for r in previous}
        cells = sweep.cells()
        todo = [(s, seed, cell) for s, seed, cell in cells if cell_id(s, seed) not in finished]
        truth = truth or get_task
        out.mkdir(parents=True, exist_ok=True)
        (out / OUTPUT_MARK).write_text("a sweep's folder, written by cgda\n")
        atomic_write(out / RESOLVED, json.dumps(sweep.resolved(), indent=1) + "\n")
        counts = {"cells": len(cells), "resumed": len(cells) - len(todo), "run": 0, "failed": 0, "cached": 0}
        line = ProgressLine(progress, sys.stderr)
        results = _Results(out / RESULTS)
        start = time.monotonic()
        by_cell = {id(cell): (settings, seed) for settings, seed, cell in todo}

        def record(entry: dict, computed: bool) -> None:
            results.append(entry)
            counts["run"] += 1
            counts["failed"] += entry["error"] is not None
            counts["cached"] += entry["error"] is None and not computed
            line.show(_progress_text(counts, len(todo), time.monotonic() - start), final=counts["run"] == len(todo))

        def finished_cell(done: Done) -> None:
            settings, seed = by_cell[id(done.cell)]
            record(cell_record(settings, seed, done, pipeline, truth(done.cell.task)), bool(done.computed))

        try:
            with make_engine(engine, workers, plugins=sweep.plugins, search=sweep.search, address=address) as pool:
                pipeline = Pipeline(Cache(cache or out / "cache"), pool)
                for settings, seed, cell in todo:
                    if isinstance(cell, str):  # settings that cannot work together: recorded, nothing run
                        record(
                            {
                                "settings": dict(settings),
                                "seed": seed,
                                "error": f"settings: {cell}",
                                "success": None,
                                "timing": {},
                            },
                            False,
                        )
                pipeline.run([cell for _, _, cell in todo if not isinstance(cell, str)], finished_cell)
        finally:
            line.end()
            results.close()
        return {**counts, "requested": pipeline.requested, "computed": pipeline.computed, "cached": pipeline.cached}


def _progress_text(counts: dict, total: int, elapsed: float) -> str:
    """Cells done (those that computed nothing of their own: cached), failed, and the time left."""
    done = counts["run"]
    left = elapsed / done * (total - done) if done else float("nan")
    return (
        f"sweep: {done}/{total} cells done ({counts['cached']} cached, {counts['failed']} failed), "
        f"{_duration(left)} left"
    )


def _duration(seconds: float) -> str:
    if seconds != seconds:
        return "?"
    minutes, seconds = divmod(int(round(seconds)), 60)
    return f"{minutes} min {seconds:02d} s" if minutes else f"{seconds} s"


def _as_list(value: str | list[str]) -> list[str]:
    return value if isinstance(value, list) else [value]
