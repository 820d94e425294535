"""Perception: from a camera frame to object positions and task features, as the lab's Kinect pipeline did.

Blocks: OpenCV colour segmentation (HSV thresholds, the largest blob inside the region of interest, which is
the projection of the blocks' workspace), then the
blob's pixels back-projected with their depth to 3-D points on the block's *visible* faces. Their mean would
sit in front of the true centre (the camera sees the front and the top, never the back), so the centre is
found from the block's known size instead: along each axis of the base frame, the visible extreme on the
camera's side is a face, and the centre lies half a block behind it; where the other block hides that face,
the far edge of a face spanning the block gives it (:func:`cube_centre`). This assumes cubes that stay square
to the table (translated, not rotated), as the teachers move them.

Wall: each square's inner part is projected into the image and its pixels vote by colour (painted blue or
unpainted white; anything else, such as an arm in front of it, abstains); the percentage painted is
100 x painted squares / squares, the lab's measure.

Positions are in the robot's base frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from cgda.errors import CGDAError
from robots.camera import Frame, back_project_pixels, project
from robots.features import block_features
from robots.scenes import PaintWall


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


RED = ColourRange(hue=(170, 8))
GREEN = ColourRange(hue=(45, 85))
BLUE = ColourRange(hue=(100, 130))
WHITE = ColourRange(hue=(0, 180), saturation=(0, 50), value=(90, 255))


def to_hsv(rgb: np.ndarray) -> np.ndarray:
    """HSV image (height, width, 3) uint8 of an RGB image (height, width, 3) uint8."""
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV)


def largest_blob(mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of the largest 8-connected blob of a mask.

    Parameters
    ----------
    mask : array of bool, shape (height, width)

    Returns
    -------
    rows, columns : arrays of int, shape (n_pixels,); empty if the mask is.
    """
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    if count < 2:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    # Search only the blob's bounding box: nonzero over the whole image costs more than the labelling.
    left, top, width, height = stats[largest, :4]
    rows, columns = np.nonzero(labels[top:top + height, left:left + width] == largest)
    return rows + top, columns + left


def cube_centre(points: np.ndarray, size: float, viewpoint: np.ndarray, footprint: float, quantile: float = 0.01,
                tolerance: float = 0.001) -> np.ndarray:
    """Centre of an axis-aligned cube from points on its visible faces.

    Visible points can only be fewer than the cube's surface, never outside it, so along each axis the visible
    extremes bound the centre: ``high - size/2 <= centre <= low + size/2``, with equality at a visible face
    or at the edge of a visible face that spans the cube. The camera beyond a face sees that face, and the
    centre is half a block behind it; but where something hides that face entirely, the opposite extreme (the
    far edge of a face that spans the cube) is used instead. A face shows as points within ``tolerance`` of the
    extreme that spread over a quarter of the block in both other directions, and are too many to be the edges of
two other faces (an L of lines): more than three times the lines' length in pixel footprints.

    Parameters
    ----------
    points : array, shape (n, 3)
        Back-projected surface points [m].
    size : float
        The cube's side [m].
    viewpoint : array, shape (3,)
        The camera's position [m].
    footprint : float
        The size of a pixel on the block, about distance / focal length [m].
    quantile : float
        The extremes are taken as this quantile (and 1 - it), so a few stray pixels do not move them.
    tolerance : float
        [m]

    Returns
    -------
    array, shape (3,) [m]
    """
    low = np.quantile(points, quantile, axis=0)
    high = np.quantile(points, 1.0 - quantile, axis=0)
    half = 0.5 * size
    centre = 0.5 * (low + high)
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        if viewpoint[axis] < low[axis]:
            at_face = points[points[:, axis] <= low[axis] + tolerance][:, others]
            centre[axis] = low[axis] + half if _is_face(at_face, size, footprint) else high[axis] - half
        elif viewpoint[axis] > high[axis]:
            at_face = points[points[:, axis] >= high[axis] - tolerance][:, others]
            centre[axis] = high[axis] - half if _is_face(at_face, size, footprint) else low[axis] + half
    return centre


def _is_face(points: np.ndarray, size: float, footprint: float) -> bool:
    """Whether points (n, 2), in the two directions across an axis, cover a patch rather than lines."""
    if len(points) == 0:
        return False
    extent = np.ptp(points, axis=0)
    return bool(np.all(extent >= 0.25 * size) and len(points) > 3.0 * extent.sum() / footprint)


