"""The simulated world: PyBullet in DIRECT mode with the humanoid, the scene's objects and a held object.

A physical world: gravity, a fixed time step (:data:`TIME_STEP`, PyBullet's 240 Hz), the humanoid's base
fixed and every joint driven by PyBullet's position motors within the URDF's effort and velocity limits (the
arm towards what :meth:`Simulation.command_arm` asks, the others held in the posture). Objects added with a
mass are dynamic (they fall, slide, are pushed); without one they are static (table, wall, floor). A held object
is attached to the hand by a fixed constraint at the grasp point (:meth:`Simulation.hold`); released, it falls
and settles (:meth:`Simulation.settle`). The held object never collides with the hand holding it (the fingers
would fight the constraint); the arm and the held object collide with everything else. The robot's links other
than the moving arm's do not collide at all: they stand still, nothing reaches them, and leaving them out of
the collision pairs makes a step several times cheaper.

Placing things (:meth:`Simulation.set_arm`, :meth:`Simulation.set_position`) still teleports them: that is how
a world is set up before it runs, and how the kinematic anchors read PyBullet's forward kinematics.

PyBullet's world frame is the robot's base frame (the robot's base link sits at the origin), so positions read
here and positions from :class:`robots.humanoid.Humanoid` are in the same frame, in metres.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import os
import sys
from collections.abc import Iterator, Sequence

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from cgda.errors import SettingsError, UnknownChoiceError
from robots.humanoid import Humanoid

RENDERERS = ("auto", "egl", "tiny")
TIME_STEP = 1.0 / 240.0  # [s] PyBullet's default: its solver's contact and friction settings are tuned for it
GRAVITY = 9.81  # [m/s^2]
#: The fixed constraint of a grasp pulls with at most this force [N] (a firm grip of a light object).
GRIP_FORCE = 60.0
_C_LIBRARY = ctypes.CDLL(None)


@contextlib.contextmanager
def quiet() -> Iterator[None]:
    """Silence what C code prints to stdout and stderr (PyBullet's loaders and plugins are chatty).

    Python's own streams are flushed first; so is the C library's buffer before the descriptors are restored
    (even on error), or what C code printed into it would come out later on the real stdout.
    """
    sys.stdout.flush()
    sys.stderr.flush()
    saved = [os.dup(1), os.dup(2)]
    null = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(null, 1)
        os.dup2(null, 2)
        yield
    finally:
        _C_LIBRARY.fflush(None)
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for descriptor in saved + [null]:
            os.close(descriptor)


# pybullet prints its build time when imported.
with quiet():
    import pybullet  # noqa: E402


def pose_matrix(position: Sequence[float], quaternion: Sequence[float]) -> np.ndarray:
    """Homogeneous transform, shape (4, 4), from a position [m] and a PyBullet quaternion (x, y, z, w)."""
    pose = np.eye(4)
    pose[:3, :3] = Rotation.from_quat(quaternion).as_matrix()
    pose[:3, 3] = position
    return pose


def pose_parts(pose: np.ndarray) -> tuple[list[float], list[float]]:
    """Position [m] and quaternion (x, y, z, w) of a transform of shape (4, 4)."""
    return pose[:3, 3].tolist(), Rotation.from_matrix(pose[:3, :3]).as_quat().tolist()


class Simulation:
    """A PyBullet world holding the humanoid in its posture.

    Parameters
    ----------
    humanoid : Humanoid
        Its URDF is loaded with the base fixed at the origin and every joint at the posture.
    renderer : {"auto", "egl", "tiny"}
        "egl" loads PyBullet's EGL plugin (OpenGL, on the CPU through Mesa where there is no GPU); "tiny" is
        PyBullet's software renderer; "auto" tries EGL and falls back to tiny.

    Attributes
    ----------
    client : int
        The PyBullet physics client.
    robot : int
        The robot's body id.
    renderer : {"egl", "tiny"}
        The renderer in use.
    joints : dict of str to int
        PyBullet joint index of each URDF joint name.
    links : dict of str to int
        PyBullet link index of each URDF link name (-1 for the base link).
    parents : dict of int to int
        Each link's parent link index.
    bodies : dict of str to int
        Body id of each object added by name.
    """

    def __init__(self, humanoid: Humanoid, *, renderer: str = "auto"):
        if renderer not in RENDERERS:
            raise UnknownChoiceError("renderer", renderer, RENDERERS)
        self.humanoid = humanoid
        self.client = pybullet.connect(pybullet.DIRECT)
        try:
            # The EGL plugin only renders bodies created after it is loaded.
            self.renderer = self._load_renderer(renderer)
            with quiet():
                self.robot = pybullet.loadURDF(str(humanoid.urdf_path), useFixedBase=True, physicsClientId=self.client)
        except BaseException:
            with quiet():
                pybullet.disconnect(self.client)
            raise
        self.joints: dict[str, int] = {}
        self.links: dict[str, int] = {pybullet.getBodyInfo(self.robot, physicsClientId=self.client)[0].decode(): -1}
        self.parents: dict[int, int] = {}
        for index in range(pybullet.getNumJoints(self.robot, physicsClientId=self.client)):
            info = pybullet.getJointInfo(self.robot, index, physicsClientId=self.client)
            self.joints[info[1].decode()] = index
            self.links[info[12].decode()] = index
            self.parents[index] = info[16]
        self._arm = [self.joints[name] for name in humanoid.arm_joint_names]
        self._grasp = np.eye(4)
        self._grasp[:3, 3] = humanoid.grasp_offset
        self.bodies: dict[str, int] = {}
        self._held: tuple[int, int] | None = None  # (body, constraint)
        self._carried: dict[int, int] = {}  # body -> constraint: objects a person's hand holds
        self.time = 0.0
        self.contacts: dict[tuple[str, str], float] = {}
        self._start_physics()
        self._set_posture()

    def _start_physics(self) -> None:
        client = self.client
        pybullet.setGravity(0.0, 0.0, -GRAVITY, physicsClientId=client)
        pybullet.setTimeStep(TIME_STEP, physicsClientId=client)
        self._motorized = [
            index
            for index in range(len(self.parents))
            if pybullet.getJointInfo(self.robot, index, physicsClientId=client)[2]
            in (pybullet.JOINT_REVOLUTE, pybullet.JOINT_PRISMATIC)
        ]
        info = [pybullet.getJointInfo(self.robot, index, physicsClientId=client) for index in self._motorized]
        # A URDF without an effort or velocity limit (0) gets a generous one rather than a locked joint.
        self._effort = {index: (joint[10] if joint[10] > 0 else 100.0) for index, joint in zip(self._motorized, info)}
        self._speed = {index: (joint[11] if joint[11] > 0 else 10.0) for index, joint in zip(self._motorized, info)}
        moving = self.arm_links()
        for link in self.links.values():
            if link not in moving:
                pybullet.setCollisionFilterGroupMask(self.robot, link, 0, 0, physicsClientId=client)
        self._link_names = {index: name for name, index in self.links.items()}
        self.arm_effort = np.array([self._effort[index] for index in self._arm])
        self.arm_speed = np.array([self._speed[index] for index in self._arm])

    def _load_renderer(self, renderer: str) -> str:
        if renderer == "tiny":
            return "tiny"
        spec = importlib.util.find_spec("eglRenderer")
        plugin = -1
        if spec is not None and spec.origin is not None:
            with quiet():
                plugin = pybullet.loadPlugin(spec.origin, "_eglRendererPlugin", physicsClientId=self.client)
        if plugin >= 0:
            return "egl"
        if renderer == "egl":
            raise SettingsError("PyBullet's EGL renderer plugin does not load here; use renderer='tiny'")
        return "tiny"

    def _set_posture(self) -> None:
        """Every joint at the posture, at rest, its motor holding it there."""
        model, q = self.humanoid.model, self.humanoid.reference_configuration
        for name, index in self.joints.items():
            if model.existJointName(name) and model.nqs[model.getJointId(name)] == 1:
                angle = q[model.idx_qs[model.getJointId(name)]]
                pybullet.resetJointState(self.robot, index, angle, 0.0, physicsClientId=self.client)
        for index in self._motorized:
            self._drive(index, pybullet.getJointState(self.robot, index, physicsClientId=self.client)[0])

    def _drive(self, index: int, angle: float, velocity: float = 0.0) -> None:
        pybullet.setJointMotorControl2(
            self.robot,
            index,
            pybullet.POSITION_CONTROL,
            targetPosition=float(angle),
            targetVelocity=float(velocity),
            force=self._effort[index],
            maxVelocity=self._speed[index],
            physicsClientId=self.client,
        )

    # ------------------------------------------------------------------ lifecycle

    def close(self) -> None:
        """Disconnect from PyBullet (idempotent)."""
        if self.client >= 0:
            with quiet():
                pybullet.disconnect(self.client)
            self.client = -1

    def __enter__(self) -> Simulation:
        return self

    def __exit__(self, *exc_info: object) -> None:
        self.close()

    # ------------------------------------------------------------------ the robot

    def set_arm(self, arm_q: np.ndarray) -> None:
        """Put the arm at ``arm_q`` (n_joints,) [rad], at rest, its motors holding it there (a teleport)."""
        for index, angle in zip(self._arm, np.asarray(arm_q, dtype=float)):
            pybullet.resetJointState(self.robot, index, float(angle), 0.0, physicsClientId=self.client)
            self._drive(index, angle)

    def command_arm(self, arm_q: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Send the arm's motors towards ``arm_q`` (n_joints,) [rad] (and ``velocities`` [rad/s]); :meth:`step`
        moves it, within each joint's effort and velocity limits."""
        velocities = np.zeros(len(self._arm)) if velocities is None else np.asarray(velocities, dtype=float)
        for index, angle, velocity in zip(self._arm, np.asarray(arm_q, dtype=float), velocities):
            self._drive(index, angle, velocity)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` time steps, noting the first time each pair of bodies touched."""
        for _ in range(n):
            pybullet.stepSimulation(physicsClientId=self.client)
            self.time += TIME_STEP
            for contact in pybullet.getContactPoints(physicsClientId=self.client):
                first, second = sorted((self._name(contact[1], contact[3]), self._name(contact[2], contact[4])))
                self.contacts.setdefault((first, second), round(self.time, 6))

    def _name(self, body: int, link: int) -> str:
        if body == self.robot:
            return self._link_names.get(link, f"link {link}")
        return next((name for name, index in self.bodies.items() if index == body), f"body {body}")

    def speeds(self) -> dict[str, float]:
        """The largest of each dynamic object's linear [m/s] and angular [rad/s] speed, by name."""
        speeds = {}
        for name, body in self.bodies.items():
            if pybullet.getDynamicsInfo(body, -1, physicsClientId=self.client)[0] > 0.0:
                linear, angular = pybullet.getBaseVelocity(body, physicsClientId=self.client)
                speeds[name] = float(max(np.linalg.norm(linear), np.linalg.norm(angular)))
        return speeds

    def settle(self, max_seconds: float = 2.0, tolerance: float = 0.005, calm: float = 0.1) -> bool:
        """Step until every dynamic object has moved slower than ``tolerance`` (m/s and rad/s) for ``calm``
        seconds, or ``max_seconds`` have passed; True if they came to rest."""
        still, needed = 0, max(1, int(round(calm / TIME_STEP)))
        for _ in range(int(round(max_seconds / TIME_STEP))):
            self.step()
            still = still + 1 if max(self.speeds().values(), default=0.0) < tolerance else 0
            if still >= needed:
                return True
        return False

    def save_state(self) -> int:
        """A snapshot of the physics (poses, velocities, contacts) to :meth:`restore_state` later.

        Constraints are not part of it: restore only while the same object is held (or none), as between the
        waypoints of one motion.
        """
        return pybullet.saveState(physicsClientId=self.client)

    def restore_state(self, state: int) -> None:
        """Return to a snapshot of :meth:`save_state`."""
        pybullet.restoreState(stateId=state, physicsClientId=self.client)

    def forget_state(self, state: int) -> None:
        """Free a snapshot of :meth:`save_state` (PyBullet keeps every one in memory until then)."""
        pybullet.removeState(state, physicsClientId=self.client)

    def arm(self) -> np.ndarray:
        """The arm's joint angles, shape (n_joints,) [rad]."""
        return np.array(
            [pybullet.getJointState(self.robot, index, physicsClientId=self.client)[0] for index in self._arm]
        )

    def link_pose(self, link: str) -> np.ndarray:
        """Pose of a robot link in the base frame, shape (4, 4)."""
        if link not in self.links:
            raise SettingsError(f"the robot has no link {link!r}")
        index = self.links[link]
        if index == -1:
            position, quaternion = pybullet.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        else:
            state = pybullet.getLinkState(self.robot, index, computeForwardKinematics=True, physicsClientId=self.client)
            position, quaternion = state[4], state[5]
        return pose_matrix(position, quaternion)

    def hand_pose(self) -> np.ndarray:
        """Pose of the grasp point (the hand frame moved by the humanoid's grasp offset), shape (4, 4)."""
        return self.link_pose(self.humanoid.hand_frame) @ self._grasp

    def hand_points(self) -> np.ndarray:
        """The corners of the convex hull of the hand's collision shapes (the hand link's parent, the wrist, and
        everything below it) in the grasp frame, shape (m, 3) [m], at the current pose."""
        hand = self.links[self.humanoid.hand_frame]
        to_grasp = np.linalg.inv(self.hand_pose())
        points = []
        for link in sorted(self.descendants(self._link_names[self.parents[hand]])):
            count, vertices = pybullet.getMeshData(self.robot, link, physicsClientId=self.client)
            if count:
                # Collision mesh vertices come in the link's centre-of-mass frame.
                state = pybullet.getLinkState(
                    self.robot, link, computeForwardKinematics=True, physicsClientId=self.client
                )
                points.append(np.c_[np.array(vertices), np.ones(count)] @ (to_grasp @ pose_matrix(*state[:2])).T)
        cloud = np.vstack(points)[:, :3]
        return cloud[ConvexHull(cloud).vertices]

    def descendants(self, link: str) -> set[int]:
        """Link indices of ``link`` and every link below it."""
        found = {self.links[link]}
        changed = True
        while changed:
            extra = {child for child, parent in self.parents.items() if parent in found and child not in found}
            found |= extra
            changed = bool(extra)
        return found

    def arm_links(self) -> set[int]:
        """Link indices that move with the arm (from the first arm joint's link down)."""
        first = pybullet.getJointInfo(self.robot, self._arm[0], physicsClientId=self.client)[12].decode()
        return self.descendants(first)

    # ------------------------------------------------------------------ objects

    def add_box(
        self,
        name: str,
        half_extents: Sequence[float],
        position: Sequence[float] | np.ndarray,
        rgba: Sequence[float],
        *,
        specular: Sequence[float] = (0.0, 0.0, 0.0),
        mass: float = 0.0,
        friction: float = 0.6,
    ) -> int:
        """Add a box (visual and collision shape), axis-aligned, centred at ``position`` [m].

        ``mass`` [kg] 0 makes it static. ``specular`` defaults to matte: highlights would wash out the colours
        the camera segments.
        """
        visual = pybullet.createVisualShape(
            pybullet.GEOM_BOX,
            halfExtents=list(half_extents),
            rgbaColor=list(rgba),
            specularColor=list(specular),
            physicsClientId=self.client,
        )
        collision = pybullet.createCollisionShape(
            pybullet.GEOM_BOX, halfExtents=list(half_extents), physicsClientId=self.client
        )
        return self._add(name, mass, collision, visual, position, friction)

    def add_sphere(
        self,
        name: str,
        radius: float,
        position: Sequence[float] | np.ndarray,
        rgba: Sequence[float],
        *,
        mass: float = 0.0,
        friction: float = 0.6,
    ) -> int:
        """Add a sphere of ``radius`` [m] centred at ``position`` [m] (static if ``mass`` [kg] is 0)."""
        visual = pybullet.createVisualShape(
            pybullet.GEOM_SPHERE,
            radius=radius,
            rgbaColor=list(rgba),
            specularColor=[0.0, 0.0, 0.0],
            physicsClientId=self.client,
        )
        collision = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius, physicsClientId=self.client)
        return self._add(name, mass, collision, visual, position, friction)

    def _add(
        self,
        name: str,
        mass: float,
        collision: int,
        visual: int,
        position: Sequence[float] | np.ndarray,
        friction: float,
    ) -> int:
        if name in self.bodies:
            raise SettingsError(f"an object named {name!r} exists already")
        body = pybullet.createMultiBody(mass, collision, visual, list(position), physicsClientId=self.client)
        pybullet.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=self.client)
        self.bodies[name] = body
        return body

    def _body(self, name: str | int) -> int:
        if isinstance(name, int):
            return name
        if name not in self.bodies:
            raise SettingsError(f"no object {name!r}; objects: {', '.join(self.bodies)}")
        return self.bodies[name]

    def set_position(self, name: str | int, position: Sequence[float] | np.ndarray) -> None:
        """Move an object (keeping its orientation) so that its centre is at ``position`` [m]."""
        body = self._body(name)
        _, quaternion = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
        pybullet.resetBasePositionAndOrientation(
            body, list(map(float, position)), quaternion, physicsClientId=self.client
        )
        pybullet.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)

    def set_pose(self, name: str | int, pose: np.ndarray) -> None:
        """Place an object at a pose of shape (4, 4)."""
        position, quaternion = pose_parts(pose)
        pybullet.resetBasePositionAndOrientation(self._body(name), position, quaternion, physicsClientId=self.client)

    def pose(self, name: str | int) -> np.ndarray:
        """An object's pose, shape (4, 4)."""
        position, quaternion = pybullet.getBasePositionAndOrientation(self._body(name), physicsClientId=self.client)
        return pose_matrix(position, quaternion)

    def position(self, name: str | int) -> np.ndarray:
        """An object's centre, shape (3,) [m]."""
        return np.array(pybullet.getBasePositionAndOrientation(self._body(name), physicsClientId=self.client)[0])

    def set_colour(self, name: str | int, rgba: Sequence[float]) -> None:
        pybullet.changeVisualShape(self._body(name), -1, rgbaColor=list(rgba), physicsClientId=self.client)

    def set_link_visible(self, link: int, visible: bool) -> None:
        """Show or hide one robot link (hidden links are fully transparent, which the renderers skip)."""
        shapes = [
            shape for shape in pybullet.getVisualShapeData(self.robot, physicsClientId=self.client) if shape[1] == link
        ]
        for index, shape in enumerate(shapes):
            rgba = list(shape[7][:3]) + [1.0 if visible else 0.0]
            pybullet.changeVisualShape(self.robot, link, shapeIndex=index, rgbaColor=rgba, physicsClientId=self.client)

    def hold(self, name: str, *, force: float = GRIP_FORCE) -> None:
        """Grasp an object: its centre is put at the grasp point (its orientation kept) and a fixed constraint
        attaches it there to the hand's link (pulling with at most ``force`` [N]). It no longer collides
        with the hand (nor after :meth:`release`: the gripper opens around it)."""
        if self._held is not None:
            raise SettingsError(f"the hand holds {self.held!r} already")
        body = self._body(name)
        pose = self.pose(body)
        pose[:3, 3] = self.hand_pose()[:3, 3]
        self.set_pose(body, pose)
        pybullet.resetBaseVelocity(body, [0.0, 0.0, 0.0], [0.0, 0.0, 0.0], physicsClientId=self.client)
        hand = self.links[self.humanoid.hand_frame]
        for link in self.descendants(self._link_names[self.parents[hand]]):
            pybullet.setCollisionFilterPair(self.robot, body, link, -1, 0, physicsClientId=self.client)
        # A constraint's frame on a link is relative to the link's centre of mass, not to its URDF frame.
        state = pybullet.getLinkState(self.robot, hand, computeForwardKinematics=True, physicsClientId=self.client)
        in_link = np.linalg.inv(pose_matrix(state[0], state[1])) @ pose
        position, quaternion = pose_parts(in_link)
        constraint = pybullet.createConstraint(
            self.robot,
            hand,
            body,
            -1,
            pybullet.JOINT_FIXED,
            [0.0, 0.0, 0.0],
            position,
            [0.0, 0.0, 0.0],
            quaternion,
            [0.0, 0.0, 0.0, 1.0],
            physicsClientId=self.client,
        )
        pybullet.changeConstraint(constraint, maxForce=force, physicsClientId=self.client)
        self._held = (body, constraint)

    def release(self) -> None:
        """Let go of the held object (if any): the constraint goes, and the object falls when stepped."""
        if self._held is not None:
            pybullet.removeConstraint(self._held[1], physicsClientId=self.client)
            self._held = None

    @property
    def held(self) -> str | None:
        """Name of the object the hand holds, if any."""
        if self._held is None:
            return None
        return next(name for name, body in self.bodies.items() if body == self._held[0])

    # ------------------------------------------------------------------ a person's hand

    def carry(self, name: str, position: Sequence[float], *, force: float = GRIP_FORCE) -> None:
        """A person's hand takes the object (the first time) and pulls it towards ``position`` [m], its
        orientation kept: a fixed constraint to the world whose anchor moves, so that what it carries pushes
        what it meets."""
        body = self._body(name)
        if body not in self._carried:
            _, quaternion = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
            self._carried[body] = pybullet.createConstraint(
                body,
                -1,
                -1,
                -1,
                pybullet.JOINT_FIXED,
                [0.0, 0.0, 0.0],
                [0.0, 0.0, 0.0],
                list(position),
                childFrameOrientation=quaternion,
                physicsClientId=self.client,
            )
        pybullet.changeConstraint(
            self._carried[body], jointChildPivot=list(map(float, position)), maxForce=force, physicsClientId=self.client
        )

    def put_down(self, name: str) -> None:
        """The person's hand lets go of the object (if it held it)."""
        constraint = self._carried.pop(self._body(name), None)
        if constraint is not None:
            pybullet.removeConstraint(constraint, physicsClientId=self.client)

    def touches(self, name: str, others: Sequence[str], distance: float = 0.0) -> bool:
        """Whether the last step found object ``name`` within ``distance`` [m] of touching any of ``others``."""
        bodies = {self._body(other) for other in others}
        return any(
            contact[2] in bodies and contact[8] <= distance
            for contact in pybullet.getContactPoints(bodyA=self._body(name), physicsClientId=self.client)
        )
