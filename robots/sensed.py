"""The sensed environment: a task's motions run in PyBullet's physics and seen by the head camera, whole or online.

:class:`SensedEnvironment` (:class:`cgda.execution.Environment`) is verification, a physical experiment.
PyBullet's motors drive the arm towards the planned joint trajectory within the URDF's limits, the hand holds
the object with its fingers (a grasp that can fail: :mod:`robots.simulation`), the whole robot collides with the
world, and every 40 ms the head camera renders a frame
that the task's perception (the code that sensed the demonstrations) turns into features. It runs a motion segment
by segment (:meth:`SensedEnvironment.drive`), so an online executor can sense between waypoints and go back
(:meth:`SensedEnvironment.save_state`, :meth:`SensedEnvironment.restore_state`); a whole verification
(:meth:`SensedEnvironment.verify`) is one such drive, then the robot lets go (the object falls and settles)
and withdraws its arm for a last look.

At the start a person hands the robot the object: their hand holds it at its start while the robot's fingers
close on it, then lets go; if the fingers closed on nothing, it falls. The report (:attr:`Verification.physics`)
says how each grasp went, every contact as an interval with its largest normal force, the arm's tracking error
at every physics step of every phase, and the success by prediction, truth and perception; the predicted
outcome is taken, as the true one, after letting go (:meth:`robots.world.TaskWorld.let_go`).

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
from robots.perception import Seen, unknown_outcome
from robots.simulation import TIME_STEP, Grasp, Simulation
from robots.world import Perturbation

FINISH_SECONDS = 1.0  # [s] at most, after the last sample, for the arm to come to rest on it
SETTLE_SECONDS = 2.0  # [s] at most, for what the robot let go of to come to rest
WITHDRAW_SECONDS = 1.0  # [s] the arm's move to its withdrawn pose


def tracking_report(tracking: dict[str, list[float]]) -> dict:
    """The arm's tracking error from :attr:`robots.simulation.Simulation.tracking` (phase -> [largest gap
    [rad], when [s]]): the largest over every phase and when, and each phase's."""
    phases = {phase: {"rad": worst[0], "at_s": worst[1]} for phase, worst in tracking.items()}
    worst = max(phases.values(), key=lambda row: row["rad"], default={"rad": 0.0, "at_s": 0.0})
    return {"tracking_error_rad": worst["rad"], "tracking_error_s": worst["at_s"], "tracking_error_phases": phases}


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
        task does) and withdrew its arm: as perceived, true and predicted (the prediction's final features
        after its own letting go, :meth:`robots.world.TaskWorld.let_go`).
    physics : dict
        ``time_step`` [s]; ``tracking_error_rad``, the largest gap between a commanded and the simulated arm
        joint at any physics step from the start to the last look, ``tracking_error_s`` when [s from the start]
        and ``tracking_error_phases`` the same per phase (motion, finish, release, withdrawal, settling);
        ``contacts``, every interval two bodies (or a robot link and a body) touched: ``bodies``, ``from_s``,
        ``to_s``, ``max_normal_n``; ``grasps``, each closing of the hand (:class:`robots.simulation.Grasp`:
        ``held``, ``closed_s``, ``slipped_s``, ``dropped_s``, ``released_s``, ``limit_n``, ``max_load_n``);
        ``settled``, whether what the robot let go of came to rest (None if it let go of nothing);
        ``success_by``, the task's criterion on the prediction, the truth and the perception;
        ``simulated_s``, the simulated time in all.
    last_look : array of uint8, shape (height, width, 3)
        The head camera's colour image of the last look.
    seen : Seen
        What the camera saw in each frame (:class:`robots.perception.Seen`): the motion's samples (the rows of
        ``perceived``), then the last look; ``features`` (n_steps + 1, F), each of ``objects`` (n_steps + 1,).
        Where it is False, ``perceived`` holds the tracker's estimate; a feature not seen at the last look makes
        the perceived outcome unknown (its entries None, ``perceived_unknown`` the reason).
    """

    feature_names: tuple[str, ...]
    predicted: np.ndarray
    truth: np.ndarray
    perceived: np.ndarray
    outcome: dict
    physics: dict
    last_look: np.ndarray
    seen: Seen


def perceived_outcome(
    task, sensed: list, looked: np.ndarray, true: np.ndarray, predicted: np.ndarray, world=None
) -> tuple:
    """The task's outcome in ``world`` (its ``[world]`` values, None for the default) from the final features (F,)
    as perceived, true and predicted, unknown as perceived where
    the last of the run's raw measurements ``sensed`` (n_frames of (R,)) did not see a feature
    (:func:`robots.perception.unknown_outcome`); and what each frame saw (:class:`robots.perception.Seen`)."""
    seen = task.seen(np.array(sensed))
    return unknown_outcome(task.world_outcome(looked, true, predicted, world), seen.unseen_at_last()), seen


@dataclass(frozen=True)
class SimulatorState:
    """A snapshot of a :class:`SensedEnvironment` (:meth:`SensedEnvironment.save_state`)."""

    bullet: int
    notes: dict  # the simulation's (Simulation.notes): clock, contacts, tracking, grasps, the hold
    task_state: dict
    sensed: tuple
    frames: int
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
        self._commanded = setup.arm_start.copy()

    def _world(self) -> tuple[Simulation, Camera]:
        if self._live is None:
            simulation = Simulation(self.setup.humanoid, renderer=self.renderer, acting=True)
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

    def reset(self, *, grasp: bool = True) -> None:
        """The start: the arm at rest on the start pose, the task's objects in place, the held one handed to the
        robot where it starts (a person holds it there while the fingers close on it, then lets go; without
        ``grasp``, the fingers stay open: a snapshot restored next says how it is held)."""
        simulation, _ = self._world()
        setup, task = self.setup, self.setup.task
        simulation.open_hand()
        simulation.set_arm(setup.arm_start)
        task.reset_world(simulation, setup.scene)
        simulation.set_pose(task.held_object, task.held_pose(setup.held_start, simulation.hand_pose()))
        simulation.set_position(task.held_object, setup.held_start)
        if grasp:
            simulation.phase = "grasp"
            simulation.carry(task.held_object, setup.held_start)
            simulation.hold(task.held_object, force=task.grip_force)
            simulation.put_down(task.held_object)
        simulation.grasps = simulation.grasps[-1:] if grasp else []
        simulation.restart_clock()
        simulation.phase = "motion"
        self._task_state, self._sensed, self._frames = {}, [], 0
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
            if sense:
                perceived.append(self.perceive())
        return np.array(perceived).reshape(len(arm), -1)

    def save_state(self) -> SimulatorState:
        """A snapshot of the world and of this run's sensing, to go back to with :meth:`restore_state`."""
        simulation, _ = self._world()
        return SimulatorState(
            simulation.save_state(),
            simulation.notes(),
            {key: np.copy(value) for key, value in self._task_state.items()},
            tuple(self._sensed),
            self._frames,
            self._commanded.copy(),
        )

    def restore_state(self, state: SimulatorState) -> None:
        """Return to a :meth:`save_state` snapshot (holding what was held then, as it was held)."""
        simulation, _ = self._world()
        simulation.restore_state(state.bullet)
        simulation.restore_notes(state.notes)
        self._task_state = {key: np.copy(value) for key, value in state.task_state.items()}
        self.setup.task.show_state(simulation, self.setup.scene, self._task_state)
        self._sensed, self._frames = list(state.sensed), state.frames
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
        # The last sample is a target the arm may still be on its way to: let it get there.
        simulation.phase = "finish"
        self._finish(simulation, setup.arm_trajectories(trajectory[-1:])[0])
        settled = None
        if task.lets_go:
            simulation.phase = "release"
            simulation.release()
            settled = simulation.settle(SETTLE_SECONDS)
        simulation.phase = "withdrawal"
        self._withdraw(simulation)
        if task.lets_go:
            simulation.phase = "settling"
            settled = simulation.settle(SETTLE_SECONDS) and settled
        look = camera.capture()
        self._sensed.append(self._sensor.sense(look))
        looked = task.track(np.array(self._sensed), "the last look")[-1]
        predicted = setup.predict(setup.arm_trajectories(trajectory))
        # The prediction lets go too, so that its outcome is of the same moment as the true and perceived ones.
        released = task.let_go(setup.scene, predicted[-1]) if task.lets_go else predicted[-1]
        true = self.truth()
        outcome, seen = perceived_outcome(task, self._sensed, looked, true, released, setup.world)
        physics = {
            "time_step": TIME_STEP,
            **tracking_report(simulation.tracking),
            "contacts": simulation.contact_intervals(),
            "grasps": [grasp.report() for grasp in simulation.grasps],
            "settled": settled,
            "success_by": self._success_by(released, true, outcome),
            "simulated_s": round(simulation.time, 6),
        }
        return Verification(
            self.feature_names, predicted, np.array(truth), np.array(perceived), outcome, physics, look.rgb, seen
        )

    def _success_by(self, released: np.ndarray, true: np.ndarray, outcome: dict) -> dict[str, bool]:
        """Success by the task's criterion as the prediction (after its own release), the simulator's truth and
        the camera judge it; never by the camera for an outcome it did not see (``perceived_unknown``)."""
        task, world = self.setup.task, self.setup.world
        return {
            "prediction": bool(task.success(task.world_outcome(released, released, released, world))),
            "truth": bool(task.success(task.world_outcome(true, true, true, world))),
            "perception": outcome.get("perceived_unknown") is None and bool(task.success(outcome)),
        }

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
        fields = dict(data["snapshot"])
        # asdict made the grasp records dicts: they are Grasps again, as the simulation's notes hold them.
        fields["notes"] = {**fields["notes"], "grasps": [Grasp(**grasp) for grasp in fields["notes"]["grasps"]]}
        snapshot = SimulatorState(**fields)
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

    def seen(self, n: int) -> np.ndarray:
        """Whether each feature of the last ``n`` samples sensed was measured, shape (n, F) bool (False: the camera
        did not see it then, and :meth:`drive` gave the tracker's last sighting)."""
        return self.sensed.setup.task.seen(np.array(self.sensed.sensed)).features[len(self.sensed.sensed) - n :]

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
        self.sensed.reset(grasp=False)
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
