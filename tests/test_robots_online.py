"""The physical world driven online: perturbations checked against the simulator's ground truth, the model
re-based on what is sensed, and OET resumed between waypoints. Small images (160 x 120) keep it quick."""

from __future__ import annotations

import numpy as np
import pybullet
import pytest

from cgda.execution import OnlineEnvironment, SearchSettings, execute, execute_online, waypoints_to_trajectory
from cgda.runner.checkpoint import FileCheckpoint, read_checkpoint
from cgda.tasks import get_task
from robots.tasks.block_moving.prediction import _tilt_extent

WIDTH, HEIGHT = 160, 120
SQUARE = 100.0 / 16  # [%] one square of the paint wall


def _world(task: str, **perturbation):
    _, sensed = get_task(task).environments(seed=0, width=WIDTH, height=HEIGHT, perturbation=perturbation or None)
    return sensed


@pytest.mark.slow
def test_a_push_really_moves_the_red_block_and_the_camera_and_the_model_see_it():
    with _world("block-moving", frame=2, displacement=0.06, direction=90.0) as sensed:
        world = sensed.online()
        assert isinstance(world, OnlineEnvironment)
        before = sensed.simulation.position("red")
        still = np.tile(world.joint_positions(), (20, 1))  # the arm holds the green block still, for 0.8 s
        world.drive(still)
        after = sensed.simulation.position("red")
        np.testing.assert_allclose(after - before, [0.0, 0.06, 0.0], atol=0.005)  # the simulator's truth
        assert sensed.perturbed["kind"] == "push" and sensed.perturbed["direction_deg"] == 90.0
        np.testing.assert_allclose(world.perceive()[:3], after, atol=0.005)  # x1, y1, z1 as perceived
        np.testing.assert_allclose(world.model().setup.scene.red_start[:2], world.perceive()[:2])


@pytest.mark.slow
def test_a_wipe_really_unpaints_squares_and_the_model_starts_from_the_wall_as_seen():
    # A motion that paints: FTE in the kinematic model, for a wall painted steadily to 100 %.
    kinematic, _ = get_task("paint").environments(seed=0)
    painting = execute(
        kinematic,
        np.linspace(0.0, 100.0, 6)[:, None],
        ("painted",),
        SearchSettings(n_waypoints=4, steps_per_segment=8, population=10, max_evaluations=300),
    ).best_trajectory
    with _world("paint", frame=30, squares=2) as sensed:
        world = sensed.online()
        world.drive(painting[1:2])
        # Four squares painted already, so that the wipe has something to take whatever this short motion paints
        # under physics (the brush painting the whole wall physically is issue 7's open part).
        state = sensed._task_state
        state.setdefault("painted", np.zeros(16, dtype=bool))[[0, 5, 10, 15]] = True
        sensed.setup.scene.show_painted(sensed.simulation, state["painted"])
        world.drive(painting[2:30])
        painted = sensed.truth()[0]
        assert painted >= 4 * SQUARE
        world.drive(painting[30:31])
        wiped = sensed.perturbed["squares"]
        assert sensed.perturbed["kind"] == "wipe" and len(wiped) == 2
        assert sensed.perturbed["painted_after_percent"] == painted - 2 * SQUARE
        # The simulator's squares: the wiped ones stay clean unless the brush, still moving in that 40 ms frame,
        # came over them again.
        wall = sensed.setup.scene.wall
        near = np.linalg.norm(wall.centres[wiped] - sensed.simulation.position("brush"), axis=1) <= wall.radius
        assert np.all(~state["painted"][wiped] | near) and not near.all()
        now = sensed.truth()[0]
        assert world.perceive()[0] == now  # as the camera sees the wall
        model = world.model()
        # The model starts from the wall as seen, square for square as the simulator has it: a wiped square the brush
        # came over again in that frame is painted there too, and at least one wiped square is clean.
        start = np.asarray(model.setup.scene.painted_start)
        assert start.sum() == round(now / SQUARE) >= 1
        np.testing.assert_array_equal(start, state["painted"])
        assert not start[wiped].all()
        # Holding still, the model keeps what is seen painted (and may paint where the brush touches).
        assert model.rollout(np.tile(model.start, (1, 3, 1)))[0, -1, 0] >= world.perceive()[0]


