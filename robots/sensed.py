"""The sensed environment: a task's motions run in PyBullet's physics and seen by the head camera, whole or online.

:class:`SensedEnvironment` (:class:`cgda.execution.Environment`) is verification, a physical experiment.
PyBullet's motors drive the arm towards the planned joint trajectory within the URDF's limits, the held object
hangs from the hand by a fixed constraint, everything collides, and every 40 ms the head camera renders a frame
that the task's perception (the code that sensed the demonstrations) turns into features. It runs a motion segment
by segment (:meth:`SensedEnvironment.drive`), so an online executor can sense between waypoints and go back
(:meth:`SensedEnvironment.save_state`, :meth:`SensedEnvironment.restore_state`); a whole verification
(:meth:`SensedEnvironment.verify`) is one such drive, then the robot lets go (the object falls and settles)
and withdraws its arm for a last look.

Three things are kept apart: the kinematic *prediction* (:mod:`robots.kinematic`), the simulator's *truth* (read
from its state: body poses, contacts) and the camera's *perception*.

Online, :class:`OnlineWorld` (its :meth:`SensedEnvironment.online`) is the sensed environment as OET executes on it.

:class:`OnlineWorld` implements :class:`cgda.execution.OnlineEnvironment`. The arm is driven a segment at a
time by PyBullet's motors, the head camera senses every 40 ms, a perturbation (if the experiment has one)
changes the world at its moment, and the model the next waypoint is planned in is the kinematic environment
started from what is sensed: the joints as the simulator's joint sensors read them, the scene re-based on the
camera's perception by the task (:meth:`robots.world.TaskWorld.rebased`: what it places in the world where it
is seen now); the goal is re-based the same way (:meth:`robots.world.TaskWorld.rebased_goal`).

Its states go into checkpoints, so they are bytes: the physics is written with PyBullet's ``saveBullet`` and
read back with ``restoreState`` into a world built anew. Saving does the same to the live world, so that an
uninterrupted run goes on from exactly the state a resumed one starts from (a person's hand pushing an object
grips it afresh in both).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from dataclasses import dataclass

import numpy as np
import pybullet

from robots.camera import Camera
from robots.kinematic import FRAME_PERIOD, KinematicEnvironment, TaskSetup
from robots.simulation import TIME_STEP, Simulation
from robots.world import Perturbation

FINISH_SECONDS = 1.0  # [s] at most, after the last sample, for the arm to come to rest on it
SETTLE_SECONDS = 2.0  # [s] at most, for what the robot let go of to come to rest
WITHDRAW_SECONDS = 1.0  # [s] the arm's move to its withdrawn pose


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
        The task's result (:meth:`robots.world.TaskWorld.outcome`) after the robot let go (where the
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
        self._live: tuple[Simulation, Camera] | None = None  # the world and its camera, once started
        self._sensor = setup.task.perception(setup.scene, robot_in_view=True)
        self._task_state: dict = {}
        self._sensed: list[np.ndarray] = []
        self._frames = 0
        self._tracking_error = 0.0
        self._commanded = setup.arm_start.copy()

    def _world(self) -> tuple[Simulation, Camera]:
        if self._live is None:
            simulation = Simulation(self.setup.humanoid, renderer=self.renderer)
            self.setup.scene.build(simulation)
            self._live = simulation, Camera(simulation, width=self.width, height=self.height)
        return self._live

    def close(self) -> None:
        if self._live is not None:
            self._live[0].close()
            self._live = None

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
            task.world_outcome(looked, self.truth(), predicted[-1], self.setup.world),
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
        """This world, at the start, to be driven online (:class:`OnlineWorld`)."""
        return OnlineWorld(self)

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Joint trajectories (n, n_steps, J) [rad] -> perceived features (n, n_steps, F), one run each."""
        return np.stack([self.verify(trajectory).perceived for trajectory in np.asarray(trajectories)])


@dataclasses.dataclass(frozen=True)
class WorldState:
    """A snapshot of an :class:`OnlineWorld` between two segments (as data, :meth:`to_data`, in a checkpoint)."""

    bullet: bytes
    snapshot: SimulatorState  # the SensedEnvironment's, without its in-memory physics
    perceived: tuple
    truth: tuple
    perturbed: dict | None

    def to_data(self) -> dict:
        """The snapshot as plain data (dicts, tuples, bytes, arrays), for :meth:`from_data`."""
        return dataclasses.asdict(self)

    @classmethod
    def from_data(cls, data: dict) -> WorldState:
        snapshot = SimulatorState(**data["snapshot"])
        return cls(data["bullet"], snapshot, data["perceived"], data["truth"], data["perturbed"])


