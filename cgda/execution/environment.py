"""What the executor needs from a robot and its world: the protocols ``robots`` (or a user's package) implements."""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np


@runtime_checkable
class Environment(Protocol):
    """A model of the robot and its world in which whole motions are tried (the search's inner loop).

    Attributes
    ----------
    feature_names : tuple of str, length n_features
        The features :meth:`rollout` produces, in its column order.
    joint_lower, joint_upper : array, shape (J,)
        Joint limits [rad].
    start : array, shape (J,)
        The arm's current pose [rad], where every motion begins.
    """

    feature_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray
    start: np.ndarray

    def rollout(self, trajectories: np.ndarray) -> np.ndarray:
        """Predict what whole motions do.

        Features may depend on the path (a painted percentage accumulates), so every trajectory starts at
        ``start`` and is rolled out from a fresh copy of the model's world.

        Parameters
        ----------
        trajectories : array, shape (n, n_steps, J)
            Joint positions [rad].

        Returns
        -------
        array, shape (n, n_steps, n_features)
        """
        ...


@runtime_checkable
class OnlineEnvironment(Protocol):
    """A robot in its world, driven a segment at a time and sensed as it goes (what OET executes on).

    The world may change under the robot (a block pushed, paint wiped); the executor is not told, it only
    senses. Every array of features has the columns of ``feature_names``.

    Optionally, ``rebased_goal(goal_values (K, F), goal_feature_names) -> (K, F)``: the goal as it reads in the
    world perceived now. Features that place things in the world (the red block's x and y) say where the
    demonstrations had them; once someone moved them, the goal is where they are now, and a search against
    the old values would push them back rather than follow them. Without it the goal is used as it is.

    Optionally, ``seen(n) -> (n, F)`` bool: whether each feature of the last ``n`` samples sensed was measured
    (False: the robot did not see it then, and the value :meth:`drive` gave is a tracker's estimate, such as the
    last sighting). OET does not take such a value for a measurement: it keeps the model's prediction of that
    sample instead. Without it every sample is taken as measured.

    Attributes
    ----------
    feature_names : tuple of str, length n_features
    joint_lower, joint_upper : array, shape (J,)
        Joint limits [rad].
    """

    feature_names: tuple[str, ...]
    joint_lower: np.ndarray
    joint_upper: np.ndarray

    def joint_positions(self) -> np.ndarray:
        """The arm's joints now, as its joint sensors read them, shape (J,) [rad]."""
        ...

    def perceive(self) -> np.ndarray:
        """The features as the robot senses the world now, shape (n_features,)."""
        ...

    def model(self) -> Environment:
        """A model in which to plan the next segment, started from what is sensed now.

        Its ``start`` is :meth:`joint_positions`; its world is the world as perceived now (where the
        blocks are seen, which squares look painted), so that its rollouts predict the features from here on.
        """
        ...

    def drive(self, segment: np.ndarray) -> np.ndarray:
        """Move the arm along ``segment`` (n, J) [rad], one sample per sensing period; the features sensed at
        each sample, shape (n, n_features)."""
        ...

    def save_state(self) -> object:
        """Everything needed to put the world back as it is now, as data: dicts, lists, tuples, str, numbers,
        bool, None, bytes and numpy arrays, no other objects (it goes into a checkpoint, which holds only data:
        :mod:`cgda.runner.checkpoint`)."""
        ...

    def restore_state(self, state: object) -> None:
        """Put the world back as :meth:`save_state` found it."""
        ...
