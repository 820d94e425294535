"""The search's side of a task: its setup on the robot (start, search space) and the kinematic environment.

:class:`KinematicEnvironment` (:class:`cgda.execution.Environment`) is the search's inner loop: the grasp point's
path comes from the arm's forward kinematics (the numba product of exponentials extracted from the Pinocchio
model), and the task turns it into features, with what the world does to the held object
(:meth:`robots.world.TaskWorld.kinematic_features`); no rendering, no physics. A whole CMA-ES population is one
call. :class:`TaskSetup` is what it shares with the sensed environment (:mod:`robots.sensed`).

The search moves the arm's joints the task evolves (:attr:`robots.world.TaskWorld.evolved_joints`)
within ``span`` of the start pose and the URDF's limits; the other joints keep their start angles, as the lab
fixed one of TEO's joints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from cgda.errors import SettingsError
from robots.humanoid import Humanoid, check_urdf
from robots.scenes import Scene
from robots.simulation import Simulation
from robots.world import TaskWorld, task_world

SPAN = 1.0  # [rad] how far from its start angle the search may turn each joint
FRAME_PERIOD = 0.04  # [s] the camera senses every 40 ms, and a motion's samples are that far apart


def reach(
    humanoid: Humanoid,
    target: np.ndarray,
    q0: np.ndarray,
    joints: np.ndarray,
    *,
    iterations: int = 200,
    tolerance: float = 1e-5,
) -> np.ndarray:
    """Arm angles that put the grasp point at ``target``, by damped least squares from ``q0``.

    Parameters
    ----------
    target : array, shape (3,) [m]
    q0 : array, shape (n_joints,) [rad]
        Start; the joints not in ``joints`` keep these angles.
    joints : array of int
        The joints that may move.

    Raises
    ------
    SettingsError
        If the target is out of reach (residual above 1 mm).
    """
    q = np.array(q0, dtype=float)
    lower, upper = humanoid.lower[joints], humanoid.upper[joints]
    step, damping = 1e-6, 1e-3
    for _ in range(iterations):
        error = target - humanoid.hand_positions(q)
        if np.linalg.norm(error) < tolerance:
            break
        probes = np.repeat(q[None], len(joints), axis=0)
        probes[np.arange(len(joints)), joints] += step
        jacobian = ((humanoid.hand_positions(probes) - humanoid.hand_positions(q)) / step).T  # (3, k)
        delta = jacobian.T @ np.linalg.solve(jacobian @ jacobian.T + damping * np.eye(3), error)
        q[joints] = np.clip(q[joints] + delta, lower, upper)
    residual = float(np.linalg.norm(target - humanoid.hand_positions(q)))
    if residual > 1e-3:
        raise SettingsError(
            f"the {humanoid.name} arm cannot reach {np.round(target, 3).tolist()} (residual {residual * 1000:.1f} mm)"
        )
    return q


@dataclass(frozen=True)
class TaskSetup:
    """Everything both environments share: the task, the robot, the scene, the start, the search's joints.

    Attributes
    ----------
    task : TaskWorld
    humanoid : Humanoid
    scene : object
        The task's scene.
    feature_names : tuple of str
    joint_names : tuple of str, length J
        The evolved joints.
    joint_lower, joint_upper : array, shape (J,) [rad]
    start : array, shape (J,) [rad]
    arm_start : array, shape (n_arm_joints,) [rad]
        The whole arm at the start; the joints not evolved stay there.
    held_start : array, shape (3,) [m]
        Where the held object's centre starts.
    evolved : array of int, shape (J,)
        The evolved joints' indices among the arm's.
    arm_withdrawn : array, shape (n_arm_joints,) [rad]
        Where the arm withdraws to, after the motion, for the camera's last look.
    hand_points : array, shape (m, 3)
        The corners of the convex hull of the hand's collision shapes (wrist and gripper) in the grasp frame [m]
        (:func:`hand_hull`): how low the hand reaches, for the prediction to know when it meets a table.
    world : dict or None
        The task's ``[world]`` values the scene was made from (:meth:`robots.world.TaskWorld.world_scene`);
        None for its defaults.
    """

    task: TaskWorld
    humanoid: Humanoid
    scene: Scene
    feature_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    start: np.ndarray
    arm_start: np.ndarray
    held_start: np.ndarray
    evolved: np.ndarray = field(repr=False)
    arm_withdrawn: np.ndarray = field(repr=False)
    hand_points: np.ndarray = field(repr=False)
    world: Mapping | None = None

    def arm_trajectories(self, trajectories: np.ndarray) -> np.ndarray:
        """Evolved-joint trajectories (..., n_steps, J) -> whole-arm trajectories (..., n_steps, n_arm_joints)."""
        trajectories = np.asarray(trajectories, dtype=float)
        arm = np.broadcast_to(self.arm_start, trajectories.shape[:-1] + self.arm_start.shape).copy()
        arm[..., self.evolved] = trajectories
        return arm

    def grasp_path(self, arm: np.ndarray) -> np.ndarray:
        """Grasp-point positions (..., n_steps, 3) [m] for whole-arm trajectories (..., n_steps, n_arm_joints)."""
        return self.humanoid.hand_positions(arm)

    def predict(self, arm: np.ndarray) -> np.ndarray:
        """The kinematic prediction of whole-arm trajectories (..., n_steps, n_arm_joints) [rad], one sample every
        40 ms: features (..., n_steps, F). The arm follows them as its motors would, no faster than the URDF's
        velocity limits (:func:`speed_limited`)."""
        arm = speed_limited(np.asarray(arm, dtype=float), self.humanoid.speed * FRAME_PERIOD)
        poses = self.humanoid.hand_poses(arm.reshape(-1, arm.shape[-1]))
        return self.features_from_poses(poses.reshape(arm.shape[:-1] + (4, 4)))

    def features_from_poses(self, poses: np.ndarray) -> np.ndarray:
        """The kinematic prediction from grasp-frame poses (..., n_steps, 4, 4): features (..., n_steps, F)."""
        return self.task.kinematic_features(
            self.scene, poses[..., :3, 3], (poses, self.hand_points, self.humanoid.hand_poses(self.arm_start))
        )


def speed_limited(arm: np.ndarray, step: np.ndarray) -> np.ndarray:
    """Joint trajectories (..., n_steps, J) [rad] as followed by motors that turn each joint at most ``step`` (J,)
    [rad] per sample: from the first sample, each next one is the planned one or as far towards it as the
    joint's speed allows."""
    flat = np.ascontiguousarray(arm.reshape(-1, arm.shape[-2], arm.shape[-1]))
    out = np.empty_like(flat)
    _follow(flat, np.asarray(step, dtype=float), out)
    return out.reshape(arm.shape)


