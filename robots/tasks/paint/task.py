"""CGDA's paint task: paint the whole wall with a brush.

Scene: a 4 x 4 wall of squares on a board that extends 40 cm beyond them, and a brush (:class:`.scene.PaintScene`).
Teacher: a person sweeps the brush over every square (:class:`.teacher.PaintTeacher`); the incorrect ones stop half
way. One feature, the percentage painted (nothing for a selection to discard). The robot starts with the brush
touching the wall's centre, moves the shoulder's roll and yaw and the elbow (three joints, as the lab evolved on
TEO), and withdraws its arm, brush in hand; success is the whole wall painted as the camera sees it.

What paints: a square is painted once the brush *touches the wall* (a contact of the brush with a square, in
the simulator) with its centre within the wall's paint radius of the square's centre. The brush is held in a
compliant grip (:attr:`Paint.grip_force`, 4 N: it gives like spring-loaded bristles, so pressing it on the wall
never loads the wrist beyond its effort limit). The kinematic prediction (:func:`.prediction.predicted_painted`)
has the arm follow the plan no faster than its motors (the controller sends them the same speed-limited
commands), the brush stopped by the wall and the hand stopped where its own front would meet it, and paints only
where the hand presses the brush into the wall.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import numpy as np

from cgda.errors import SettingsError
from cgda.tasks import Ranking
from robots.kinematic import reach
from robots.perception import Seen, hold_last_seen
from robots.tasks.base import SimulatedTask
from robots.tasks.paint.features import PAINT_FEATURES, UNITS
from robots.tasks.paint.perception import WallPerception, WallSensor, wall_seen
from robots.tasks.paint.prediction import in_front, predicted_painted
from robots.tasks.paint.scene import TALOS_WALL, PaintScene
from robots.tasks.paint.teacher import PaintTeacher
from robots.tasks.paint.world import PaintPerturbation, paint_world, world_scene
from robots.world import Perturbation

BACK_OFF = 0.10  # [m] off the wall, before the arm withdraws
CONTACT = 0.005  # [m] a brush nearer a square than this touches it (its bristles)
BOX_GRID = 40  # poses per joint, to find the search's box (Paint.search_box)
BOX_DEPTH = 0.03  # [m]
BOX_PAD = 0.05  # [rad]
REACH = 0.10  # [m] the brush's head beyond the grasp point (Paint.reach)
SCENE = PaintScene(wall=TALOS_WALL.scaled(1.0, (-REACH, 0.0, 0.0)))


class Paint(SimulatedTask):
    """The paint task (see the module's description)."""

    name = "paint"
    feature_names = PAINT_FEATURES
    units = UNITS
    irrelevant_features = ()
    physical_limits = {"painted": (0.0, 100.0)}
    success_criterion = "after the robot withdrew its arm, the camera sees every square of the wall painted"
    held_object = "brush"
    lets_go = False
    evolved_joints = (1, 2, 3)  # the shoulder's roll and yaw, and the elbow
    # The brush's head is on a handle, 10 cm beyond the grasp point, so that the fingers stay off the wall; the
    # wall is as much nearer than the lab's (TALOS_WALL), which leaves the hand where it was.
    reach = REACH
    # A compliant grip: the brush gives (it slides in the hand, and comes back) beyond 4 N, as spring-loaded
    # bristles would; pressed on the wall, 17 cm from the wrist, it loads the wrist with at most ~0.7 N m, under
    # its 3 N m (with 10 N the wrist yielded); 4 N still carries the 0.05 kg brush's weight and the arm's swings.
    grip_force = 4.0
    truth_columns = ("brush_x", "brush_y", "brush_z", "painted")
    perturbation_schema = PaintPerturbation
    world_schema = paint_world(SCENE)
    outcome_keys = ("final_painted_percent",)
    ranking = Ranking("final_painted_percent", "higher")

    def success(self, outcome) -> bool:
        return float(outcome["final_painted_percent"]) >= 100.0

    def scene(self) -> PaintScene:
        return PaintScene(wall=TALOS_WALL.scaled(1.0, (-self.reach, 0.0, 0.0)))

    def world_scene(self, world: Mapping | None = None) -> PaintScene:
        """The scene with the board where ``[world]``'s values put it (:func:`.world.world_scene`)."""
        if world is None:
            return self.scene()
        assert self.world_schema is not None
        return world_scene(self.scene(), self.world_schema, world)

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
        return {
            "kind": "wipe",
            "squares": wiped.tolist(),
            "asked": int(perturbation.settings["squares"]),
            "painted_before_percent": float(before),
            "painted_after_percent": float(100.0 * painted.mean()),
        }

    def rebased(self, scene: PaintScene, sensed, perceived) -> PaintScene:
        """The squares the camera sees painted now count as painted from the start."""
        squares = sensed[-1, 1 : 1 + len(scene.wall.centres)]  # each square's look (WallSensor.sense)
        return dataclasses.replace(scene, painted_start=tuple(bool(v) for v in squares > 0.5))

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

    def perception(self, scene: PaintScene, robot_in_view: bool = False):  # the wall's votes ignore the arm already
        return WallSensor(WallPerception(scene.wall))

    def track(self, sensed, name):
        return hold_last_seen(np.asarray(sensed)[:, :1], name)

    def seen(self, sensed) -> Seen:
        return wall_seen(sensed)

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

    def search_box(self, humanoid, scene: PaintScene, arm_start, evolved, lower, upper):
        """The joints' box that holds every pose (on a grid of :data:`BOX_GRID` per joint) in which the brush
        faces a square, on the wall or pressed up to :data:`BOX_DEPTH` into it, widened by :data:`BOX_PAD`:
        within the span around the start, only about 7 % of the poses put the brush on the squares, the rest
        are off the wall or push the hand into it."""
        axes = [np.linspace(low, high, BOX_GRID) for low, high in zip(lower, upper)]
        poses = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(evolved))
        arm = np.tile(arm_start, (len(poses), 1))
        arm[:, evolved] = poses
        brush = humanoid.hand_positions(arm)
        surface = scene.wall.x - scene.brush_radius
        on = in_front(brush, *scene.wall.spans()) & (brush[:, 0] >= surface) & (brush[:, 0] <= surface + BOX_DEPTH)
        return (np.maximum(lower, poses[on].min(axis=0) - BOX_PAD), np.minimum(upper, poses[on].max(axis=0) + BOX_PAD))

    def withdrawal(self, setup, arm: np.ndarray) -> list[np.ndarray]:
        """First back off the wall (the brush :data:`BACK_OFF` in front of it, as a painter lifts the brush; as far
        as the shoulder and elbow reach, else the whole arm), then down: straight down from the wall, the hand
        would sweep the board."""
        grasp = setup.humanoid.hand_positions(arm)
        for distance in (BACK_OFF, 0.5 * BACK_OFF):
            for joints in (np.arange(4), np.arange(len(arm))):
                try:
                    return [reach(setup.humanoid, grasp - [distance, 0.0, 0.0], arm, joints), setup.arm_withdrawn]
                except SettingsError:
                    continue
        return [setup.arm_withdrawn]

    def held_pose(self, held_start, hand):
        """The brush is handed over turned as the hand is: its handle (:data:`.scene.BRUSH_HANDLE`) between the
        fingers."""
        pose = np.array(hand, dtype=float)
        pose[:3, 3] = held_start
        return pose

    def kinematic_features(self, scene: PaintScene, grasp_path, hand=None):
        return predicted_painted(scene, grasp_path, hand)

    def outcome(self, perceived, true, predicted) -> dict:
        return {
            "final_painted_percent": float(perceived[0]),
            "true_final_painted_percent": float(true[0]),
            "predicted_final_painted_percent": float(predicted[0]),
        }
