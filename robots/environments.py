"""The executor's environments (:class:`cgda.execution.Environment`), built twice on the same task geometry.

- :class:`KinematicEnvironment`: the search's inner loop. The grasp point's path comes from the arm's forward
  kinematics (the numba product of exponentials extracted from the Pinocchio model); the task turns it into
  features, with what the world does to the held object (a wall or a table stops it, a block it meets is
  pushed: :meth:`robots.tasks.base.SimulatedTask.kinematic_features`); no rendering, no physics. A whole
  CMA-ES population is one call.
- :class:`SensedEnvironment`: verification, a physical experiment. PyBullet's motors drive the arm towards the
  planned joint trajectory within the URDF's limits, the held object hangs from the hand by a fixed constraint,
  everything collides, and every 40 ms the head camera renders a frame that :mod:`robots.perception` (the code
  that sensed the demonstrations) turns into features. It runs a motion segment by segment
  (:meth:`SensedEnvironment.drive`), so an online executor can sense between waypoints and go back
  (:meth:`SensedEnvironment.save_state`, :meth:`SensedEnvironment.restore_state`); a whole verification
  (:meth:`SensedEnvironment.verify`) is one such drive, then the robot lets go (the object falls and settles)
  and withdraws its arm for a last look.

Three things are kept apart: the kinematic *prediction*, the simulator's *truth* (read from its state: body
poses, contacts) and the camera's *perception*.

The search moves the arm's joints the task evolves (:attr:`robots.tasks.base.SimulatedTask.evolved_joints`)
within ``span`` of the start pose and the URDF's limits; the other joints keep their start angles, as the lab
fixed one of TEO's joints.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from cgda.errors import SettingsError
from cgda.tasks import get_task
from robots.camera import Camera
from robots.humanoid import Humanoid, check_urdf
from robots.simulation import TIME_STEP, Simulation
from robots.tasks.base import Perturbation

SPAN = 1.0  # [rad] how far from its start angle the search may turn each joint
FRAME_PERIOD = 0.04  # [s] the camera senses every 40 ms, and a motion's samples are that far apart
FINISH_SECONDS = 1.0  # [s] at most, after the last sample, for the arm to come to rest on it
SETTLE_SECONDS = 2.0  # [s] at most, for what the robot let go of to come to rest
WITHDRAW_SECONDS = 1.0  # [s] the arm's move to its withdrawn pose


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
    task : SimulatedTask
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
    """

    task: object
    humanoid: Humanoid
    scene: object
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


def task_setup(task, *, seed: int = 0, robot: str | None = None, span: float = SPAN) -> TaskSetup:
    """The start and the search space of ``task`` (a task or its registered name) on ``robot`` (the task's
    default if None); the task may choose its start from ``seed``."""
    task = get_task(task) if isinstance(task, str) else task
    scene = task.scene()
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


@dataclass(frozen=True)
class Verification:
    """One motion run in the physical world and sensed through the head camera.

    Attributes
    ----------
    feature_names : tuple of str, length F
    predicted : array, shape (n_steps, F)
        The kinematic prediction of the motion's features.
    truth : array, shape (n_steps, F)
        The features of the simulator's state at each sample.
    perceived : array, shape (n_steps, F)
        What perception made of each frame.
    outcome : dict
        The task's result (:meth:`robots.tasks.base.SimulatedTask.outcome`) after the robot let go (where the
        task does) and withdrew its arm: as perceived, true and predicted.
    physics : dict
        ``time_step`` [s]; ``tracking_error_rad``, the largest gap between a commanded and the simulated arm
        joint at a sample; ``contacts``, which bodies touched which and when first [s from the start];
        ``settled``, whether what the robot let go of came to rest (None if it let go of nothing);
        ``simulated_s``, the simulated time in all.
    last_look : array of uint8, shape (height, width, 3)
        The head camera's colour image of the last look.
    """

    feature_names: tuple[str, ...]
    predicted: np.ndarray
    truth: np.ndarray
    perceived: np.ndarray
    outcome: dict
    physics: dict
    last_look: np.ndarray


