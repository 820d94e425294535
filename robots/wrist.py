"""The arm's own senses: the wrist's force/torque sensor and the hand's pose from the joint encoders.

The lab's TEO carries a JR3 six-axis force/torque sensor between its right wrist and its hand, and records the
hand's pose from its arm's encoders (X Y Z [m] and the axis-angle of the hand, as ``teo/rightArm`` holds it).
Here:

- **The wrist sensor** is PyBullet's joint force/torque sensor (``enableJointForceTorqueSensor``) on the fixed
  joint that holds the hand's sensor link (Talos: ``wrist_right_ft_joint``, the joint of its own wrist F/T
  sensor; a robot without one: the arm's last joint). It is read after every physics step; a sample is the mean
  of the readings of its period (:data:`WristSensor.rate_hz`, about 5 Hz as the lab's recordings), held until the
  next one, as the JR3's driver low-pass filters and the lab logged it. It is *tared* at the start (the held
  tool's weight at rest reads zero, as a JR3 driver biases it), and it reads, in its own frame, the load the hand
  side puts on it: the opposite of the reaction PyBullet gives (what the arm's side exerts on the hand's), so that
  a tool pressed down on a surface, the sensor's z up, reads a positive Fz.
- **The hand's pose** comes from the arm's simulated joint encoders (PyBullet's joint states) through the
  Pinocchio model (:meth:`robots.humanoid.Humanoid.frame_pose`): the grasp point's position and the hand's
  orientation as an axis (unit, 3) and an angle [deg] (:func:`axis_angle`).

The sensor's state between samples is a few arrays (:meth:`WristSensor.state`), so that a task can keep it in its
per-run memory and a snapshot of the world restores it with the physics.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

from robots.humanoid import Humanoid

# pybullet is imported where its start-up banner is silenced.
from robots.simulation import TIME_STEP, Simulation, pybullet

WRENCH_NAMES = ("Fx", "Fy", "Fz", "Tx", "Ty", "Tz")
POSE_NAMES = ("X", "Y", "Z", "axis_x", "axis_y", "axis_z", "angle")
WRENCH_UNITS = {"Fx": "N", "Fy": "N", "Fz": "N", "Tx": "N m", "Ty": "N m", "Tz": "N m"}
POSE_UNITS = {"X": "m", "Y": "m", "Z": "m", "axis_x": "-", "axis_y": "-", "axis_z": "-", "angle": "deg"}
RATE_HZ = 5.0  # the lab's JR3 recordings: a sample about every 0.2 s
TARE_SECONDS = 0.5  # [s] at rest, holding the tool, before the sensor is biased


def sensor_joint(simulation: Simulation) -> tuple[str, str]:
    """The joint the wrist sensor sits on and the link whose frame it reads in: the arm's ``wrist_<arm>_ft_joint``
    where the URDF has one (Talos), else the arm's last joint."""
    humanoid = simulation.humanoid
    joint = f"wrist_{humanoid.arm}_ft_joint"
    if joint not in simulation.joints:
        joint = humanoid.arm_joint_names[-1]
    index = simulation.joints[joint]
    link = pybullet.getJointInfo(simulation.robot, index, physicsClientId=simulation.client)[12].decode()
    return joint, link


class WristSensor:
    """The wrist's force/torque sensor in a simulation (see the module's description).

    Parameters
    ----------
    simulation : Simulation
    rate_hz : float
        Samples per second; each is the mean of the physics steps' readings over its period.

    Attributes
    ----------
    joint, link : str
        The sensed joint and the link whose frame the wrench is in.
    """

    def __init__(self, simulation: Simulation, *, rate_hz: float = RATE_HZ):
        self.simulation, self.rate_hz = simulation, rate_hz
        self.joint, self.link = sensor_joint(simulation)
        self._index = simulation.joints[self.joint]
        pybullet.enableJointForceTorqueSensor(simulation.robot, self._index, True, physicsClientId=simulation.client)
        self.period_steps = max(1, int(round(1.0 / (rate_hz * TIME_STEP))))
        self.bias = np.zeros(6)
        self._sum, self._count, self._held = np.zeros(6), 0, np.zeros(6)

    def raw(self) -> np.ndarray:
        """The load on the sensor after the last physics step, untared, shape (6,) [N, N m]."""
        reaction = pybullet.getJointState(self.simulation.robot, self._index, physicsClientId=self.simulation.client)[2]
        return -np.asarray(reaction, dtype=float)

    def update(self) -> None:
        """Take the last physics step's reading (call after every step); a period's last one makes a sample."""
        self._sum += self.raw()
        self._count += 1
        if self._count >= self.period_steps:
            self._held = self._sum / self._count - self.bias
            self._sum, self._count = np.zeros(6), 0

    def wrench(self) -> np.ndarray:
        """The latest sample, tared, shape (6,): Fx Fy Fz [N], Tx Ty Tz [N m] in the sensor's frame."""
        return self._held.copy()

    def tare(self, seconds: float = TARE_SECONDS) -> None:
        """Rest the arm where it is commanded for ``seconds``, average the readings of the last half and take
        them as the bias (the tool's weight at rest reads zero from now on); the sample restarts at zero."""
        steps = max(2, int(round(seconds / TIME_STEP)))
        readings = []
        for k in range(steps):
            self.simulation.step()
            if k >= steps // 2:
                readings.append(self.raw())
        self.bias = np.mean(readings, axis=0)
        self._sum, self._count, self._held = np.zeros(6), 0, np.zeros(6)

    def state(self) -> dict[str, np.ndarray]:
        """What the sensor holds between samples, as arrays (for a task's per-run memory)."""
        return {"bias": self.bias.copy(), "sum": self._sum.copy(), "count": np.array([self._count]), "held": self._held}

    def set_state(self, state: dict[str, np.ndarray]) -> None:
        """Back to a :meth:`state`."""
        self.bias, self._sum = np.array(state["bias"]), np.array(state["sum"])
        self._count, self._held = int(np.asarray(state["count"])[0]), np.array(state["held"])

    def pose(self) -> np.ndarray:
        """The sensor link's pose in the base frame from PyBullet's link state, shape (4, 4)."""
        return self.simulation.link_pose(self.link)


