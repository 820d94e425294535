"""Recognition of taught block actions: three actions that share the 13 block features, demonstrated by scripted
teachers in the simulated scene, generalized into a library, and fresh demonstrations (other seeds) recognized,
first on the simulator's true block positions (fast), then (slow) as sensed through the head camera."""

from __future__ import annotations

import numpy as np
import pytest

from cgda.demonstrations import Demonstration
from cgda.errors import UnknownChoiceError
from cgda.generalization import generalize
from cgda.recognition import Recognition, recognize
from robots.tasks.block_moving.actions import ACTIONS, ActionTeacher, record_actions
from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features
from robots.tasks.block_moving.scene import BlockScene

LIBRARY_SEEDS = (0, 1, 2)
QUERY_SEEDS = (100, 101)
# 10 goal points for demonstrations of 3 to 6 s: one every 0.3 to 0.6 s, enough for a single move between pauses.
N_INTERVALS = 10
MARGIN = 1.1  # the runner-up's cost over the winner's
# 320 x 240 locates the blocks to 2 mm. 160 x 120 (with the tiny renderer) would halve the recording time, but it
# misplaces a block by 3 to 4 cm in about 1 % of the frames (the green block on or beside the red one).
WIDTH, HEIGHT = 320, 240


def _true_demonstration(teacher: ActionTeacher, action: str, seed: int) -> Demonstration:
    """The features of the simulator's true block positions, seeded as :func:`record_actions` seeds."""
    motion = teacher.demonstrate(action, np.random.default_rng([ACTIONS.index(action), seed]))
    return Demonstration(
        f"{action}-{seed}", motion.times, block_features(motion.paths["red"], motion.paths["green"]), BLOCK_FEATURES
    )


def _margin(recognition: Recognition, action: str) -> float:
    """The runner-up's cost over ``action``'s (below 1 when another action is nearer)."""
    return min(cost for name, cost in recognition.costs.items() if name != action) / recognition.costs[action]


def _check_recognized(library: dict, queries: dict[str, list[Demonstration]]) -> None:
    for action, demonstrations in queries.items():
        for query in demonstrations:
            recognition = recognize(query, library)
            costs = ", ".join(f"{name} {cost:.3f}" for name, cost in recognition.costs.items())
            print(f"{query.name}: {costs}; margin {_margin(recognition, action):.2f}")
            assert recognition.action == action, recognition.costs
            assert _margin(recognition, action) > MARGIN, recognition.costs


def test_actions_move_the_blocks_as_described():
    scene = BlockScene()
    teacher = ActionTeacher(scene)
    low, high = np.array(scene.workspace[0]), np.array(scene.workspace[1])
    for seed in range(20):
        for action in ACTIONS:
            motion = teacher.demonstrate(action, np.random.default_rng([ACTIONS.index(action), seed]))
            red, green = motion.paths["red"], motion.paths["green"]
            assert 3.0 <= motion.duration <= 6.0
            np.testing.assert_allclose(np.diff(motion.times), 0.04)
            # The same start layout for every action: red at home, green on the table 9 to 14 cm to its left.
            assert np.linalg.norm(red[0] - scene.red_start) < 0.01
            offset = green[0] - red[0]
            assert offset[2] == 0.0 and 0.09 <= np.linalg.norm(offset[:2]) <= 0.14 and offset[1] > 0.0
            for path in (red, green):
                assert np.all(path[:, :2] >= low[:2]) and np.all(path[:, :2] <= high[:2])
            end = green[-1] - red[-1]
            if action == "green-onto-red":
                assert np.ptp(red, axis=0).max() == 0.0
                assert abs(end[2] - scene.block_size) < 1e-9 and np.linalg.norm(end[:2]) < 0.01
            elif action == "green-beside-red":
                assert np.ptp(red, axis=0).max() == 0.0
                assert abs(green[-1, 2] - scene.rest_height) < 1e-9 and 0.07 <= np.linalg.norm(end[:2]) <= 0.09
            else:
                assert np.ptp(green, axis=0).max() == 0.0 and np.all(red[:, 2] == scene.rest_height)
                pushed = red[-1] - red[0]
                assert 0.10 - 1e-9 <= np.linalg.norm(pushed) <= 0.15 + 1e-9
                # Away from the green block: it ends farther from it than it started.
                assert np.linalg.norm(end) > np.linalg.norm(offset) + 0.05


def test_unknown_action_lists_the_valid_ones():
    with pytest.raises(UnknownChoiceError, match="green-beside-red"):
        ActionTeacher(BlockScene()).demonstrate("green-under-red", np.random.default_rng(0))
    with pytest.raises(UnknownChoiceError, match="red-pushed-away"):
        record_actions({"green-under-red": [0]})


def test_recognizes_fresh_demonstrations_from_true_positions():
    teacher = ActionTeacher(BlockScene())
    library = {
        action: generalize(
            [_true_demonstration(teacher, action, seed) for seed in LIBRARY_SEEDS], "lab", n_intervals=N_INTERVALS
        )
        for action in ACTIONS
    }
    _check_recognized(
        library,
        {action: [_true_demonstration(teacher, action, seed) for seed in range(100, 110)] for action in ACTIONS},
    )


@pytest.fixture(scope="module")
def taught() -> dict[str, list[Demonstration]]:
    """Every action's library and query demonstrations, sensed through the head camera."""
    return record_actions({action: [*LIBRARY_SEEDS, *QUERY_SEEDS] for action in ACTIONS}, width=WIDTH, height=HEIGHT)


@pytest.mark.slow
def test_taught_demonstrations_match_the_true_positions(taught):
    teacher = ActionTeacher(BlockScene())
    errors = []
    for action, demonstrations in taught.items():
        for demonstration, seed in zip(demonstrations, [*LIBRARY_SEEDS, *QUERY_SEEDS]):
            truth = _true_demonstration(teacher, action, seed)
            np.testing.assert_array_equal(demonstration.times, truth.times)
            # x1 y1 z1 x2 y2 z2: the two centroids.
            perceived, true = demonstration.values[:, :6].reshape(-1, 2, 3), truth.values[:, :6].reshape(-1, 2, 3)
            errors.append(np.linalg.norm(perceived - true, axis=2).ravel())
    errors = np.concatenate(errors)
    assert np.median(errors) < 0.002 and errors.max() < 0.005


@pytest.mark.slow
def test_recognizes_fresh_taught_demonstrations(taught):
    library = {
        action: generalize(demonstrations[: len(LIBRARY_SEEDS)], "lab", n_intervals=N_INTERVALS)
        for action, demonstrations in taught.items()
    }
    _check_recognized(
        library, {action: demonstrations[len(LIBRARY_SEEDS) :] for action, demonstrations in taught.items()}
    )
