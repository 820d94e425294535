"""The humanoid's compiled arm kinematics against Pinocchio, and its limits against the URDF read by yourdfpy."""

from __future__ import annotations

import numpy as np
import pytest
import yourdfpy

from cgda.errors import CGDAError
from robots.humanoid import MODELS, Humanoid


def _grasp(humanoid: Humanoid) -> np.ndarray:
    offset = np.eye(4)
    offset[:3, 3] = humanoid.grasp_offset
    return offset


@pytest.mark.parametrize("model", sorted(MODELS))
def test_batch_forward_kinematics_matches_pinocchio(model):
    humanoid = Humanoid(model)
    rng = np.random.default_rng(0)
    q = rng.uniform(humanoid.lower, humanoid.upper, size=(50, humanoid.n_joints))
    poses = humanoid.hand_poses(q)
    for configuration, pose in zip(q, poses):
        reference = humanoid.frame_pose(humanoid.hand_frame, configuration) @ _grasp(humanoid)
        np.testing.assert_allclose(pose, reference, atol=1e-12)
    np.testing.assert_allclose(humanoid.hand_positions(q[None]), poses[None, :, :3, 3], atol=1e-15)


def test_a_batch_whose_joints_repeat_gives_each_configuration_s_own_pose_bit_for_bit():
    # As in a search: the joints it does not evolve keep their angle, and an arm at rest repeats its samples;
    # the compiled chain reuses a repeated angle's sine and cosine, which must change nothing.
    humanoid = Humanoid()
    rng = np.random.default_rng(1)
    q = np.repeat(rng.uniform(humanoid.lower, humanoid.upper, size=(20, humanoid.n_joints)), 3, axis=0)
    q[:, 4:] = humanoid.arm_reference[4:]
    poses = humanoid.hand_poses(q)
    for configuration, pose in zip(q, poses):
        np.testing.assert_array_equal(pose, humanoid.hand_poses(configuration))
        reference = humanoid.frame_pose(humanoid.hand_frame, configuration) @ _grasp(humanoid)
        np.testing.assert_allclose(pose, reference, atol=1e-12)


def test_posture_moves_the_arm_base_and_the_camera():
    upright, leaning = Humanoid(), Humanoid(posture={"torso_2_joint": 0.3, "head_1_joint": 0.785})
    q = upright.arm_reference
    assert not np.allclose(upright.hand_poses(q), leaning.hand_poses(q))
    reference = leaning.frame_pose(leaning.hand_frame, q) @ _grasp(leaning)
    np.testing.assert_allclose(leaning.hand_poses(q), reference, atol=1e-12)
    # Pitched 45 deg down and leaning: the optical axis points forward and down.
    axis = leaning.camera_pose()[:3, 2]
    assert axis[0] > 0.3 and axis[2] < -0.7


def test_arm_limits_are_the_urdf_limits():
    humanoid = Humanoid()
    urdf = yourdfpy.URDF.load(str(humanoid.urdf_path), load_meshes=False, build_scene_graph=False)
    for name, low, high in zip(humanoid.arm_joint_names, humanoid.lower, humanoid.upper):
        limit = urdf.joint_map[name].limit
        assert (low, high) == pytest.approx((limit.lower, limit.upper))


def test_unknown_names_list_the_valid_ones():
    with pytest.raises(CGDAError, match="talos"):
        Humanoid("teo")
    with pytest.raises(CGDAError, match="head_1_joint"):
        Humanoid(posture={"neck_joint": 0.1})


def test_a_robot_is_checked_when_chosen(monkeypatch):
    from dataclasses import replace

    from cgda.errors import SettingsError, UnknownChoiceError
    from robots.humanoid import check_urdf

    check_urdf("talos")
    monkeypatch.setitem(MODELS, "headless", replace(MODELS["talos"], camera_frame="no_camera_frame"))
    with pytest.raises(SettingsError, match="talos_reduced.urdf: robot 'headless' cannot run a task: no head camera"):
        check_urdf("headless")
    with pytest.raises(UnknownChoiceError, match="unknown robot model .asimo.; valid: headless, icub"):
        check_urdf("asimo")
