"""The block-moving prediction (robots.tasks.block_moving.prediction.blocks_meeting) against a slow, obvious one.

The compiled prediction skips the hand's hull corners where their bounding box cannot reach the table or the red
block, and tests a corner's x before it computes its y and z; the reference below computes every corner of every
sample in plain Python floats, as the prediction's docstring describes it. The sums are the same, in the same
order, so the two must agree bit for bit.
"""

from __future__ import annotations

from collections import Counter

import numpy as np
import pytest

from robots.kinematic import task_setup
from robots.tasks.block_moving.prediction import (
    HAND_CLEARANCE,
    HULL_MARGIN,
    PRESSED,
    SLIDE,
    TABLE_MARGIN,
    blocks_meeting,
)
from robots.tasks.block_moving.scene import BlockScene


def _push(r: list, dx: float, dy: float, reach_x: float, reach_y: float) -> None:
    if reach_x <= reach_y:
        r[0] -= (reach_x + SLIDE) if dx > 0.0 else -(reach_x + SLIDE)
    else:
        r[1] -= (reach_y + SLIDE) if dy > 0.0 else -(reach_y + SLIDE)


def reference_meeting(grasp, poses, hull, start, red_start, size, rest, table_top, events: Counter):
    """``blocks_meeting`` sample by sample: grasp (n, n_steps, 3), poses (n, n_steps, 4, 4), hull (m, 3),
    start (4, 4) -> red, green (n, n_steps, 3); counts in ``events`` what happened how often."""
    half = 0.5 * size
    red, green = np.empty_like(grasp), np.empty_like(grasp)
    hull, start = hull.tolist(), start.tolist()
    for i in range(grasp.shape[0]):
        r = [float(v) for v in red_start]
        for k in range(grasp.shape[1]):
            pose = poses[i, k].tolist()
            corners = [
                [pose[a][3] + pose[a][0] * h0 + pose[a][1] * h1 + pose[a][2] * h2 for a in range(3)]
                for h0, h1, h2 in hull
            ]
            depth = max([0.0] + [table_top + TABLE_MARGIN - corner[2] for corner in corners])
            events["hull near the table"] += depth > 0.0
            for corner in corners:
                d = [corner[a] - r[a] for a in range(3)]
                overlap = [half + HULL_MARGIN - abs(v) for v in d]
                if min(overlap) > 0.0:
                    _push(r, d[0], d[1], overlap[0], overlap[1])
                    events["pushed by the hull"] += 1
            g = grasp[i, k].tolist()
            depth = max(depth, rest - g[2])
            if depth > 0.0:
                g[2] = rest - PRESSED - depth
                events["pressed"] += 1
            d = [g[a] - r[a] for a in range(3)]
            px, py, pz = (size - abs(v) for v in d)
            lowest = half * sum(
                abs(pose[2][0] * start[j][0] + pose[2][1] * start[j][1] + pose[2][2] * start[j][2]) for j in range(3)
            )
            off = lowest - half
            from_above = px > 0.0 and py > 0.0 and pz + off > 0.0 and d[2] > 0.0 and pz + off <= px and pz + off <= py
            if from_above:
                g[2] += off if d[2] >= size else -off
                events["on the red block"] += 1
            elif px + HAND_CLEARANCE > 0.0 and py + HAND_CLEARANCE > 0.0 and pz > 0.0:
                _push(r, d[0], d[1], px + HAND_CLEARANCE, py + HAND_CLEARANCE)
                events["pushed by the green block"] += 1
            red[i, k], green[i, k] = r, g
    return red, green


def _rotations(rng: np.random.Generator, n: int, largest: float) -> np.ndarray:
    """n random rotations (n, 3, 3) by at most ``largest`` [rad] about random axes (Rodrigues)."""
    axes = rng.normal(size=(n, 3))
    axes /= np.linalg.norm(axes, axis=1, keepdims=True)
    angles = rng.uniform(0.0, largest, size=(n, 1, 1))
    cross = np.zeros((n, 3, 3))
    cross[:, 0, 1], cross[:, 0, 2], cross[:, 1, 2] = -axes[:, 2], axes[:, 1], -axes[:, 0]
    cross -= cross.transpose(0, 2, 1)
    return np.eye(3) + np.sin(angles) * cross + (1.0 - np.cos(angles)) * cross @ cross


