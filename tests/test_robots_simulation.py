"""PyBullet against Pinocchio, the camera's geometry against the scene it renders, and the scenes' layout."""

from __future__ import annotations

import numpy as np
import pytest

from robots.camera import Camera, Intrinsics, back_project, project
from robots.humanoid import Humanoid
from robots.kinematic import reach
from robots.perception import to_hsv
from robots.simulation import Simulation
from robots.tasks.block_moving.perception import BlockPerception
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.paint.scene import PaintScene


@pytest.fixture(scope="module")
def block_world():
    scene = BlockScene()
    humanoid = Humanoid(posture=scene.posture)
    with Simulation(humanoid) as simulation:
        scene.build(simulation)
        yield scene, humanoid, simulation


def test_pybullet_and_pinocchio_agree_on_the_hand(block_world):
    _, humanoid, simulation = block_world
    rng = np.random.default_rng(0)
    worst = 0.0
    for q in rng.uniform(humanoid.lower, humanoid.upper, size=(25, humanoid.n_joints)):
        simulation.set_arm(q)
        link = simulation.link_pose(humanoid.hand_frame)[:3, 3]
        worst = max(
            worst,
            np.linalg.norm(link - humanoid.frame_pose(humanoid.hand_frame, q)[:3, 3]),
            np.linalg.norm(simulation.hand_pose()[:3, 3] - humanoid.hand_positions(q)),
        )
    simulation.set_arm(humanoid.arm_reference)
    assert worst < 1e-3


@pytest.mark.slow
@pytest.mark.physics
def test_a_held_object_hangs_at_the_grasp_point_while_the_motors_move_the_arm():
    scene = BlockScene()
    humanoid = Humanoid(posture=scene.posture, reach=0.07)  # the block task's: held by its back end
    with Simulation(humanoid, renderer="tiny", acting=True) as simulation:
        scene.build(simulation)
        start = np.array([scene.red_home[0] + 0.05, scene.red_home[1] - 0.12, scene.rest_height + 0.05])
        simulation.set_arm(reach(humanoid, start, humanoid.arm_reference, np.arange(4)))
        simulation.set_position("green", start)
        simulation.carry("green", start)  # a person holds it there while the fingers close on it
        grasp = simulation.hold("green")
        simulation.put_down("green")
        assert grasp.held and 0.0 < grasp.closed_s < 1.0
        target = simulation.arm() + [0.15, -0.1, 0.1, -0.1, 0.0, 0.0, 0.0]
        simulation.command_arm(target)
        simulation.step(240)
        assert simulation.held == "green"
        assert np.abs(simulation.arm() - target).max() < 0.01  # the motors got there within a second
        np.testing.assert_allclose(simulation.position("green"), humanoid.hand_positions(simulation.arm()), atol=0.003)
        assert np.linalg.norm(simulation.position("green") - start) > 0.03
        # Both jaws press on it all along (their contact intervals lasted from the closing to now).
        held = [rows for pair, rows in simulation.contacts.items() if "green" in pair and "gripper" in str(pair)]
        assert len(held) >= 2 and all(rows[-1][1] == round(simulation.time, 6) for rows in held)
        assert grasp.slipped_s is None and grasp.max_load_n > 0.5  # it carried the block's weight (0.98 N)


def test_projection_and_back_projection_invert_each_other():
    intrinsics = Intrinsics.from_fov(64, 48)
    rng = np.random.default_rng(0)
    pose = np.eye(4)
    pose[:3, 3] = [0.1, -0.2, 0.3]
    depth = rng.uniform(0.5, 2.0, size=(48, 64))
    points = back_project(depth, intrinsics, pose)
    pixels, z = project(points, intrinsics, pose)
    rows, columns = np.divmod(np.arange(48 * 64), 64)
    np.testing.assert_allclose(pixels, np.stack([columns, rows], axis=1), atol=1e-9)
    np.testing.assert_allclose(z, depth.ravel())


def test_rendered_depth_lies_on_the_block_surfaces(block_world):
    scene, _, simulation = block_world
    red = scene.red_start
    simulation.set_position("red", red)
    simulation.set_position("green", red + [0.0, 0.0, scene.block_size])
    camera = Camera(simulation, width=160, height=120)
    frame = camera.capture()
    perception = BlockPerception(scene.block_size, scene.workspace)
    mask = perception.red.mask(to_hsv(frame.rgb))
    points = back_project(frame.depth, frame.intrinsics, frame.pose, mask)
    assert len(points) > 20
    # Every point seen on the red cube is on its surface: inside it, and on at least one face.
    offset = np.abs(points - red) - 0.5 * scene.block_size
    assert offset.max() < 2e-3
    assert np.all(offset.max(axis=1) > -2e-3)
    located_red, located_green = perception.locate(frame)
    assert np.linalg.norm(located_red - red) < 5e-3
    assert np.linalg.norm(located_green - red - [0.0, 0.0, scene.block_size]) < 5e-3


def test_block_workspace_is_in_view_and_in_reach():
    scene = BlockScene()
    humanoid = Humanoid(posture=scene.posture)
    low, high = np.array(scene.workspace[0]), np.array(scene.workspace[1])
    half = 0.5 * scene.block_size
    table = np.array(
        [[x, y, scene.rest_height] for x in (low[0] + half, high[0] - half) for y in (low[1] + half, high[1] - half)]
    )
    pixels, depth = project(table, Intrinsics.from_fov(), humanoid.camera_pose())
    assert np.all(depth > 0) and np.all((pixels >= 0) & (pixels <= [639, 479]))
    reach = humanoid.hand_positions(np.random.default_rng(0).uniform(humanoid.lower, humanoid.upper, (200_000, 7)))
    for point in (scene.red_start + [0.0, 0.0, scene.block_size], *table):
        assert np.min(np.linalg.norm(reach - point, axis=1)) < 0.02


def test_paint_wall_is_in_view_and_in_reach():
    scene = PaintScene()
    humanoid = Humanoid(posture=scene.posture)
    corners = np.concatenate([scene.wall.corners(square) for square in range(16)])
    pixels, depth = project(corners, Intrinsics.from_fov(), humanoid.camera_pose())
    assert np.all(depth > 0) and np.all((pixels >= 0) & (pixels <= [639, 479]))
    reach = humanoid.hand_positions(np.random.default_rng(0).uniform(humanoid.lower, humanoid.upper, (200_000, 7)))
    for centre in scene.wall.centres:
        assert np.min(np.linalg.norm(reach - centre, axis=1)) < 0.5 * scene.wall.radius
