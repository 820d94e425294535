"""The ironing task's kinematic prediction: the wrist's wrench, the hand's pose and the cloth ironed, from the hand's
path, through a contact model of the soleplate on the padded board identified from the simulator itself.

The contact model (:class:`ContactModel`): the board's cover pushes back on the soleplate with a normal force
``stiffness`` x the mean penetration of the soleplate's four corners below the cover where the hand would put
them (the cover's softness, the arm's and the grip's compliance in series, as one spring), and friction
``friction`` x that normal force against the soleplate's motion along the cover. Its parameters, and the sensor's
bias, are *identified* when the task's world is built (:func:`identify`): the arm presses the iron, level, at a
few depths in PyBullet and slides it once, and the least-squares fits of what the contacts report are the
model's (the damping from the presses' transients, as the arm goes from one depth to the next). They are cached
per robot and scene (:data:`_IDENTIFIED`), as the hand's collision hull is.

The wrench predicted is what the tared wrist sensor would read (:mod:`robots.wrist`): the contact force and its
moment about the sensor, in the sensor's frame, and the change in the iron's weight as the sensor turns away
from the pose it was tared in. A cell is ironed at a step where the normal force is at least
:data:`IRONED_FORCE` and the cell's centre is under the soleplate where it presses into the cover.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from cgda.errors import SettingsError
from robots.humanoid import Humanoid
from robots.simulation import GRAVITY, TIME_STEP, Grasp, Simulation, pybullet
from robots.tasks.iron.scene import IronScene
from robots.wrist import WristSensor, pose_features, reach_pointing

IRONED_FORCE = 5.0  # [N] the least pressing force that irons the cloth under the soleplate
# The prediction counts a cell ironed only where its centre is this far inside the soleplate's edges and the press
# this much above IRONED_FORCE: the simulated arm strays from the plan by millimetres and its force by a newton or
# two (measured), so a pass planned at the very edge of a cell irons it in the prediction and misses it in the world.
MARGIN = (0.01, 2.0)  # [m], [N]
DEPTHS = (0.005, 0.01, 0.015, 0.02, 0.025)  # [m] the identification's presses
PRESS_SECONDS = 0.5  # [s] each press settles for this long; the last half is read
SLIDE = (0.015, 0.08, 1.6)  # the identification's slide: depth [m], length along y [m], duration [s]
SLIP_SPEED = 0.005  # [m/s] below this the soleplate is taken to stick (friction unknown, taken as none)
FRAME_PERIOD = 0.04  # [s] between two samples of a path


@dataclass(frozen=True)
class ContactModel:
    """The soleplate on the board's cover, as identified (:func:`identify`).

    Attributes
    ----------
    stiffness : float
        [N/m] normal force per metre of the soleplate corners' mean penetration.
    friction : float
        [-] friction force over normal force while sliding.
    stiffness_residual_n : float
        [N] the RMS residual of the normal-force fit over the presses.
    presses : tuple of (float, float)
        (depth [m], normal force [N]) of each press.
    bias : array, shape (6,)
        The wrist sensor's reading at rest in the start pose, holding the iron (its tare).
    sensor_in_grasp : array, shape (4, 4)
        The sensor's frame in the grasp frame.
    iron_in_grasp : array, shape (4, 4)
        The iron's frame in the grasp frame (as it was taken, square to the board).
    damping : float
        [N s/m] normal force per metre per second of the corners' mean penetration rate, beyond the spring's
        (the cover's damping): a soleplate going down into the cover at 0.1 m/s reads some 8 N more than at rest
        at the same depth. The online re-basing needs it (:func:`cover_under`): a sample read while the iron went
        down would put the cover a centimetre too high. The search's prediction leaves it out
        (:func:`predicted_features`): with it, the taught searches of seeds 0 and 1 found no motion that irons the
        whole cloth (docs/results/iron.md).
    """

    stiffness: float
    friction: float
    stiffness_residual_n: float
    presses: tuple
    bias: np.ndarray
    sensor_in_grasp: np.ndarray
    iron_in_grasp: np.ndarray
    damping: float = 0.0

    def describe(self) -> dict:
        """JSON-ready."""
        return {
            "stiffness_n_per_m": self.stiffness,
            "damping_n_s_per_m": self.damping,
            "friction": self.friction,
            "stiffness_residual_n": self.stiffness_residual_n,
            "presses": [list(p) for p in self.presses],
        }


def contact_forces(simulation: Simulation, iron: str = "iron", board: str = "board") -> list[tuple]:
    """The board's contact points on the iron after the last step: (point on the iron (3,) [m], force on the
    iron (3,) [N], normal force [N]) each."""
    points = pybullet.getContactPoints(
        bodyA=simulation.bodies[iron], bodyB=simulation.bodies[board], physicsClientId=simulation.client
    )
    out = []
    for c in points:
        force = c[9] * np.array(c[7]) + c[10] * np.array(c[11]) + c[12] * np.array(c[13])
        out.append((np.array(c[5]), force, float(c[9])))
    return out


def _settle(simulation: Simulation, sensor: WristSensor, steps: int, scene: IronScene, record: list) -> list:
    """Step ``steps`` times; the normal forces of the last half (settled). Every step's (the soleplate corners'
    mean clipped penetration [m], the contacts' normal force [N]) goes into ``record``."""
    normals = []
    for k in range(steps):
        simulation.step()
        sensor.update()
        normal = sum(n for _, _, n in contact_forces(simulation))
        corners = soleplate_corners(scene, simulation.pose("iron"))[:, 2]
        record.append((float(np.clip(scene.board_top - corners, 0.0, None).mean()), normal))
        if k >= steps // 2:
            normals.append(normal)
    return normals