@dataclass(frozen=True)
class SimulatorState:
    """A snapshot of a :class:`SensedEnvironment` (:meth:`SensedEnvironment.save_state`)."""

    bullet: int
    held: str | None
    task_state: dict
    sensed: tuple
    time: float
    frames: int
    contacts: dict
    tracking_error: float
    commanded: np.ndarray


class SensedEnvironment:
    """Motions run in PyBullet's physics, sensed by the head camera every 40 ms (see the module's description).

    Online use, segment by segment::

        sensed.reset()                          # the start: arm at rest on ``start``, the object in the hand
        features = sensed.drive(segment)        # (n, J) joint targets, one per 40 ms -> (n, F) perceived
        where = sensed.joint_positions()        # (J,) the simulated evolved joints now
        token = sensed.save_state(); ...; sensed.restore_state(token); sensed.forget_state(token)

    The simulator is started on first use and reused; :meth:`close` ends it.
    """

    def __init__(
        self,
        setup: TaskSetup,
        *,
        width: int = 640,
        height: int = 480,
        renderer: str = "auto",
        perturbation: Perturbation | None = None,
    ):
        self.setup = setup
        self.perturbation = perturbation
        self.perturbed: dict | None = None  # what the perturbation did, once it happened in this run
        self.feature_names = setup.feature_names
        self.joint_names = setup.joint_names
        self.joint_lower, self.joint_upper, self.start = setup.joint_lower, setup.joint_upper, setup.start
        self.width, self.height, self.renderer = width, height, renderer
        self._simulation: Simulation | None = None
        self._camera: Camera | None = None
        self._sensor = setup.task.perception(setup.scene, robot_in_view=True)
        self._task_state: dict = {}
        self._sensed: list[np.ndarray] = []
        self._frames = 0
        self._tracking_error = 0.0
        self._commanded = setup.arm_start.copy()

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

    # ------------------------------------------------------------------ segment by segment

    def reset(self) -> None:
        """The start: the arm at rest on the start pose, the task's objects in place, the held one in the hand."""
        simulation, _ = self._world()
        setup, task = self.setup, self.setup.task
        simulation.release()
        simulation.set_arm(setup.arm_start)
        task.reset_world(simulation, setup.scene)
        simulation.set_position(task.held_object, setup.held_start)
        simulation.hold(task.held_object, force=task.grip_force)
        simulation.time, simulation.contacts = 0.0, {}
        self._task_state, self._sensed, self._frames, self._tracking_error = {}, [], 0, 0.0
        self._commanded = setup.arm_start.copy()
        self.perturbed = None

    def joint_positions(self) -> np.ndarray:
        """The evolved joints' simulated angles now, shape (J,) [rad]."""
        simulation, _ = self._world()
        return simulation.arm()[self.setup.evolved]

    def perceive(self) -> np.ndarray:
        """One camera frame now, as features (F,) (what it misses is held from the earlier frames of this run)."""
        _, camera = self._world()
        self._sensed.append(self._sensor.sense(camera.capture()))
        return self.setup.task.track(np.array(self._sensed), "the replay")[-1]

    def truth(self) -> np.ndarray:
        """The features of the simulator's state now, shape (F,)."""
        simulation, _ = self._world()
        task = self.setup.task
        return task.true_features(task.truth(simulation, self.setup.scene, self._task_state))

    def drive(self, segment: np.ndarray, *, sense: bool = True) -> np.ndarray:
        """Drive the arm through ``segment`` (n, J) [rad], one row every 40 ms, from wherever it is now.

        Each row is the evolved joints' target for the next sample; the motors go for it (with the velocity
        that leads there from the previous target) while the physics runs for 40 ms, then the camera senses.

        Returns
        -------
        array, shape (n, F)
            The perceived features after each row (empty columns if ``sense`` is False).
        """
        simulation, _ = self._world()
        arm = self.setup.arm_trajectories(np.atleast_2d(segment))
        perceived = []
        turn = self.setup.humanoid.speed * FRAME_PERIOD  # (n_arm,) [rad] the most a joint turns in a frame
        for planned in arm:
            # The controller never asks a joint for more than its velocity limit: the command goes as far towards
            # the plan as that allows, exactly as the prediction's arm does (speed_limited).
            target = self._commanded + np.clip(planned - self._commanded, -turn, turn)
            velocity = (target - self._commanded) / FRAME_PERIOD
            self._frames += 1
            if self.perturbation is not None and self._frames == self.perturbation.frame:
                self.perturbed = self.setup.task.perturb(
                    simulation, self.setup.scene, self._task_state, self.perturbation
                )
            # The controller streams the reference at the physics' rate (a straight line from the last target to
            # this one, at the velocity that leads there), so that the motors track it closely instead of
            # chasing a target 40 ms ahead.
            steps = int(round(self._frames * FRAME_PERIOD / TIME_STEP)) - int(
                round((self._frames - 1) * FRAME_PERIOD / TIME_STEP)
            )
            for k in range(1, steps + 1):
                simulation.command_arm(self._commanded + (target - self._commanded) * (k / steps), velocity)
                self.setup.task.advance(simulation, self.setup.scene, self._task_state, 1)
            self._commanded = target
            self._tracking_error = max(self._tracking_error, float(np.abs(simulation.arm() - target).max()))
            if sense:
                perceived.append(self.perceive())
        return np.array(perceived).reshape(len(arm), -1)

    def save_state(self) -> SimulatorState:
        """A snapshot of the world and of this run's sensing, to go back to with :meth:`restore_state`."""
        simulation, _ = self._world()
        return SimulatorState(
            simulation.save_state(),
            simulation.held,
            {key: np.copy(value) for key, value in self._task_state.items()},
            tuple(self._sensed),
            simulation.time,
            self._frames,
            dict(simulation.contacts),
            self._tracking_error,
            self._commanded.copy(),
        )

    def restore_state(self, state: SimulatorState) -> None:
        """Return to a :meth:`save_state` snapshot (holding what was held then)."""
        simulation, _ = self._world()
        if simulation.held != state.held:
            simulation.release()
            if state.held is not None:
                simulation.hold(state.held, force=self.setup.task.grip_force)
        simulation.restore_state(state.bullet)
        self._task_state = {key: np.copy(value) for key, value in state.task_state.items()}
        self.setup.task.show_state(simulation, self.setup.scene, self._task_state)
        self._sensed, self._frames = list(state.sensed), state.frames
        simulation.time, simulation.contacts = state.time, dict(state.contacts)
        self._tracking_error = state.tracking_error
        self._commanded = state.commanded.copy()
        simulation.command_arm(self._commanded)

    def forget_state(self, state: SimulatorState) -> None:
        """Free a :meth:`save_state` snapshot that will not be restored again."""
        simulation, _ = self._world()
        simulation.forget_state(state.bullet)

    # ------------------------------------------------------------------ a whole motion

    def verify(self, trajectory: np.ndarray) -> Verification:
        """Run one motion (n_steps, J) [rad] from the start, sensing every sample; then let go, withdraw and look."""
        trajectory = np.asarray(trajectory, dtype=float)
        self.reset()
        perceived = [self.perceive()]
        truth = [self.truth()]
        for row in trajectory[1:]:
            perceived.append(self.drive(row[None])[0])
            truth.append(self.truth())
        return self.conclude(trajectory, perceived, truth)

    def conclude(self, trajectory: np.ndarray, perceived: list, truth: list) -> Verification:
        """After a motion driven from the start (n_steps, J) [rad], its features perceived and true at each
        sample (n_steps, F): let the arm finish, let go, withdraw and look; the verification."""
        setup, task = self.setup, self.setup.task
        simulation, camera = self._world()
        tracking_error = self._tracking_error
        # The last sample is a target the arm may still be on its way to: let it get there.
        self._finish(simulation, setup.arm_trajectories(trajectory[-1:])[0])
        settled = None
        if task.lets_go:
            simulation.release()
            settled = simulation.settle(SETTLE_SECONDS)
        self._withdraw(simulation)
        if task.lets_go:
            settled = simulation.settle(SETTLE_SECONDS) and settled
        look = camera.capture()
        self._sensed.append(self._sensor.sense(look))
        looked = task.track(np.array(self._sensed), "the last look")[-1]
        predicted = setup.predict(setup.arm_trajectories(trajectory))
        physics = {
            "time_step": TIME_STEP,
            "tracking_error_rad": tracking_error,
            "contacts": [
                {"bodies": list(pair), "first_s": first}
                for pair, first in sorted(simulation.contacts.items(), key=lambda item: item[1])
            ],
            "settled": settled,
            "simulated_s": round(simulation.time, 6),
        }
        return Verification(
            self.feature_names,
            predicted,
            np.array(truth),
            np.array(perceived),
            task.outcome(looked, self.truth(), predicted[-1]),
            physics,
            look.rgb,
        )

    def _finish(self, simulation: Simulation, target: np.ndarray) -> None:
        """Hold the whole arm's ``target`` (n_arm_joints,) until the arm is on it, for FINISH_SECONDS at most."""
        simulation.command_arm(target)
        for _ in range(int(round(FINISH_SECONDS / TIME_STEP))):
            self.setup.task.advance(simulation, self.setup.scene, self._task_state, 1)
            if np.abs(simulation.arm() - target).max() < 1e-3:
                break

    def _withdraw(self, simulation: Simulation) -> None:
        """The arm moves through the task's withdrawal poses along minimum-jerk paths, then rests on the last."""
        poses = self.setup.task.withdrawal(self.setup, simulation.arm())
        steps = int(round(WITHDRAW_SECONDS / TIME_STEP / len(poses)))
        for end in poses:
            start = simulation.arm()
            for k in range(1, steps + 1):
                s = k / steps
                simulation.command_arm(start + (end - start) * s**3 * (10.0 - 15.0 * s + 6.0 * s * s))
                self.setup.task.advance(simulation, self.setup.scene, self._task_state, 1)
        self._finish(simulation, poses[-1])

    @property
    def simulation(self) -> Simulation:
        """The PyBullet world (started on first use)."""
        return self._world()[0]

    @property
    def sensed(self) -> list[np.ndarray]:
        """The raw measurements of every frame of this run so far (:meth:`perceive`), each (R,)."""
        return list(self._sensed)

    def online(self):
        """This world, at the start, to be driven online (:class:`robots.online.OnlineWorld`)."""
        from robots.online import OnlineWorld

        return OnlineWorld(self)

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Joint trajectories (n, n_steps, J) [rad] -> perceived features (n, n_steps, F), one run each."""
        return np.stack([self.verify(trajectory).perceived for trajectory in np.asarray(trajectories)])


def environments(
    task,
    *,
    seed: int = 0,
    width: int = 640,
    height: int = 480,
    renderer: str = "auto",
    robot: str | None = None,
    perturbation: Mapping | None = None,
) -> tuple[KinematicEnvironment, SensedEnvironment]:
    """The kinematic and the sensed environment of ``task`` (a task or its name), on one shared setup.

    ``perturbation`` (``frame``, ``seed`` and the task's ``[perturb]`` settings) changes the sensed world at that
    sample of every motion it runs (:class:`robots.tasks.base.Perturbation`).
    """
    if width < 16 or height < 16:
        raise SettingsError(f"image size {width} x {height}: both must be >= 16 pixels")
    setup = task_setup(task, seed=seed, robot=robot)
    if perturbation is not None:
        settings = dict(perturbation)
        perturbation = Perturbation(int(settings.pop("frame")), settings, int(settings.pop("seed", seed)))
    return KinematicEnvironment(setup), SensedEnvironment(
        setup, width=width, height=height, renderer=renderer, perturbation=perturbation
    )
