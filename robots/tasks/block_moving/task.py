"""The DMF paper's task: put the green block on top of the red one.

Scene: a table with a red and a green 5 cm cube (:class:`.scene.BlockScene`). Teacher: a person puts the green
block on the red one from some side (:class:`.teacher.BlockTeacher`); the incorrect ones push the red block away
instead. Features: the paper's 13 (:data:`.features.BLOCK_FEATURES`); a correct selection discards the four that
depend on where the green block starts (x2, y2, x1-x2, y1-y2). The robot starts holding the green block beside
the red one (the side follows the seed), moves its shoulder and elbow, lets go and withdraws; success is the green
block resting on the red one. The kinematic prediction: :mod:`.prediction`; the taught set's figures:
:mod:`.figures`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence

import numpy as np

from cgda.demonstrations import DemonstrationSet
from cgda.errors import SettingsError
from cgda.tasks import Ranking
from robots.kinematic import hand_hull, reach
from robots.perception import Seen
from robots.scenes import FLOOR
from robots.simulation import TIME_STEP
from robots.tasks.base import SimulatedTask
from robots.tasks.block_moving.features import BLOCK_FEATURES, UNITS, block_features
from robots.tasks.block_moving.figures import trajectory_figures
from robots.tasks.block_moving.perception import BlockPerception, BlockSensor, block_seen, tracked_block_features
from robots.tasks.block_moving.prediction import blocks_meeting, hand_clearance
from robots.tasks.block_moving.scene import BlockScene
from robots.tasks.block_moving.teacher import BlockTeacher
from robots.tasks.block_moving.world import BlockPerturbation, BlockWorld, world_scene
from robots.world import Perturbation

LIFT = 0.03  # [m] the held green block starts this far above the table
START_DISTANCE = 0.15  # [m] from the red block, in the table's plane
GREEN_ON_RED_TOLERANCE = 0.02  # [m]
LIFT_OFF = 0.1  # [m] how far the hand rises, having let go, before it withdraws
DRAW_BACK = 0.04  # [m] how far the hand draws back along its axis, having let go, before it rises
START_CLEARANCE = 0.04  # [m] the least gap between the hand's hull and the red block at the start
PUSH_SECONDS = 0.25  # [s] a perturbation's push of the red block, from rest to rest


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
    units = UNITS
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
    perturbation_schema = BlockPerturbation
    world_schema = BlockWorld
    outcome_keys = ("green_on_red_error_m",)
    ranking = Ranking("green_on_red_error_m", "lower")

    def success(self, outcome) -> bool:
        return float(outcome["green_on_red_error_m"]) <= GREEN_ON_RED_TOLERANCE

    def scene(self) -> BlockScene:
        return BlockScene()

    def world_scene(self, world: Mapping | None = None) -> BlockScene:
        """The scene of ``[world]``'s values (:func:`.world.world_scene`), the defaults' for None."""
        return self.scene() if world is None else world_scene(world)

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

    def figures(self, demonstrations: DemonstrationSet, *, incorrect: Sequence[str] = ()) -> dict[str, bytes]:
        """Each block's centroid over the set (:func:`.figures.trajectory_figures`)."""
        return trajectory_figures(demonstrations, incorrect)

    # ------------------------------------------------------------------ sensing

    def perception(self, scene: BlockScene, robot_in_view: bool = False):
        return BlockSensor(BlockPerception(scene.block_size, scene.workspace, robot_in_view=robot_in_view))

    def track(self, sensed, name):
        return tracked_block_features(sensed, name)

    def seen(self, sensed) -> Seen:
        return block_seen(sensed)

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
        """First draw the hand back along its own axis (:data:`DRAW_BACK`: the open fingers come off the block's
        back end they held), then lift it straight up off the blocks (:data:`LIFT_OFF`), then back to the start:
        lifted at once, an open finger would catch the block's edge; going straight back, the hand would sweep
        through the blocks it has just let go of."""
        pose = setup.humanoid.hand_poses(arm)
        joints = np.array(self.evolved_joints)
        try:
            back = reach(setup.humanoid, pose[:3, 3] + DRAW_BACK * pose[:3, 2], arm, joints)
            up = reach(setup.humanoid, setup.humanoid.hand_positions(back) + [0.0, 0.0, LIFT_OFF], back, joints)
        except SettingsError:
            return [setup.arm_withdrawn]
        return [back, up, setup.arm_withdrawn]

    def let_go(self, scene: BlockScene, features: np.ndarray) -> np.ndarray:
        """The green block falls straight down from where the prediction left it: onto the red block's top if
        their footprints overlap, else onto the table if it is over it, else to the floor (it does not tip)."""
        red, green = np.array(features[0:3], dtype=float), np.array(features[3:6], dtype=float)
        size = scene.block_size
        (x0, y0), (depth, width) = scene.table_centre, scene.table_size
        if np.all(np.abs(green[:2] - red[:2]) < size):
            green[2] = red[2] + size
        elif abs(green[0] - x0) <= 0.5 * depth and abs(green[1] - y0) <= 0.5 * width:
            green[2] = scene.rest_height
        else:
            green[2] = FLOOR + 0.5 * size
        return block_features(red, green)

    def kinematic_features(self, scene: BlockScene, grasp_path, hand=None):
        red, green = blocks_meeting(
            grasp_path, scene.red_start, scene.block_size, scene.rest_height, scene.table_top, hand
        )
        return block_features(red, green)

    def outcome(self, perceived, true, predicted) -> dict:
        return self.world_outcome(perceived, true, predicted)

    def world_outcome(self, perceived, true, predicted, world: Mapping | None = None) -> dict:
        """How far the green block's centre is from the top of the red one (one block's side above its centre)."""
        on_top = np.array([0.0, 0.0, self.world_scene(world).block_size])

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
