"""``cgda reproduce recognition``: which of the three block actions (:mod:`.actions`) a new demonstration shows,
with libraries and queries drawn from each reproduction seed, from the default and the all-round starts, on the
true block positions and through the head camera.

A trial (one seed, one setting): a library of :data:`LIBRARY` demonstrations per action and fresh queries per
action (:data:`QUERIES` on the true positions, :data:`CAMERA_QUERIES` through the camera), their seeds drawn
from the reproduction seed (never the tests' 0-199); the library is compared over the features DMF keeps for
every action under both :data:`NORMALIZATIONS` (:func:`cgda.recognition.dmf_library`), each query is recognized
by :func:`cgda.recognition.recognize`. The figures: the error rate over all queries with its 95 % Wilson
interval, per setting, and the worst library's. Registered in cgda's reproductions by an entry point.

A camera trial renders every frame of its demonstrations (about 110 each, 3 to 6 s at 25 Hz); PyBullet's EGL
renderer costs about 0.04 s of a core per frame whatever the image size (160 x 120 costs 85 % of 320 x 240: the
cost is the renderer's, not the pixels'), so a trial of the true positions' size (69 demonstrations) takes 6
minutes of a core and 20 seeds of both starts 4 hours. The camera's part is smaller: :data:`CAMERA_QUERIES`
queries per action on the first :data:`CAMERA_SEEDS` seeds.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from cgda.demonstrations import Demonstration, DemonstrationSet
from cgda.recognition import dmf_library, recognize
from cgda.runner.reproduction import Reproduction, Trials, seed_text
from cgda.stats import cluster_bootstrap_rate, rate_text, wilson
from robots.tasks.block_moving.actions import ACTIONS, ActionTeacher, record_actions
from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.task import BlockMoving

LIBRARY = 3  # demonstrations per action in a library
QUERIES = 20  # queries per action, on the true positions
CAMERA_QUERIES = 5  # queries per action through the camera (see the module: a camera frame's cost)
CAMERA_SEEDS = 10  # the camera's trials run on the first 10 of the reproduction's seeds
N_INTERVALS = 10  # goal points: one every 0.3 to 0.6 s of a 3 to 6 s demonstration
WIDTH, HEIGHT = 320, 240  # the camera's: locates the blocks to about 2 mm
# A feature is compared where DMF keeps it for every action both standardized (its changes' shape) and against
# its physical range (their size): standardized alone keeps |x1-x2| and |y1-y2|, whose shape is the same from
# every start but whose size is not, and misrecognized 71 of 1200 queries from all round on seeds 1000-1019 (47 so).
NORMALIZATIONS = ("standardize", "physical")
# Where the green block starts about the red one [rad]: the teacher's default side, or anywhere round it.
STARTS = {"default": None, "all-round": (-np.pi, np.pi)}
SETTINGS = {
    sensing: tuple({"starts": starts, "sensing": sensing} for starts in STARTS) for sensing in ("true", "camera")
}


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


def _queries(settings: Mapping) -> int:
    return CAMERA_QUERIES if settings["sensing"] == "camera" else QUERIES


def recognition_trial(seed: int, settings: Mapping) -> dict:
    """One library and its queries (see the module): how many queries, which were misrecognized, and the
    features the library compares."""
    teacher = _teacher(settings["starts"])
    # The camera's queries are the first of the true positions' (the same demonstrations, sensed).
    seeds = demonstration_seeds(seed)[: LIBRARY + _queries(settings)]
    if settings["sensing"] == "camera":
        taught = record_actions({action: seeds for action in ACTIONS}, teacher=teacher, width=WIDTH, height=HEIGHT)
    else:
        taught = {action: [_true(teacher, action, s) for s in seeds] for action in ACTIONS}
    library = dmf_library(
        {action: DemonstrationSet(tuple(d[:LIBRARY])) for action, d in taught.items()},
        normalization=NORMALIZATIONS,
        limits=BlockMoving.physical_limits,
        n_intervals=N_INTERVALS,
    )
    wrong = [
        query.name
        for action, demonstrations in taught.items()
        for query in demonstrations[LIBRARY:]
        if recognize(query, library).action != action
    ]
    return {
        "queries": _queries(settings) * len(ACTIONS),
        "wrong": len(wrong),
        "misrecognized": wrong,
        "features": list(next(iter(library.values())).feature_names),
    }


def _label(settings: Mapping) -> str:
    return f"{settings['starts']}, {settings['sensing']}"


def _analyse(parts: Mapping[str, list[dict]]) -> dict:
    """Per setting: the pooled error rate, the libraries, the worst library and how many libraries compared
    each feature (most often first)."""
    figures = {}
    for part, settings_of_part in zip(PARTS, SETTINGS.values()):
        for settings in settings_of_part:
            trials = [r for r in parts.get(part, []) if r["settings"] == settings and r["error"] is None]
            if not trials:
                continue
            rates = [wilson(r["wrong"], r["queries"]) for r in trials]
            worst = max(trials, key=lambda r: r["wrong"] / r["queries"])
            counts: dict[str, int] = {}
            for name in (name for r in trials for name in r["features"]):
                counts[name] = counts.get(name, 0) + 1
            figures[_label(settings)] = {
                "error": wilson(sum(r["wrong"] for r in trials), sum(r["queries"] for r in trials)).as_dict(),
                # The queries of one library share it: the interval with the libraries drawn again.
                "error_over_libraries": dict(
                    zip(
                        ("low", "high"),
                        cluster_bootstrap_rate([r["wrong"] for r in trials], [r["queries"] for r in trials]),
                    )
                ),
                "libraries": len(trials),
                "seeds": sorted(r["seed"] for r in trials),
                "worst_library": {"seed": worst["seed"], **rates[trials.index(worst)].as_dict()},
                "features": dict(sorted(counts.items(), key=lambda item: (-item[1], BLOCK_FEATURES.index(item[0])))),
            }
    return {"settings": figures}


def _text(rate: Mapping) -> str:
    from cgda.stats import Rate

    return rate_text(Rate(rate["successes"], rate["trials"], rate["low"], rate["high"]))


def _interval(interval: Mapping) -> str:
    return f"[{100 * interval['low']:.1f}, {100 * interval['high']:.1f}]"


def _snippets(results: Mapping) -> dict[str, str]:
    rows = results["figures"]["settings"]
    lines = [
        "| starts, sensing | misrecognized (95 % Wilson interval) | 95 % interval, libraries drawn again | libraries "
        "(seeds) | worst library | features compared (by how many libraries) |",
        "|---|---|---|---|---|---|",
    ]
    for label, figures in rows.items():
        worst = figures["worst_library"]
        features = ", ".join(f"{name.replace('|', chr(92) + '|')} {n}" for name, n in figures["features"].items())
        lines.append(
            f"| {label} | {_text(figures['error'])} | {_interval(figures['error_over_libraries'])} | "
            f"{figures['libraries']} ({seed_text(figures['seeds'])}) | "
            f"{_text(worst)} (seed {worst['seed']}) | {features} |"
        )
    seeds = results["seeds"]
    snippets = {
        "table": "\n".join(lines),
        "seeds": f"{len(seeds)} seed{'s' if len(seeds) > 1 else ''} ({seed_text(seeds)})",
    }
    for label, figures in rows.items():
        key = label.replace(", ", ".")
        snippets[f"error.{key}"] = _text(figures["error"])
        snippets[f"error-over-libraries.{key}"] = _interval(figures["error_over_libraries"])
    return snippets


def _render(results: Mapping) -> str:
    return (
        f"Three block actions (green onto red, green beside red, red pushed away); per seed a library of {LIBRARY} "
        f"demonstrations per action and fresh queries per action, drawn from the seed ({QUERIES} on the true "
        f"positions; through the head camera at {WIDTH} x {HEIGHT}, the first {CAMERA_QUERIES} of them, on the "
        f"first {CAMERA_SEEDS} seeds: a camera frame costs 0.04 s of a core); the library compared over the "
        f"features DMF keeps for every action under both the {' and the '.join(NORMALIZATIONS)} normalizations. "
        "The error rate pools every query of every library; its Wilson interval counts the queries as independent, "
        "the second interval draws the libraries again (a percentile bootstrap over them, "
        "`cgda.stats.cluster_bootstrap_rate`): the queries of one library share it, and the worst library "
        "shows how much one draw matters.\n\n" + _snippets(results)["table"] + "\n"
    )


PARTS = ("recognition", "recognition-camera")
RECOGNITION = Reproduction(
    name="recognition",
    title="Recognition of block actions (Morante et al., ICRA 2014)",
    source="the lab's recognizer (Morante et al., ICRA 2014), which gives no rates on these actions; the claim held "
    "here (issue 21): under 5 % misrecognized, with the upper end of the interval stated",
    parts=(),
    analyse=_analyse,
    render=_render,
    snippets=_snippets,
    trials={
        "recognition": Trials(SETTINGS["true"], recognition_trial),
        "recognition-camera": Trials(SETTINGS["camera"], recognition_trial, seeds=CAMERA_SEEDS),
    },
)
