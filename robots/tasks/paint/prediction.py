"""The paint task's kinematic prediction: which squares a held brush paints along a path, where the wall stops it.

The brush is held in a compliant grip: the wall stops it on its surface where the hand would push it through
(:func:`against_wall`), and a hand whose own front would meet the wall stops, and the brush paints nothing more
(:func:`stuck_against`).
A square is painted where the brush sweeps near its centre (:func:`painted_squares`), touching the wall.
"""

from __future__ import annotations

import numpy as np

from robots.tasks.paint.scene import PaintScene

# [m] the hand's front nearer the wall than this meets it. Pressed, the brush slides back in the hand only until its
# head meets the fingers (4 cm, measured in PyBullet: then its handle is at the gripper's motor links); the hand's
# front is then 1.4 cm off the wall, and a hand driven nearer presses the bottomed-out brush rigidly (37 N on paint
# seed 2, which knocked it out of the jaws). 2 cm leaves the arm's tracking 6 mm (with 1 cm, the prediction let
# the brush slide 4.4 cm, which it cannot).
CLEARANCE = 0.02
# [m] how far behind the wall's surface the hand must put the brush for the prediction to count it touching: the
# simulator reports a contact only for a brush on the surface (one planned 2 mm short of it touches nothing, a
# tracking error of a few mm would lose it), so the search paints only pressing, where the brush surely touches.
PRESS = 0.003
# [m] the prediction counts a square painted where the brush passes this much nearer its centre than the wall's
# paint radius: the simulated arm strays from the plan by a few millimetres where the motion turns (measured), so
# a pass planned at the radius's very edge may miss the square in the simulator.
MARGIN = 0.005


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


def stuck_against(
    path: np.ndarray,
    y: tuple[float, float],
    z: tuple[float, float],
    hand_front: np.ndarray | None = None,
    plane: float = np.inf,
) -> np.ndarray:
    """Where the brush gets, if the hand is stopped where its own front would first come within :data:`CLEARANCE`
    of the wall's ``plane`` (an x [m]).

    The brush itself may be pushed as deep as the hand puts it: the grip gives (``Paint.grip_force``) and the
    wall stops it on its surface (:func:`against_wall`). A hand that would meet the wall is stopped, and the
    brush with it, for the rest of the motion (it stays where it was last clear: it paints nothing more; in
    PyBullet the hand presses the bottomed-out brush on the wall and knocks it out of the jaws). ``path`` (..., n_steps, 3)
    [m]; ``hand_front`` (..., n_steps), the x [m] of the hand's farthest point forward (None: no robot hand, a
    person's); the wall spans ``y`` and ``z`` [m].
    """
    path = np.asarray(path, dtype=float)
    if hand_front is None:
        return path
    free = ~(in_front(path, y, z) & (hand_front > plane - CLEARANCE))
    free[..., 0] = True  # where the motion starts is where the arm is
    # Once the hand has met the wall it has pressed the bottomed-out brush on it and knocked it about in the jaws
    # (in PyBullet it is lost): the brush paints nothing more, even where the planned path comes back.
    free = np.logical_and.accumulate(free, axis=-1)
    steps = np.arange(path.shape[-2])
    last_free = np.maximum.accumulate(np.where(free, steps, 0), axis=-1)
    return np.take_along_axis(path, last_free[..., None], axis=-2)


def predicted_painted(scene: PaintScene, grasp_path: np.ndarray, hand: tuple | None = None) -> np.ndarray:
    """The percentage painted (..., n_steps, 1) [%] as the hand moves the brush's centre along ``grasp_path``
    (..., n_steps, 3) [m]: the hand stopped where its front first meets the wall (:func:`stuck_against`), the brush where
    the wall stops it (:func:`against_wall`), a square painted where the hand presses the brush :data:`PRESS` into
    the wall within the paint radius less :data:`MARGIN` (:func:`painted_squares`), and the squares
    ``scene.painted_start`` painted from the start. ``hand``: as :meth:`robots.world.TaskWorld.kinematic_features`
    says."""
    wall, (y, z) = scene.wall, scene.board
    # The hand's farthest point forward: each hull corner's x is the pose's first row applied to it.
    front = None if hand is None else hand[0][..., 0, 3] + np.max(hand[0][..., 0, :3] @ hand[1].T, axis=-1)
    stuck = stuck_against(grasp_path, y, z, front, wall.x)
    path = against_wall(stuck, wall.x, y, z, scene.brush_radius)
    # It touches where the hand presses it PRESS into the wall; it paints around where the wall stops it.
    touching = wall.x - scene.brush_radius + PRESS
    squares = painted_squares(path, wall.centres, wall.radius - MARGIN, touching, stuck[..., 0])
    if scene.painted_start:
        squares = squares | np.asarray(scene.painted_start)
    return 100.0 * squares.mean(axis=-1)[..., None]
