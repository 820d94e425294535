"""The ``cgda`` command: select, generalize, recognize, teach, run, sweep, datasets, join.

Bad input ends with one line on standard error naming the file (and line) and exit status 2.
The simulator is imported only by the commands that need it, so ``cgda select`` starts fast without it.
"""

from __future__ import annotations

import argparse
import contextlib
import math
import os
import re
import signal
import sys
import threading
from collections.abc import Sequence
from pathlib import Path

from cgda.errors import CGDAError, SettingsError
from cgda.stages import DISSIMILARITIES, FILTERS, MAPPINGS, NORMALIZATIONS, REDUCTIONS

EXIT_BUG, EXIT_BAD_INPUT, EXIT_INTERRUPTED, EXIT_TERMINATED = 1, 2, 130, 143


class _Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one line, as every other error of the tool."""

    def error(self, message: str) -> None:  # type: ignore[override]
        self.exit(EXIT_BAD_INPUT, f"{self.prog}: error: {message}\n")


_INTEGER = re.compile(r"[+-]?[0-9]+")


def integer(text: str) -> int:
    """An option's integer as a person writes it: ASCII digits with a sign at most (Python's ``int`` also takes
    ``1_000``, spaces around it and other scripts' digits, which argparse then reports as this ValueError)."""
    if not _INTEGER.fullmatch(text):
        raise ValueError(text)
    return int(text)


def number(text: str) -> float:
    """An option's number as ``float`` reads it, but written plainly: ASCII, no ``1_000``, no spaces around it
    (``nan`` and ``inf`` pass here, for the option's own check to say they are not finite)."""
    if "_" in text or not text.isascii() or text != text.strip():
        raise ValueError(text)
    return float(text)


def _add_plugin_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--plugin",
        action="append",
        default=[],
        metavar="MODULE|FILE.py",
        help="import an installed MODULE, or the file FILE.py, first, for what it registers: stages, strategies, engines, tasks (repeatable)",
    )


def _plugins_named(argv: Sequence[str]) -> list[str]:
    """The ``--plugin`` modules, read before the parser is built: their stages become valid choices."""
    early = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    _add_plugin_option(early)
    return early.parse_known_args(argv)[0].plugin


def _add_select(commands) -> None:
    parser = commands.add_parser(
        "select",
        help="DMF: keep the consistent demonstrations and relevant features",
        description="Dissimilarity Mapping Filtering on a folder of demonstrations.",
    )
    parser.add_argument("path", type=Path, help="folder of demonstration files, or one .npz archive")
    parser.add_argument("--normalization", choices=list(NORMALIZATIONS), default="none")
    parser.add_argument("--limits", type=Path, help='JSON {"feature": [lo, hi], ...} for --normalization physical')
    parser.add_argument("--reduction", choices=list(REDUCTIONS), default="columns")
    parser.add_argument("--dissimilarity", choices=list(DISSIMILARITIES), default="dtw")
    parser.add_argument("--mapping", choices=list(MAPPINGS), default="sum")
    parser.add_argument("--filter", choices=list(FILTERS), default="zscore")
    parser.add_argument("--alpha", type=number, default=0.5, help="discard where z > alpha (default 0.5)")
    parser.add_argument("--band", type=integer, help="Sakoe-Chiba half-width of the DTW (default: no window)")
    parser.add_argument("--no-demonstration-selection", action="store_true")
    parser.add_argument("--no-feature-selection", action="store_true")
    _add_columns(parser)
    parser.add_argument("--json", dest="json_path", help="write the selection JSON to FILE ('-': stdout)")
    parser.add_argument("--out", type=Path, help="write the kept demonstrations, the JSON and the plots here")
    parser.add_argument("--n-jobs", type=integer, default=-1, help="threads for the DTW matrices (-1: all cores)")
    _add_join_options(parser)
    _add_plugin_option(parser)
    parser.set_defaults(run=_select)


def _input_folder(path: Path) -> Path:
    """What an input of demonstrations covers: its folder, since a file's neighbours (demonstrations.json) are read too."""
    return path if path.is_dir() else path.parent


