"""The block task's kinematic prediction: where the red and the held green block go as the hand moves.

:func:`blocks_meeting` knows what the table and the red block do to the held block,
and makes costly what the physics would not follow: a hand or held block pressed onto the table shows the held
block below it (the arm would go off its plan); the held block comes to rest on the
red block's top from above, and is shown inside it where the plan presses on; meeting the red block from a side,
or the hand's hull meeting it, pushes it away and on (it slides), so a push always costs a red block out of place.
"""

from __future__ import annotations

import numpy as np
from numba import njit

HAND_CLEARANCE = 0.001  # [m] PyBullet's contacts begin this far out (its collision margin)
# [m] A pushed block slides on this much further than the push: the simulated red block, knocked by the hand at
# its speed, slides and turns rather than stopping where it was pushed to. This makes a push, however light,
# cost the search a red block moved out of place, so it plans motions that do not touch it (a near-miss
# by a plan that grazes the red block is not what the physics does).
SLIDE = 0.03
# [m] The hand's hull corners count as touching the red block this far out: they only sample the hand's surface
# (a face between corners meets the cube's edge first), and the arm lags behind its plan.
HULL_MARGIN = 0.005
# [m] Where the hand or the held block would be pressed into the table, the arm's motors fight the table and the
# arm goes off its plan (0.5 to 0.8 rad of tracking error measured in such runs): the prediction does not know
# where to, and shows the held block this much below the table's top, and as much again as the plan goes into the
# table (or nearer to it than TABLE_MARGIN: the arm sags and lags behind its plan): a cost rather than a place,
# and one that never looks like lifting the block (a raised block would, and the search used it so).
PRESSED = 0.03
TABLE_MARGIN = 0.01


# [m] Rounding allowance of the hull's bounding box (below): its corners' coordinates are computed to ~1e-15 m.
BOX_SLACK = 1e-9


@njit(cache=True, nogil=True)
def _pushed(r0, r1, dx, dy, reach_x, reach_y):
    """The red centre ``(r0, r1)`` moved out of the way of something ``(dx, dy)`` from it that overlaps it by
    ``reach_x``, ``reach_y`` [m] (both > 0), along the axis of least overlap, and as far again as it slides on:
    :data:`SLIDE`."""
    if reach_x <= reach_y:
        r0 -= (reach_x + SLIDE) if dx > 0.0 else -(reach_x + SLIDE)
    else:
        r1 -= (reach_y + SLIDE) if dy > 0.0 else -(reach_y + SLIDE)
    return r0, r1


@njit(cache=True, nogil=True)
def _tilt_extent(pose, start, half):
    """How far below its centre the held cube reaches [m]: it turns with the hand (``pose``, (4, 4)) from square
    to the table at the ``start`` pose (4, 4)."""
    extent = 0.0
    for j in range(3):
        extent += abs(pose[2, 0] * start[j, 0] + pose[2, 1] * start[j, 1] + pose[2, 2] * start[j, 2])
    return half * extent


@njit(cache=True, nogil=True)
def _box_reach(pose, centre, extent, axis):
    """Where along world ``axis`` the hull's bounding box (``centre``, half-``extent`` (3,), grasp frame) lies in
    ``pose`` (4, 4): its lowest and highest coordinate [m], widened by :data:`BOX_SLACK`."""
    middle = pose[axis, 3] + pose[axis, 0] * centre[0] + pose[axis, 1] * centre[1] + pose[axis, 2] * centre[2]
    spread = (
        abs(pose[axis, 0]) * extent[0] + abs(pose[axis, 1]) * extent[1] + abs(pose[axis, 2]) * extent[2] + BOX_SLACK
    )
    return middle - spread, middle + spread


