"""The executor's environments: the start pose, the search space, kinematic features against the simulator."""

from __future__ import annotations

import numpy as np
import pytest

from cgda.errors import SettingsError
from cgda.execution import Environment, waypoints_to_trajectory
from robots.kinematic import KinematicEnvironment, reach, task_setup
from robots.sensed import SensedEnvironment
from robots.tasks.paint.prediction import against_wall


@pytest.fixture(scope="module")
def blocks():
    return task_setup("block-moving", seed=0)


def test_reach_puts_the_grasp_point_on_the_target_by_pinocchio(blocks):
    humanoid = blocks.humanoid
    target = blocks.scene.red_start + [0.0, 0.0, blocks.scene.block_size]
    q = reach(humanoid, target, blocks.arm_start, blocks.evolved)
    grasp = humanoid.frame_pose(humanoid.hand_frame, q) @ np.append(humanoid.grasp_offset, 1.0)
    assert np.linalg.norm(grasp[:3] - target) < 1e-3
    assert np.all(q >= humanoid.lower) and np.all(q <= humanoid.upper)
    with pytest.raises(SettingsError, match="cannot reach"):
        reach(humanoid, np.array([3.0, 0.0, 0.0]), blocks.arm_start, blocks.evolved)


@pytest.mark.parametrize("task", ["block-moving", "paint"])
def test_setup_starts_where_it_says_inside_its_bounds(task):
    setup = task_setup(task, seed=1)
    environment = KinematicEnvironment(setup)
    assert isinstance(environment, Environment)
    assert np.all(setup.joint_lower <= setup.start) and np.all(setup.start <= setup.joint_upper)
    assert np.all(setup.humanoid.lower[setup.evolved] <= setup.joint_lower)
    assert np.all(setup.joint_upper <= setup.humanoid.upper[setup.evolved])
    start = environment.grasp_path(setup.start[None, None])[0, 0]
    np.testing.assert_allclose(start, setup.held_start, atol=1e-3)


def test_the_seed_chooses_where_the_green_block_starts():
    starts = {tuple(np.round(task_setup("block-moving", seed=seed).held_start, 3)) for seed in range(4)}
    assert len(starts) == 4


@pytest.mark.slow
@pytest.mark.physics
def test_a_gentle_motion_goes_as_predicted_and_is_perceived_as_it_goes():
    setup = task_setup("block-moving", seed=0)
    # Up and away from the red block (the green one starts on its -y side for seed 0), and back down a little.
    targets = setup.held_start + np.array([[0.0, -0.03, 0.04], [0.02, -0.06, 0.06], [0.02, -0.06, 0.03]])
    waypoints, arm = [], setup.arm_start
    for target in targets:
        arm = reach(setup.humanoid, target, arm, setup.evolved)
        waypoints.append(arm[setup.evolved])
    trajectory = waypoints_to_trajectory(setup.start, np.array(waypoints), 10)
    predicted = KinematicEnvironment(setup).rollout(trajectory[None])[0]
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    np.testing.assert_allclose(verification.predicted, predicted)
    np.testing.assert_allclose(verification.truth, predicted, atol=0.01)  # the held block hangs in the hand
    np.testing.assert_allclose(verification.perceived, verification.truth, atol=0.01)
    physics = verification.physics
    assert 0.0 < physics["tracking_error_phases"]["motion"]["rad"] < 0.05 and physics["settled"]
    # The fingers carried the block (0.98 N) without letting it slip; the whole run's contacts say so.
    (grasp,) = physics["grasps"]
    assert grasp["held"] and grasp["slipped_s"] is None and grasp["dropped_s"] is None
    assert grasp["max_load_n"] > 0.5 and grasp["released_s"] > 0.0
    assert physics["success_by"]["prediction"] == physics["success_by"]["truth"]
    assert verification.last_look.shape == (120, 160, 3)


def test_the_wall_stops_the_brush():
    points = np.array([[0.40, -0.4, 0.1], [0.60, -0.4, 0.1], [0.60, -0.9, 0.1], [0.60, -0.4, 0.5]])
    stopped = against_wall(points, 0.55, (-0.6, -0.2), (-0.05, 0.35), 0.02)
    np.testing.assert_array_equal(stopped[[0, 2, 3]], points[[0, 2, 3]])  # in front, or beside the wall
    np.testing.assert_allclose(stopped[1], [0.53, -0.4, 0.1])  # pushed into it: stopped on its surface


def test_no_paint_motion_takes_the_brush_through_the_wall():
    setup = task_setup("paint")
    rng = np.random.default_rng(2)
    waypoints = rng.uniform(setup.joint_lower, setup.joint_upper, size=(200, 4, len(setup.start)))
    wall, half = setup.scene.wall, 0.5 * setup.scene.wall.square
    path = against_wall(
        KinematicEnvironment(setup).grasp_path(waypoints_to_trajectory(setup.start, waypoints, 8)),
        wall.x,
        (min(wall.y) - half, max(wall.y) + half),
        (min(wall.z) - half, max(wall.z) + half),
        setup.scene.brush_radius,
    )
    facing = (
        (path[..., 1] >= min(wall.y) - half)
        & (path[..., 1] <= max(wall.y) + half)
        & (path[..., 2] >= min(wall.z) - half)
        & (path[..., 2] <= max(wall.z) + half)
    )
    assert facing.any() and np.all(path[..., 0][facing] <= wall.x - setup.scene.brush_radius + 1e-12)


def test_the_predicted_outcome_is_taken_after_the_predictions_own_release(blocks):
    from cgda.execution import ExecutionResult
    from cgda.runner.steps.camera import World
    from cgda.runner.steps.execute import Executed
    from cgda.runner.steps.verify import verify_job

    # The green block carried up and aside, off the red one, over the table: let go there, it falls to the table.
    environment = KinematicEnvironment(blocks)
    up = reach(blocks.humanoid, blocks.held_start + [0.0, 0.1, 0.1], blocks.arm_start, blocks.evolved)[blocks.evolved]
    motion = waypoints_to_trajectory(blocks.start, up[None], 10)
    last = environment.rollout(motion[None])[0][-1]
    released = environment.released(motion)
    assert last[5] > blocks.scene.rest_height + 0.05  # in the air at the motion's end
    assert released[5] == pytest.approx(blocks.scene.rest_height) and np.all(released[:5] == last[:5])
    # The kinematic verification reports that outcome, not the block hanging in the air.
    result = ExecutionResult(
        "fte",
        blocks.feature_names,
        up[None],
        motion,
        last[None],
        0.0,
        1,
        np.zeros((0, 2)),
        np.zeros(0, dtype=int),
        {},
        "budget",
    )
    document = verify_job(
        "block-moving", 0, "talos", Executed(result, last[None], ""), "kinematic", World(16, 16, None)
    ).document
    assert document["predicted"]["final_green"][2] == pytest.approx(blocks.scene.rest_height)