def _read_limits(path: Path | None) -> dict | None:
    if path is None:
        return None
    from cgda._io import read_json_object

    return read_json_object(path, 'a JSON object {"feature": [lo, hi], ...}')


def _check_outputs(inputs: dict, folders: dict, files: dict) -> None:
    """Before any work: every output folder and file (option -> path, None when not given) apart from the
    inputs and from each other, and each one writable as what it is."""
    from cgda._io import check_output_file, check_output_folder, refuse_output_clash, refuse_overlap

    refuse_overlap({**folders, **files}, inputs)
    refuse_output_clash({**folders, **files})
    for option, folder in folders.items():
        if folder is not None:
            check_output_folder(folder, option)
    for option, file in files.items():
        if file is not None and str(file) != "-":
            check_output_file(file, option)


def _select(args: argparse.Namespace) -> int:
    from cgda._io import output_lock

    if args.no_demonstration_selection and args.no_feature_selection:
        raise SettingsError("--no-demonstration-selection and --no-feature-selection leave nothing to do")
    if args.normalization == "physical" and args.limits is None:
        raise SettingsError("--normalization physical needs --limits FILE")
    from cgda.runner.config import check_options

    check_options("select", {"alpha": args.alpha, "band": args.band})
    inputs = {"the input folder": _input_folder(args.path), **_join_inputs(args.join), "the limits file": args.limits}
    _check_outputs(inputs, {"--out": args.out}, {"--json": args.json_path})
    # Held from before the work: a second `cgda select --out` of the same folder is refused at once.
    with output_lock(args.out) if args.out is not None else contextlib.nullcontext():
        return _selected(args)


def _selected(args: argparse.Namespace) -> int:
    from cgda._io import assembled_folder, atomic_write
    from cgda.report import json_text, write_selection
    from cgda.selection import dmf

    demonstrations = _read_sets(args, [args.path, *args.join]).demonstrations
    result = dmf(
        demonstrations,
        demonstration_selection=not args.no_demonstration_selection,
        feature_selection=not args.no_feature_selection,
        normalization=args.normalization,
        reduction=args.reduction,
        dissimilarity=args.dissimilarity,
        mapping=args.mapping,
        filter=args.filter,
        alpha=args.alpha,
        limits=_read_limits(args.limits),
        band=args.band,
        n_jobs=args.n_jobs,
    )
    for warning in result.warnings:
        print(f"cgda select: warning: {warning}", file=sys.stderr)
    text = json_text(result.to_dict())
    if args.out is not None:
        with assembled_folder(args.out) as folder:
            write_selection(result, folder)
    if args.json_path == "-":
        sys.stdout.write(text)
    elif args.json_path:
        atomic_write(Path(args.json_path), text)
    if args.json_path != "-":
        _summary(result)
    return 0


def _summary(result) -> None:
    for selection in (result.demonstrations, result.features):
        if selection is not None:
            print(
                f"{selection.kind}: kept {len(selection.kept)} of {len(selection.names)}; discarded: "
                f"{', '.join(selection.discarded) or 'none'}"
            )


def _add_columns(parser) -> None:
    parser.add_argument("--time-column", type=integer, default=1, help="headerless files: the time column (1)")
    parser.add_argument(
        "--first-feature-column", type=integer, default=2, help="headerless files: the first feature column (2)"
    )


def _add_generalize(commands) -> None:
    parser = commands.add_parser(
        "generalize",
        help="average a folder of demonstrations into a goal",
        description="Generalize demonstrations into a goal trajectory (normalized time, then the features).",
    )
    parser.add_argument("path", type=Path, help="folder of demonstration files, or one .npz archive")
    parser.add_argument("--method", choices=("lab", "dba"), default="lab")
    points = parser.add_mutually_exclusive_group()
    points.add_argument("--intervals", type=integer, help="K goal points (dba: resampled to K)")
    points.add_argument(
        "--interval-seconds",
        type=number,
        help="lab: K from the durations, one point per T seconds (10, the lab's paint)",
    )
    parser.add_argument(
        "--lab-compatible",
        action="store_true",
        help="lab: exactly xgnitive's cgda-generalization.py (leaves out each last sample)",
    )
    parser.add_argument(
        "--demonstrated-ends",
        action="store_true",
        help="lab: start and end at the demonstrations' mean first and last samples",
    )
    parser.add_argument("--features", help="comma-separated features to keep, in this order")
    _add_columns(parser)
    _add_join_options(parser)
    parser.add_argument("--out", type=Path, required=True, help="GOAL.csv or GOAL.json")
    parser.set_defaults(run=_generalize)


