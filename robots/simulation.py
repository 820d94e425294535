"""The simulated world: PyBullet in DIRECT mode with the humanoid, the scene's objects and a held object.

Everything is kinematic: joints and objects are placed (reset), never stepped by the physics engine, so a
replay is exact and deterministic. PyBullet's world frame is the robot's base frame (the robot's base link
sits at the origin), so positions read here and positions from :class:`robots.humanoid.Humanoid` are in the
same frame, in metres.
"""

from __future__ import annotations

import contextlib
import ctypes
import os
import pkgutil
import sys
from collections.abc import Iterator, Sequence

import numpy as np
from scipy.spatial.transform import Rotation

from cgda.errors import SettingsError, UnknownChoiceError
from robots.humanoid import Humanoid

RENDERERS = ("auto", "egl", "tiny")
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
                self.robot = pybullet.loadURDF(str(humanoid.urdf_path), useFixedBase=True,
                                               physicsClientId=self.client)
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
        self._held: tuple[int, np.ndarray] | None = None
        self._set_posture()

    def _load_renderer(self, renderer: str) -> str:
        if renderer == "tiny":
            return "tiny"
        loader = pkgutil.get_loader("eglRenderer")
        plugin = -1
        if loader is not None:
            with quiet():
                plugin = pybullet.loadPlugin(loader.get_filename(), "_eglRendererPlugin", physicsClientId=self.client)
        if plugin >= 0:
            return "egl"
        if renderer == "egl":
            raise SettingsError("PyBullet's EGL renderer plugin does not load here; use renderer='tiny'")
        return "tiny"

    def _set_posture(self) -> None:
        model, q = self.humanoid.model, self.humanoid.reference_configuration
        for name, index in self.joints.items():
            if model.existJointName(name) and model.nqs[model.getJointId(name)] == 1:
                angle = q[model.idx_qs[model.getJointId(name)]]
                pybullet.resetJointState(self.robot, index, angle, physicsClientId=self.client)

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
        """Put the arm at ``arm_q`` (n_joints,) [rad]; a held object follows the hand."""
        for index, angle in zip(self._arm, np.asarray(arm_q, dtype=float)):
            pybullet.resetJointState(self.robot, index, float(angle), physicsClientId=self.client)
        if self._held is not None:
            body, in_hand = self._held
            self.set_pose(body, self.hand_pose() @ in_hand)

    def arm(self) -> np.ndarray:
        """The arm's joint angles, shape (n_joints,) [rad]."""
        return np.array([pybullet.getJointState(self.robot, index, physicsClientId=self.client)[0]
                         for index in self._arm])

    def link_pose(self, link: str) -> np.ndarray:
        """Pose of a robot link in the base frame, shape (4, 4)."""
        if link not in self.links:
            raise SettingsError(f"the robot has no link {link!r}")
        index = self.links[link]
        if index == -1:
            position, quaternion = pybullet.getBasePositionAndOrientation(self.robot, physicsClientId=self.client)
        else:
            state = pybullet.getLinkState(self.robot, index, computeForwardKinematics=True,
                                          physicsClientId=self.client)
            position, quaternion = state[4], state[5]
        return pose_matrix(position, quaternion)

    def hand_pose(self) -> np.ndarray:
        """Pose of the grasp point (the hand frame moved by the humanoid's grasp offset), shape (4, 4)."""
        return self.link_pose(self.humanoid.hand_frame) @ self._grasp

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

    def add_box(self, name: str, half_extents: Sequence[float], position: Sequence[float],
                rgba: Sequence[float], *, specular: Sequence[float] = (0.0, 0.0, 0.0)) -> int:
        """Add a static box (visual and collision shape), axis-aligned, centred at ``position`` [m].

        ``specular`` defaults to matte: highlights would wash out the colours the camera segments.
        """
        if name in self.bodies:
            raise SettingsError(f"an object named {name!r} exists already")
        visual = pybullet.createVisualShape(pybullet.GEOM_BOX, halfExtents=list(half_extents), rgbaColor=list(rgba),
                                            specularColor=list(specular), physicsClientId=self.client)
        collision = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=list(half_extents),
                                                  physicsClientId=self.client)
        body = pybullet.createMultiBody(0.0, collision, visual, list(position), physicsClientId=self.client)
        self.bodies[name] = body
        return body

    def add_sphere(self, name: str, radius: float, position: Sequence[float], rgba: Sequence[float]) -> int:
        """Add a static sphere of ``radius`` [m] centred at ``position`` [m]."""
        if name in self.bodies:
            raise SettingsError(f"an object named {name!r} exists already")
        visual = pybullet.createVisualShape(pybullet.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba),
                                            specularColor=[0.0, 0.0, 0.0], physicsClientId=self.client)
        collision = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius, physicsClientId=self.client)
        body = pybullet.createMultiBody(0.0, collision, visual, list(position), physicsClientId=self.client)
        self.bodies[name] = body
        return body

    def _body(self, name: str | int) -> int:
        if isinstance(name, int):
            return name
        if name not in self.bodies:
            raise SettingsError(f"no object {name!r}; objects: {', '.join(self.bodies)}")
        return self.bodies[name]

    def set_position(self, name: str | int, position: Sequence[float]) -> None:
        """Move an object (keeping its orientation) so that its centre is at ``position`` [m]."""
        body = self._body(name)
        _, quaternion = pybullet.getBasePositionAndOrientation(body, physicsClientId=self.client)
        pybullet.resetBasePositionAndOrientation(body, list(map(float, position)), quaternion,
                                                 physicsClientId=self.client)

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
        shapes = [shape for shape in pybullet.getVisualShapeData(self.robot, physicsClientId=self.client)
                  if shape[1] == link]
        for index, shape in enumerate(shapes):
            rgba = list(shape[7][:3]) + [1.0 if visible else 0.0]
            pybullet.changeVisualShape(self.robot, link, shapeIndex=index, rgbaColor=rgba, physicsClientId=self.client)

    def hold(self, name: str, *, snap: bool = True) -> None:
        """Attach an object to the hand: from now on it follows the grasp point.

        With ``snap`` the object's centre is moved to the grasp point (its orientation kept); otherwise it keeps
        its current offset from the hand.
        """
        body = self._body(name)
        pose = self.pose(body)
        hand = self.hand_pose()
        if snap:
            pose[:3, 3] = hand[:3, 3]
            self.set_pose(body, pose)
        self._held = (body, np.linalg.inv(hand) @ pose)

    def release(self) -> None:
        """Let go of the held object, which stays where it is."""
        self._held = None

    @property
    def held(self) -> str | None:
        """Name of the held object, if any."""
        if self._held is None:
            return None
        return next(name for name, body in self.bodies.items() if body == self._held[0])
