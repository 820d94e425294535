"""The block-moving task's kinematic prediction and its re-basing, against geometry worked out by hand."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import ConvexHull

from robots.features import BLOCK_FEATURES
from robots.tasks.block_moving import SURFACE_SPACING, BlockMoving, blocks_meeting, hand_clearance, hull_surface

SIZE, REST, TABLE = 0.05, -0.095, -0.12  # [m] the cubes' side, a cube's centre on the table, the table's top
RED = np.array([0.5, 0.0, REST])


def _hand(grasp: np.ndarray, hull: np.ndarray) -> tuple:
    """A hand that keeps its orientation (the identity) along ``grasp`` (n, 3), hull corners ``hull`` (m, 3)."""
    poses = np.broadcast_to(np.eye(4), grasp.shape[:-1] + (4, 4)).copy()
    poses[..., :3, 3] = grasp
    return poses, hull, np.eye(4)


def test_the_hull_surface_covers_every_face_and_keeps_the_corners():
    rng = np.random.default_rng(0)
    corners = rng.normal(0.0, 0.05, (30, 3))
    hull = corners[ConvexHull(corners).vertices]
    surface = hull_surface(hull)
    # Every sample is on the hull's surface (no plane has it outside, one has it on itself)...
    planes = ConvexHull(hull).equations  # (faces, 4): normal . x + offset <= 0 inside
    signed = surface @ planes[:, :3].T + planes[:, 3]
    assert signed.max() < 1e-9 and np.abs(signed).min(axis=1).max() < 1e-9
    np.testing.assert_array_equal(surface[:len(hull)], hull)
    # ... and every point of a face has a sample within about one spacing of it.
    a, b, c = (hull[ConvexHull(hull).simplices][:, k] for k in range(3))
    u, v = rng.uniform(size=(2, len(a), 1))
    flip = (u + v) > 1
    u, v = np.where(flip, 1 - u, u), np.where(flip, 1 - v, v)
    points = a + u * (b - a) + v * (c - a)
    nearest = np.linalg.norm(points[:, None] - surface[None], axis=-1).min(axis=1)
    assert nearest.max() < SURFACE_SPACING * np.sqrt(3)


def test_a_face_of_the_hand_between_far_corners_pushes_the_red_block():
    # The hand's hull: a flat plate 20 cm square, 20 cm above the grasp point, whose middle is 3 mm into the red
    # block's top while its corners are over 10 cm from it (the held green block, 20 cm lower, is under the
    # table: it meets nothing).
    plate = np.array([[x, y, z] for x in (-0.1, 0.1) for y in (-0.1, 0.1) for z in (0.2, 0.202)])
    grasp = np.array([[0.5, 0.0, -0.073 - 0.2]])
    hand = _hand(grasp, plate)
    assert hand_clearance(hand[0][0], plate, RED, SIZE) > 0.1
    red, _ = blocks_meeting(grasp, RED, SIZE, REST, TABLE, hand)
    assert np.linalg.norm(red[0] - RED) > SIZE / 2
    # 2 cm higher, the plate is clear of it.
    red, _ = blocks_meeting(grasp + [0.0, 0.0, 0.02], RED, SIZE, REST, TABLE, _hand(grasp + [0.0, 0.0, 0.02], plate))
    np.testing.assert_array_equal(red[0], RED)


def test_the_goal_follows_the_red_block_as_far_as_it_is_seen_moved():
    names = ("x1", "y1", "z1", "x2", "z2", "|x1-x2|", "distance")
    goal = np.arange(len(names) * 3, dtype=float).reshape(3, len(names))
    start = np.zeros(len(BLOCK_FEATURES))
    now = start.copy()
    now[BLOCK_FEATURES.index("x1")], now[BLOCK_FEATURES.index("y1")] = 0.03, -0.04
    now[BLOCK_FEATURES.index("z1")] = 0.5  # the table's height never moves the goal
    rebased = BlockMoving().rebased_goal(goal, names, BLOCK_FEATURES, start, now)
    expected = goal.copy()
    expected[:, 0] += 0.03
    expected[:, 1] -= 0.04
    expected[:, 3] += 0.03
    np.testing.assert_allclose(rebased, expected)
    assert BlockMoving().rebased_goal(goal, names, BLOCK_FEATURES, start, start) == pytest.approx(goal)
