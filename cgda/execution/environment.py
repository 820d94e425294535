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