def _generalize(args: argparse.Namespace) -> int:
    from cgda._io import output_lock
    from cgda.runner.goal_files import GOAL_SUFFIXES

    if args.out.suffix.lower() not in GOAL_SUFFIXES:
        raise SettingsError(f"--out {args.out}: a goal is written as {' or '.join(GOAL_SUFFIXES)}")
    if args.method == "dba" and (args.lab_compatible or args.demonstrated_ends or args.interval_seconds is not None):
        raise SettingsError("--lab-compatible, --demonstrated-ends and --interval-seconds are for --method lab")
    _check_outputs({"the input folder": _input_folder(args.path), **_join_inputs(args.join)}, {}, {"--out": args.out})
    with output_lock(args.out):
        return _generalized(args)


def _generalized(args: argparse.Namespace) -> int:
    import numpy as np

    from cgda.demonstrations import check_point_count
    from cgda.errors import InputError
    from cgda.generalization import NotFiniteError, generalize
    from cgda.runner.goal_files import save_goal

    names = [name.strip() for name in args.features.split(",")] if args.features else []
    repeated = sorted({name for name in names if names.count(name) > 1})
    if repeated:
        raise SettingsError(f"--features {args.features}: {', '.join(map(repr, repeated))} named twice")
    demonstrations = _read_sets(args, [args.path, *args.join]).demonstrations
    if names:
        demonstrations = demonstrations.select_features(names)
    if args.intervals is not None:
        check_point_count(demonstrations, args.intervals, "--intervals")
    if args.method == "lab":
        options: dict = {
            "n_intervals": args.intervals,
            "lab_compatible": args.lab_compatible,
            "demonstrated_ends": args.demonstrated_ends,
        }
        if args.interval_seconds is not None:
            options["interval_seconds"] = args.interval_seconds
    else:
        options = {"n_points": args.intervals}
    # Overflow in huge values is not silent: the goal refuses values that are not finite, named here.
    with np.errstate(all="ignore"):
        try:
            goal = generalize(demonstrations, args.method, **options)
        except NotFiniteError:
            goal = None
    # DBA's alignment costs overflow before its goal does: then it aligned nothing and the goal is wrong.
    if goal is None or not all(map(math.isfinite, _numbers(goal.details))):
        largest = max(float(np.abs(d.values).max()) for d in demonstrations)
        raise InputError(
            args.path,
            f"the {args.method} generalization overflowed: the values (largest |value| {largest:g}) are too "
            "large for its sums; rescale them (smaller units)",
        )
    save_goal(goal, args.out)
    print(
        f"goal of {goal.n_points} points ({', '.join(goal.feature_names)}) from {len(demonstrations)} "
        f"demonstrations written to {args.out}"
    )
    return 0


def _numbers(value: object) -> list[float]:
    """Every number (not a bool) in a JSON-like value of dicts, lists and tuples."""
    if isinstance(value, dict):
        return [number for item in value.values() for number in _numbers(item)]
    if isinstance(value, (list, tuple)):
        return [number for item in value for number in _numbers(item)]
    return [float(value)] if isinstance(value, (int, float)) and not isinstance(value, bool) else []


