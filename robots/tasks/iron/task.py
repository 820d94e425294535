"""The lab's ironing task (IROS 2018): iron the whole cloth, pressing as a person does.

Scene: a padded ironing board on the table with a cloth of 3 x 4 cells on it, and a 1.2 kg iron
(:class:`.scene.IronScene`). Teacher: kinesthetic; a person guides the robot's own arm, the iron in its hand, through
a pressed stroke across the cloth (:class:`.teacher.IronTeacher`); the incorrect ones iron the air or half the cloth.
Features: the wrist sensor's wrench (6), the hand's pose from the encoders (7) and the percentage ironed (1), as
the camera sees it (:data:`.features.IRON_FEATURES`): force, kinesthetic and vision. A correct selection discards
what depends on which end of the cloth the person started from: the friction along the stroke and its moment
about the horizontal (Fx, Fy, Tx, Ty: the sensor's axes are turned about the vertical from the table's, so both
Fx and Fy hold the friction).

What irons: a cell is ironed once the board's contact points on the iron press with at least
:data:`.prediction.IRONED_FORCE` in all and the cell's centre is inside their footprint (as the simulator reports
them: the pressed part of the soleplate). The robot starts holding the iron over the cloth's centre, moves the
shoulder's pitch and yaw and the elbow, and withdraws the iron up and to its right; success is the whole cloth
ironed as the camera sees it after the withdrawal. The kinematic prediction's wrench comes from a contact model
identified from the simulator when the task's setup is made (:mod:`.prediction`).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping

import cv2
import numpy as np

from cgda.dtw import dtw_path
from cgda.errors import SettingsError
from cgda.tasks import Ranking
from robots.humanoid import Humanoid
from robots.tasks.base import SimulatedTask
from robots.tasks.iron.features import FORCES, IRON_FEATURES, POSITIONS, UNITS
from robots.tasks.iron.perception import IronSensor, ironed_tracks
from robots.tasks.iron.prediction import (
    FRAME_PERIOD,
    IRONED_FORCE,
    ContactModel,
    contact_forces,
    cover_under,
    hand_over,
    identify,
    pose_matrices,
    predicted_features,
)
from robots.tasks.iron.scene import IronScene
from robots.tasks.iron.teacher import ASIDE, IronTeacher
from robots.tasks.iron.world import IronPerturbation, IronWorld, world_scene
from robots.world import Perturbation
from robots.wrist import POSE_NAMES, RATE_HZ, WRENCH_NAMES, WristSensor, encoder_pose, pose_features, reach_pointing

FOOTPRINT_MARGIN = 0.003  # [m] a cell's centre this near the contacts' footprint is under it
BOX_GRID = 24  # poses per joint, to find the search's box (Iron.search_box)
BOX_PAD = 0.05  # [rad]
BOX_TILT = np.radians(8.0)  # the search's box holds poses that tilt the soleplate at most this much
# Camera frames (40 ms) over which one sample of the wrist sensor (5 Hz, robots.wrist) averages its readings.
SAMPLE_FRAMES = int(round(1.0 / (RATE_HZ * FRAME_PERIOD)))
_IDENTIFIED: dict[tuple, ContactModel] = {}


def _limits() -> dict[str, tuple[float, float]]:
    limits = {name: (-40.0, 40.0) for name in FORCES}
    limits |= {name: (-5.0, 5.0) for name in ("Tx", "Ty", "Tz")}
    limits |= {"X": (0.2, 0.8), "Y": (-0.6, 0.2), "Z": (-0.2, 0.3)}
    limits |= {name: (-1.0, 1.0) for name in ("axis_x", "axis_y", "axis_z")}
    return limits | {"angle": (0.0, 360.0), "ironed": (0.0, 100.0)}


def along_path(values: np.ndarray, goal: np.ndarray) -> float:
    """The mean distance (Euclidean over the columns; for one, the absolute difference) between a run (n, k) and
    the goal (K, k) along their DTW path (:func:`cgda.dtw.dtw_path`, L1)."""
    path, _ = dtw_path(values, goal, metric="l1")
    return float(np.linalg.norm(values[path[:, 0]] - goal[path[:, 1]], axis=1).mean())


def contact_model(humanoid, scene: IronScene, arm_start: np.ndarray, grip_force: float) -> ContactModel:
    """The identified contact model (:func:`.prediction.identify`), once per robot, arm, scene and start."""
    key = (humanoid.name, humanoid.arm, tuple(humanoid.grasp_offset), repr(scene), tuple(np.round(arm_start, 9)))
    if key not in _IDENTIFIED:
        _IDENTIFIED[key] = identify(humanoid, scene, arm_start, grip_force)
    return _IDENTIFIED[key]


def cover_estimate(scene: IronScene, sensed: np.ndarray, model: ContactModel) -> float | None:
    """The board's cover height [m] as the wrist sensor and the encoders tell it, from the frames of a run so far
    (n_frames, R) (frame 0 the start; Fz in column 2, the hand's pose in 6:13); None where nothing told it yet.

    The sensor's samples are read in turn, each the mean of its period's readings (0.2 s, :data:`SAMPLE_FRAMES`
    frames), published at the end of frames :data:`SAMPLE_FRAMES`, 2 :data:`SAMPLE_FRAMES`, ... of the run (its
    period restarts with the run, :meth:`Iron.reset_world`); it pairs with the encoders' poses of its own frames.
    A sample that presses with at least :data:`.prediction.IRONED_FORCE` *measures* the cover: the height under
    which the contact model presses the soleplate, at those poses, with that force (:func:`.prediction.cover_under`:
    a tilted iron's lower end is where it presses). A lighter one bounds it: the cover is at most where the model
    would press that little (a lowered board is not pressed at all, and the estimate comes down to the soleplate's
    lowest corner, not below, as nothing says how far it went); the estimate is the last measurement, lowered by
    every bound since. A sample pairs with its frames, not with the frame the run has reached: the sample a frame
    holds may have been taken up to four frames before, where the soleplate was up to a centimetre higher or lower.
    """
    top = None
    for end in range(SAMPLE_FRAMES, len(sensed), SAMPLE_FRAMES):
        force = float(sensed[end, 2])
        poses = pose_matrices(sensed[end - SAMPLE_FRAMES : end + 1, 6:13])  # the frame before the sample's, too
        if force >= IRONED_FORCE:
            top = cover_under(scene, poses, force, model)
            continue
        bound = cover_under(scene, poses, max(force, 0.0), model)
        if bound < (scene.built_top if top is None else top):
            top = bound
    return top


class Iron(SimulatedTask):
    """The ironing task (see the module's description)."""

    name = "iron"
    feature_names = IRON_FEATURES
    units = UNITS
    irrelevant_features = ("Fx", "Fy", "Tx", "Ty")
    physical_limits = _limits()
    success_criterion = "after the robot withdrew the iron, the camera sees every cell of the cloth ironed"
    held_object = "iron"
    lets_go = False
    evolved_joints = (0, 2, 3)  # the shoulder's pitch and yaw, and the elbow
    # The iron's centre 9.5 cm beyond the grasp point: Talos's closed fingertips reach 5.2 cm past that point, so
    # that they close on the handle 0.8 cm above the iron's top (.scene.HANDLE), 8 cm clear of the soleplate.
    reach = 0.095
    # Kinesthetic teaching: the person guides the robot's own hand, the iron in its fingers (an acting world).
    kinesthetic = True
    truth_columns = tuple(f"true_{name}" for name in IRON_FEATURES)
    perturbation_schema = IronPerturbation
    world_schema = IronWorld
    outcome_keys = ("ironed_percent", "force_error_n", "pose_error_m")
    # After the success rate (the whole cloth ironed), how closely the robot pressed as it was shown: the
    # ironed percentage is 100 for every success, and the force is what the task's demonstrations teach.
    ranking = Ranking("force_error_n", "lower")

    def success(self, outcome) -> bool:
        return float(outcome["ironed_percent"]) >= 100.0

    def scene(self) -> IronScene:
        return IronScene()

    def world_scene(self, world: Mapping | None = None) -> IronScene:
        """The scene of ``[world]``'s values (:func:`.world.world_scene`), the defaults' for None."""
        return self.scene() if world is None else world_scene(world)

    # ------------------------------------------------------------------ the robot's senses

    def _sensor(self, simulation, scene: IronScene) -> WristSensor:
        """The wrist sensor of ``simulation`` (made on first use, biased as identified where the setup was)."""
        readout = scene.readout
        if readout.sensor is None or readout.sensor.simulation is not simulation:
            readout.sensor = WristSensor(simulation)
            if "contact" in scene.derived:
                readout.sensor.bias = scene.derived["contact"].bias.copy()
        return readout.sensor

    def _publish(self, simulation, scene: IronScene) -> None:
        scene.readout.wrench = self._sensor(simulation, scene).wrench()

    def reset_world(self, simulation, scene: IronScene) -> None:
        """The board back where it was built (a perturbation moves it), the cloth unironed, the sensor's sample
        restarted."""
        scene.move_board(simulation, scene.table_top + scene.board_half[2] - float(simulation.position("board")[2]))
        scene.show_ironed(simulation, np.zeros(len(scene.centres), dtype=bool))
        sensor = self._sensor(simulation, scene)
        sensor.set_state({**sensor.state(), "sum": np.zeros(6), "count": np.array([0]), "held": np.zeros(6)})
        self._publish(simulation, scene)

    def show_state(self, simulation, scene: IronScene, state: dict) -> None:
        scene.show_ironed(simulation, state.get("ironed", np.zeros(len(scene.centres), dtype=bool)))
        sensor = self._sensor(simulation, scene)
        if "sum" in state:
            sensor.set_state(state)
        self._publish(simulation, scene)

    def after_step(self, simulation, scene: IronScene, state: dict) -> None:
        """Read the wrist sensor and the encoders; mark the cells the soleplate presses now, and colour them."""
        sensor = self._sensor(simulation, scene)
        sensor.update()
        state.update(sensor.state())
        self._publish(simulation, scene)
        ironed = state.setdefault("ironed", np.zeros(len(scene.centres), dtype=bool))
        contacts = contact_forces(simulation)
        if sum(normal for _, _, normal in contacts) < IRONED_FORCE:
            return
        footprint = cv2.convexHull(np.array([point[:2] for point, _, _ in contacts], dtype=np.float32))
        under = np.array(
            [
                cv2.pointPolygonTest(footprint, (float(c[0]), float(c[1])), True) >= -FOOTPRINT_MARGIN
                for c in scene.centres
            ]
        )
        if np.any(under & ~ironed):
            ironed |= under
            scene.show_ironed(simulation, ironed)

    # ------------------------------------------------------------------ a changing world

    def perturb(self, simulation, scene: IronScene, state, perturbation: Perturbation) -> dict:
        """Someone raises the board (with the cloth on it) by ``board_rise`` [m], or lowers it where negative."""
        dz = float(perturbation.settings["board_rise"])
        before = float(simulation.position("board")[2])
        scene.move_board(simulation, dz)
        return {"kind": "raise" if dz > 0 else "lower", "body": "board", "board_rise_m": dz, "board_z_before": before}

    def rebased(self, scene: IronScene, sensed, perceived) -> IronScene:
        """The board's cover where the arm felt it (:func:`cover_estimate`), as built if it never told."""
        if "contact" not in scene.derived:
            return scene
        top = cover_estimate(scene, np.asarray(sensed, dtype=float), scene.derived["contact"])
        return scene if top is None else dataclasses.replace(scene, board_shift=float(top - scene.built_top))

    # ------------------------------------------------------------------ teaching

    def motions(self, scene: IronScene, rngs, wrong, rng):
        """The person's strokes; the incorrect ones alternate between ironing the air and half the cloth (which
        comes first follows the seed). The arm's joint path is solved on the robot that is taught (:meth:`show`)."""
        kinds = ["air", "half"] if rng.random() < 0.5 else ["half", "air"]
        order = {k: kinds[i % 2] for i, k in enumerate(sorted(wrong))}
        return [IronTeacher(scene).demonstrate(r, kind=order.get(k, "correct")) for k, r in enumerate(rngs)]

    def show(self, simulation, scene: IronScene, motion, step: int) -> None:
        """The person guides the arm: at the start they hand the robot the iron over the cloth (its fingers close
        on the handle, :func:`.prediction.hand_over`), it rests and tares its wrist sensor; then its motors follow the joint angles that put its hand where the person's is."""
        if step == 0:
            humanoid = simulation.humanoid
            start = self.start_pose(humanoid, scene)
            scene.derived["arm_path"] = IronTeacher(scene).arm_path(humanoid, motion.paths["iron"], start)
            simulation.open_hand()
            simulation.set_arm(scene.derived["arm_path"][0])
            hand_over(simulation, humanoid.hand_positions(scene.derived["arm_path"][0]), self.grip_force)
            self._sensor(simulation, scene).tare()
            self._publish(simulation, scene)
            return
        arm = scene.derived["arm_path"]
        simulation.command_arm(arm[step], (arm[step] - arm[step - 1]) / (motion.times[step] - motion.times[step - 1]))

    # ------------------------------------------------------------------ sensing

    def perception(self, scene: IronScene, robot_in_view: bool = False):
        return IronSensor(scene)

    def track(self, sensed, name):
        return ironed_tracks(sensed)

    def truth(self, simulation, scene: IronScene, state) -> np.ndarray:
        """The board's contact forces on the iron as a wrench about the wrist sensor in its frame, the hand's pose
        from PyBullet's link state and the cells ironed."""
        sensor = self._sensor(simulation, scene).pose()
        force, moment = np.zeros(3), np.zeros(3)
        for point, push, _ in contact_forces(simulation):
            force += push
            moment += np.cross(point - sensor[:3, 3], push)
        rotation = sensor[:3, :3]
        ironed = state.get("ironed", np.zeros(len(scene.centres), dtype=bool))
        return np.concatenate(
            [rotation.T @ force, rotation.T @ moment, pose_features(simulation.hand_pose()), [100.0 * ironed.mean()]]
        )

    def true_features(self, truth):
        return np.asarray(truth, dtype=float)

    # ------------------------------------------------------------------ the robot

    def start_pose(self, humanoid, scene: IronScene) -> np.ndarray:
        """The arm (n_arm,) [rad] holding the iron level over the cloth's centre (:meth:`.scene.IronScene.start_pose`)."""
        return scene.start_pose(humanoid)

    def start_features(self, *, robot: str | None = None, world: Mapping | None = None) -> dict[str, float]:
        """The features where every motion starts (:meth:`start_pose`): the wrench zero (the sensor is tared
        there), the hand's pose from the encoders, nothing ironed."""
        scene = self.world_scene(world)
        humanoid = Humanoid(robot or self.default_robot, posture=scene.posture, reach=self.reach)
        pose = pose_features(encoder_pose(humanoid, self.start_pose(humanoid, scene)))
        return {**dict.fromkeys(WRENCH_NAMES, 0.0), **dict(zip(POSE_NAMES, map(float, pose))), "ironed": 0.0}

    def start(self, humanoid, scene: IronScene, seed: int):
        """Over the cloth's centre (the same for every seed); the contact model is identified from there."""
        arm = self.start_pose(humanoid, scene)
        scene.derived["contact"] = contact_model(humanoid, scene, arm, self.grip_force)
        up = reach_pointing(humanoid, scene.hover + [0.0, 0.0, ASIDE[2]], arm, np.arange(humanoid.n_joints))
        aside = reach_pointing(humanoid, scene.hover + ASIDE, up, np.arange(humanoid.n_joints))
        return arm, humanoid.hand_positions(arm), aside

    def search_box(self, humanoid, scene: IronScene, arm_start, evolved, lower, upper):
        """The joints' box that holds every pose (on a grid of :data:`BOX_GRID` per joint) in which the iron's
        centre is over the cloth, between 3 cm into the cover and 3 cm over the start, the soleplate tilted at most
        :data:`BOX_TILT`, widened by :data:`BOX_PAD`."""
        axes = [np.linspace(low, high, BOX_GRID) for low, high in zip(lower, upper)]
        poses = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, len(evolved))
        arm = np.tile(arm_start, (len(poses), 1))
        arm[:, evolved] = poses
        hands = humanoid.hand_poses(arm)
        iron = hands[:, :3, 3]
        half = 0.5 * np.array(scene.cells) * scene.cell
        over = np.all(np.abs(iron[:, :2] - scene.board_centre) <= half, axis=1)
        low = scene.board_top + scene.iron_half[2] - 0.03
        level = np.arccos(
            np.clip(humanoid.hand_poses(arm)[:, 2, 2] * np.sign(humanoid.hand_poses(arm_start)[2, 2]), -1.0, 1.0)
        )
        on = over & (iron[:, 2] >= low) & (iron[:, 2] <= scene.hover[2] + 0.03) & (level <= BOX_TILT)
        return (np.maximum(lower, poses[on].min(axis=0) - BOX_PAD), np.minimum(upper, poses[on].max(axis=0) + BOX_PAD))

    def withdrawal(self, setup, arm: np.ndarray) -> list[np.ndarray]:
        """Lift the iron straight up off the cloth, then aside (to the start's withdrawn pose), as the teacher leaves it."""
        humanoid = setup.humanoid
        up = reach_pointing(
            humanoid, humanoid.hand_positions(arm) + [0.0, 0.0, ASIDE[2]], arm, np.arange(humanoid.n_joints)
        )
        return [up, setup.arm_withdrawn]

    def kinematic_features(self, scene: IronScene, grasp_path, hand=None):
        if hand is None or "contact" not in scene.derived:
            raise SettingsError("the iron task predicts from the robot's hand poses, on a scene set up for it")
        return predicted_features(scene, hand[0], scene.derived["contact"])

    def motion_outcome(self, feature_names, goal_names, goal_values, perceived, true, predicted) -> dict:
        """The force and the hand's path against the goal along the DTW path (:func:`along_path`) as the wrist
        sensor and the encoders sensed them (``force_error_n``, ``pose_error_m``), as the simulator's contacts
        and link states have them (``true_...``) and as the search predicted them (``predicted_...``), over the
        goal's forces and positions (None where the selection kept none); the force profiles (each (n_steps,
        3) [N], the goal's (K, kept)) and their mean gaps."""
        names, goal_names = list(feature_names), list(goal_names)
        runs = {"": perceived, "true_": true, "predicted_": predicted}
        out: dict = {}
        for group, key in ((FORCES, "force_error_n"), (POSITIONS, "pose_error_m")):
            kept = [name for name in group if name in goal_names]
            goal = np.asarray(goal_values)[:, [goal_names.index(name) for name in kept]]
            for prefix, run in runs.items():
                values = np.asarray(run)[:, [names.index(name) for name in kept]]
                out[prefix + key] = along_path(values, goal) if kept else None
        forces = [names.index(name) for name in FORCES]
        sensed, simulated, model = (np.asarray(run)[:, forces] for run in (perceived, true, predicted))
        out["force_profiles_n"] = {
            "features": list(FORCES),
            "goal_features": [name for name in FORCES if name in goal_names],
            "goal": np.round(
                np.asarray(goal_values)[:, [goal_names.index(n) for n in FORCES if n in goal_names]], 3
            ).tolist(),
            "predicted": np.round(model, 3).tolist(),
            "simulated": np.round(simulated, 3).tolist(),
            "sensed": np.round(sensed, 3).tolist(),
        }
        gap = lambda a, b: float(np.linalg.norm(a - b, axis=1).mean())  # noqa: E731
        out["force_gaps_n"] = {
            "predicted_vs_simulated": gap(model, simulated),
            "simulated_vs_sensed": gap(simulated, sensed),
            "predicted_vs_sensed": gap(model, sensed),
        }
        return out

    def outcome(self, perceived, true, predicted) -> dict:
        return {
            "ironed_percent": float(perceived[-1]),
            "true_ironed_percent": float(true[-1]),
            "predicted_ironed_percent": float(predicted[-1]),
        }
