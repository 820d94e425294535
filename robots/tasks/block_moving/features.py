"""The block task's features: the DMF paper's 13, pure functions of the two blocks' centres.

The same function serves the taught demonstrations (centres perceived through the camera), the kinematic
prediction (centres from the held block's forward kinematics) and the simulator's truth, so that a feature means
the same thing wherever it comes from.
"""

from __future__ import annotations

import numpy as np

#: The DMF paper's 13 block-moving features, in its order (red is block 1, green block 2).
BLOCK_FEATURES = (
    "x1",
    "y1",
    "z1",
    "x2",
    "y2",
    "z2",
    "x1-x2",
    "y1-y2",
    "z1-z2",
    "|x1-x2|",
    "|y1-y2|",
    "|z1-z2|",
    "distance",
)
#: Every feature is a length or a distance.
UNITS = {name: "m" for name in BLOCK_FEATURES}


def block_features(red: np.ndarray, green: np.ndarray) -> np.ndarray:
    """The 13 block features of each sample.

    Parameters
    ----------
    red, green : array, shape (..., 3)
        Centroids of the red (1) and the green (2) block [m].

    Returns
    -------
    array, shape (..., 13)
        x1 y1 z1, x2 y2 z2, the differences 1 - 2, their absolute values, the Euclidean distance
        (:data:`BLOCK_FEATURES`) [m].
    """
    red, green = np.asarray(red, dtype=float), np.asarray(green, dtype=float)
    difference = red - green
    distance = np.linalg.norm(difference, axis=-1, keepdims=True)
    return np.concatenate([red, green, difference, np.abs(difference), distance], axis=-1)
