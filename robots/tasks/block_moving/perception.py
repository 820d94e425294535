"""The block task's perception: from a camera frame to the two blocks' centres, as the lab's Kinect pipeline did.

Blocks: OpenCV colour segmentation (HSV thresholds, the blobs inside the region of interest, which is
the projection of the blocks' workspace, but for a few stray pixels), then the
blob's pixels back-projected with their depth to 3-D points on the block's *visible* faces. Their mean would
sit in front of the true centre (the camera sees the front and the top, never the back), so the centre is
found from the block's known size instead: along each axis of the base frame, the visible extreme on the
camera's side is a face, and the centre lies half a block behind it; where the other block hides that face,
the far edge of a face spanning the block gives it (:func:`cube_centre`). An extreme that borders something
nearer the camera (the other block held above it, the robot's hand) is where the view is cut off, not an edge
of the block, and is not used; with both extremes of an axis cut off, that coordinate is not seen (NaN: a
tracker holds its last estimate, and :func:`block_seen` says it was not seen). The cubes stand square to the
table, as the teachers leave them, but may be turned about the vertical (a hand that grazed one): the turn is read
from the outline first (:func:`square_yaw`), and the extremes taken in the cube's own frame.

Positions are in the robot's base frame [m].
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from robots.camera import Frame, back_project_pixels, project
from robots.perception import ColourRange, Seen, hold_last_seen, objects_seen, to_hsv
from robots.tasks.block_moving.features import BLOCK_FEATURES, block_features

RED = ColourRange(hue=(170, 8))
GREEN = ColourRange(hue=(45, 85))


def block_blobs(mask: np.ndarray, min_pixels: int | None) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of a block in a mask: its largest 8-connected blob and every other one of ``min_pixels`` or more
    (a finger in front of the block splits its view in two; a few stray pixels are not a block).

    Parameters
    ----------
    mask : array of bool, shape (height, width)
    min_pixels : int or None
        None: the largest blob only (the first of equal ones).

    Returns
    -------
    rows, columns : arrays of int, shape (n_pixels,); empty if the mask is.
    """
    count, labels, stats, _ = cv2.connectedComponentsWithStats(mask.view(np.uint8), connectivity=8)
    if count < 2:
        return np.empty(0, dtype=np.intp), np.empty(0, dtype=np.intp)
    areas = stats[1:, cv2.CC_STAT_AREA]
    if min_pixels is None:
        kept = 1 + np.argmax(areas, keepdims=True)
    else:
        kept = 1 + np.flatnonzero((areas >= min_pixels) | (areas == areas.max()))
    # Search only the blobs' bounding box: nonzero over the whole image costs more than the labelling.
    left, top = stats[kept, 0].min(), stats[kept, 1].min()
    right, bottom = (stats[kept, 0] + stats[kept, 2]).max(), (stats[kept, 1] + stats[kept, 3]).max()
    rows, columns = np.nonzero(np.isin(labels[top:bottom, left:right], kept))
    return rows + top, columns + left