@njit(cache=True, nogil=True)
def _hull_depth(pose, hull, centre, extent, level):
    """How far the lowest of the hull's corners ``hull`` (m, 3) in ``pose`` (4, 4) comes below ``level`` [m]:
    0 if none does (at once where its bounding box is above it)."""
    if _box_reach(pose, centre, extent, 2)[0] > level:
        return 0.0
    p20, p21, p22, p23 = pose[2, 0], pose[2, 1], pose[2, 2], pose[2, 3]
    depth = 0.0
    for c in range(hull.shape[0]):
        depth = max(depth, level - (p23 + p20 * hull[c, 0] + p21 * hull[c, 1] + p22 * hull[c, 2]))
    return depth


@njit(cache=True, nogil=True)
def _hull_pushes(pose, hull, centre, extent, r0, r1, r2, reach):
    """The red centre ``(r0, r1)`` after the hull's corners ``hull`` (m, 3) in ``pose`` (4, 4), one after the
    other, have pushed it out of their way where they come within ``reach`` [m] of it on every axis (none can
    where the hull's bounding box does not)."""
    for axis, middle in ((0, r0), (1, r1), (2, r2)):
        low, high = _box_reach(pose, centre, extent, axis)
        if low >= middle + reach or high <= middle - reach:
            return r0, r1
    p00, p01, p02, p03 = pose[0, 0], pose[0, 1], pose[0, 2], pose[0, 3]
    p10, p11, p12, p13 = pose[1, 0], pose[1, 1], pose[1, 2], pose[1, 3]
    p20, p21, p22, p23 = pose[2, 0], pose[2, 1], pose[2, 2], pose[2, 3]
    for c in range(hull.shape[0]):
        h0, h1, h2 = hull[c, 0], hull[c, 1], hull[c, 2]
        dx = p03 + p00 * h0 + p01 * h1 + p02 * h2 - r0
        px = reach - abs(dx)
        if px <= 0.0:
            continue
        dy = p13 + p10 * h0 + p11 * h1 + p12 * h2 - r1
        py = reach - abs(dy)
        if py > 0.0 and reach - abs(p23 + p20 * h0 + p21 * h1 + p22 * h2 - r2) > 0.0:
            r0, r1 = _pushed(r0, r1, dx, dy, px, py)
    return r0, r1


@njit(cache=True, nogil=True)
def _meet(grasp, poses, hull, start, red_start, size, rest, table_top, red, green):
    half = 0.5 * size
    reach = half + HULL_MARGIN  # a hull corner this near the red centre on every axis pushes it
    level = table_top + TABLE_MARGIN
    centre, extent = np.zeros(3), np.zeros(3)  # the hull's bounding box in the grasp frame
    if hull.shape[0] > 0:
        for axis in range(3):
            low, high = hull[:, axis].min(), hull[:, axis].max()
            centre[axis], extent[axis] = 0.5 * (low + high), 0.5 * (high - low)
    for i in range(grasp.shape[0]):
        r0, r1, r2 = red_start[0], red_start[1], red_start[2]
        for k in range(grasp.shape[1]):
            pose = poses[i, k]
            depth = 0.0  # how far the hand's lowest corner comes nearer the table than TABLE_MARGIN
            if hull.shape[0] > 0:
                depth = _hull_depth(pose, hull, centre, extent, level)
                r0, r1 = _hull_pushes(pose, hull, centre, extent, r0, r1, r2, reach)
            g0, g1, g2 = grasp[i, k, 0], grasp[i, k, 1], grasp[i, k, 2]
            depth = max(depth, rest - g2)
            if depth > 0.0:  # pressed onto the table: the arm goes off its plan, the more the deeper
                g2 = rest - PRESSED - depth
            dx, dy, dz = g0 - r0, g1 - r1, g2 - r2
            px, py, pz = size - abs(dx), size - abs(dy), size - abs(dz)
            # From above (the least overlap vertical) it is on the red block's top, which the plan should not go
            # below: where it does, the block is shown inside the red one (a cost: the hand would press it in and
            # sink beside it as the grasp yields). Tilted, it meets the top by its lowest corner, and cannot
            # rest square on it (let go so, it tips off): it is shown as much further from the square resting
            # height, above or below, a cost the plan cannot make up by pressing lower. From a side it pushes
            # the red block away.
            off = _tilt_extent(pose, start, half) - half  # how much lower its lowest corner reaches
            tilted_pz = pz + off
            from_above = px > 0.0 and py > 0.0 and tilted_pz > 0.0 and dz > 0.0 and tilted_pz <= px and tilted_pz <= py
            if from_above:  # a tilted block rests on its corner, never square: shown that much off, up or down
                g2 += off if dz >= size else -off
            if not from_above and px + HAND_CLEARANCE > 0.0 and py + HAND_CLEARANCE > 0.0 and pz > 0.0:
                r0, r1 = _pushed(r0, r1, dx, dy, px + HAND_CLEARANCE, py + HAND_CLEARANCE)
            red[i, k, 0], red[i, k, 1], red[i, k, 2] = r0, r1, r2
            green[i, k, 0], green[i, k, 1], green[i, k, 2] = g0, g1, g2