def _add_recognize(commands) -> None:
    parser = commands.add_parser(
        "recognize",
        help="which known action a demonstration shows",
        description="Recognize the action of a demonstration (or of each one in a "
        "folder) by DTW to each action's goal.",
    )
    parser.add_argument("query", type=Path, help="a demonstration file, or a folder of them")
    parser.add_argument(
        "--action",
        action="append",
        required=True,
        metavar="NAME=PATH",
        help="an action: a folder of its demonstrations or a goal file (.csv, .json); repeat for "
        "each action. All are compared over the features DMF keeps for every taught one",
    )
    parser.add_argument("--intervals", type=integer, help="goal points of actions given as folders (default: T = 10 s)")
    parser.add_argument(
        "--normalization",
        choices=list(NORMALIZATIONS),
        default="standardize",
        help="DMF's normalization when it chooses the features (standardize)",
    )
    _add_columns(parser)
    parser.add_argument("--json", dest="json_path", help="write the recognitions as JSON to FILE ('-': stdout)")
    parser.set_defaults(run=_recognize)


def _is_goal_file(path: Path) -> bool:
    return path.is_file() and path.suffix.lower() in (".csv", ".json")


def _action_library(args: argparse.Namespace) -> dict:
    from cgda.demonstrations import check_point_count, load_demonstrations
    from cgda.recognition import dmf_library
    from cgda.runner.goal_files import load_goal

    taught, goals = {}, {}
    for given in args.action:
        name, equals, path = given.partition("=")
        if not (equals and name and path):
            raise SettingsError(f"--action {given!r}: expected NAME=PATH")
        if name in taught or name in goals:
            raise SettingsError(f"--action {name!r} is given twice")
        path = Path(path)
        if _is_goal_file(path):
            goals[name] = load_goal(path)
        else:
            taught[name] = load_demonstrations(
                path, time_column=args.time_column, first_feature_column=args.first_feature_column
            )
            if args.intervals is not None:
                check_point_count(taught[name], args.intervals, f"--intervals (the action {name!r})")
    library = dmf_library(taught, goals, normalization=args.normalization, n_intervals=args.intervals)
    # In the order given.
    return {given.partition("=")[0]: library[given.partition("=")[0]] for given in args.action}


def _recognize(args: argparse.Namespace) -> int:
    from cgda.demonstrations import load_demonstrations
    from cgda.recognition import recognize
    from cgda.report import json_text

    # A goal file is read alone; a folder (or a demonstration file) with what lies beside it.
    actions = {
        f"the action {name!r}": Path(path) if _is_goal_file(Path(path)) else _input_folder(Path(path))
        for name, _, path in (given.partition("=") for given in args.action)
        if path
    }
    _check_outputs({"the query folder": _input_folder(args.query), **actions}, {}, {"--json": args.json_path})
    library = _action_library(args)
    queries = load_demonstrations(
        args.query, time_column=args.time_column, first_feature_column=args.first_feature_column
    )
    recognitions = [(query.name, recognize(query, library)) for query in queries]
    document = {
        "actions": {
            name: {"features": list(goal.feature_names), "points": goal.n_points} for name, goal in library.items()
        },
        "cost": "DTW, Euclidean local cost, not normalized, over the features DMF keeps for every action",
        "queries": [{"name": name, "action": r.action, "costs": r.costs} for name, r in recognitions],
    }
    if args.json_path == "-":
        sys.stdout.write(json_text(document))
        return 0
    if args.json_path:
        from cgda._io import atomic_write

        atomic_write(Path(args.json_path), json_text(document))
    for name, r in recognitions:
        print(f"{name}: {r.action} ({', '.join(f'{action} {cost:.4g}' for action, cost in r.costs.items())})")
    return 0


def _add_teach(commands) -> None:
    parser = commands.add_parser(
        "teach",
        help="record demonstrations through the humanoid's head camera",
        description="A scripted teacher performs the task in simulation; the head "
        "camera records its features every 40 ms.",
    )
    # Defaults (None here) come from the experiment schema's [teach] section, the one source of them.
    parser.add_argument("task", help="a registered task, for example block-moving or paint")
    parser.add_argument("--demos", type=integer, help="number of demonstrations (10)")
    parser.add_argument("--incorrect", type=integer, help="how many of them are performed wrongly (2)")
    parser.add_argument("--seed", type=integer, help="(0)")
    parser.add_argument("--out", type=Path, required=True, help="folder for demo-01.csv ... and the metadata")
    parser.add_argument("--width", type=integer, help="camera image width [px] (640)")
    parser.add_argument("--height", type=integer, help="camera image height [px] (480)")
    parser.add_argument("--robot", help="the humanoid whose head camera watches (talos)")
    _add_engine_options(parser, "the demonstrations are recorded in parallel, one job each")
    parser.add_argument("--quiet", action="store_true", help="no progress bar")
    parser.set_defaults(run=_teach)


