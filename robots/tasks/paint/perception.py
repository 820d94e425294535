"""The paint task's perception: which squares of the wall the camera sees painted.

Wall: each square's inner part is projected into the image and its pixels vote by colour (painted blue or
unpainted white; anything else, such as an arm in front of it, abstains); the percentage painted is
100 x painted squares / squares, the lab's measure. The squares are taken on the wall's plane where the depth
camera finds it (a board moved back shows its squares elsewhere in the image). A square is seen where at least
``min_votes`` of its inner pixels vote; the percentage is a measurement only where every square is
(:func:`wall_seen`): where the arm hides a square, the lab's measure counts it unpainted, and that is an estimate.
"""

from __future__ import annotations

import numpy as np

from robots.camera import Frame, back_project_pixels, polygon_pixels
from robots.perception import ColourRange, Seen, to_hsv
from robots.tasks.paint.features import PAINT_FEATURES
from robots.tasks.paint.scene import PaintWall

BLUE = ColourRange(hue=(100, 130))
WHITE = ColourRange(hue=(0, 180), saturation=(0, 50), value=(90, 255))


class WallPerception:
    """Measures the percentage of a paint wall that is painted, square by square, from a frame.

    Parameters
    ----------
    wall : PaintWall
    painted, unpainted : ColourRange
    inset : float
        Fraction of a square's side left out at each border, so that a square's vote never samples its
        neighbours [-].
    min_votes : float
        A square is seen where at least this fraction of its inner pixels vote (look painted or unpainted) [-].
    tolerance : float
        The wall is taken where it is expected unless the depth camera finds it farther than this off its plane
        [m] (:meth:`located_wall`).
    """

    def __init__(
        self,
        wall: PaintWall,
        *,
        painted: ColourRange = BLUE,
        unpainted: ColourRange = WHITE,
        inset: float = 0.2,
        min_votes: float = 0.5,
        tolerance: float = 0.005,
    ):
        self.wall, self.painted, self.unpainted, self.inset = wall, painted, unpainted, inset
        self.min_votes, self.tolerance = min_votes, tolerance
        self._pixels_for: tuple | None = None
        self._pixels: dict[PaintWall, list[tuple[np.ndarray, np.ndarray]]] = {}

    def _square_pixels(self, frame: Frame, wall: PaintWall) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rows and columns of each square's inner part in the image, for the wall where it is taken to be (cached
        while the camera stands still)."""
        key = (frame.pose.tobytes(), frame.intrinsics)
        if self._pixels_for != key:
            self._pixels_for, self._pixels = key, {}
        if wall not in self._pixels:
            self._pixels[wall] = [
                polygon_pixels(wall.corners(square, inset=self.inset * wall.square), frame.intrinsics, frame.pose)
                for square in range(len(wall.centres))
            ]
        return self._pixels[wall]

    def located_wall(self, frame: Frame, voting: np.ndarray) -> PaintWall:
        """The wall where the depth camera finds it: moved along its normal (x) by the median of how far behind its
        expected plane the pixels that look like wall (``voting``, bool (height, width): painted or unpainted)
        inside the expected squares lie, to the millimetre, where that is more than :attr:`tolerance`; else where
        it is expected (a board moved back shows its squares elsewhere in the image)."""
        pixels = self._square_pixels(frame, self.wall)
        rows = np.concatenate([r for r, _ in pixels])
        columns = np.concatenate([c for _, c in pixels])
        wall = voting[rows, columns]
        points = back_project_pixels(frame.depth, frame.intrinsics, frame.pose, rows[wall], columns[wall])
        if len(points) == 0:
            return self.wall
        offset = float(np.median(points[:, 0])) - self.wall.x
        if abs(offset) <= self.tolerance:
            return self.wall
        return self.wall.scaled(1.0, (round(offset, 3), 0.0, 0.0))

    def votes(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Which squares look painted (more painted than unpainted votes; a hidden one does not), and which were
        seen (:attr:`min_votes`), on the wall where the camera finds it (:meth:`located_wall`): bool arrays of
        shape (n_squares,) each."""
        hsv = to_hsv(frame.rgb)
        painted, unpainted = self.painted.mask(hsv), self.unpainted.mask(hsv)
        pixels = self._square_pixels(frame, self.located_wall(frame, painted | unpainted))
        blue = np.array([painted[rows, columns].sum() for rows, columns in pixels])
        white = np.array([unpainted[rows, columns].sum() for rows, columns in pixels])
        inner = np.array([len(rows) for rows, _ in pixels])
        return blue > white, (inner > 0) & (blue + white >= self.min_votes * inner)

    def painted_squares(self, frame: Frame) -> np.ndarray:
        """Which squares look painted, bool of shape (n_squares,)."""
        return self.votes(frame)[0]

    def percentage(self, frame: Frame) -> float:
        """Percentage of the wall painted [%]."""
        return 100.0 * float(self.painted_squares(frame).mean())


class WallSensor:
    """A frame's raw measurements for the paint task: the percentage painted, each square's look, each square seen."""

    def __init__(self, perception: WallPerception):
        self.perception = perception

    def sense(self, frame) -> np.ndarray:
        """The percentage painted (as the lab measured: a square counts by the votes of what shows of it, a hidden one
        as unpainted), each square (1 painted, 0 not) and whether each was seen (1 seen, 0 not), shape
        (1 + 2 n_squares,)."""
        squares, seen = self.perception.votes(frame)
        return np.concatenate([[100.0 * squares.mean()], squares, seen]).astype(float)


def wall_seen(sensed: np.ndarray) -> Seen:
    """Which frames saw the whole wall, from their raw measurements (n_frames, 1 + 2 n_squares)
    (:meth:`WallSensor.sense`): the percentage painted is measured where every square was seen.

    Returns
    -------
    Seen
        ``features`` (n_frames, 1); ``objects`` ``wall`` (n_frames,).
    """
    sensed = np.atleast_2d(np.asarray(sensed, dtype=float))
    squares = (sensed.shape[1] - 1) // 2
    wall = np.all(sensed[:, 1 + squares :] > 0.5, axis=1).reshape(-1)
    return Seen(PAINT_FEATURES, wall[:, None].copy(), {"wall": wall})