@njit(cache=True, nogil=True)
def _follow(plan, step, out):
    for i in range(plan.shape[0]):
        for j in range(plan.shape[2]):
            q = plan[i, 0, j]
            out[i, 0, j] = q
            for k in range(1, plan.shape[1]):
                q += min(max(plan[i, k, j] - q, -step[j]), step[j])
                out[i, k, j] = q


_HULLS: dict[tuple, np.ndarray] = {}


def hand_hull(humanoid: Humanoid) -> np.ndarray:
    """The corners of the convex hull of the hand's collision meshes (the links from the wrist down), in the grasp
    frame, shape (m, 3) [m]; read once per robot, arm and grasp from PyBullet's collision shapes."""
    key = (humanoid.name, humanoid.arm, tuple(humanoid.grasp_offset))
    if key not in _HULLS:
        with Simulation(humanoid, renderer="tiny") as simulation:
            _HULLS[key] = simulation.hand_points()
    return _HULLS[key]


def task_setup(
    task: TaskWorld | str,
    *,
    seed: int = 0,
    robot: str | None = None,
    span: float = SPAN,
    world: Mapping | None = None,
) -> TaskSetup:
    """The start and the search space of ``task`` (a task or its registered name) on ``robot`` (the task's
    default if None), in the scene of its ``world`` values (None: its defaults); the task may choose its start
    from ``seed``."""
    task = task_world(task)
    scene = task.world_scene(world)
    robot = robot or task.default_robot
    check_urdf(robot)
    humanoid = Humanoid(robot, posture=scene.posture, reach=task.reach)
    evolved = np.array(task.evolved_joints)
    seed_pose, held_start, withdrawn = task.start(humanoid, scene, seed)
    arm_start = reach(humanoid, np.asarray(held_start, dtype=float), seed_pose, evolved)
    lower, upper = task.search_box(
        humanoid,
        scene,
        arm_start,
        evolved,
        np.maximum(humanoid.lower[evolved], arm_start[evolved] - span),
        np.minimum(humanoid.upper[evolved], arm_start[evolved] + span),
    )
    return TaskSetup(
        task,
        humanoid,
        scene,
        tuple(task.feature_names),
        tuple(humanoid.arm_joint_names[k] for k in evolved),
        lower,
        upper,
        arm_start[evolved].copy(),
        arm_start,
        np.asarray(held_start, float),
        evolved,
        arm_start if withdrawn is None else np.asarray(withdrawn, dtype=float),
        hand_hull(humanoid),
        world,
    )


class KinematicEnvironment:
    """Features of whole motions from forward kinematics alone (the executor's inner loop).

    Attributes
    ----------
    feature_names, joint_names, joint_lower, joint_upper, start : see :class:`TaskSetup`
    """

    def __init__(self, setup: TaskSetup):
        self.setup = setup
        self.feature_names = setup.feature_names
        self.joint_names = setup.joint_names
        self.joint_lower, self.joint_upper, self.start = setup.joint_lower, setup.joint_upper, setup.start

    def grasp_path(self, trajectories: np.ndarray) -> np.ndarray:
        """Grasp-point positions, shape (..., n_steps, 3) [m], for joint trajectories (..., n_steps, J) [rad]."""
        return self.setup.grasp_path(self.setup.arm_trajectories(trajectories))

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Joint trajectories (n, n_steps, J) [rad] -> predicted features (n, n_steps, F)."""
        return self.setup.predict(self.setup.arm_trajectories(trajectories))

    def released(self, trajectory: np.ndarray) -> np.ndarray:
        """The predicted final features (F,) of a motion (n_steps, J) [rad] once the robot let go of what it held
        and it came to rest (:meth:`robots.world.TaskWorld.let_go`, for a task that lets go): the moment the
        verification takes the true and the perceived outcome at, so that the three are comparable."""
        final = self.rollout(np.asarray(trajectory, dtype=float)[None])[0][-1]
        task = self.setup.task
        return task.let_go(self.setup.scene, final) if task.lets_go else final