def _teach(args: argparse.Namespace) -> int:
    from cgda.runner.config import check_options

    settings = check_options(
        "teach",
        {
            "task": args.task,
            "demos": args.demos,
            "incorrect": args.incorrect,
            "width": args.width,
            "height": args.height,
            "robot": args.robot,
        },
    )
    seed = check_options("experiment", {"seed": args.seed})["seed"]
    from cgda._io import assembled_folder, check_output_folder
    from cgda.runner.cache import write_files
    from cgda.runner.config import TeachSection
    from cgda.runner.engines import check_engine, make_engine
    from cgda.runner.pipeline import run_parts
    from cgda.runner.steps.teach import teach_parts

    workers = check_engine(args.engine, args.workers, args.address)
    check_output_folder(args.out)
    parts = teach_parts(settings["task"], seed, TeachSection.model_validate(settings))
    # No more workers than demonstrations: each one is a job (a world of its own), the same on any engine.
    with (
        make_engine(args.engine, min(workers, settings["demos"]), address=args.address) as engine,
        assembled_folder(args.out) as folder,
    ):
        write_files(folder, run_parts(parts, engine, progress=not args.quiet).files)
    print(f"wrote {settings['demos']} demonstrations to {args.out}")
    return 0


def _add_run(commands) -> None:
    parser = commands.add_parser(
        "run",
        help="a whole experiment: teach, select, generalize, execute, verify",
        description="Run the experiment a TOML configuration describes; options override the file.",
    )
    parser.add_argument(
        "config",
        type=Path,
        help="experiment configuration, e.g. experiments/block_moving.toml, or the name of one that ships "
        "with cgda, e.g. block_moving (cgda datasets lists them)",
    )
    parser.add_argument("--seed", type=integer)
    parser.add_argument("--strategy", help="an execution strategy: fte, iet or oet (online)")
    parser.add_argument("--out", type=Path, help="output folder (default: runs/<name>-<strategy>-seed<S>)")
    parser.add_argument(
        "--resume",
        action="store_true",
        help="continue an interrupted run: its stored steps, its execution from OUT/checkpoint.npz",
    )
    parser.add_argument(
        "--cache", type=Path, help="the steps' cache, to share results between runs and sweeps (default: OUT/cache)"
    )
    _add_engine_options(parser, "the demonstrations are recorded in parallel, one job each")
    parser.add_argument("--quiet", action="store_true", help="no progress output")
    _add_plugin_option(parser)
    parser.set_defaults(run=_run)


def _add_engine_options(parser: argparse.ArgumentParser, what: str) -> None:
    from cgda.runner.engines import ENGINES

    parser.add_argument(
        "--engine",
        choices=ENGINES,
        default="local",
        help=f"{what}: local: a process pool here (default); ray: Ray tasks (pip install -e '.[ray]')",
    )
    parser.add_argument("--workers", type=integer, help="worker processes (default: every core)")
    parser.add_argument("--address", help="the Ray cluster's address (default: RAY_ADDRESS, else a local Ray)")


def _runner_options(args: argparse.Namespace) -> dict:
    """What ``run``, ``sweep`` and ``reproduce`` pass on to the runner: the engine (:func:`_add_engine_options`),
    the cache, whether to resume and whether to show progress."""
    return {
        "engine": args.engine,
        "workers": args.workers,
        "address": args.address,
        "resume": args.resume,
        "cache": args.cache,
        "progress": not args.quiet,
    }


