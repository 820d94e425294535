"""The ironing task's perception: which cells of the cloth the head camera sees ironed, and the arm's own senses.

Cloth: each cell's inner part is projected into the image and its pixels vote by colour (ironed blue or unironed
white); anything else (the iron, the arm in front of it) abstains, and a cell nobody votes for is unseen in that
frame (NaN). Ironing cannot be undone: a cell the camera has seen ironed stays ironed, and the percentage is
100 x cells seen ironed / cells (:func:`ironed_tracks`).

The robot's senses: each frame also records the latest sample of the wrist's force/torque sensor and the hand's
pose from the encoders that the task published (:class:`.scene.ArmReadout`).
"""

from __future__ import annotations

import numpy as np

from robots.camera import Frame, polygon_pixels
from robots.perception import ColourRange, to_hsv
from robots.tasks.iron.scene import IronScene

BLUE = ColourRange(hue=(100, 130))
WHITE = ColourRange(hue=(0, 180), saturation=(0, 50), value=(90, 255))
N_SENSED = 13  # the wrench (6) and the pose (7) before the cells in a frame's measurements


class ClothPerception:
    """Which cells of the cloth look ironed in a frame (``inset``: the fraction of a cell's side left out at each
    border)."""

    def __init__(self, scene: IronScene, *, inset: float = 0.2):
        self.scene, self.inset = scene, inset
        self._masks_for: tuple | None = None
        self._pixels: list[tuple[np.ndarray, np.ndarray]] = []

    def _cell_pixels(self, frame: Frame) -> list[tuple[np.ndarray, np.ndarray]]:
        """Rows and columns of each cell's inner part in the image (cached while the camera stands still)."""
        # The head stands still up to the motors' jitter, a few micrometres: the masks are those of the pixels.
        key = (np.round(frame.pose, 4).tobytes(), frame.intrinsics)
        if self._masks_for != key:
            self._pixels = [
                polygon_pixels(self.scene.corners(cell, self.inset * self.scene.cell), frame.intrinsics, frame.pose)
                for cell in range(len(self.scene.centres))
            ]
            self._masks_for = key
        return self._pixels

    def cells(self, frame: Frame) -> np.ndarray:
        """Each cell as seen: 1 ironed, 0 not, NaN unseen (covered), shape (n_cells,)."""
        hsv = to_hsv(frame.rgb)
        blue, white = BLUE.mask(hsv), WHITE.mask(hsv)
        seen = []
        for rows, columns in self._cell_pixels(frame):
            ironed, plain = int(blue[rows, columns].sum()), int(white[rows, columns].sum())
            seen.append(np.nan if ironed + plain < 0.2 * max(len(rows), 1) else float(ironed > plain))
        return np.array(seen)


class IronSensor:
    """A frame's raw measurements: the wrench (6) and the pose (7) the robot's sensors published, then each cell."""

    def __init__(self, scene: IronScene):
        self.scene, self.perception = scene, ClothPerception(scene)

    def sense(self, frame: Frame) -> np.ndarray:
        """Shape (13 + n_cells,)."""
        readout = self.scene.readout
        return np.concatenate([readout.wrench, readout.pose(), self.perception.cells(frame)])


def ironed_tracks(sensed: np.ndarray) -> np.ndarray:
    """Raw measurements (n_steps, 13 + n_cells) -> features (n_steps, 14): the wrench and the pose as sensed, and
    the percentage ironed, each cell counted from the first frame that saw it ironed."""
    sensed = np.asarray(sensed, dtype=float)
    cells = np.nan_to_num(sensed[:, N_SENSED:], nan=0.0)
    ironed = np.maximum.accumulate(cells, axis=0)
    return np.concatenate([sensed[:, :N_SENSED], 100.0 * ironed.mean(axis=1, keepdims=True)], axis=1)