@dataclass(frozen=True)
class BlockPerception:
    """Locates the red and the green block in a frame and computes the 13 block features.

    Parameters
    ----------
    block_size : float
        Side of the cubes [m].
    workspace : two 3-tuples, optional
        Corners of the box the blocks are in [m]; its projection bounds the region of interest (with
        ``margin`` pixels around it). The whole image when None.
    red, green : ColourRange
    min_pixels : int
        Fewer pixels than this and the block is not seen (NaN).
    min_visible : float
        A block showing less than this fraction of one face's area is taken as hidden (NaN) too: the arm in
        front of it leaves a sliver whose extremes are not the block's, and a tracker holds its last estimate
        rather than believe it [-].
    margin : int
        [px]
    """

    block_size: float = 0.05
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    red: ColourRange = RED
    green: ColourRange = GREEN
    min_pixels: int = 20
    min_visible: float = 0.25
    margin: int = 10

    def region_of_interest(self, frame: Frame) -> tuple[int, int, int, int] | None:
        """(u0, v0, u1, v1) bounding the workspace's projection, clipped to the image."""
        if self.workspace is None:
            return None
        low, high = np.asarray(self.workspace[0]), np.asarray(self.workspace[1])
        half = 0.5 * self.block_size
        corners = np.array([[x, y, z] for x in (low[0] - half, high[0] + half) for y in (low[1] - half, high[1] + half)
                            for z in (low[2], high[2] + half)])
        pixels, depth = project(corners, frame.intrinsics, frame.pose)
        if np.any(depth <= 0.0):
            return None
        k = frame.intrinsics
        u0, v0 = np.floor(pixels.min(axis=0)).astype(int) - self.margin
        u1, v1 = np.ceil(pixels.max(axis=0)).astype(int) + self.margin + 1
        return max(u0, 0), max(v0, 0), min(u1, k.width), min(v1, k.height)

    def locate(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the red and the green block, shapes (3,) [m]; NaN for a block not seen."""
        k = frame.intrinsics
        u0, v0, u1, v1 = self.region_of_interest(frame) or (0, 0, k.width, k.height)
        # Only the region of interest is converted and segmented: it is a third of the image or less.
        hsv = to_hsv(np.ascontiguousarray(frame.rgb[v0:v1, u0:u1]))
        centres = []
        for colour in (self.red, self.green):
            rows, columns = largest_blob(colour.mask(hsv))
            points = back_project_pixels(frame.depth, k, frame.pose, rows + v0, columns + u0)
            if len(points) < self.min_pixels:
                centres.append(np.full(3, np.nan))
                continue
            footprint = np.linalg.norm(points.mean(axis=0) - frame.pose[:3, 3]) / k.fx  # [m] per pixel
            if len(points) < self.min_visible * (self.block_size / footprint) ** 2:
                centres.append(np.full(3, np.nan))
                continue
            centres.append(cube_centre(points, self.block_size, frame.pose[:3, 3], footprint))
        return centres[0], centres[1]

    def features(self, frame: Frame) -> np.ndarray:
        """The 13 block features of a frame, shape (13,) [m] (NaN where a block is not seen)."""
        red, green = self.locate(frame)
        return block_features(red, green)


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

    def __init__(self, wall: PaintWall, *, painted: ColourRange = BLUE, unpainted: ColourRange = WHITE,
                 inset: float = 0.2):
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
                self._pixels.append(np.nonzero(mask))
            self._masks_for = key
        return self._pixels

    def painted_squares(self, frame: Frame) -> np.ndarray:
        """Which squares look painted, bool of shape (n_squares,)."""
        hsv = to_hsv(frame.rgb)
        painted, unpainted = self.painted.mask(hsv), self.unpainted.mask(hsv)
        return np.array([painted[rows, columns].sum() > unpainted[rows, columns].sum()
                         for rows, columns in self._square_pixels(frame)])

    def percentage(self, frame: Frame) -> float:
        """Percentage of the wall painted [%]."""
        return 100.0 * float(self.painted_squares(frame).mean())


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


def tracked_block_features(located: np.ndarray, name: str) -> np.ndarray:
    """The 13 block features of a sequence of frames, each block held where it was last seen.

    The positions are held, not the features: a difference of a held red and a moving green must not mix two
    frames.

    Parameters
    ----------
    located : array, shape (n_steps, 6)
        Red then green centre per frame [m] (:meth:`BlockPerception.locate`), NaN where a block was hidden.
    name : str
        What is being sensed, for the error message.

    Returns
    -------
    array, shape (n_steps, 13)
    """
    held = hold_last_seen(located, name)
    return block_features(held[:, :3], held[:, 3:])
