"""The executor's environments (:class:`cgda.execution.Environment`), built twice on the same task geometry.

- :class:`KinematicEnvironment`: the search's inner loop. The held object's path comes from the arm's forward
  kinematics (the numba product of exponentials extracted from the Pinocchio model), the features from that
  path by the same pure functions as everywhere (:mod:`robots.features`); no rendering. A whole CMA-ES
  population is one call.
- :class:`SensedEnvironment`: verification. The motion is replayed in PyBullet with the object in the hand;
  every 40 ms the head camera renders a frame and :mod:`robots.perception` (the code that sensed the
  demonstrations) turns it into features.

The robot starts holding the object: the green block, lifted just off the table beside the red one (the side
follows the seed), or the paint brush touching the wall's centre (the wall stops it: where the hand would push
it through, it slides on the surface, in both environments). The search moves the arm's joints in
:data:`EVOLVED_JOINTS` (for blocks the shoulder and the elbow; for paint the shoulder's roll and yaw and the
elbow, three joints as the lab evolved on TEO), within ``span`` of the start pose and the URDF's limits; the
other joints keep their start angles, as the lab fixed one of TEO's joints.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from cgda.errors import SettingsError, UnknownChoiceError
from robots.camera import Camera
from robots.features import (BLOCK_FEATURES, PAINT_FEATURES, against_wall, block_features, painted_percentage,
                             painted_squares)
from robots.humanoid import Humanoid
from robots.perception import BlockPerception, WallPerception, hold_last_seen, tracked_block_features
from robots.scenes import BlockScene, PaintScene
from robots.simulation import Simulation

TASKS = ("block-moving", "paint")
#: The arm joints the search moves, by task (indices into the arm's joints, shoulder to wrist). Blocks: the
#: shoulder (3) and the elbow. Paint: the shoulder's roll and yaw and the elbow (Talos's arm joints 2 to 4):
#: the roll turns the brush about an axis through the shoulder normal to the wall, so it moves the brush in
#: the wall's plane, and the elbow and the yaw move it across that; the shoulder's first joint keeps the
#: angle that brings the brush to the wall's centre.
EVOLVED_JOINTS = {"block-moving": (0, 1, 2, 3), "paint": (1, 2, 3)}
SPAN = 1.0  # [rad] how far from its start angle the search may turn each joint
LIFT = 0.03  # [m] the held green block starts this far above the table
START_DISTANCE = 0.15  # [m] from the red block, in the table's plane


def reach(humanoid: Humanoid, target: np.ndarray, q0: np.ndarray, joints: np.ndarray, *,
          iterations: int = 200, tolerance: float = 1e-5) -> np.ndarray:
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
        raise SettingsError(f"the {humanoid.name} arm cannot reach {np.round(target, 3).tolist()} "
                            f"(residual {residual * 1000:.1f} mm)")
    return q


@dataclass(frozen=True)
class TaskSetup:
    """Everything both environments share: the robot, the scene, the start, the search's joints and bounds.

    Attributes
    ----------
    task : str
    humanoid : Humanoid
    scene : BlockScene or PaintScene
    feature_names : tuple of str
    joint_names : tuple of str, length J
        The evolved joints.
    joint_lower, joint_upper : array, shape (J,) [rad]
    start : array, shape (J,) [rad]
    arm_start : array, shape (n_arm_joints,) [rad]
        The whole arm at the start; the joints not evolved stay there.
    held_start : array, shape (3,) [m]
        Where the held object's centre starts.
    arm_withdrawn : array, shape (n_arm_joints,) [rad]
        Where the arm withdraws to, after letting go, for the camera's last look: the start pose for blocks
        (the green block starts beside the red one, away from it), the arm of the posture, hanging at the
        robot's side, for paint (the brush starts on the wall, where the hand would hide squares).
    """

    task: str
    humanoid: Humanoid
    scene: BlockScene | PaintScene
    feature_names: tuple[str, ...]
    joint_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    start: np.ndarray
    arm_start: np.ndarray
    held_start: np.ndarray
    evolved: np.ndarray = field(repr=False)
    arm_withdrawn: np.ndarray = field(repr=False)

    def arm_trajectories(self, trajectories: np.ndarray) -> np.ndarray:
        """Evolved-joint trajectories (..., n_steps, J) -> whole-arm trajectories (..., n_steps, n_arm_joints)."""
        trajectories = np.asarray(trajectories, dtype=float)
        arm = np.broadcast_to(self.arm_start, trajectories.shape[:-1] + self.arm_start.shape).copy()
        arm[..., self.evolved] = trajectories
        return arm

    def held_path(self, arm: np.ndarray) -> np.ndarray:
        """Held-object centres (..., n_steps, 3) [m] for whole-arm trajectories (..., n_steps, n_arm_joints) [rad].

        The object sits at the grasp point, but the paint brush is stopped by the wall's surface
        (:func:`robots.features.against_wall`): it slides on the wall rather than pass through it.
        """
        path = self.humanoid.hand_positions(arm)
        if self.task != "paint":
            return path
        wall, half = self.scene.wall, 0.5 * self.scene.wall.square
        return against_wall(path, wall.x, (min(wall.y) - half, max(wall.y) + half),
                            (min(wall.z) - half, max(wall.z) + half), self.scene.brush_radius)

    def features_from_path(self, path: np.ndarray) -> np.ndarray:
        """The task's features along held-object paths (..., n_steps, 3) -> (..., n_steps, F)."""
        if self.task == "paint":
            wall = self.scene.wall
            return painted_percentage(path, wall.centres, wall.radius)[..., None]
        return block_features(np.broadcast_to(self.scene.red_start, path.shape), path)


