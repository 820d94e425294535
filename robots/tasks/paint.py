"""CGDA's paint task: paint the whole wall with a brush.

Scene: a 4 x 4 wall of squares and a brush (:class:`robots.scenes.PaintScene`). Teacher: a person sweeps the
brush over every square (:class:`robots.teachers.PaintTeacher`); the incorrect ones stop half way. One
feature, the percentage painted (nothing for a selection to discard). The robot starts with the brush touching
the wall's centre, moves the shoulder's roll and yaw and the elbow (three joints, as the lab evolved on TEO),
and withdraws its arm, brush in hand; success is the whole wall painted as the camera sees it.

What paints: a square is painted once the brush *touches the wall* (a contact of the brush with a square, in
the simulator) with its centre within the wall's paint radius of the square's centre. The kinematic prediction
has the brush stopped by the wall (it slides on the surface where the hand would push it through,
:func:`robots.features.against_wall`), the hand stopped where it would push it more than :data:`COMPLIANCE` into
the wall (:func:`stuck_against`), and paints, touching the wall, within the radius
(:func:`robots.features.painted_squares`): what it plans is what the world does.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from cgda.errors import SettingsError
from robots.environments import reach
from robots.features import PAINT_FEATURES, against_wall, painted_squares
from robots.perception import WallPerception, hold_last_seen
from robots.scenes import TALOS_WALL, PaintScene
from robots.tasks.base import Perturbation, SimulatedTask
from robots.teachers import PaintTeacher

COMPLIANCE = 0.02  # [m] how far behind the wall's surface the hand may push the brush before it is stopped
BACK_OFF = 0.10  # [m] off the wall, before the arm withdraws
CONTACT = 0.005  # [m] a brush nearer a square than this touches it (its bristles)


class Paint(SimulatedTask):
    """The paint task (see the module's description)."""

    name = "paint"
    feature_names = PAINT_FEATURES
    irrelevant_features = ()
    physical_limits = {"painted": (0.0, 100.0)}
    success_criterion = "after the robot withdrew its arm, the camera sees every square of the wall painted"
    held_object = "brush"
    lets_go = False
    evolved_joints = (1, 2, 3)  # the shoulder's roll and yaw, and the elbow
    # The brush's head is on a handle, 10 cm beyond the grasp point, so that the fingers stay off the wall; the
    # wall is as much nearer than the lab's (TALOS_WALL), which leaves the hand where it was.
    reach = 0.10
    # A light grip: the wall's push on the brush, 17 cm from the wrist, must not overpower the wrist's 3 N m.
    grip_force = 10.0
    truth_columns = ("brush_x", "brush_y", "brush_z", "painted")

    def success(self, outcome) -> bool:
        return float(outcome["final_painted_percent"]) >= 100.0

    def scene(self) -> PaintScene:
        return PaintScene(wall=TALOS_WALL.scaled(1.0, (-self.reach, 0.0, 0.0)))

    def reset_world(self, simulation, scene: PaintScene) -> None:
        scene.show_painted(simulation, np.zeros(len(scene.wall.centres), dtype=bool))

    def show_state(self, simulation, scene: PaintScene, state: dict) -> None:
        scene.show_painted(simulation, state.get("painted", np.zeros(len(scene.wall.centres), dtype=bool)))

    def after_step(self, simulation, scene: PaintScene, state: dict) -> None:
        """Mark the squares the brush paints now (see the module's description), and colour them."""
        painted = state.setdefault("painted", np.zeros(len(scene.wall.centres), dtype=bool))
        squares = [scene.square_name(k) for k in range(len(painted))]
        if not simulation.touches("brush", squares, CONTACT):
            return
        near = np.linalg.norm(scene.wall.centres - simulation.position("brush"), axis=1) <= scene.wall.radius
        if np.any(near & ~painted):
            painted |= near
            scene.show_painted(simulation, painted)

    # ------------------------------------------------------------------ a changing world

    def perturb(self, simulation, scene: PaintScene, state, perturbation: Perturbation) -> dict:
        """Someone wipes ``squares`` of the painted squares clean (drawn from the seed; all of them if fewer are
        painted). The brush paints them again if it touches them."""
        painted = state.setdefault("painted", np.zeros(len(scene.wall.centres), dtype=bool))
        candidates = np.flatnonzero(painted)
        count = min(int(perturbation.settings["squares"]), len(candidates))
        wiped = np.sort(np.random.default_rng([perturbation.seed, 2]).choice(candidates, count, replace=False))
        before = 100.0 * painted.mean()
        painted[wiped] = False
        scene.show_painted(simulation, painted)
        return {"kind": "wipe", "squares": wiped.tolist(), "asked": int(perturbation.settings["squares"]),
                "painted_before_percent": float(before), "painted_after_percent": float(100.0 * painted.mean())}

    def rebased(self, scene: PaintScene, sensed, perceived) -> PaintScene:
        """The squares the camera sees painted now count as painted from the start."""
        return dataclasses.replace(scene, painted_start=tuple(bool(v) for v in sensed[-1, 1:] > 0.5))

    # ------------------------------------------------------------------ teaching

    def motions(self, scene, rngs, wrong, rng):
        teacher = PaintTeacher(scene)
        return [teacher.demonstrate(r, incorrect=k in wrong) for k, r in enumerate(rngs)]

    def show(self, simulation, scene, motion, step: int) -> None:
        """The person's hand holds the brush all along its path (the wall stops it where the path presses)."""
        if step == 0:
            simulation.put_down("brush")
            simulation.set_position("brush", motion.paths["brush"][0])
        simulation.carry("brush", motion.paths["brush"][step])

    # ------------------------------------------------------------------ sensing

    def perception(self, scene: PaintScene):
        return _WallSensor(WallPerception(scene.wall))

    def track(self, sensed, name):
        return hold_last_seen(np.asarray(sensed)[:, :1], name)

    def truth(self, simulation, scene, state) -> np.ndarray:
        painted = state.get("painted", np.zeros(len(scene.wall.centres), dtype=bool))
        return np.append(simulation.position("brush"), 100.0 * painted.mean())

    def true_features(self, truth):
        return np.asarray(truth, dtype=float)[..., 3:4]

    # ------------------------------------------------------------------ the robot

    def start(self, humanoid, scene: PaintScene, seed: int):
        centre = scene.wall.centres.mean(axis=0)
        # The brush starts touching the wall's centre (a corner of four squares, none of them painted yet):
        # its centre a brush radius in front of the plane, as the teacher's brush paints.
        held_start = centre - [scene.brush_radius, 0.0, 0.0]
        # The arm reaches a point in several ways; start in the one in which the shoulder and the elbow reach the
        # wall's centre (this fixes the joints not evolved), so the whole wall lies within the search's span.
        seed_pose = reach(humanoid, centre, humanoid.arm_reference, np.arange(4))
        # The brush starts on the wall, where the hand would hide squares: the arm withdraws to hang at the side.
        return seed_pose, held_start, humanoid.arm_reference

    def withdrawal(self, setup, arm: np.ndarray) -> list[np.ndarray]:
        """First back off the wall (the brush 10 cm in front of it, as a painter lifts the brush), then down."""
        grasp = setup.humanoid.hand_positions(arm)
        try:
            off = reach(setup.humanoid, grasp - [BACK_OFF, 0.0, 0.0], arm, np.arange(4))
        except SettingsError:
            return [setup.arm_withdrawn]
        return [off, setup.arm_withdrawn]

    def kinematic_features(self, scene: PaintScene, grasp_path, hand=None):
        wall, half = scene.wall, 0.5 * scene.wall.square
        y, z = (min(wall.y) - half, max(wall.y) + half), (min(wall.z) - half, max(wall.z) + half)
        # The hand's farthest point forward: each hull corner's x is the pose's first row applied to it.
        front = None if hand is None else hand[0][..., 0, 3] + np.max(hand[0][..., 0, :3] @ hand[1].T, axis=-1)
        path = against_wall(stuck_against(grasp_path, wall.x - scene.brush_radius + COMPLIANCE, y, z, front, wall.x),
                            wall.x, y, z, scene.brush_radius)
        touching = wall.x - scene.brush_radius - CONTACT
        squares = painted_squares(path, wall.centres, wall.radius, touching)
        if scene.painted_start:
            squares = squares | np.asarray(scene.painted_start)
        return 100.0 * squares.mean(axis=-1)[..., None]

    def outcome(self, perceived, true, predicted) -> dict:
        return {"final_painted_percent": float(perceived[0]), "true_final_painted_percent": float(true[0]),
                "predicted_final_painted_percent": float(predicted[0])}


def stuck_against(path: np.ndarray, limit: float, y: tuple[float, float], z: tuple[float, float],
                  hand_front: np.ndarray | None = None, plane: float = np.inf) -> np.ndarray:
    """Where the brush gets, if the hand cannot push it deeper than ``limit`` (an x [m]) into the wall, nor go
    through the wall itself.

    The grip gives a little (the brush slides on the wall while the grasp point is within ``COMPLIANCE`` behind
    its surface), but a hand that would push farther, or whose own front (``hand_front`` (..., n_steps), an x [m])
    would pass the wall's ``plane``, is stopped: the arm stays where it was last free until the planned path
    comes back. ``path`` (..., n_steps, 3) [m]; the wall spans ``y`` and ``z`` [m].
    """
    path = np.asarray(path, dtype=float)
    facing = (path[..., 1] >= y[0]) & (path[..., 1] <= y[1]) & (path[..., 2] >= z[0]) & (path[..., 2] <= z[1])
    blocked = path[..., 0] > limit
    if hand_front is not None:
        blocked |= hand_front > plane
    free = ~(facing & blocked)
    free[..., 0] = True  # where the motion starts is where the arm is
    steps = np.arange(path.shape[-2])
    last_free = np.maximum.accumulate(np.where(free, steps, 0), axis=-1)
    return np.take_along_axis(path, last_free[..., None], axis=-2)


class _WallSensor:
    def __init__(self, perception: WallPerception):
        self.perception = perception

    def sense(self, frame) -> np.ndarray:
        """The percentage painted, then each square (1 painted, 0 not), shape (1 + n_squares,)."""
        squares = self.perception.painted_squares(frame)
        return np.concatenate([[100.0 * squares.mean()], squares.astype(float)])
