"""The physical world driven online: a :class:`robots.environments.SensedEnvironment` as OET executes on it.

:class:`OnlineWorld` implements :class:`cgda.execution.OnlineEnvironment`. The arm is driven a segment at a
time by PyBullet's motors, the head camera senses every 40 ms, a perturbation (if the experiment has one)
changes the world at its moment, and the model the next waypoint is planned in is the kinematic environment
started from what is sensed: the joints as the simulator's joint sensors read them, the scene re-based on the
camera's perception by the task (:meth:`robots.tasks.base.SimulatedTask.rebased`: the red block where it is
seen, the squares seen painted); the goal is re-based the same way (the red block's demonstrated place is
where it is seen now).

Its states go into checkpoints, so they are bytes: the physics is written with PyBullet's ``saveBullet`` and
read back with ``restoreState`` into a world built anew. Saving does the same to the live world, so that an
uninterrupted run goes on from exactly the state a resumed one starts from (a person's hand pushing a block
grips it afresh in both).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile

import numpy as np
import pybullet

from robots.environments import KinematicEnvironment, SensedEnvironment, Verification


@dataclasses.dataclass(frozen=True)
class WorldState:
    """A picklable snapshot of an :class:`OnlineWorld` between two segments."""

    bullet: bytes
    snapshot: object  # the SensedEnvironment's SimulatorState, without its in-memory physics
    perceived: tuple
    truth: tuple
    perturbed: dict | None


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
        with what was seen moved since the start (:meth:`robots.tasks.base.SimulatedTask.rebased_goal`)."""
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

    def save_state(self) -> WorldState:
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
        self.restore_state(state)
        return state

    def restore_state(self, state: WorldState) -> None:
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
