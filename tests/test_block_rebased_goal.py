"""The block-moving task's goal re-based on the world as perceived (what OET plans against), worked out by hand."""

from __future__ import annotations

import numpy as np

from robots.tasks.block_moving import BlockMoving
from robots.tasks.block_moving.features import BLOCK_FEATURES


def test_the_goal_follows_the_red_block_as_far_as_it_is_seen_moved():
    names = ("x1", "y1", "z1", "x2", "z2", "|x1-x2|", "distance")
    goal = np.arange(len(names) * 3, dtype=float).reshape(3, len(names))
    start = np.zeros(len(BLOCK_FEATURES))
    now = start.copy()
    now[BLOCK_FEATURES.index("x1")], now[BLOCK_FEATURES.index("y1")] = 0.03, -0.04
    now[BLOCK_FEATURES.index("z1")] = 0.5  # the table's height never moves the goal
    now[BLOCK_FEATURES.index("x2")] = 0.7  # nor where the green block is seen
    rebased = BlockMoving().rebased_goal(goal, names, BLOCK_FEATURES, start, now)
    expected = goal.copy()
    expected[:, 0] += 0.03  # x1
    expected[:, 1] -= 0.04  # y1
    expected[:, 3] += 0.03  # x2: where the green block goes is relative to the red one
    np.testing.assert_allclose(rebased, expected)
    np.testing.assert_array_equal(BlockMoving().rebased_goal(goal, names, BLOCK_FEATURES, start, start), goal)
    np.testing.assert_array_equal(goal, np.arange(len(names) * 3, dtype=float).reshape(3, len(names)))  # untouched