def _damping(record: list, stiffness: float) -> float:
    """The damping [N s/m] that explains, by least squares through the origin, what the steps of ``record`` ((mean
    penetration [m], normal force [N]) each, a physics step apart) pressed beyond the spring, from the
    penetration's rate (central differences), over the steps in contact."""
    depth, normal = np.array(record).T
    rate = np.gradient(depth, TIME_STEP)
    touching = (depth > 0.0) & (normal > 0.0)
    residual = normal[touching] - stiffness * depth[touching]
    rate = rate[touching]
    return float(rate @ residual / (rate @ rate)) if rate @ rate > 0.0 else 0.0


def _slide_ratio(simulation: Simulation, sensor: WristSensor, humanoid: Humanoid, scene: IronScene, q: np.ndarray):
    """Slide the pressed iron along y; the ratio of the contacts' tangential to normal force while it moves."""
    depth, length, seconds = SLIDE
    start = scene.hover - [0.0, 0.5 * length, 0.03 + depth]
    q = reach_pointing(humanoid, start, q, np.arange(humanoid.n_joints))
    simulation.command_arm(q)
    _settle(simulation, sensor, int(round(PRESS_SECONDS / TIME_STEP)), scene, [])
    steps = int(round(seconds / TIME_STEP))
    ratios = []
    for k in range(1, steps + 1):
        s = k / steps
        target = start + [0.0, length * s, 0.0]
        q = reach_pointing(humanoid, target, q, np.arange(humanoid.n_joints), iterations=5)
        simulation.command_arm(q)
        simulation.step()
        sensor.update()
        contacts = contact_forces(simulation)
        normal = sum(n for _, _, n in contacts)
        if 0.25 < s < 0.75 and normal > 1.0:
            total = np.sum([force for _, force, _ in contacts], axis=0)
            ratios.append(float(np.hypot(total[0], total[1]) / normal))
    return float(np.median(ratios))


def hand_over(simulation: Simulation, position: np.ndarray, grip_force: float) -> Grasp:
    """A person holds the iron level and square to the board, its centre at ``position`` (3,) [m] (where the
    robot's grasp point is), while the robot's fingers close on its handle (:meth:`Simulation.hold`, at most
    ``grip_force`` [N]), then lets go of it.

    Raises
    ------
    SettingsError
        If the fingers did not take it (closed beside the handle).
    """
    pose = np.eye(4)
    pose[:3, 3] = position
    simulation.set_pose("iron", pose)
    simulation.carry("iron", position)
    grasp = simulation.hold("iron", force=grip_force)
    simulation.put_down("iron")
    if not grasp.held:
        raise SettingsError(f"the {simulation.humanoid.name} fingers closed beside the iron's handle")
    return grasp


