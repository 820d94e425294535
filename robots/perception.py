"""What every task's perception shares: colour ranges in HSV, a tracker that holds what a frame missed, and
what was seen.

A task's own perception (its colour segmentation, its geometry) lives in its package: ``robots/tasks/<task>/
perception.py``. Positions are in the robot's base frame [m].

A tracker fills what a frame missed (:func:`hold_last_seen`), so that a feature trajectory has a value at every
sample; what it filled is an estimate, not a measurement, and :class:`Seen` says which is which: per frame, which
features and which objects the camera saw. A feature not seen at the last look makes the perceived outcome unknown
(:func:`unknown_outcome`), never the last sighting.
"""

from __future__ import annotations

from collections.abc import Mapping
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


@dataclass(frozen=True)
class Seen:
    """What the camera saw in each frame of a run: where a feature's value is a measurement, where the tracker's.

    Attributes
    ----------
    feature_names : tuple of str, length F
    features : array of bool, shape (n_frames, F)
        Whether the feature was measured in that frame (False: the value there is the tracker's estimate).
    objects : dict of str to array of bool, shape (n_frames,)
        Whether each object the features are of was seen in that frame (all its measurements), by name.
    """

    feature_names: tuple[str, ...]
    features: np.ndarray
    objects: Mapping[str, np.ndarray]

    def fractions(self) -> dict[str, float]:
        """The fraction of frames in which each object was seen [-], by name."""
        return {name: float(np.mean(seen)) if len(seen) else 0.0 for name, seen in self.objects.items()}

    def unseen_at_last(self, look: str = "the last look") -> str | None:
        """Why the last frame's features are not all measurements (the objects not seen then, else the features),
        or None if they are."""
        if len(self.features) and self.features[-1].all():
            return None
        hidden = [name for name, seen in self.objects.items() if not (len(seen) and seen[-1])]
        if not hidden:
            hidden = [name for name, seen in zip(self.feature_names, self.features[-1]) if not seen]
        return f"{' and '.join(hidden)} not seen at {look}"

    def __getitem__(self, rows: slice) -> Seen:
        """The frames ``rows`` of the run."""
        return Seen(self.feature_names, self.features[rows], {k: v[rows] for k, v in self.objects.items()})


def objects_seen(sensed: np.ndarray, columns: Mapping[str, slice | list[int]]) -> dict[str, np.ndarray]:
    """Which objects each frame saw: those whose raw measurements (``columns`` of ``sensed``) are all finite.

    Parameters
    ----------
    sensed : array, shape (n_frames, R)
        Raw measurements per frame, NaN where not seen.
    columns : dict of str to columns of ``sensed``
        Each object's measurements.

    Returns
    -------
    dict of str to array of bool, shape (n_frames,)
    """
    sensed = np.atleast_2d(np.asarray(sensed, dtype=float))
    return {name: np.isfinite(sensed[:, where]).all(axis=1) for name, where in columns.items()}


def seen_as_scene(sensed: np.ndarray, feature_names: tuple[str, ...], name: str = "scene") -> Seen:
    """A task's frames seen all or nothing: an object ``name`` seen where all of a frame's raw measurements
    (n_frames, R) are finite, and every feature with it (a task that knows which feature rests on which measurement
    says so itself: :meth:`robots.world.TaskWorld.seen`)."""
    whole = objects_seen(sensed, {name: slice(None)})
    return Seen(feature_names, np.repeat(whole[name][:, None], len(feature_names), axis=1), whole)


UNKNOWN_KEY = "perceived_unknown"


def unknown_outcome(outcome: Mapping, reason: str | None) -> dict:
    """A task's outcome (:meth:`robots.world.TaskWorld.outcome`) with what perception cannot know: with a
    ``reason`` (:meth:`Seen.unseen_at_last`), every perceived entry (those not named ``true_...`` or
    ``predicted_...``) is None; ``perceived_unknown`` holds the reason, or None where the last look saw
    everything."""
    if reason is None:
        return {**outcome, UNKNOWN_KEY: None}
    perceived = {key: None for key in outcome if not key.startswith(("true_", "predicted_"))}
    return {**outcome, **perceived, UNKNOWN_KEY: reason}