def _run(args: argparse.Namespace) -> int:
    from cgda._io import refuse_overlap
    from cgda.datasets import experiment_file
    from cgda.runner.config import load_config

    config_file = experiment_file(args.config)
    config = load_config(config_file, {"experiment": {"seed": args.seed}, "execute": {"strategy": args.strategy}})
    name, strategy, seed = config["experiment"]["name"], config["execute"]["strategy"], config["experiment"]["seed"]
    out = args.out or Path("runs") / f"{name}-{strategy}-seed{seed}"
    recorded = config["demonstrations"]["from"]
    refuse_overlap({"the run folder": out, "--cache": args.cache}, _recorded_inputs(recorded))
    if not args.resume:  # a resumed run continues its own folder, config.toml included
        refuse_overlap({"the run folder": out}, {"the config": config_file})
    from cgda.runner.experiment import run_experiment  # after the checks: they need none of what it imports

    report = run_experiment(config, out, **_runner_options(args))
    execution = report["execution"]
    outcome = ", ".join(
        f"{key} {value:.4g}"
        for key, value in execution.items()
        if isinstance(value, float) and key not in ("best_fitness", "perceived_error")
    )
    print(
        f"{name}: {execution['strategy'].upper()} {execution['evaluations']} evaluations, best fitness "
        f"{execution['best_fitness']:.4g}, perceived error {execution['perceived_error']:.4g}; {outcome}"
    )
    print(f"results in {out}")
    return 0


def _add_sweep(commands) -> None:
    parser = commands.add_parser(
        "sweep",
        help="many selection settings x many seeds, each run end to end and scored against the task's ground truth",
        description="Run every cell of a sweep file's grid, cached so that no work is "
        "done twice, on a local process pool or a Ray cluster.",
    )
    parser.add_argument(
        "sweep", type=Path, help="sweep file, e.g. experiments/sweep_selection.toml, or the name of one that ships"
    )
    _add_engine_options(parser, "the cells' steps run as jobs")
    parser.add_argument("--out", type=Path, help="output folder (default: sweeps/<sweep file's name>)")
    parser.add_argument("--cache", type=Path, help="the step cache, to share between sweeps (default: OUT/cache)")
    parser.add_argument("--resume", action="store_true", help="compute only the cells missing from OUT/results.jsonl")
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    _add_plugin_option(parser)
    parser.set_defaults(run=_sweep)


def _sweep(args: argparse.Namespace) -> int:
    from cgda.datasets import experiment_file
    from cgda.runner.sweep import load_sweep, run_sweep
    from cgda.runner.sweep_report import write_reports

    sweep = load_sweep(experiment_file(args.sweep))
    out = args.out or Path("sweeps") / args.sweep.stem
    counts = run_sweep(sweep, out, **_runner_options(args))
    write_reports(out, counts)
    computed = ", ".join(f"{step} {n}" for step, n in counts["computed"].items())
    print(
        f"{counts['cells']} cells ({counts['resumed']} from an earlier run, {counts['failed']} failed); "
        f"computed: {computed}"
    )
    print(f"results in {out}")
    return 0


def _add_reproduce(commands) -> None:
    parser = commands.add_parser(
        "reproduce",
        help="a published result made again on 20 unseen seeds, each rate with its 95 %% interval",
        description="Run a reproduction's sweeps (experiments/reproduce/), then write its results.md and "
        "results.json: the rates with their intervals, the paper's values beside them, the seeds, the commit, "
        "the machine and the wall time. --publish copies them into the documentation instead.",
    )
    parser.add_argument("name", help="dmf-2015, paint, oet-2018, recognition")
    parser.add_argument(
        "--seeds", type=integer, help="the first N of the 20 reproduction seeds 1000-1019 (default: all)"
    )
    _add_engine_options(parser, "the cells' steps run as jobs")
    parser.add_argument("--out", type=Path, help="output folder (default: reproductions/NAME)")
    parser.add_argument(
        "--cache", type=Path, help="the step cache, to share taught sets between reproductions (default: OUT/cache)"
    )
    parser.add_argument("--resume", action="store_true", help="continue: compute only the cells not yet recorded")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="copy OUT's results into docs/results/data/NAME and rewrite the documentation's generated figures",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress line")
    parser.set_defaults(run=_reproduce)