def identify(humanoid: Humanoid, scene: IronScene, arm_start: np.ndarray, grip_force: float) -> ContactModel:
    """Identify the contact model in PyBullet (an acting world: the robot's fingers hold the iron by its handle):
    take the iron at ``arm_start`` (n_joints,) [rad] over the cloth, tare the wrist sensor, press the iron,
    level, at each of :data:`DEPTHS` below the cover and read the contacts' normal force; fit the stiffness
    through the origin; slide it once for the friction.

    Raises
    ------
    SettingsError
        If the fingers did not take the iron, or it slid in them or fell (too heavy for the grip).
    """
    with Simulation(humanoid, renderer="tiny", acting=True) as simulation:
        scene.build(simulation)
        simulation.set_arm(arm_start)
        taken = hand_over(simulation, humanoid.hand_positions(arm_start), grip_force)
        grasp = simulation.hand_pose()
        iron_in_grasp = np.linalg.inv(grasp) @ simulation.pose("iron")
        sensor = WristSensor(simulation)
        sensor_in_grasp = np.linalg.inv(grasp) @ sensor.pose()
        sensor.tare()
        presses: list[tuple[float, float]] = []
        record: list[tuple[float, float]] = []
        q = arm_start
        for depth in DEPTHS:
            target = scene.hover - [0.0, 0.0, 0.03 + depth]
            q = reach_pointing(humanoid, target, q, np.arange(humanoid.n_joints))
            simulation.command_arm(q)
            settled = _settle(simulation, sensor, int(round(PRESS_SECONDS / TIME_STEP)), scene, record)
            presses.append((depth, float(np.mean(settled))))
        friction = _slide_ratio(simulation, sensor, humanoid, scene, q)
    if taken.slipped_s is not None or taken.dropped_s is not None:
        raise SettingsError(
            f"the {humanoid.name} grip (at most {taken.limit_n:.1f} N) does not hold a {scene.iron_mass:g} kg iron"
            f" pressed on the board (it {'fell' if taken.dropped_s is not None else 'slipped'} at {taken.slipped_s} s)"
        )
    depths, forces = np.array(presses).T
    stiffness = float(depths @ forces / (depths @ depths))
    residual = float(np.sqrt(np.mean((forces - stiffness * depths) ** 2)))
    return ContactModel(
        stiffness,
        friction,
        residual,
        tuple(presses),
        sensor.bias,
        sensor_in_grasp,
        iron_in_grasp,
        _damping(record, stiffness),
    )


def soleplate_corners(scene: IronScene, iron_poses: np.ndarray) -> np.ndarray:
    """The soleplate's corners (..., 4, 3) [m] for iron poses (..., 4, 4)."""
    hx, hy, hz = scene.iron_half
    local = np.array([[-hx, -hy, -hz, 1.0], [hx, -hy, -hz, 1.0], [hx, hy, -hz, 1.0], [-hx, hy, -hz, 1.0]])
    return np.einsum("...ij,kj->...ki", iron_poses, local)[..., :3]


def pose_matrices(features: np.ndarray) -> np.ndarray:
    """Pose features (..., 7) (X Y Z [m], axis, angle [deg], :func:`robots.wrist.pose_features`) -> poses (..., 4, 4)."""
    features = np.asarray(features, dtype=float)
    flat = features.reshape(-1, 7)
    poses = np.tile(np.eye(4), (len(flat), 1, 1))
    poses[:, :3, :3] = Rotation.from_rotvec(flat[:, 3:6] * np.radians(flat[:, 6:7])).as_matrix()
    poses[:, :3, 3] = flat[:, :3]
    return poses.reshape(features.shape[:-1] + (4, 4))


def cover_under(scene: IronScene, grasp_poses: np.ndarray, normal: float, model: ContactModel) -> float:
    """The cover's height [m] under which the contact model presses the soleplate with ``normal`` [N] on average over
    the frames of one sample of the wrist sensor: grasp poses (n + 1, 4, 4), a frame (40 ms) apart, the first the
    frame before the sample's.

    At each of the sample's frames each corner of the soleplate below the cover presses with the stiffness times
    its depth and the damping times the rate it goes down (the frames' differences), never pulling (as
    PyBullet's contacts); their mean over the corners and frames is ``normal`` at the height found. A tilted
    soleplate presses with its lowest corners only: its centre's height plus the force over the stiffness would
    put the cover too high by up to half the tilt's drop; and a sample taken as the iron went down reads the
    damping's force too, which the spring alone would take for a centimetre's more depth."""
    corners = soleplate_corners(scene, grasp_poses @ model.iron_in_grasp)[..., 2]  # (n + 1, 4)
    heights, sinking = corners[1:], -np.diff(corners, axis=0) / FRAME_PERIOD  # (n, 4) [m], [m/s]
    depth = normal / model.stiffness
    low = float(heights.min())
    high = float(heights.max()) + depth + model.damping * float(np.abs(sinking).max()) / model.stiffness
    for _ in range(40):  # the mean force grows with the height: bisect it
        top = 0.5 * (low + high)
        below = heights < top
        push = np.where(below, model.stiffness * (top - heights) + model.damping * sinking, 0.0)
        low, high = (top, high) if np.clip(push, 0.0, None).mean() < normal else (low, top)
    return 0.5 * (low + high)