def axis_angle(rotation: np.ndarray, reference: tuple[float, float, float] = (0.0, 0.0, 1.0)) -> np.ndarray:
    """Rotations (..., 3, 3) -> axis (unit) and angle [deg], shape (..., 4).

    The axis is the one of the two (n and -n, with angles a and 360 - a) that points to the side of ``reference``
    (3,), so that a hand turning through 180 degrees about an axis near it changes continuously (scipy's rotation
    vector flips there).
    """
    rotvec = Rotation.from_matrix(np.asarray(rotation, dtype=float).reshape(-1, 3, 3)).as_rotvec()
    angle = np.linalg.norm(rotvec, axis=-1)
    axis = np.where(angle[:, None] > 1e-9, rotvec / np.maximum(angle, 1e-12)[:, None], np.asarray(reference))
    flip = axis @ np.asarray(reference) < 0.0
    axis[flip] *= -1.0
    angle = np.where(flip, 2.0 * np.pi - angle, angle)
    out = np.concatenate([axis, np.degrees(angle)[:, None]], axis=-1)
    return out.reshape(np.shape(rotation)[:-2] + (4,))


def pose_features(poses: np.ndarray) -> np.ndarray:
    """Hand poses (..., 4, 4) -> X Y Z [m], axis (3) and angle [deg], shape (..., 7) (:data:`POSE_NAMES`)."""
    poses = np.asarray(poses, dtype=float)
    return np.concatenate([poses[..., :3, 3], axis_angle(poses[..., :3, :3])], axis=-1)


def encoder_pose(humanoid: Humanoid, arm_q: np.ndarray) -> np.ndarray:
    """The grasp point's pose (4, 4) from the arm's encoder angles (n_joints,) [rad] through Pinocchio."""
    offset = np.eye(4)
    offset[:3, 3] = humanoid.grasp_offset
    return humanoid.frame_pose(humanoid.hand_frame, arm_q) @ offset


def encoder_pose_features(simulation: Simulation) -> np.ndarray:
    """The hand's pose as the lab records it (:func:`pose_features`), shape (7,), from the simulated encoders."""
    return pose_features(encoder_pose(simulation.humanoid, simulation.arm()))


def reach_pointing(
    humanoid: Humanoid,
    target: np.ndarray,
    q0: np.ndarray,
    joints: np.ndarray,
    *,
    pointing: tuple[float, float, float] = (0.0, 0.0, -1.0),
    rotation: np.ndarray | None = None,
    weight: float = 0.3,
    iterations: int = 300,
) -> np.ndarray:
    """Arm angles (n_joints,) [rad] that put the grasp point at ``target`` (3,) [m] with the grasp offset's
    direction (the fingers') along ``pointing`` (3,), by damped least squares on ``joints`` from ``q0``.

    With ``rotation`` (3, 3), the hand's whole orientation is held to it instead (its yaw too). ``weight`` [m]
    trades a radian of the direction against a metre of the position. The residual is what it is
    (a pose out of reach comes as near as the joints' limits allow): the caller checks what it needs.
    """
    q = np.array(q0, dtype=float)
    joints = np.asarray(joints)
    along = humanoid.grasp_offset / np.linalg.norm(humanoid.grasp_offset)

    def residual(angles: np.ndarray) -> np.ndarray:
        pose = humanoid.hand_poses(angles)
        if rotation is not None:
            return np.r_[target - pose[:3, 3], weight * (rotation - pose[:3, :3]).ravel()]
        return np.r_[target - pose[:3, 3], weight * (np.asarray(pointing) - pose[:3, :3] @ along)]

    step = 1e-6
    for _ in range(iterations):
        error = residual(q)
        if np.linalg.norm(error) < 1e-7:
            break
        jacobian = np.empty((len(error), len(joints)))
        for column, joint in enumerate(joints):
            probe = q.copy()
            probe[joint] += step
            jacobian[:, column] = (error - residual(probe)) / step
        delta = np.linalg.solve(jacobian.T @ jacobian + 1e-4 * np.eye(len(joints)), jacobian.T @ error)
        q[joints] = np.clip(q[joints] + delta, humanoid.lower[joints], humanoid.upper[joints])
    return q
