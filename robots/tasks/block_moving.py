"""The DMF paper's task: put the green block on top of the red one.

Scene: a table with a red and a green 5 cm cube (:class:`robots.scenes.BlockScene`). Teacher: a person puts the
green block on the red one from some side (:class:`robots.teachers.BlockTeacher`); the incorrect ones push the
red block away instead. Features: the paper's 13 (:data:`robots.features.BLOCK_FEATURES`); a correct selection
discards the four that depend on where the green block starts (x2, y2, x1-x2, y1-y2). The robot starts holding
the green block beside the red one (the side follows the seed), moves its shoulder and elbow, lets go and
withdraws; success is the green block resting on the red one.

The kinematic prediction (:func:`blocks_meeting`) knows what the table and the red block do to the held block,
and makes costly what the physics would not follow: a hand or held block pressed onto the table shows the held
block below it (the arm would go off its plan); the held block comes to rest on the
red block's top from above, and is shown inside it where the plan presses on; meeting the red block from a side,
or the hand's hull meeting it, pushes it away and on (it slides), so a push always costs a red block out of place.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

from cgda.errors import SettingsError
from robots.environments import hand_hull, reach
from robots.features import BLOCK_FEATURES, block_features
from robots.perception import BlockPerception, tracked_block_features
from robots.scenes import BlockScene
from robots.simulation import TIME_STEP
from robots.tasks.base import Perturbation, SimulatedTask
from robots.teachers import BlockTeacher

LIFT = 0.03  # [m] the held green block starts this far above the table
START_DISTANCE = 0.15  # [m] from the red block, in the table's plane
GREEN_ON_RED_TOLERANCE = 0.02  # [m]
LIFT_OFF = 0.1  # [m] how far the hand rises, having let go, before it withdraws
START_CLEARANCE = 0.04  # [m] the least gap between the hand's hull and the red block at the start
PUSH_SECONDS = 0.25  # [s] a perturbation's push of the red block, from rest to rest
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


def _limits(scene: BlockScene) -> dict[str, tuple[float, float]]:
    """Every feature's range over the workspace [m]."""
    low, high = np.array(scene.workspace[0]), np.array(scene.workspace[1])
    span = high - low
    limits = {}
    for axis, (lo, hi, extent) in zip("xyz", zip(low, high, span)):
        limits[f"{axis}1"] = limits[f"{axis}2"] = (float(lo), float(hi))
        limits[f"{axis}1-{axis}2"] = (float(-extent), float(extent))
        limits[f"|{axis}1-{axis}2|"] = (0.0, float(extent))
    limits["distance"] = (0.0, float(np.linalg.norm(span)))
    return {name: limits[name] for name in BLOCK_FEATURES}


