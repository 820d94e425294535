"""``cgda reproduce recognition``: which of the three block actions (:mod:`.actions`) a new demonstration shows,
with libraries and queries drawn from each reproduction seed, from the default and the all-round starts, on the
true block positions and through the head camera.

A trial (one seed, one setting): a library of :data:`LIBRARY` demonstrations per action and :data:`QUERIES`
fresh queries per action, their seeds drawn from the reproduction seed (never the tests' 0-199); the library is
compared over the features DMF keeps for every action (:func:`cgda.recognition.dmf_library`), each query is
recognized by :func:`cgda.recognition.recognize`. The figures: the error rate over all queries with its 95 %
Wilson interval, per setting, and the worst library's. Registered in cgda's reproductions by an entry point.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.recognition import dmf_library, recognize
from cgda.runner.reproduction import Reproduction, Trials
from cgda.stats import rate_text, wilson
from robots.tasks.block_moving.actions import ACTIONS, ActionTeacher, record_actions
from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features
from robots.tasks.block_moving.scene import BlockScene

LIBRARY = 3  # demonstrations per action in a library
QUERIES = 20  # queries per action
N_INTERVALS = 10  # goal points: one every 0.3 to 0.6 s of a 3 to 6 s demonstration
WIDTH, HEIGHT = 320, 240  # the camera's: locates the blocks to about 2 mm
# Where the green block starts about the red one [rad]: the teacher's default side, or anywhere round it.
STARTS = {"default": None, "all-round": (-np.pi, np.pi)}
SETTINGS = tuple({"starts": starts, "sensing": sensing} for sensing in ("true", "camera") for starts in STARTS)


def _teacher(starts: str) -> ActionTeacher:
    sides = STARTS[starts]
    return ActionTeacher(BlockScene()) if sides is None else ActionTeacher(BlockScene(), sides=sides)


def _true(teacher: ActionTeacher, action: str, seed: int) -> Demonstration:
    """The features of the true block positions, seeded as :func:`.actions.record_actions` seeds."""
    motion = teacher.demonstrate(action, np.random.default_rng([ACTIONS.index(action), seed]))
    paths = motion.paths
    return Demonstration(f"{action}-{seed}", motion.times, block_features(paths["red"], paths["green"]), BLOCK_FEATURES)


def demonstration_seeds(seed: int) -> list[int]:
    """The library's and the queries' seeds of reproduction seed ``seed``: distinct, drawn from 10 000 up (the
    tests use 0-199)."""
    rng = np.random.default_rng([21, seed])
    return [int(s) for s in rng.choice(np.arange(10_000, 1_000_000), size=LIBRARY + QUERIES, replace=False)]


def recognition_trial(seed: int, settings: Mapping) -> dict:
    """One library and its queries (see the module): how many queries, which were misrecognized, and the
    features the library compares."""
    teacher = _teacher(settings["starts"])
    seeds = demonstration_seeds(seed)
    if settings["sensing"] == "camera":
        taught = record_actions({action: seeds for action in ACTIONS}, teacher=teacher, width=WIDTH, height=HEIGHT)
    else:
        taught = {action: [_true(teacher, action, s) for s in seeds] for action in ACTIONS}
    library = dmf_library(
        {action: DemonstrationSet(tuple(d[:LIBRARY])) for action, d in taught.items()}, n_intervals=N_INTERVALS
    )
    wrong = [
        query.name
        for action, demonstrations in taught.items()
        for query in demonstrations[LIBRARY:]
        if recognize(query, library).action != action
    ]
    return {
        "queries": QUERIES * len(ACTIONS),
        "wrong": len(wrong),
        "misrecognized": wrong,
        "features": list(next(iter(library.values())).feature_names),
    }


def _label(settings: Mapping) -> str:
    return f"{settings['starts']}, {settings['sensing']}"


def _analyse(parts: Mapping[str, list[dict]]) -> dict:
    figures = {}
    for settings in SETTINGS:
        trials = [r for r in parts["recognition"] if r["settings"] == settings and r["error"] is None]
        if not trials:
            continue
        rates = [wilson(r["wrong"], r["queries"]) for r in trials]
        worst = max(trials, key=lambda r: r["wrong"] / r["queries"])
        figures[_label(settings)] = {
            "error": wilson(sum(r["wrong"] for r in trials), sum(r["queries"] for r in trials)).as_dict(),
            "libraries": len(trials),
            "worst_library": {"seed": worst["seed"], **rates[trials.index(worst)].as_dict()},
            "features": sorted({name for r in trials for name in r["features"]}),
        }
    return {"settings": figures}


def _text(rate: Mapping) -> str:
    from cgda.stats import Rate

    return rate_text(Rate(rate["successes"], rate["trials"], rate["low"], rate["high"]))


def _snippets(results: Mapping) -> dict[str, str]:
    rows = results["figures"]["settings"]
    lines = [
        "| starts, sensing | misrecognized (95 % interval) | libraries | worst library | features compared |",
        "|---|---|---|---|---|",
    ]
    for label, figures in rows.items():
        worst = figures["worst_library"]
        lines.append(
            f"| {label} | {_text(figures['error'])} | {figures['libraries']} | {_text(worst)} (seed {worst['seed']}) "
            f"| {', '.join(figures['features'])} |"
        )
    snippets = {"table": "\n".join(lines)}
    snippets.update({f"error.{label.replace(', ', '.')}": _text(f["error"]) for label, f in rows.items()})
    return snippets


def _render(results: Mapping) -> str:
    return (
        f"Three block actions (green onto red, green beside red, red pushed away); per seed a library of {LIBRARY} "
        f"demonstrations per action and {QUERIES} fresh queries per action, drawn from the seed; the library "
        "compared over the features DMF keeps for every action. The error rate pools every query of every "
        "library (its interval counts queries as independent; the worst library shows how much one draw "
        "matters).\n\n" + _snippets(results)["table"] + "\n"
    )


RECOGNITION = Reproduction(
    name="recognition",
    title="Recognition of block actions (Morante et al., ICRA 2014)",
    source="the documentation's claim (docs/results/recognition.md): from all round, none misrecognized over the "
    "kept features on 180 queries, 2.9 % on 240 others",
    parts=(),
    analyse=_analyse,
    render=_render,
    snippets=_snippets,
    trials={"recognition": Trials(SETTINGS, recognition_trial)},
)