def cube_centre(
    points: np.ndarray,
    size: float,
    viewpoint: np.ndarray,
    footprint: float,
    quantile: float = 0.01,
    tolerance: float = 0.001,
    cut_off: np.ndarray | None = None,
    yaw: float = 0.0,
) -> np.ndarray:
    """Centre of a cube, square to the table and turned ``yaw`` about the vertical, from points on its visible faces.

    In the cube's own frame (turned ``yaw``), visible points can only be fewer than the cube's surface, never
    outside it, so along each axis the visible extremes bound the centre: ``high - size/2 <= centre <= low + size/2``,
    with equality at a visible face or at the edge of a visible face that spans the cube. The camera beyond a face
    sees that face, and the centre is half a block behind it; but where something hides that face entirely, the
    opposite extreme (the far edge of a face that spans the cube) is used instead. A face shows as points within
    ``tolerance`` of the extreme that spread over a quarter of the block in both other directions, and are too many
    to be the edges of two other faces (an L of lines): more than three times the lines' length in pixel footprints.

    An extreme a quarter or more of whose points are ``cut_off`` (the view of the cube ends there at something
    nearer the camera) is not an edge of the cube: it is used only where it is a face, and an axis whose extremes
    are both cut off that way has no centre (NaN).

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
    cut_off : array of bool, shape (n,), optional
        Points next to something nearer the camera (:func:`cut_off_pixels`); None: none are.
    yaw : float
        The cube's turn about the vertical [rad] (:func:`square_yaw`).

    Returns
    -------
    array, shape (3,) [m]
    """
    if yaw:  # in the cube's own frame, where it is axis-aligned; then back
        turn = _about_z(-yaw)
        centre = cube_centre(points @ turn.T, size, turn @ viewpoint, footprint, quantile, tolerance, cut_off)
        return _about_z(yaw) @ centre
    low = np.quantile(points, quantile, axis=0)
    high = np.quantile(points, 1.0 - quantile, axis=0)
    cut_off = np.zeros(len(points), dtype=bool) if cut_off is None else np.asarray(cut_off, dtype=bool)
    half = 0.5 * size
    centre = 0.5 * (low + high)
    for axis in range(3):
        others = [k for k in range(3) if k != axis]
        at_low, at_high = points[:, axis] <= low[axis] + tolerance, points[:, axis] >= high[axis] - tolerance
        # Each extreme as a bound on the centre, or NaN where the view is cut off there.
        from_low = low[axis] + half if cut_off[at_low].mean() < 0.25 else np.nan
        from_high = high[axis] - half if cut_off[at_high].mean() < 0.25 else np.nan
        if viewpoint[axis] < low[axis]:
            face = _is_face(points[at_low][:, others], size, footprint)
            centre[axis] = low[axis] + half if face else from_high if np.isfinite(from_high) else from_low
        elif viewpoint[axis] > high[axis]:
            face = _is_face(points[at_high][:, others], size, footprint)
            centre[axis] = high[axis] - half if face else from_low if np.isfinite(from_low) else from_high
        elif not (np.isfinite(from_low) and np.isfinite(from_high)):
            centre[axis] = from_high if np.isfinite(from_high) else from_low
    return centre


def _about_z(angle: float) -> np.ndarray:
    """The rotation (3, 3) by ``angle`` [rad] about the vertical."""
    c, s = np.cos(angle), np.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


# [rad] A block turned less than this is taken as square: its axis-aligned extremes are then off by at most
# (cos + sin - 1) x half a side, 1.3 mm, less than the turn's own estimate from a partly hidden outline.
SQUARE = np.radians(3.0)


def square_yaw(points: np.ndarray, size: float, quantile: float = 0.01) -> float:
    """How far a cube of side ``size`` [m] standing on the table is turned about the vertical, in [-pi/4, pi/4)
    [rad], from the points seen on it (n, 3) [m].

    Seen from above, the points lie in the cube's square, and those on its sides (below its top) on the square's
    outline. The turns considered are those where the smallest rectangle around the points, of that turn, is one
    the square can make: one side the cube's side (within a tenth: that edge is seen whole), the other at least a
    third of it (more than one face seen) or at most a tenth (one side face, seen from above as a line along that
    edge). Of these, the turn is the one that puts the sides' points nearest that rectangle's outline (all the
    points' where no side is seen: then the smallest rectangle). The rectangles' sides are taken from the
    ``quantile`` and 1 - ``quantile`` of the points, so that a few stray pixels at a depth edge do not widen them;
    the turns on a grid of 1 degree refined to 0.1. 0 where no turn fits (too little of the outline is seen to tell
    it), or the turn is below :data:`SQUARE`.
    """
    on_sides = points[:, 2] < np.quantile(points[:, 2], 1.0 - quantile) - 0.1 * size

    def best(angles: np.ndarray) -> float | None:  # angles (A,) [rad]
        axes = np.stack([np.stack([np.cos(angles), np.sin(angles)]), np.stack([-np.sin(angles), np.cos(angles)])])
        turned = np.einsum("nk,dka->dna", points[:, :2], axes)  # (2, n, A) [m]
        low, high = np.quantile(turned, [quantile, 1.0 - quantile], axis=1)  # (2, A) each
        sides = high - low
        long, short = sides.max(axis=0), sides.min(axis=0)
        fits = (np.abs(long - size) <= 0.1 * size) & ((short >= size / 3.0) | (short <= 0.1 * size))
        if not fits.any():
            return None
        if on_sides.sum() < 3:
            return float(angles[fits][np.argmin((long * short)[fits])])
        edge = turned[:, on_sides][..., fits]  # (2, m, A')
        outline = np.minimum(np.abs(edge - low[:, None, fits]), np.abs(edge - high[:, None, fits])).min(axis=0)
        return float(angles[fits][np.argmin(np.median(outline, axis=0))])

    coarse = best(np.radians(np.arange(-45.0, 45.0, 1.0)))
    if coarse is None:
        return 0.0
    refined = best(coarse + np.radians(np.arange(-1.0, 1.05, 0.1)))
    yaw = ((coarse if refined is None else refined) + np.pi / 4) % (np.pi / 2) - np.pi / 4
    return 0.0 if abs(yaw) < SQUARE else float(yaw)