class BlockMoving(SimulatedTask):
    """The block-moving task (see the module's description)."""

    name = "block-moving"
    feature_names = BLOCK_FEATURES
    irrelevant_features = ("x2", "y2", "x1-x2", "y1-y2")
    physical_limits = _limits(BlockScene())
    success_criterion = (
        f"after letting go and settling, the green block's centre as perceived is within "
        f"{100 * GREEN_ON_RED_TOLERANCE:.0f} cm of the top of the red one"
    )
    held_object = "green"
    lets_go = True
    evolved_joints = (0, 1, 2, 3)  # the shoulder's three and the elbow
    # Held by its back face, 7 cm beyond the gripper's grasp point: Talos's open fingers reach 4.2 cm past that
    # point, and would otherwise hang below the green block into the red one it is put on.
    reach = 0.07
    truth_columns = ("red_x", "red_y", "red_z", "green_x", "green_y", "green_z")

    def success(self, outcome) -> bool:
        return float(outcome["green_on_red_error_m"]) <= GREEN_ON_RED_TOLERANCE

    def scene(self) -> BlockScene:
        return BlockScene()

    def reset_world(self, simulation, scene: BlockScene) -> None:
        simulation.set_position("red", scene.red_start)

    # ------------------------------------------------------------------ a changing world

    def perturb(self, simulation, scene, state, perturbation: Perturbation) -> dict:
        """Someone pushes the red block ``displacement`` [m] along the table, towards ``direction`` [deg] (from
        +x towards +y; drawn from the seed if None): a hand's constraint pulls it there along a minimum-jerk path
        over PUSH_SECONDS, pushing what it meets, and lets go (:meth:`after_step`)."""
        settings = perturbation.settings
        direction = settings.get("direction")
        if direction is None:
            direction = float(np.random.default_rng([perturbation.seed, 1]).uniform(0.0, 360.0))
        angle = np.radians(direction)
        before = simulation.position("red")
        target = before + settings["displacement"] * np.array([np.cos(angle), np.sin(angle), 0.0])
        state["push"] = np.concatenate([before, target, [0.0]])  # from, to, physics steps done
        return {
            "kind": "push",
            "body": "red",
            "displacement_m": float(settings["displacement"]),
            "direction_deg": float(direction),
            "red_before": before.tolist(),
            "red_target": target.tolist(),
            "duration_s": PUSH_SECONDS,
        }

    def after_step(self, simulation, scene, state) -> None:
        """Carry on a push (:meth:`perturb`) by one physics step."""
        push = state.get("push")
        if push is None:
            return
        steps = int(round(PUSH_SECONDS / TIME_STEP))
        push[6] += 1
        s = min(push[6] / steps, 1.0)
        simulation.carry("red", push[:3] + (push[3:6] - push[:3]) * s**3 * (10.0 - 15.0 * s + 6.0 * s * s))
        if push[6] >= steps:
            simulation.put_down("red")
            del state["push"]

    def rebased(self, scene: BlockScene, sensed, perceived) -> BlockScene:
        """The red block where the camera sees it now (on the table: its height is the table's)."""
        return dataclasses.replace(scene, red_home=(float(perceived[0]), float(perceived[1])))

    def rebased_goal(self, goal_values, goal_names, feature_names, start, perceived):
        """The demonstrations put the green block on the red one where it stood: the goal's places on the table
        (x and y of both blocks) move with the red block as far as it is seen moved since the start (someone
        pushed it); what is relative to it stays. Against the old places, the search would push the red block
        back rather than follow it."""
        names = list(feature_names)
        moved = {axis: perceived[names.index(f"{axis}1")] - start[names.index(f"{axis}1")] for axis in "xy"}
        goal = np.array(goal_values, dtype=float)
        for column, name in enumerate(goal_names):
            if name in ("x1", "x2", "y1", "y2"):
                goal[:, column] += moved[name[0]]
        return goal

    # ------------------------------------------------------------------ teaching

    def motions(self, scene, rngs, wrong, rng):
        teacher = BlockTeacher(scene)
        sides = iter(teacher.sides(rng, len(rngs) - len(wrong)))
        return [
            teacher.demonstrate(r, incorrect=True) if k in wrong else teacher.demonstrate(r, side=next(sides))
            for k, r in enumerate(rngs)
        ]

    def show(self, simulation, scene, motion, step: int) -> None:
        """The person's hand carries a block while the teacher's path moves it, and lets go when it stops."""
        for name in ("red", "green"):
            path = motion.paths[name]
            if step == 0:
                simulation.put_down(name)
                simulation.set_position(name, path[0])
            moving = any(0 <= other < len(path) and np.any(path[other] != path[step]) for other in (step - 1, step + 1))
            if moving:
                simulation.carry(name, path[step])
            else:
                simulation.put_down(name)

    # ------------------------------------------------------------------ sensing

    def perception(self, scene: BlockScene, robot_in_view: bool = False):
        return _BlockSensor(BlockPerception(scene.block_size, scene.workspace, robot_in_view=robot_in_view))

    def track(self, sensed, name):
        return tracked_block_features(sensed, name)

    def truth(self, simulation, scene, state) -> np.ndarray:
        return np.concatenate([simulation.position("red"), simulation.position("green")])

    def true_features(self, truth):
        truth = np.asarray(truth, dtype=float)
        return block_features(truth[..., :3], truth[..., 3:6])

    # ------------------------------------------------------------------ the robot

    def start(self, humanoid, scene: BlockScene, seed: int):
        """Beside the red block, away from the robot's body (y < red's) or in front of it, at an angle the seed
        chooses; turned towards the side away from the body (in steps of 15 degrees) until the hand holding the
        green block there is :data:`START_CLEARANCE` clear of the red one."""
        angle = np.random.default_rng(seed).uniform(-0.75 * np.pi, 0.25 * np.pi) - 0.25 * np.pi
        away = -0.5 * np.pi  # straight out of the robot's side: the hand reaches the green block past the red one
        hull = hand_hull(humanoid)
        for turn in np.arange(0.0, np.pi, np.pi / 12.0):
            held_start = self._held_start(scene, angle + np.clip(away - angle, -turn, turn))
            arm = reach(humanoid, held_start, humanoid.arm_reference, np.array(self.evolved_joints))
            if hand_clearance(humanoid.hand_poses(arm), hull, scene.red_start, scene.block_size) >= START_CLEARANCE:
                return humanoid.arm_reference, held_start, None
        raise SettingsError(
            f"the {humanoid.name} hand holding the green block beside the red one touches it from every start"
        )

    @staticmethod
    def _held_start(scene: BlockScene, angle: float) -> np.ndarray:
        held_start = scene.red_start + [START_DISTANCE * np.cos(angle), START_DISTANCE * np.sin(angle), LIFT]
        low, high = np.array(scene.workspace[0]), np.array(scene.workspace[1])
        return np.clip(held_start, low + 0.5 * scene.block_size, high)

    def withdrawal(self, setup, arm: np.ndarray) -> list[np.ndarray]:
        """First lift the hand straight up off the blocks (:data:`LIFT_OFF`), then back to the start: going straight
        back, the hand would sweep through the blocks it has just let go of."""
        grasp = setup.humanoid.hand_positions(arm)
        try:
            up = reach(setup.humanoid, grasp + [0.0, 0.0, LIFT_OFF], arm, np.array(self.evolved_joints))
        except SettingsError:
            return [setup.arm_withdrawn]
        return [up, setup.arm_withdrawn]

    def kinematic_features(self, scene: BlockScene, grasp_path, hand=None):
        red, green = blocks_meeting(
            grasp_path, scene.red_start, scene.block_size, scene.rest_height, scene.table_top, hand
        )
        return block_features(red, green)

    def outcome(self, perceived, true, predicted) -> dict:
        on_top = np.array([0.0, 0.0, BlockScene().block_size])

        def gap(features: np.ndarray) -> float:
            return float(np.linalg.norm(features[3:6] - (features[0:3] + on_top)))

        return {
            "green_on_red_error_m": gap(perceived),
            "true_green_on_red_error_m": gap(true),
            "predicted_green_on_red_error_m": gap(predicted),
            "final_red": perceived[0:3].tolist(),
            "final_green": perceived[3:6].tolist(),
            "true_final_red": true[0:3].tolist(),
            "true_final_green": true[3:6].tolist(),
        }


class _BlockSensor:
    def __init__(self, perception: BlockPerception):
        self.perception = perception

    def sense(self, frame) -> np.ndarray:
        """Red and green centres, shape (6,) [m], NaN where hidden."""
        return np.concatenate(self.perception.locate(frame))