def predicted_features(scene: IronScene, grasp_poses: np.ndarray, model: ContactModel) -> np.ndarray:
    """Grasp-frame poses (..., n_steps, 4, 4), a sample every 40 ms -> the features (..., n_steps, 14): the wrench
    the wrist sensor would read, the hand's pose and the percentage ironed (see the module's description)."""
    iron = grasp_poses @ model.iron_in_grasp
    sensor = grasp_poses @ model.sensor_in_grasp
    corners = soleplate_corners(scene, iron)  # (..., n, 4, 3)
    penetration = np.clip(scene.board_top - corners[..., 2], 0.0, None)
    normal = model.stiffness * penetration.mean(axis=-1)  # (..., n)
    weights = penetration / np.maximum(penetration.sum(axis=-1, keepdims=True), 1e-12)
    at = np.einsum("...k,...ki->...i", weights, corners)  # the pressure's centre (..., n, 3)
    velocity = np.gradient(iron[..., :3, 3], FRAME_PERIOD, axis=-2) if iron.shape[-3] > 1 else 0.0 * iron[..., :3, 3]
    velocity[..., 2] = 0.0
    speed = np.linalg.norm(velocity, axis=-1, keepdims=True)
    sliding = velocity / np.maximum(speed, SLIP_SPEED)
    force = normal[..., None] * (np.array([0.0, 0.0, 1.0]) - model.friction * sliding)
    # The iron's weight as the turned sensor sees it, less what it saw when tared (the start's).
    weight = np.array([0.0, 0.0, -scene.iron_mass * GRAVITY])
    start_sensor = grasp_poses[..., :1, :, :] @ model.sensor_in_grasp
    rotation = sensor[..., :3, :3]
    moment = np.cross(at - sensor[..., :3, 3], force) + np.cross(iron[..., :3, 3] - sensor[..., :3, 3], weight)
    start_moment = np.cross(iron[..., :1, :3, 3] - start_sensor[..., :3, 3], weight)
    wrench_force = np.einsum("...ji,...j->...i", rotation, force + weight) - np.einsum(
        "...ji,j->...i", start_sensor[..., :3, :3], weight
    )
    wrench_moment = np.einsum("...ji,...j->...i", rotation, moment) - np.einsum(
        "...ji,...j->...i", start_sensor[..., :3, :3], start_moment
    )
    return np.concatenate(
        [
            wrench_force,
            wrench_moment,
            pose_features(grasp_poses),
            ironed_percent(scene, iron, normal, penetration)[..., None],
        ],
        axis=-1,
    )


def ironed_percent(scene: IronScene, iron_poses: np.ndarray, normal: np.ndarray, penetration: np.ndarray) -> np.ndarray:
    """The percentage ironed (..., n_steps) [%] for iron poses (..., n_steps, 4, 4) pressing with ``normal``
    (..., n_steps) [N], the soleplate's corners (:func:`soleplate_corners`) ``penetration`` (..., n_steps, 4) [m]
    into the cover: a cell is ironed from the first step its centre is inside the footprint the simulator's contacts
    make, pressed with at least :data:`IRONED_FORCE` (both with :data:`MARGIN` to spare).

    PyBullet's contacts of a box on a box are the corners that went into it: their hull is the footprint
    (:meth:`robots.tasks.iron.task.Iron.after_step`). All four: the soleplate; three (the iron tilted, one corner
    up): the triangle of the three, without the half beyond the diagonal of the raised corner's neighbours, though
    part of that half is under the cover too; one or two: a point or an edge, under which no cell's centre is by a
    margin."""
    hx, hy, _ = scene.iron_half
    centres = scene.centres  # (c, 3)
    # Each cell centre in the iron's frame: under the soleplate where its x and y are inside it.
    rotation, origin = iron_poses[..., None, :3, :3], iron_poses[..., None, :3, 3]
    local = np.einsum("...ji,...j->...i", rotation, centres + [0.0, 0.0, scene.board_shift] - origin)  # (..., n, c, 3)
    inside = (np.abs(local[..., 0]) <= hx - MARGIN[0]) & (np.abs(local[..., 1]) <= hy - MARGIN[0])
    pressing = penetration > 0.0  # (..., n, 4)
    count = pressing.sum(axis=-1)[..., None]  # (..., n, 1)
    # With one corner up, how far inside the diagonal between its two neighbours the centre is (towards the
    # opposite corner): the corners (-hx, -hy), (hx, -hy), (hx, hy), (-hx, hy) (soleplate_corners'), so corner m's
    # neighbours' diagonal has the normal (sx hy, sy hx) / |.| towards the opposite corner, m's signs (sx, sy).
    signs = np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    up = np.argmin(penetration, axis=-1)[..., None]  # (..., n, 1)
    towards = -signs[up] * [hy, hx] / np.hypot(hx, hy)  # (..., n, 1, 2)
    beyond = (local[..., :2] * towards).sum(axis=-1)  # (..., n, c): from the diagonal (through the soleplate's centre)
    under = inside & ((count == 4) | ((count == 3) & (beyond >= MARGIN[0])))
    pressed = under & (normal[..., None] >= IRONED_FORCE + MARGIN[1])
    return 100.0 * np.logical_or.accumulate(pressed, axis=-2).mean(axis=-1)