def _reproduce(args: argparse.Namespace) -> int:
    from cgda.runner.reproduce import get_reproduction

    get_reproduction(args.name)  # an unknown name fails before anything runs
    out = args.out or Path("reproductions") / args.name
    if args.publish:
        from cgda.runner.publish import publish

        for path in publish(args.name, out):
            print(f"wrote {path}")
        return 0
    from cgda.runner.reproduce import run_reproduction

    results = run_reproduction(args.name, out, seeds=args.seeds, **_runner_options(args))
    failed = sum(part["failed"] for part in results["parts"].values())
    cells = sum(part["cells"] for part in results["parts"].values())
    print(f"{args.name}: {cells} cells on {len(results['seeds'])} seeds ({failed} failed)")
    print(f"results in {out / 'results.md'}")
    return 0


def _add_datasets(commands) -> None:
    parser = commands.add_parser(
        "datasets",
        help="the data and experiments that ship with cgda: what, where from, licence",
        description="List the datasets that ship with cgda (files, size, source, licence) and its experiments; "
        "with NAME, print where that dataset (or a file or folder inside it) is installed.",
    )
    parser.add_argument("name", nargs="?", help="a dataset, or a path inside one, e.g. icra2018/paint/jr3")
    parser.set_defaults(run=_datasets)


def _datasets(args: argparse.Namespace) -> int:
    from cgda import datasets

    if args.name:
        print(datasets.path(args.name))
    else:
        sys.stdout.write(datasets.listing())
    return 0


# ---------------------------------------------------------------------------------------------- join (issue 20)


def _add_join(commands) -> None:
    parser = commands.add_parser(
        "join",
        help="join the same demonstrations seen by several sensors into one folder",
        description="Join folders that hold the same demonstrations (files matched by name) recorded by different "
        "sensors: each file of a later folder is aligned with the first folder's by its start (or by --offset) "
        "and interpolated at the first folder's times; the features are the folders' in order.",
    )
    parser.add_argument("paths", type=Path, nargs="+", metavar="FOLDER", help="two or more folders (or archives)")
    _add_offset_option(parser)
    _add_columns(parser)
    parser.add_argument("--out", type=Path, required=True, help="the joined demonstration folder")
    parser.set_defaults(run=_join)


def _add_offset_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--offset",
        type=number,
        action="append",
        metavar="SECONDS",
        help="how far a later folder's clock reads ahead of the first's, one per later folder in order "
        "(default: each file aligned by its start)",
    )


def _add_join_options(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--join",
        type=Path,
        action="append",
        default=[],
        metavar="FOLDER",
        help="a folder of the same demonstrations seen by another sensor, joined to PATH's (cgda join; repeatable)",
    )
    _add_offset_option(parser)


def _recorded_inputs(recorded: str | list[str] | None) -> dict:
    """What ``[demonstrations] from`` reads: none, one folder, or the folders of a join."""
    if isinstance(recorded, list):
        return {f"the recorded demonstrations {path}": _input_folder(Path(path)) for path in recorded}
    return {"the recorded demonstrations": None if recorded is None else _input_folder(Path(recorded))}


def _join_inputs(paths: Sequence[Path]) -> dict:
    """The folders a join reads, by what the error messages call them."""
    return {f"the input folder {path}": _input_folder(path) for path in paths}


def _read_sets(args: argparse.Namespace, paths: Sequence[Path]):
    """The demonstrations of ``paths`` (several: joined), with the join's warnings printed."""
    from cgda.demonstrations import read_demonstrations

    joined = read_demonstrations(
        paths, offsets=args.offset, time_column=args.time_column, first_feature_column=args.first_feature_column
    )
    for warning in joined.warnings:
        print(f"cgda {args.command}: warning: {warning}", file=sys.stderr)
    return joined


