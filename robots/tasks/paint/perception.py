"""The paint task's perception: which squares of the wall the camera sees painted.

Wall: each square's inner part is projected into the image and its pixels vote by colour (painted blue or
unpainted white; anything else, such as an arm in front of it, abstains); the percentage painted is
100 x painted squares / squares, the lab's measure.
"""

from __future__ import annotations

import cv2
import numpy as np

from robots.camera import Frame, project
from robots.perception import ColourRange, to_hsv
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
    """

    def __init__(
        self, wall: PaintWall, *, painted: ColourRange = BLUE, unpainted: ColourRange = WHITE, inset: float = 0.2
    ):
        self.wall, self.painted, self.unpainted, self.inset = wall, painted, unpainted, inset
        self._masks_for: tuple | None = None
        self._pixels: list[tuple[np.ndarray, np.ndarray]] = []

    def _square_pixels(self, frame: Frame) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rows and columns of each square's inner part in the image (cached while the camera stands still)."""
        key = (frame.pose.tobytes(), frame.intrinsics)
        if self._masks_for != key:
            k = frame.intrinsics
            self._pixels = []
            for square in range(len(self.wall.centres)):
                corners = self.wall.corners(square, inset=self.inset * self.wall.square)
                pixels, depth = project(corners, k, frame.pose)
                mask = np.zeros((k.height, k.width), dtype=np.uint8)
                if np.all(depth > 0.0):
                    cv2.fillConvexPoly(mask, np.round(pixels).astype(np.int32), 1)
                rows, columns = np.nonzero(mask)
                self._pixels.append((rows, columns))
            self._masks_for = key
        return self._pixels

    def painted_squares(self, frame: Frame) -> np.ndarray:
        """Which squares look painted, bool of shape (n_squares,)."""
        hsv = to_hsv(frame.rgb)
        painted, unpainted = self.painted.mask(hsv), self.unpainted.mask(hsv)
        return np.array(
            [
                painted[rows, columns].sum() > unpainted[rows, columns].sum()
                for rows, columns in self._square_pixels(frame)
            ]
        )

    def percentage(self, frame: Frame) -> float:
        """Percentage of the wall painted [%]."""
        return 100.0 * float(self.painted_squares(frame).mean())


class WallSensor:
    """A frame's raw measurements for the paint task: the percentage painted, then each square."""

    def __init__(self, perception: WallPerception):
        self.perception = perception

    def sense(self, frame) -> np.ndarray:
        """The percentage painted, then each square (1 painted, 0 not), shape (1 + n_squares,)."""
        squares = self.perception.painted_squares(frame)
        return np.concatenate([[100.0 * squares.mean()], squares.astype(float)])
