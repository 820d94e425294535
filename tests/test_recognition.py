"""Recognition: the lab's cost against a slow DTW, and the right action for fresh block demonstrations."""

from __future__ import annotations

import math

import numpy as np
import pytest

from cgda.demonstrations import Demonstration
from cgda.errors import SettingsError
from cgda.generalization import GoalTrajectory, generalize
from cgda.recognition import recognize

BLOCK_FEATURES = (
    "x1",
    "y1",
    "z1",
    "x2",
    "y2",
    "z2",
    "x1-x2",
    "y1-y2",
    "z1-z2",
    "|x1-x2|",
    "|y1-y2|",
    "|z1-z2|",
    "distance",
)
EDGE = 0.05  # [m] of a cubic block
ON_TABLE = EDGE / 2  # [m] height of a centroid resting on the table
ACTIONS = ("green onto red", "green beside red", "red pushed away")


def _minimum_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10 - 15 * s + 6 * s**2)


def block_demonstration(action: str, seed: int) -> Demonstration:
    """A person moving a red and a green block, seen as the 13 features at 25 Hz.

    The blocks start at slightly different places each time; the motion starts and ends at different
    moments of demonstrations of different durations; the camera adds noise to the centroids.
    """
    rng = np.random.default_rng(seed)
    times = np.arange(0.0, rng.uniform(6.0, 12.0), 0.04)  # [s]
    start, end = rng.uniform(0.05, 0.3), rng.uniform(0.65, 0.95)
    s = _minimum_jerk((times / times[-1] - start) / (end - start))[:, None]
    arc = np.sin(np.pi * s)  # 0 at rest, 1 halfway through the motion
    red = np.array([0.45, -0.10, ON_TABLE]) + rng.normal(0.0, 0.02, 3) * [1, 1, 0]
    green = np.array([0.45, 0.15, ON_TABLE]) + rng.normal(0.0, 0.02, 3) * [1, 1, 0]
    red, green = np.tile(red, (len(times), 1)), np.tile(green, (len(times), 1))
    if action == "green onto red":
        green = green + s * (red + [0, 0, EDGE] - green) + arc * [0, 0, 0.08]
    elif action == "green beside red":
        side = rng.uniform(np.pi / 4, 3 * np.pi / 4)  # beside the red block, on the green block's side
        green = green + s * (red + 1.4 * EDGE * np.array([np.cos(side), np.sin(side), 0]) - green) + arc * [0, 0, 0.04]
    elif action == "red pushed away":
        away = rng.uniform(-0.3, 0.3)  # about straight away from the robot
        red = red + s * 0.15 * np.array([np.cos(away), np.sin(away), 0])
    else:
        raise ValueError(action)
    red = red + rng.normal(0.0, 0.003, red.shape)
    green = green + rng.normal(0.0, 0.003, green.shape)
    difference = red - green
    values = np.column_stack([red, green, difference, np.abs(difference), np.linalg.norm(difference, axis=1)])
    return Demonstration(f"{action} {seed}", times + 100.0, values, BLOCK_FEATURES)


def slow_recognition_cost(query: np.ndarray, goal: np.ndarray) -> float:
    """DTW written out: Euclidean local cost, steps (1,1), (1,0), (0,1), accumulated, not normalized."""
    rows, columns = len(query), len(goal)
    accumulated = [[math.inf] * (columns + 1) for _ in range(rows + 1)]
    accumulated[0][0] = 0.0
    for i in range(rows):
        for j in range(columns):
            local = math.sqrt(sum((a - b) ** 2 for a, b in zip(query[i], goal[j])))
            accumulated[i + 1][j + 1] = local + min(accumulated[i][j], accumulated[i][j + 1], accumulated[i + 1][j])
    return accumulated[rows][columns]


@pytest.fixture(scope="module")
def teaching() -> dict[str, list[Demonstration]]:
    return {action: [block_demonstration(action, seed) for seed in range(4)] for action in ACTIONS}


