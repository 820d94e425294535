"""The world can disagree with the plan: things fall, are pushed, and a brush off the wall paints nothing.

Each of these fails in a world that only renders the kinematic plan (bodies teleported, nothing stepped): they are
marked ``physics``, and ``pytest --runslow --teleport -m physics`` runs them against the teleport mutant
(tests/mutants/teleport.py), expecting each to fail.
"""

from __future__ import annotations

import numpy as np
import pytest
from motions import handed, straight_line

from robots.humanoid import Humanoid
from robots.kinematic import reach, task_setup
from robots.sensed import SensedEnvironment
from robots.simulation import TIME_STEP, Simulation
from robots.tasks.block_moving.scene import BlockScene

pytestmark = [pytest.mark.slow, pytest.mark.physics]


def test_a_released_block_falls_to_the_table_and_settles():
    scene = BlockScene()
    with Simulation(Humanoid(posture=scene.posture, reach=0.07), renderer="tiny", acting=True) as simulation:
        scene.build(simulation)
        above = np.array([scene.red_home[0] + 0.05, scene.red_home[1] - 0.12, scene.rest_height + 0.08])
        simulation.set_arm(reach(simulation.humanoid, above, simulation.humanoid.arm_reference, np.arange(4)))
        assert handed(simulation, "green", above).held
        simulation.step(24)
        np.testing.assert_allclose(simulation.position("green"), above, atol=0.003)  # held: it does not fall
        released = simulation.time
        simulation.release()
        assert simulation.settle(2.0)
        landed = simulation.position("green")
        assert abs(landed[2] - scene.rest_height) < 0.002
        np.testing.assert_allclose(landed[:2], above[:2], atol=0.02)
        landing = simulation.contacts[("green", "table")]
        # It fell for about sqrt(2 h / g) = 0.11 s, then pressed on the table with about its weight.
        assert simulation.time < released + 2.0 and landing[0][0] - released > 0.08
        assert max(force for _, _, force in landing) > 0.5


def test_a_motion_through_the_red_block_pushes_it():
    setup = task_setup("block-moving", seed=0)
    red, size = setup.scene.red_start, setup.scene.block_size
    # The held block's centre 2 cm above its rest: its lower half meets the red one, the fingers clear the table
    # (at 1 cm, a finger meets the table, which pushes it open, and the block drops: the hand then pushes red).
    low = setup.scene.rest_height + 0.02
    # From the start, down beside the red block, then straight through where it stands and 8 cm past it.
    beside = red + [0.0, -0.09, 0.0]
    beside[2] = low
    points = np.array([setup.held_start, beside, red + [0.0, 0.08, low - red[2]]])
    trajectory = straight_line(setup, points, 40)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    moved_true = verification.truth[-1, :3] - red
    moved_seen = verification.perceived[-1, :3] - red
    assert np.linalg.norm(moved_true[:2]) > 0.03
    np.testing.assert_allclose(moved_seen, moved_true, atol=0.01)  # the camera sees where it went
    pushes = [contact for contact in verification.physics["contacts"] if set(contact["bodies"]) == {"red", "green"}]
    assert pushes and max(contact["max_normal_n"] for contact in pushes) > 0.1
    # The kinematic prediction knows the push too (robots.tasks.block_moving.prediction.blocks_meeting), roughly.
    assert np.linalg.norm(verification.predicted[-1, :3] - red) > 0.03
    assert np.linalg.norm(verification.predicted[-1, :3] - verification.truth[-1, :3]) < 0.03 + size


def test_a_brush_held_off_the_wall_paints_nothing():
    setup = task_setup("paint")
    wall = setup.scene.wall
    # 3 cm in front of the wall, along the second row of squares' centres.
    off = np.array([setup.held_start[0] - 0.03, setup.held_start[1], wall.z[1]])
    points = np.array([setup.held_start - [0.03, 0.0, 0.0], off, off + [0.0, 0.12, 0.0], off - [0.0, 0.12, 0.0]])
    trajectory = straight_line(setup, points, 50)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        verification = sensed.verify(trajectory)
    # Within the paint radius of squares' centres, but never touching the wall.
    path = setup.grasp_path(setup.arm_trajectories(trajectory))
    near = np.linalg.norm(path[:, None] - wall.centres[None], axis=2).min(axis=0) < wall.radius
    assert near.sum() >= 3
    assert verification.truth.max() == 0.0 and verification.perceived.max() == 0.0
    assert verification.outcome["true_final_painted_percent"] == 0.0
    assert verification.outcome["final_painted_percent"] == 0.0
    wall = [c for c in verification.physics["contacts"] if "brush" in c["bodies"] and "gripper" not in str(c["bodies"])]
    assert not any(contact["to_s"] > 10 * TIME_STEP for contact in wall)
    # What held the brush off the wall was the fingers, pressing on its handle, and the hold carried its weight.
    (grasp,) = verification.physics["grasps"]
    assert grasp["held"] and grasp["dropped_s"] is None and grasp["max_load_n"] > 0.3
    fingers = [c for c in verification.physics["contacts"] if "brush" in c["bodies"] and "gripper" in str(c["bodies"])]
    assert fingers and max(contact["max_normal_n"] for contact in fingers) > 0.5


def test_a_segment_driven_again_from_a_restored_state_senses_the_same():
    setup = task_setup("block-moving", seed=0)
    up = setup.held_start + [0.0, -0.02, 0.04]
    segment = straight_line(setup, np.array([setup.held_start, up]), 8)
    with SensedEnvironment(setup, width=160, height=120) as sensed:
        sensed.reset()
        first = sensed.drive(segment[:4])
        state = sensed.save_state()
        rest = sensed.drive(segment[4:])
        where = sensed.joint_positions()
        sensed.restore_state(state)
        again = sensed.drive(segment[4:])
        np.testing.assert_allclose(again, rest, atol=1e-6)
        np.testing.assert_allclose(sensed.joint_positions(), where, atol=1e-6)
        sensed.forget_state(state)
    assert first.shape == (4, len(setup.feature_names))
    # The motors carry the arm and the block: they lag their targets a little, and come near.
    assert 1e-4 < np.abs(where - segment[-1]).max() < 0.05