def task_setup(task: str, *, seed: int = 0, model: str = "talos", span: float = SPAN) -> TaskSetup:
    """The start and the search space of ``task``; for blocks the green block's start side follows ``seed``."""
    if task not in TASKS:
        raise UnknownChoiceError("task", task, TASKS)
    scene = BlockScene() if task == "block-moving" else PaintScene()
    humanoid = Humanoid(model, posture=scene.posture)
    evolved = np.array(EVOLVED_JOINTS[task])
    if task == "block-moving":
        # Beside the red block, away from the robot's body (y < red's) or in front of it, chosen by the seed.
        angle = np.random.default_rng(seed).uniform(-0.75 * np.pi, 0.25 * np.pi) - 0.25 * np.pi
        held_start = scene.red_start + [START_DISTANCE * np.cos(angle), START_DISTANCE * np.sin(angle), LIFT]
        low, high = np.array(scene.workspace[0]), np.array(scene.workspace[1])
        held_start = np.clip(held_start, low + 0.5 * scene.block_size, high)
        features = BLOCK_FEATURES
        seed_pose = humanoid.arm_reference
    else:
        centre = scene.wall.centres.mean(axis=0)
        # The brush starts touching the wall's centre (a corner of four squares, none of them painted yet):
        # its centre a brush radius in front of the plane, as the teacher's brush paints.
        held_start = centre - [scene.brush_radius, 0.0, 0.0]
        features = PAINT_FEATURES
        # The arm reaches a point in several ways; start in the one in which the shoulder and the elbow reach the
        # wall's centre (this fixes the joints not evolved), so the whole wall lies within the search's span.
        seed_pose = reach(humanoid, centre, humanoid.arm_reference, np.arange(4))
    arm_start = reach(humanoid, held_start, seed_pose, evolved)
    lower = np.maximum(humanoid.lower[evolved], arm_start[evolved] - span)
    upper = np.minimum(humanoid.upper[evolved], arm_start[evolved] + span)
    withdrawn = humanoid.arm_reference if task == "paint" else arm_start
    return TaskSetup(task, humanoid, scene, features, tuple(humanoid.arm_joint_names[k] for k in evolved),
                     lower, upper, arm_start[evolved].copy(), arm_start, np.asarray(held_start, float), evolved,
                     withdrawn)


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

    def held_path(self, trajectories: np.ndarray) -> np.ndarray:
        """Held-object centres, shape (..., n_steps, 3) [m], for joint trajectories (..., n_steps, J) [rad]."""
        return self.setup.held_path(self.setup.arm_trajectories(trajectories))

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Joint trajectories (n, n_steps, J) [rad] -> features (n, n_steps, F)."""
        return self.setup.features_from_path(self.held_path(trajectories))


@dataclass(frozen=True)
class Verification:
    """One motion replayed in the simulator and sensed through the head camera.

    Attributes
    ----------
    feature_names : tuple of str, length F
    perceived : array, shape (n_steps, F)
        What perception made of each frame.
    truth : array, shape (n_steps, F)
        The same features from the simulator's true object positions.
    outcome : dict
        The task's result as perceived after the robot let go and withdrew its arm (and true): for paint
        ``final_painted_percent``; for blocks ``green_on_red_error_m``, the distance of the green block's centre
        from the top of the red one.
    last_look : array of uint8, shape (height, width, 3)
        The head camera's colour image of that last look.
    """

    feature_names: tuple[str, ...]
    perceived: np.ndarray
    truth: np.ndarray
    outcome: dict
    last_look: np.ndarray


class SensedEnvironment:
    """Motions replayed in PyBullet with the object in the hand, sensed by the head camera.

    The simulator is started on first use and reused; :meth:`close` ends it.
    """

    def __init__(self, setup: TaskSetup, *, width: int = 640, height: int = 480, renderer: str = "auto"):
        self.setup = setup
        self.feature_names = setup.feature_names
        self.joint_names = setup.joint_names
        self.joint_lower, self.joint_upper, self.start = setup.joint_lower, setup.joint_upper, setup.start
        self.width, self.height, self.renderer = width, height, renderer
        self._simulation: Simulation | None = None
        self._camera: Camera | None = None

    def _world(self) -> tuple[Simulation, Camera]:
        if self._simulation is None:
            simulation = Simulation(self.setup.humanoid, renderer=self.renderer)
            self.setup.scene.build(simulation)
            self._simulation = simulation
            self._camera = Camera(simulation, width=self.width, height=self.height)
        return self._simulation, self._camera

    def close(self) -> None:
        if self._simulation is not None:
            self._simulation.close()
            self._simulation = self._camera = None

    def __enter__(self) -> SensedEnvironment:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    def verify(self, trajectory: np.ndarray) -> Verification:
        """Replay one motion (n_steps, J) [rad] from the start, sensing every sample."""
        simulation, camera = self._world()
        setup, scene = self.setup, self.setup.scene
        arm = setup.arm_trajectories(trajectory)
        simulation.release()
        simulation.set_arm(setup.arm_start)
        held = "green" if setup.task == "block-moving" else "brush"
        if setup.task == "block-moving":
            simulation.set_position("red", scene.red_start)
            perception = BlockPerception(scene.block_size, scene.workspace)
        else:
            perception = WallPerception(scene.wall)
        simulation.set_position(held, setup.held_start)
        simulation.hold(held)
        path = setup.held_path(arm)
        painted = (painted_squares(path, scene.wall.centres, scene.wall.radius) if setup.task == "paint" else None)
        perceived, true_path = [], []
        for step, angles in enumerate(arm):
            simulation.set_arm(angles)
            if painted is not None:
                simulation.set_position(held, path[step])  # where the wall stopped it, if it did
                if step == 0 or np.any(painted[step] != painted[step - 1]):
                    scene.show_painted(simulation, painted[step])
            frame = camera.capture()
            true_path.append(simulation.position(held))
            if painted is None:
                perceived.append(np.concatenate(perception.locate(frame)))
            else:
                perceived.append([perception.percentage(frame)])
        # Then, as a robot would, it lets go, withdraws the arm (TaskSetup.arm_withdrawn) and takes one more look,
        # with nothing of it in front of the scene: that look is the outcome.
        simulation.release()
        simulation.set_arm(setup.arm_withdrawn)
        last_look = camera.capture()
        track = tracked_block_features if painted is None else hold_last_seen
        perceived = track(np.array(perceived, dtype=float), f"replay of {setup.task}")
        truth = setup.features_from_path(np.array(true_path))
        if painted is None:
            looked = tracked_block_features(np.vstack([perceived[-1:, :6], np.concatenate(perception.locate(last_look))]),
                                            "the last look")[-1]
        else:
            looked = np.array([perception.percentage(last_look)])
        return Verification(self.feature_names, perceived, truth, self._outcome(looked, truth[-1]), last_look.rgb)

    def _outcome(self, looked: np.ndarray, truth: np.ndarray) -> dict:
        """The task's result from the last look's features (F,) and the true final features (F,)."""
        if self.setup.task == "paint":
            return {"final_painted_percent": float(looked[0]), "true_final_painted_percent": float(truth[0])}
        on_top = np.array([0.0, 0.0, self.setup.scene.block_size])

        def gap(features: np.ndarray) -> float:
            return float(np.linalg.norm(features[3:6] - (features[0:3] + on_top)))

        return {"green_on_red_error_m": gap(looked), "true_green_on_red_error_m": gap(truth),
                "final_red": looked[0:3].tolist(), "final_green": looked[3:6].tolist()}

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Joint trajectories (n, n_steps, J) [rad] -> perceived features (n, n_steps, F), one replay each."""
        return np.stack([self.verify(trajectory).perceived for trajectory in np.asarray(trajectories)])


def environments(task: str, *, seed: int = 0, width: int = 640, height: int = 480,
                 renderer: str = "auto") -> tuple[KinematicEnvironment, SensedEnvironment]:
    """The kinematic and the sensed environment of ``task``, on one shared setup."""
    setup = task_setup(task, seed=seed)
    if width < 16 or height < 16:
        raise SettingsError(f"image size {width} x {height}: both must be >= 16 pixels")
    return KinematicEnvironment(setup), SensedEnvironment(setup, width=width, height=height, renderer=renderer)