def blocks_meeting(
    grasp: np.ndarray, red_start: np.ndarray, size: float, rest: float, table_top: float, hand: tuple | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Where the red and the held green cube are as the hand moves the green one along ``grasp``.

    The cubes stay square to the table. Where the hand's hull comes nearer
    the table than :data:`TABLE_MARGIN` or the green cube would go below ``rest`` (its centre's height on the
    table), the arm is pressed against the table and goes off its plan, and the green cube is shown
    :data:`PRESSED` plus that depth below ``rest``. Coming down onto the red cube (the smallest overlap vertical)
    the green one is on its top, and shown inside it where the plan goes below the top. Otherwise, where it would
    enter the red cube, or a hull corner comes within :data:`HULL_MARGIN` of it, the red cube is pushed out of the
    way along the axis of smallest overlap, and :data:`SLIDE` further. These costs are what the search must
    avoid: the simulated arm, pressed or pushing, does not go where a plan would put it.

    Parameters
    ----------
    grasp : array, shape (..., n_steps, 3)
        Where the hand would put the green cube's centre [m].
    red_start : array, shape (3,)
    size : float
        The cubes' side [m].
    rest, table_top : float
        [m]
    hand : (poses (..., n_steps, 4, 4), hull (m, 3), start (4, 4)), optional
        The hand's grasp-frame poses, its hull's corners in that frame [m], and its pose at the start, where it
        holds the green cube square to the table; None for no hand (the cube stays square).

    Returns
    -------
    red, green : arrays, shape (..., n_steps, 3) [m]
    """
    grasp = np.asarray(grasp, dtype=float)
    flat = np.ascontiguousarray(grasp.reshape(-1, grasp.shape[-2], 3))
    if hand is None:
        poses, hull = np.ascontiguousarray(np.broadcast_to(np.eye(4), flat.shape[:2] + (4, 4))), np.zeros((0, 3))
        start = np.eye(4)
    else:
        poses = np.ascontiguousarray(np.reshape(hand[0], flat.shape[:2] + (4, 4)), dtype=float)
        hull = np.ascontiguousarray(hand[1], dtype=float)
        start = np.ascontiguousarray(hand[2], dtype=float)
    red, green = np.empty_like(flat), np.empty_like(flat)
    _meet(
        flat,
        poses,
        hull,
        start,
        np.asarray(red_start, dtype=float),
        float(size),
        float(rest),
        float(table_top),
        red,
        green,
    )
    return red.reshape(grasp.shape), green.reshape(grasp.shape)


def hand_clearance(pose: np.ndarray, hull: np.ndarray, red: np.ndarray, size: float) -> float:
    """The gap [m] between the hand's hull corners ``hull`` (m, 3) in the grasp frame ``pose`` (4, 4) and the
    red cube of side ``size`` centred at ``red`` (3,): 0 where a corner is inside it."""
    corners = hull @ pose[:3, :3].T + pose[:3, 3]
    return float(np.linalg.norm(np.maximum(np.abs(corners - red) - 0.5 * size, 0.0), axis=1).min())