@pytest.mark.parametrize(
    ("method", "options", "n_points"),
    [
        ("lab", {"interval_seconds": 1.0}, None),
        ("lab", {"interval_seconds": 1.0}, 200),
        ("dba", {"n_iterations": 5}, None),
    ],
)
def test_recognizes_fresh_block_demonstrations(teaching, method: str, options: dict, n_points: int | None) -> None:
    library = {action: generalize(demonstrations, method, **options) for action, demonstrations in teaching.items()}
    for k, action in enumerate(ACTIONS):
        for seed in range(100 + 10 * k, 105 + 10 * k):
            recognition = recognize(block_demonstration(action, seed), library, n_points=n_points)
            assert recognition.action == action, recognition.costs
            assert list(recognition.costs.values()) == sorted(recognition.costs.values())


def test_costs_are_the_lab_dtw() -> None:
    rng = np.random.default_rng(0)
    library = {
        "one": GoalTrajectory(("a", "b"), np.linspace(0, 1, 5), rng.normal(size=(5, 2)), "test"),
        "two": GoalTrajectory(("a", "b"), np.linspace(0, 1, 8), rng.normal(size=(8, 2)), "test"),
    }
    query = rng.normal(size=(30, 2))
    recognition = recognize(query, library)
    for action, goal in library.items():
        assert recognition.costs[action] == pytest.approx(slow_recognition_cost(query, goal.values), rel=1e-12)
    assert recognition.action == min(recognition.costs, key=recognition.costs.get)
    dense = recognize(query, library, n_points=12)
    assert dense.n_points == 12
    assert dense.costs["two"] == pytest.approx(slow_recognition_cost(query, library["two"].resample(12)), rel=1e-12)


def test_features_are_matched_by_name(teaching) -> None:
    library = {
        action: generalize(demonstrations, "lab", n_intervals=8).select_features(["z2", "distance", "x1"])
        for action, demonstrations in teaching.items()
    }
    query = block_demonstration("green onto red", 7)
    shuffled = query.select_features(list(reversed(BLOCK_FEATURES)))
    narrow = query.select_features(["x1", "z2", "distance"])
    assert recognize(shuffled, library).costs == recognize(query, library).costs == recognize(narrow, library).costs
    as_array = recognize(query.select_features(["z2", "distance", "x1"]).values, library)
    assert as_array.costs == recognize(query, library).costs
    with pytest.raises(SettingsError, match="uses feature 'distance', which green onto red 7 lacks"):
        recognize(query.select_features(["x1", "z2"]), library)
    with pytest.raises(SettingsError, match="pass a Demonstration"):
        recognize(query.values, library)


def test_bad_libraries_and_queries() -> None:
    goal = GoalTrajectory(("a",), [0.0, 1.0], [[0.0], [1.0]], "test")
    with pytest.raises(SettingsError, match="at least one action"):
        recognize(np.zeros((3, 1)), {})
    with pytest.raises(SettingsError, match="shape"):
        recognize(np.zeros(3), {"up": goal})
    tie = recognize(np.zeros((3, 1)), {"first": goal, "second": goal})
    assert (tie.action, list(tie.costs)) == ("first", ["first", "second"])


def test_a_library_of_several_normalizations_keeps_what_each_keeps(teaching) -> None:
    from cgda.demonstrations import DemonstrationSet
    from cgda.recognition import dmf_library
    from cgda.selection import select_features

    actions = {action: DemonstrationSet(tuple(demonstrations)) for action, demonstrations in teaching.items()}
    limits = {name: (-0.5, 0.5) for name in BLOCK_FEATURES}
    library = dmf_library(actions, normalization=("standardize", "physical"), limits=limits, interval_seconds=1.0)
    each = [
        set(select_features(demonstrations, normalization=normalization, limits=limits).kept)
        for normalization in ("standardize", "physical")
        for demonstrations in actions.values()
    ]
    expected = [name for name in BLOCK_FEATURES if all(name in kept for kept in each)]
    assert expected and all(goal.feature_names == tuple(expected) for goal in library.values())
    alone = dmf_library(actions, interval_seconds=1.0)
    assert set(expected) <= set(next(iter(alone.values())).feature_names)