def _is_face(points: np.ndarray, size: float, footprint: float) -> bool:
    """Whether points (n, 2), in the two directions across an axis, cover a patch rather than lines."""
    if len(points) == 0:
        return False
    extent = np.ptp(points, axis=0)
    return bool(np.all(extent >= 0.25 * size) and len(points) > 3.0 * extent.sum() / footprint)


# [px] How far from a block's pixel something nearer the camera may be to cut off the view of the block there: the
# extremes are taken a pixel or so inside the blob.
CUT_OFF_REACH = 2
# How much nearer it must be, in pixel footprints per pixel of reach, and at least NEARER [m]: a surface that goes on
# from the block's edge (the table it stands on, the other block on top of it) changes depth by up to a few
# footprints per pixel where the camera sees it aslant; the other block held above it is 3 cm or more nearer.
NEARER_SLOPE = 3.0
NEARER = 0.005


def cut_off_pixels(
    depth: np.ndarray, mask: np.ndarray, rows: np.ndarray, columns: np.ndarray, footprint: float
) -> np.ndarray:
    """Which of a block's pixels (``rows``, ``columns``, shapes (n,)) lie within :data:`CUT_OFF_REACH` pixels of
    one outside ``mask`` (height, width) whose ``depth`` (height, width) [m] is nearer the camera by
    :data:`NEARER_SLOPE` x that reach x ``footprint`` [m per pixel] (at least :data:`NEARER`): where the view of
    the block is cut off by something in front of it. Bool, shape (n,)."""
    outside = np.where(mask | ~np.isfinite(depth), np.inf, depth).astype(np.float32)
    side = 2 * CUT_OFF_REACH + 1
    nearest = cv2.erode(
        outside, np.ones((side, side), np.uint8), borderType=cv2.BORDER_CONSTANT, borderValue=np.inf
    )  # the least depth around each pixel, outside the mask
    gap = max(NEARER, NEARER_SLOPE * CUT_OFF_REACH * footprint)
    return nearest[rows, columns] < depth[rows, columns] - gap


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
    robot_in_view : bool
        True for the robot's own sensing as it acts, its hand and the block it holds in view: an extreme cut off by
        something nearer the camera is not taken for an edge, a block split in two by a finger is kept whole, and
        a turned block is read in its own frame. False for teaching, as its taught sets were recorded (the largest
        blob, the extremes along the base frame's axes): those recordings, and every figure measured on them,
        stay as they are.
    """

    block_size: float = 0.05
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None
    red: ColourRange = RED
    green: ColourRange = GREEN
    min_pixels: int = 20
    min_visible: float = 0.25
    margin: int = 10
    robot_in_view: bool = False

    def region_of_interest(self, frame: Frame) -> tuple[int, int, int, int] | None:
        """(u0, v0, u1, v1) bounding the workspace's projection, clipped to the image."""
        if self.workspace is None:
            return None
        low, high = np.asarray(self.workspace[0]), np.asarray(self.workspace[1])
        half = 0.5 * self.block_size
        corners = np.array(
            [
                [x, y, z]
                for x in (low[0] - half, high[0] + half)
                for y in (low[1] - half, high[1] + half)
                for z in (low[2], high[2] + half)
            ]
        )
        pixels, depth = project(corners, frame.intrinsics, frame.pose)
        if np.any(depth <= 0.0):
            return None
        k = frame.intrinsics
        u0, v0 = np.floor(pixels.min(axis=0)).astype(int) - self.margin
        u1, v1 = np.ceil(pixels.max(axis=0)).astype(int) + self.margin + 1
        return max(u0, 0), max(v0, 0), min(u1, k.width), min(v1, k.height)

    def locate(self, frame: Frame) -> tuple[np.ndarray, np.ndarray]:
        """Centres of the red and the green block, shapes (3,) [m]; NaN for a block (or a coordinate) not seen."""
        k = frame.intrinsics
        u0, v0, u1, v1 = self.region_of_interest(frame) or (0, 0, k.width, k.height)
        # Only the region of interest is converted and segmented: it is a third of the image or less.
        hsv = to_hsv(np.ascontiguousarray(frame.rgb[v0:v1, u0:u1]))
        depth = frame.depth[v0:v1, u0:u1]
        centres = []
        for colour in (self.red, self.green):
            mask = colour.mask(hsv)
            rows, columns = block_blobs(mask, self.min_pixels if self.robot_in_view else None)
            seen = np.isfinite(depth[rows, columns])
            points = back_project_pixels(frame.depth, k, frame.pose, rows + v0, columns + u0)
            if len(points) < self.min_pixels:
                centres.append(np.full(3, np.nan))
                continue
            footprint = np.linalg.norm(points.mean(axis=0) - frame.pose[:3, 3]) / k.fx  # [m] per pixel
            if len(points) < self.min_visible * (self.block_size / footprint) ** 2:
                centres.append(np.full(3, np.nan))
                continue
            if self.robot_in_view:
                cut_off = cut_off_pixels(depth, mask, rows[seen], columns[seen], footprint)
                centres.append(
                    cube_centre(
                        points,
                        self.block_size,
                        frame.pose[:3, 3],
                        footprint,
                        cut_off=cut_off,
                        yaw=square_yaw(points, self.block_size),
                    )
                )
            else:
                centres.append(cube_centre(points, self.block_size, frame.pose[:3, 3], footprint))
        return centres[0], centres[1]

    def features(self, frame: Frame) -> np.ndarray:
        """The 13 block features of a frame, shape (13,) [m] (NaN where a block is not seen)."""
        red, green = self.locate(frame)
        return block_features(red, green)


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


def block_seen(located: np.ndarray) -> Seen:
    """Which blocks, and which of the 13 features, each frame saw.

    A block is seen where all three coordinates of its centre were; a feature where every coordinate it is
    computed from was (x1 on the red block's x, x1-x2 on both blocks' x, the distance on all six).

    Parameters
    ----------
    located : array, shape (n_frames, 6)
        Red then green centre per frame [m] (:meth:`BlockPerception.locate`), NaN where not seen.

    Returns
    -------
    Seen
        ``features`` (n_frames, 13); ``objects`` ``red`` and ``green``, (n_frames,) each.
    """
    located = np.atleast_2d(np.asarray(located, dtype=float))
    # NaN goes through the features' arithmetic exactly as far as each feature depends on it.
    features = np.isfinite(block_features(located[:, :3], located[:, 3:]))
    return Seen(BLOCK_FEATURES, features, objects_seen(located, {"red": slice(0, 3), "green": slice(3, 6)}))


class BlockSensor:
    """A frame's raw measurements for the block task: :meth:`BlockPerception.locate`'s two centres, one row."""

    def __init__(self, perception: BlockPerception):
        self.perception = perception

    def sense(self, frame) -> np.ndarray:
        """Red and green centres, shape (6,) [m], NaN where hidden."""
        return np.concatenate(self.perception.locate(frame))
