"""Task features from the world's state: pure functions of object positions.

The same functions serve the taught demonstrations (positions perceived through the camera), the fast
kinematic environment (positions from forward kinematics of the held object) and the sensed one, so that a
feature means the same thing wherever it comes from.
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
#: The paint task's one feature: the percentage of the wall painted.
PAINT_FEATURES = ("painted",)
UNITS = {**{name: "m" for name in BLOCK_FEATURES}, "painted": "%"}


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


def painted_squares(
    path: np.ndarray,
    centres: np.ndarray,
    radius: float,
    touching: float | None = None,
    pressing: np.ndarray | None = None,
) -> np.ndarray:
    """Which squares are painted at each step, as the held object sweeps along a path.

    The object moves continuously, in a straight line from each sample to the next: a square is painted at
    the first step whose sweep (the segment from the previous sample, or the first sample itself) comes
    within ``radius`` of its centre, and stays painted. A fast brush thus paints what it passes between two
    samples, and the result does not depend on how densely a motion is sampled. With ``touching``, only a brush
    on the wall paints: the sweep's point nearest the centre must also be at ``x >= touching`` (the plane a
    touching brush's centre is on, less a tolerance). With ``pressing``, that test is on ``pressing`` (..., n_steps)
    (an x [m], as along the path: where the hand would put the brush, which the wall stops) instead of the path's x.

    Parameters
    ----------
    path : array, shape (..., n_steps, 3)
        Positions of the held object [m]; leading dimensions are a batch.
    centres : array, shape (n_squares, 3)
        Centres of the wall's squares [m].
    radius : float
        [m]
    touching : float, optional
        [m]

    Returns
    -------
    array of bool, shape (..., n_steps, n_squares)
    """
    path, centres = np.asarray(path, dtype=float), np.asarray(centres, dtype=float)
    start = path[..., :-1, None, :]  # (..., n_steps - 1, 1, 3): each segment's first end
    along = path[..., 1:, None, :] - start
    length2 = np.sum(along * along, axis=-1)
    # The segment's point nearest each centre: its parameter in [0, 1] (0 for a segment of zero length).
    t = np.clip(np.sum((centres - start) * along, axis=-1) / np.where(length2 > 0.0, length2, 1.0), 0.0, 1.0)
    nearest = start + t[..., None] * along
    swept = np.sum((nearest - centres) ** 2, axis=-1) <= radius * radius
    first = np.sum((path[..., :1, None, :] - centres) ** 2, axis=-1) <= radius * radius
    if touching is not None:
        x = path[..., 0] if pressing is None else np.asarray(pressing, dtype=float)
        swept &= x[..., :-1, None] + t * (x[..., 1:, None] - x[..., :-1, None]) >= touching
        first &= x[..., :1, None] >= touching
    return np.logical_or.accumulate(np.concatenate([first, swept], axis=-2), axis=-2)


def against_wall(
    path: np.ndarray, plane_x: float, y: tuple[float, float], z: tuple[float, float], radius: float
) -> np.ndarray:
    """Where a held ball of ``radius`` is when the hand would push it into a wall: on the wall's surface.

    The wall is the rectangle ``y[0] <= y <= y[1]``, ``z[0] <= z <= z[1]`` of the plane ``x = plane_x``, facing
    the robot (-x). A ball whose centre would go past ``plane_x - radius`` there is stopped at it, as a brush in
    a compliant grip slides on the wall instead of passing through it; elsewhere it follows the hand.

    Parameters
    ----------
    path : array, shape (..., 3)
        Where the hand would put the ball's centre [m].

    Returns
    -------
    array, shape (..., 3) [m]
    """
    path = np.array(path, dtype=float)
    path[..., 0] = np.where(in_front(path, y, z), np.minimum(path[..., 0], plane_x - radius), path[..., 0])
    return path


def in_front(points: np.ndarray, y: tuple[float, float], z: tuple[float, float]) -> np.ndarray:
    """Which points (..., 3) [m] face the wall rectangle ``y[0] <= y <= y[1]``, ``z[0] <= z <= z[1]`` (bool,
    shape (...))."""
    points = np.asarray(points, dtype=float)
    return (points[..., 1] >= y[0]) & (points[..., 1] <= y[1]) & (points[..., 2] >= z[0]) & (points[..., 2] <= z[1])


def painted_percentage(
    path: np.ndarray,
    centres: np.ndarray,
    radius: float,
    touching: float | None = None,
    pressing: np.ndarray | None = None,
) -> np.ndarray:
    """Percentage of the wall painted at each step, shape (..., n_steps) [%] (see :func:`painted_squares`)."""
    return 100.0 * painted_squares(path, centres, radius, touching, pressing).mean(axis=-1)
