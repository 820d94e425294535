"""What every task's perception shares: colour ranges in HSV, and a tracker that holds what a frame missed.

A task's own perception (its colour segmentation, its geometry) lives in its package: ``robots/tasks/<task>/
perception.py``. Positions are in the robot's base frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgda.errors import CGDAError


@dataclass(frozen=True)
class ColourRange:
    """An HSV box in OpenCV's scale (hue 0..180, saturation and value 0..255); hue may wrap past 180.

    Attributes
    ----------
    hue : tuple of 2 int
        (low, high); low > high means the range wraps through 0 (red).
    saturation, value : tuple of 2 int
        (low, high), inclusive.
    """

    hue: tuple[int, int]
    saturation: tuple[int, int] = (120, 255)
    value: tuple[int, int] = (40, 255)

    def mask(self, hsv: np.ndarray) -> np.ndarray:
        """Pixels inside the range, bool of shape (height, width), from an HSV image (height, width, 3)."""
        (h0, h1), (s0, s1), (v0, v1) = self.hue, self.saturation, self.value
        if h0 <= h1:
            return cv2.inRange(hsv, (h0, s0, v0), (h1, s1, v1)) > 0
        low = cv2.inRange(hsv, (0, s0, v0), (h1, s1, v1))
        high = cv2.inRange(hsv, (h0, s0, v0), (180, s1, v1))
        return cv2.bitwise_or(low, high) > 0


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """HSV image (height, width, 3) uint8 of an RGB image (height, width, 3) uint8."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def hold_last_seen(values: np.ndarray, name: str) -> np.ndarray:
    """Hold the last value seen where a frame saw nothing (NaN), as a tracker does; before the first, the first.

    Parameters
    ----------
    values : array, shape (n_steps, n_features)
        Features per frame, NaN where an object was not seen (hidden by the arm, say).
    name : str
        What is being sensed, for the error message.

    Raises
    ------
    CGDAError
        If a feature was never seen at all.
    """
    values = np.array(values, dtype=float)
    for column in values.T:
        seen = np.flatnonzero(np.isfinite(column))
        if seen.size == 0:
            raise CGDAError(f"{name}: the camera never saw the objects; the scene is out of its view")
        index = np.maximum.accumulate(np.where(np.isfinite(column), np.arange(len(column)), -1))
        column[:] = np.where(index >= 0, column[np.maximum(index, 0)], column[seen[0]])
    return values