class OnlineWorld:
    """A sensed environment at the start of a motion, to drive segment by segment (see the module's description).

    Attributes
    ----------
    feature_names, joint_lower, joint_upper : as the sensed environment's
    perceived, truth : list of arrays (F,)
        The features perceived, and the simulator's true ones, at every sample so far (the start included).
    """

    def __init__(self, sensed: SensedEnvironment):
        self.sensed = sensed
        self.feature_names = sensed.feature_names
        self.joint_lower, self.joint_upper = sensed.joint_lower, sensed.joint_upper
        sensed.reset()
        self.perceived = [sensed.perceive()]
        self.truth = [sensed.truth()]

    def joint_positions(self) -> np.ndarray:
        return self.sensed.joint_positions()

    def perceive(self) -> np.ndarray:
        """The features of the camera's latest frame (it senses every 40 ms), shape (F,)."""
        return self.perceived[-1]

    def model(self) -> KinematicEnvironment:
        """The kinematic environment started from the sensed joints and the scene as perceived now.

        Its ``arm_start`` stays the motion's start: the pose where the hand took the held object, square to the
        table, from which the prediction measures how the hand has turned it since (a block held tilted meets
        the red one's top by its lowest corner); measured from the sensed pose, a block tilted by the segments
        driven so far would be taken for a square one."""
        setup = self.sensed.setup
        joints = self.joint_positions()
        scene = setup.task.rebased(setup.scene, np.array(self.sensed.sensed), self.perceived[-1])
        return KinematicEnvironment(dataclasses.replace(setup, scene=scene, start=joints))

    def rebased_goal(self, goal_values: np.ndarray, goal_feature_names) -> np.ndarray:
        """The goal (K, F) as it reads in the world perceived now: the task moves what it places in the world
        with what was seen moved since the start (:meth:`robots.world.TaskWorld.rebased_goal`)."""
        return self.sensed.setup.task.rebased_goal(
            goal_values, tuple(goal_feature_names), self.feature_names, self.perceived[0], self.perceived[-1]
        )

    def drive(self, segment: np.ndarray) -> np.ndarray:
        """Drive the arm through ``segment`` (n, J) [rad], a sample per 40 ms; the perceived features (n, F)."""
        perceived = []
        for row in np.atleast_2d(segment):
            perceived.append(self.sensed.drive(row[None])[0])
            self.truth.append(self.sensed.truth())
        self.perceived.extend(perceived)
        return np.array(perceived)

    def finish(self, trajectory: np.ndarray) -> Verification:
        """After the whole motion ``trajectory`` (n_steps, J) [rad] was driven: let go, withdraw, look."""
        return self.sensed.conclude(trajectory, self.perceived, self.truth)

    def save_state(self) -> dict:
        """A :class:`WorldState` as data (what a checkpoint holds)."""
        simulation = self.sensed.simulation
        snapshot = self.sensed.save_state()
        pybullet.removeState(snapshot.bullet, physicsClientId=simulation.client)
        descriptor, path = tempfile.mkstemp(suffix=".bullet")
        os.close(descriptor)
        try:
            pybullet.saveBullet(path, physicsClientId=simulation.client)
            with open(path, "rb") as stream:
                physics = stream.read()
        finally:
            os.unlink(path)
        state = WorldState(
            physics,
            dataclasses.replace(snapshot, bullet=-1),
            tuple(self.perceived),
            tuple(self.truth),
            self.sensed.perturbed,
        )
        data = state.to_data()
        self.restore_state(data)
        return data

    def restore_state(self, data: dict) -> None:
        """Back to a :meth:`save_state` snapshot, in a world built anew."""
        state = WorldState.from_data(data)
        # A new world, built as at the start, then the physics read back: no solver cache, contact or constraint
        # of the old one survives, so that a resumed run and an uninterrupted one go on alike.
        self.sensed.close()
        self.sensed.reset()
        simulation = self.sensed.simulation
        descriptor, path = tempfile.mkstemp(suffix=".bullet")
        try:
            with os.fdopen(descriptor, "wb") as stream:
                stream.write(state.bullet)
            pybullet.restoreState(fileName=path, physicsClientId=simulation.client)
        finally:
            os.unlink(path)
        memory = pybullet.saveState(physicsClientId=simulation.client)
        try:
            self.sensed.restore_state(dataclasses.replace(state.snapshot, bullet=memory))
        finally:
            pybullet.removeState(memory, physicsClientId=simulation.client)
        self.perceived, self.truth = list(state.perceived), list(state.truth)
        self.sensed.perturbed = state.perturbed