class KilledWorld:
    """An online world whose controlling process is killed as it starts its ``after``-th segment."""

    def __init__(self, world, after: int):
        self.world, self.after, self.drives = world, after, 0

    def __getattr__(self, name):
        return getattr(self.world, name)

    def drive(self, segment):
        self.drives += 1
        if self.drives == self.after:
            raise KeyboardInterrupt
        return self.world.drive(segment)


@pytest.mark.slow
def test_oet_in_the_pushed_block_world_resumed_between_waypoints_ends_as_an_uninterrupted_run(tmp_path):
    task = get_task("block-moving")
    kinematic, _ = task.environments(seed=0)
    reference = kinematic.rollout(waypoints_to_trajectory(kinematic.start, kinematic.start[None] + 0.2, 12)[None])
    goal, names = reference[0, ::3], kinematic.feature_names
    settings = SearchSettings(n_waypoints=2, steps_per_segment=6, population=8, max_evaluations=64, seed=2)
    push = {"frame": 5, "displacement": 0.06, "direction": None}
    with _world("block-moving", **push) as sensed:
        straight = execute_online(sensed.online(), goal, names, settings)
    path = tmp_path / "oet.npz"
    with _world("block-moving", **push) as sensed, pytest.raises(KeyboardInterrupt):
        execute_online(KilledWorld(sensed.online(), after=2), goal, names, settings, checkpoint=FileCheckpoint(path))
    assert read_checkpoint(path)["state"]["waypoint"] == 1
    with _world("block-moving", **push) as sensed:  # a new world, as a new process would build
        resumed = execute_online(sensed.online(), goal, names, settings, checkpoint=FileCheckpoint(path, resume=True))
        assert sensed.perturbed is not None
    for name in ("best_waypoints", "best_trajectory", "best_features", "history"):
        np.testing.assert_array_equal(getattr(straight, name), getattr(resumed, name), err_msg=name)
    assert [r.to_dict() for r in straight.waypoint_log] == [r.to_dict() for r in resumed.waypoint_log]


@pytest.mark.slow
def test_the_model_measures_the_held_blocks_tilt_from_where_the_hand_took_it_square():
    with _world("block-moving") as sensed:
        world = sensed.online()
        # [rad] the hand turns the green block aslant, up and away from the table (turned down towards it, as
        # [0, 0.3, 0.5, 0], a finger meets the table and the block drops out of the hand)
        turned = world.joint_positions() + [0.0, -0.2, -0.6, 0.0]
        world.drive(waypoints_to_trajectory(world.joint_positions(), turned[None], 8)[1:])
        setup = world.model().setup
        np.testing.assert_array_equal(setup.arm_start, sensed.setup.arm_start)
        # How far below its centre the held cube reaches: the model's, from the hand's pose now against its pose
        # at the start, and the simulator's, from the cube's orientation.
        pose = setup.humanoid.hand_poses(setup.arm_trajectories(world.joint_positions()))
        half = 0.5 * setup.scene.block_size
        predicted = _tilt_extent(pose, setup.humanoid.hand_poses(setup.arm_start), half)
        simulation = sensed.simulation
        _, quaternion = pybullet.getBasePositionAndOrientation(
            simulation._body("green"), physicsClientId=simulation.client
        )
        true = half * np.abs(np.array(pybullet.getMatrixFromQuaternion(quaternion)).reshape(3, 3)[2]).sum()
        assert true > half + 0.005  # it is aslant
        assert abs(predicted - true) < 1e-3


@pytest.mark.slow
def test_a_checkpoint_and_a_resume_keep_the_block_in_the_hand():
    with _world("block-moving") as sensed:
        world = sensed.online()
        up = world.joint_positions() + [0.0, -0.1, -0.2, 0.0]
        path = waypoints_to_trajectory(world.joint_positions(), up[None], 10)[1:]
        world.drive(path[:4])
        state = world.save_state()  # the world is built anew and read back: the hold is made again
        world.drive(path[4:])
        assert sensed.simulation.held == "green" and sensed.simulation.grasps[0].dropped_s is None
        world.restore_state(state)
        world.drive(path[4:])
        (grasp,) = sensed.simulation.grasps
        assert sensed.simulation.held == "green" and grasp.held and grasp.dropped_s is None