def _wandering_hand(rng: np.random.Generator, scene: BlockScene, n: int, n_steps: int):
    """Random walks of a tilting hand around the red block, into the table and through the block:
    grasp (n, n_steps, 3), poses (n, n_steps, 4, 4), hull (12, 3), start (4, 4)."""
    start = np.eye(4)
    start[:3, :3] = _rotations(rng, 1, np.pi)[0]
    steps = rng.normal(scale=0.008, size=(n, n_steps, 3))
    begin = scene.red_start + rng.uniform([-0.08, -0.08, 0.0], [0.08, 0.08, 0.1], size=(n, 1, 3))
    grasp = begin + np.cumsum(steps, axis=1)
    poses = np.zeros((n, n_steps, 4, 4))
    poses[..., :3, :3] = _rotations(rng, n * n_steps, 0.3).reshape(n, n_steps, 3, 3) @ start[:3, :3]
    poses[..., :3, 3], poses[..., 3, 3] = grasp, 1.0
    # A hand's hull, in the start frame's terms: mostly above and behind the grasp point, some of it beside.
    hull = rng.uniform([-0.04, -0.04, 0.0], [0.04, 0.04, 0.12], size=(12, 3)) @ start[:3, :3]
    return grasp, poses, hull, start


def _agree(grasp, poses, hull, start, scene: BlockScene) -> Counter:
    events = Counter()
    expected = reference_meeting(
        grasp, poses, hull, start, scene.red_start, scene.block_size, scene.rest_height, scene.table_top, events
    )
    red, green = blocks_meeting(
        grasp, scene.red_start, scene.block_size, scene.rest_height, scene.table_top, (poses, hull, start)
    )
    np.testing.assert_array_equal(red, expected[0])
    np.testing.assert_array_equal(green, expected[1])
    return events


@pytest.mark.parametrize("seed", range(3))
def test_the_prediction_is_the_slow_one_bit_for_bit_on_random_hands(seed):
    scene = BlockScene()
    events = _agree(*_wandering_hand(np.random.default_rng(seed), scene, 40, 31), scene)
    # Every rule of the prediction was exercised, not only the hull's shortcut past the block.
    for event in (
        "hull near the table",
        "pushed by the hull",
        "pressed",
        "on the red block",
        "pushed by the green block",
    ):
        assert events[event] >= 5, (event, events)


def test_the_prediction_is_the_slow_one_bit_for_bit_on_the_robot_s_motions():
    setup = task_setup("block-moving")
    rng = np.random.default_rng(0)
    trajectories = rng.uniform(setup.joint_lower, setup.joint_upper, size=(30, 1, 4))
    trajectories = setup.start + np.linspace(0.0, 1.0, 31)[:, None] * (trajectories - setup.start)
    arm = setup.arm_trajectories(trajectories)
    poses = setup.humanoid.hand_poses(arm.reshape(-1, arm.shape[-1])).reshape(arm.shape[:-1] + (4, 4))
    events = _agree(
        poses[..., :3, 3], poses, setup.hand_points, setup.humanoid.hand_poses(setup.arm_start), setup.scene
    )
    assert events["pushed by the hull"] > 0 and events["hull near the table"] > 0, events


def test_without_a_hand_the_cube_stays_square_and_only_the_blocks_meet():
    scene = BlockScene()
    grasp, poses, _, _ = _wandering_hand(np.random.default_rng(5), scene, 20, 31)
    square = np.broadcast_to(np.eye(4), poses.shape).copy()
    expected = reference_meeting(
        grasp,
        square,
        np.zeros((0, 3)),
        np.eye(4),
        scene.red_start,
        scene.block_size,
        scene.rest_height,
        scene.table_top,
        Counter(),
    )
    red, green = blocks_meeting(grasp, scene.red_start, scene.block_size, scene.rest_height, scene.table_top)
    np.testing.assert_array_equal(red, expected[0])
    np.testing.assert_array_equal(green, expected[1])