def _join(args: argparse.Namespace) -> int:
    from cgda._io import assembled_folder, output_lock
    from cgda.demonstrations import save_demonstrations

    if len(args.paths) < 2:
        raise SettingsError("cgda join needs at least two folders")
    _check_outputs(_join_inputs(args.paths), {"--out": args.out}, {})
    # Held from before the work, as cgda select --out holds its folder's.
    with output_lock(args.out):
        joined = _read_sets(args, args.paths)
        with assembled_folder(args.out) as folder:
            save_demonstrations(joined.demonstrations, folder, file_format="csv")
    for name, offsets in joined.offsets.items():
        print(f"{name}: clock offset{'s' if len(offsets) > 1 else ''} {', '.join(f'{o:.3f} s' for o in offsets)}")
    demonstrations = joined.demonstrations
    print(
        f"wrote {len(demonstrations)} demonstrations of {len(demonstrations.feature_names)} features "
        f"({', '.join(demonstrations.feature_names)}) to {args.out}"
    )
    return 0


def build_parser() -> argparse.ArgumentParser:
    from cgda import __version__

    parser = _Parser(
        prog="cgda",
        description="Continuous Goal-Directed Actions: teach, select, generalize, execute and verify a robot action.",
    )
    parser.add_argument("--version", action="version", version=f"cgda {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, parser_class=_Parser)
    _add_select(commands)
    _add_generalize(commands)
    _add_recognize(commands)
    _add_teach(commands)
    _add_run(commands)
    _add_sweep(commands)
    _add_reproduce(commands)
    _add_datasets(commands)
    _add_join(commands)
    return parser


class _Terminated(BaseException):
    """SIGTERM, raised where the program is, so that every clean-up on the way out runs as for Ctrl-C."""


def _terminate(signum: int, frame: object) -> None:
    raise _Terminated


def main(argv: Sequence[str] | None = None) -> int:
    """Run one command; every way it can end is one line on standard error and an exit status.

    2: bad input, settings or files (CGDAError, OSError); 130: Ctrl-C; 143: SIGTERM; 1: a bug in cgda (set
    CGDA_DEBUG=1 for its traceback). Every subcommand runs through here, so one added later is covered too.
    """
    from cgda.plugins import load_command_plugins

    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        # Before the parser is built, so that the plugins' stages are valid choices. Not from the working
        # folder unless named by path (`--plugin ./my_stages.py`): a numba.py lying there is not imported.
        load_command_plugins(_plugins_named(argv))
    except CGDAError as error:
        return _fail(f"cgda: error: {error}", EXIT_BAD_INPUT)
    except KeyboardInterrupt:  # Ctrl-C while a plugin imports: the same one line as during the work
        return _fail("cgda: interrupted", EXIT_INTERRUPTED)
    args = build_parser().parse_args(argv)
    prefix = f"cgda {args.command}"
    in_main_thread = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main_thread else None
    try:
        return args.run(args)
    except CGDAError as error:
        return _fail(f"{prefix}: error: {error}", EXIT_BAD_INPUT)
    except BrokenPipeError:
        # The reader of standard output went away (`cgda select --json - | head`): nothing left to say.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 128 + signal.SIGPIPE
    except OSError as error:
        where = f"{error.filename}: " if error.filename is not None else ""
        return _fail(f"{prefix}: error: {where}{error.strerror or error}", EXIT_BAD_INPUT)
    except KeyboardInterrupt:
        return _fail(f"{prefix}: interrupted", EXIT_INTERRUPTED)
    except _Terminated:
        return _fail(f"{prefix}: terminated", EXIT_TERMINATED)
    except Exception as error:
        if os.environ.get("CGDA_DEBUG"):
            raise
        return _fail(
            f"{prefix}: internal error (a bug in cgda; CGDA_DEBUG=1 shows where): "
            f"{type(error).__name__}: {error}".splitlines()[0],
            EXIT_BUG,
        )
    finally:
        if in_main_thread:
            signal.signal(signal.SIGTERM, previous)


def _fail(line: str, status: int) -> int:
    print(line, file=sys.stderr, flush=True)
    return status


if __name__ == "__main__":
    sys.exit(main())
