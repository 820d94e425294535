"""Block perception where the online robot meets it: a red block turned by the hand that grazed it, and partly
hidden under the green block held above it (seed 0 of the perturbed block experiment: there the square-block
perception put the red block 4 cm off, and OET planned its last segment towards that place)."""

from __future__ import annotations

import numpy as np
import pytest

from robots.camera import Camera, back_project_pixels
from robots.humanoid import Humanoid
from robots.perception import to_hsv
from robots.simulation import Simulation
from robots.tasks.block_moving.perception import BlockPerception, block_blobs, cube_centre, cut_off_pixels, square_yaw
from robots.tasks.block_moving.scene import BlockScene

RED = np.array([0.576, -0.208])  # [m] on the table, where seed 0's push left it
GREEN_ABOVE = np.array([0.546, -0.188, -0.011])  # [m] where seed 0's hand held the green block then


def _turned(position: np.ndarray, yaw: float) -> np.ndarray:
    pose = np.eye(4)
    pose[:2, :2] = [[np.cos(yaw), -np.sin(yaw)], [np.sin(yaw), np.cos(yaw)]]
    pose[:3, 3] = position
    return pose


@pytest.fixture(scope="module")
def world():
    scene = BlockScene()
    with Simulation(Humanoid(posture=scene.posture)) as simulation:
        scene.build(simulation)
        yield scene, simulation


def _red_points(frame, perception):
    """The red block's points (n, 3) [m], their cut-off flags (n,) and the pixel footprint [m], as locate finds
    them."""
    u0, v0, u1, v1 = perception.region_of_interest(frame)
    mask = perception.red.mask(to_hsv(np.ascontiguousarray(frame.rgb[v0:v1, u0:u1])))
    depth = frame.depth[v0:v1, u0:u1]
    rows, columns = block_blobs(mask, perception.min_pixels)
    points = back_project_pixels(frame.depth, frame.intrinsics, frame.pose, rows + v0, columns + u0)
    footprint = np.linalg.norm(points.mean(axis=0) - frame.pose[:3, 3]) / frame.intrinsics.fx
    return points, cut_off_pixels(depth, mask, rows, columns, footprint), footprint


@pytest.mark.parametrize("degrees", [25.0, -35.0])
def test_a_turned_block_is_located_where_it_stands(world, degrees):
    scene, simulation = world
    red = np.array([*RED, scene.rest_height])
    simulation.set_pose("red", _turned(red, np.radians(degrees)))
    simulation.set_position("green", [0.7, -0.35, scene.rest_height])
    frame = Camera(simulation, width=320, height=240).capture()
    perception = BlockPerception(scene.block_size, scene.workspace, robot_in_view=True)
    located, _ = perception.locate(frame)
    assert np.linalg.norm(located - red) < 2e-3
    # Taken square to the table, as the teachers leave it, the same points put it several millimetres off.
    points, _, footprint = _red_points(frame, perception)
    assert abs(np.degrees(square_yaw(points, scene.block_size)) - degrees) < 1.0
    assert np.linalg.norm(cube_centre(points, scene.block_size, frame.pose[:3, 3], footprint) - red) > 4e-3


def test_a_block_partly_hidden_under_the_held_one_is_located_or_not_seen_never_misplaced(world):
    scene, simulation = world
    red = np.array([*RED, scene.rest_height])
    simulation.set_pose("red", _turned(red, np.radians(25.0)))
    camera = Camera(simulation, width=640, height=480)
    perception = BlockPerception(scene.block_size, scene.workspace, robot_in_view=True)
    simulation.set_position("green", GREEN_ABOVE)
    located, _ = perception.locate(camera.capture())
    assert np.linalg.norm(located - red) < 3e-3
    # Lower and further over it, the green block leaves too little of the red one to tell: not seen (a tracker
    # holds its last estimate), where taking the edge of the view for the block's own puts it 3 cm off.
    simulation.set_position("green", red + [-0.04, 0.02, 0.084])
    frame = camera.capture()
    located, _ = perception.locate(frame)
    assert np.isnan(located).any()
    points, cut_off, footprint = _red_points(frame, perception)
    assert cut_off.any()
    blind = cube_centre(
        points, scene.block_size, frame.pose[:3, 3], footprint, yaw=square_yaw(points, scene.block_size)
    )
    assert np.linalg.norm(blind - red) > 0.03


def _cube_faces(centre: np.ndarray, size: float, yaw: float, spacing: float = 0.001) -> np.ndarray:
    """Points (n, 3) [m] on the top and the four sides of a cube turned ``yaw`` [rad] about the vertical."""
    u = np.arange(-0.5 * size, 0.5 * size + 1e-12, spacing)
    a, b = (grid.ravel() for grid in np.meshgrid(u, u))
    half = np.full_like(a, 0.5 * size)
    faces = [np.stack([a, b, half], 1)] + [
        np.stack(p, 1) for p in ((half, a, b), (-half, a, b), (a, half, b), (a, -half, b))
    ]
    rotation = np.array([[np.cos(yaw), -np.sin(yaw), 0.0], [np.sin(yaw), np.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    return np.concatenate(faces) @ rotation.T + centre


def test_square_yaw_reads_the_turn_and_calls_a_square_block_square():
    centre = np.array([0.5, -0.2, -0.095])
    for degrees in (0.0, 2.0, 10.0, 30.0, -20.0, -44.0):
        yaw = np.degrees(square_yaw(_cube_faces(centre, 0.05, np.radians(degrees)), 0.05))
        expected = 0.0 if abs(degrees) < 3.0 else degrees
        assert abs(yaw - expected) < 0.2, (degrees, yaw)
    # A corner alone (a quarter of the top, nothing of the sides) cannot tell the turn.
    corner = _cube_faces(centre, 0.05, np.radians(20.0))
    corner = corner[(corner[:, 2] > centre[2] + 0.0249) & np.all(corner[:, :2] > centre[:2] + 0.005, axis=1)]
    assert square_yaw(corner, 0.05) == 0.0


def test_cut_off_pixels_are_those_next_to_something_nearer():
    depth = np.full((20, 20), 1.0)
    mask = np.zeros((20, 20), dtype=bool)
    mask[5:15, 5:15] = True
    depth[mask] = 0.9  # the block, in front of a wall
    depth[2:5, 5:15] = 0.8  # a finger in front of its top rows
    rows, columns = np.nonzero(mask)
    cut = cut_off_pixels(depth, mask, rows, columns, footprint=0.001)
    assert set(np.unique(rows[cut])) == {5, 6}  # within two pixels of the finger
    # The wall behind it cuts nothing off.
    depth[2:5, 5:15] = 1.0
    assert not cut_off_pixels(depth, mask, rows, columns, footprint=0.001).any()


def test_a_block_split_by_a_finger_keeps_both_parts_and_drops_specks():
    mask = np.zeros((30, 30), dtype=bool)
    mask[5:25, 5:12] = mask[5:25, 14:25] = True  # the block, a finger across it
    mask[1, 1:4] = True  # three stray pixels
    rows, columns = block_blobs(mask, min_pixels=20)
    assert len(rows) == 20 * 7 + 20 * 11
    assert columns.min() == 5 and columns.max() == 24
