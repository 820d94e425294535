"""The simulated world: PyBullet in DIRECT mode with the humanoid, the scene's objects and a held object.

A physical world: gravity, a fixed time step (:data:`TIME_STEP`, PyBullet's 240 Hz), the humanoid's base
fixed and every joint driven by PyBullet's position motors within the URDF's effort and velocity limits (the
arm towards what :meth:`Simulation.command_arm` asks, the others held in the posture). Objects added with a
mass are dynamic (they fall, slide, are pushed); without one they are static (table, wall, floor).

Two kinds of world. For teaching (the default) the robot is a backdrop: a person's hand moves the objects
(:meth:`Simulation.carry`), and the robot's links other than the moving arm's do not collide (nothing reaches
them; leaving them out makes a step several times cheaper). An *acting* world (``acting=True``, verification
and OET) is the robot's own experiment: every link of the robot collides with the world (table, blocks, wall,
board, floor), and the hand grasps with its fingers (:meth:`Simulation.hold`, a :class:`Grasp`):

- PyBullet ignores URDF mimic joints, and Talos's reduced URDF fixes the fingers: the acting world loads a copy
  of the URDF whose mimic joints are revolute, each driven by its own motor towards its multiple of the gripper
  joint's angle, with the gripper joint's effort (1 N m on Talos). Pinocchio keeps the reduced model (the
  fingers open, as before).
- Holding closes the fingers (the motors, stepped, :data:`CLOSE_SECONDS` at most, until the fingers stop). The
  object is held only if the closed fingers then touch it on both sides (contact points, within
  :data:`TOUCH_DISTANCE`; the motors then hold the fingers where they closed); a fixed constraint is then made *at that moment*, at the object's pose in the hand
  as it is (nothing is moved into the hand). The constraint pulls with at most the grip's friction, the
  friction coefficient between the fingers and the object times the fingers' normal force measured at that
  moment (and never more than the task's grip force): beyond it, the object slides in the fingers (a *slip*,
  once it moved :data:`SLIP_DISTANCE` from where it was taken), and once the fingers have not been within
  :data:`GRIP_GAP` of it on both sides for :data:`DROP_STEPS` steps the hold gives way: the constraint goes and the object falls (a
  *drop*). The constraint's force is read every step (the grasp's ``max_load_n``).
- Letting go (:meth:`Simulation.release`) removes the constraint and opens the fingers; the hand and the object
  collide throughout, before, while and after holding (no collision filter).

Why a constraint made at contact rather than friction alone: PyBullet's friction between the gripper's mesh
fingers and a box is a handful of contact points that come and go from step to step, and a friction-only grasp
creeps, which would make the verification's outcome a property of the solver; the constraint holds exactly as
far as the measured squeeze and friction allow, so a heavy object slips and falls, and a grasp closed beside an
object holds nothing.

Every step notes the contacts as intervals per pair of bodies (from, to [s], the largest normal force [N])
and the gap between the arm's commanded and its simulated joints (:attr:`Simulation.tracking`, per phase).

Placing things (:meth:`Simulation.set_arm`, :meth:`Simulation.set_position`) still teleports them: that is how
a world is set up before it runs, and how the kinematic anchors read PyBullet's forward kinematics.

PyBullet's world frame is the robot's base frame (the robot's base link sits at the origin), so positions read
here and positions from :class:`robots.humanoid.Humanoid` are in the same frame, in metres.
"""

from __future__ import annotations

import contextlib
import ctypes
import dataclasses
import hashlib
import importlib.util
import os
import re
import sys
import tempfile
from collections.abc import Iterator, Sequence
from pathlib import Path

import numpy as np
from scipy.spatial import ConvexHull
from scipy.spatial.transform import Rotation

from cgda.errors import SettingsError, UnknownChoiceError
from robots.humanoid import Humanoid, share_directory

RENDERERS = ("auto", "egl", "tiny")
TIME_STEP = 1.0 / 240.0  # [s] PyBullet's default: its solver's contact and friction settings are tuned for it
GRAVITY = 9.81  # [m/s^2]
#: The fixed constraint of a grasp pulls with at most this force [N] (a firm grip of a light object).
GRIP_FORCE = 60.0
CLOSE_SECONDS = 1.2  # [s] at most, for the fingers to close (Talos's gripper closes 1.05 rad at 1 rad/s)
TOUCH_DISTANCE = 0.002  # [m] a finger nearer the object than this touches it
SLIP_DISTANCE = 0.003  # [m] a held object moved this far in the hand from where it was taken has slipped
DROP_STEPS = 24  # physics steps (100 ms) without the fingers on both sides: the hold gives way (a brush
# knocked about in the hand by the wall leaves a jaw for up to ~60 ms and is caught again)
GRIP_GAP = 0.005  # [m] a closed jaw this near the held object still holds it (the fingers give a little)
SQUEEZE_STEPS = 10  # physics steps (42 ms) both jaws press on the object: the hand has closed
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


@dataclasses.dataclass
class Grasp:
    """One closing of the hand on an object, as it went (times [s] on the simulation's clock).

    Attributes
    ----------
    body : str
        The object the hand closed on.
    closed_s : float
        When the fingers had closed (stopped).
    held : bool
        Whether the closed fingers touched it on both sides, so that it was held.
    limit_n : float
        The most the hold pulls with [N]: the grip's friction (0 if not held).
    slipped_s, dropped_s, released_s : float or None
        When it first slid :data:`SLIP_DISTANCE` in the hand, when the hold gave way (it fell), when the hand let
        go of it; None if it did not.
    max_load_n : float
        The largest force the hold pulled with [N] (PyBullet's constraint force, read every step).
    """

    body: str
    closed_s: float
    held: bool
    limit_n: float = 0.0
    slipped_s: float | None = None
    dropped_s: float | None = None
    released_s: float | None = None
    max_load_n: float = 0.0

    def report(self) -> dict:
        """JSON-ready, times rounded to the microsecond."""
        return {
            key: (round(value, 6) if isinstance(value, float) else value)
            for key, value in dataclasses.asdict(self).items()
        }


_MIMIC = re.compile(
    r'(<joint name="([^"]+)" type=")fixed("(?:(?!</joint>).)*?<mimic joint="([^"]+)"'
    r'(?:\s+multiplier="([^"]+)")?(?:\s+offset="([^"]+)")?)',
    re.S,
)


def articulated_urdf(path: Path, drivers: set[str]) -> tuple[Path, dict[str, tuple[str, float, float]]]:
    """A copy of the URDF at ``path`` whose fixed joints that mimic one of ``drivers`` are revolute (PyBullet
    ignores mimic tags, and Talos's reduced URDF fixes its fingers), with its ``package://`` meshes made
    absolute; and each such joint's (driving joint, multiplier, offset). Written once into the temporary folder.
    """
    text = Path(path).read_text()
    mimics = {
        m.group(2): (m.group(4), float(m.group(5) or 1.0), float(m.group(6) or 0.0))
        for m in _MIMIC.finditer(text)
        if m.group(4) in drivers
    }
    text = _MIMIC.sub(lambda m: m.group(1) + ("revolute" if m.group(4) in drivers else "fixed") + m.group(3), text)
    text = text.replace("package://", f"{share_directory()}/")
    digest = hashlib.sha1(text.encode()).hexdigest()[:16]
    copy = Path(tempfile.gettempdir()) / f"cgda-{Path(path).stem}-articulated-{digest}.urdf"
    if not copy.exists():
        scratch = copy.with_suffix(f".{os.getpid()}.tmp")
        scratch.write_text(text)
        os.replace(scratch, copy)
    return copy, mimics


def _hand_joints(humanoid: Humanoid) -> set[str]:
    """The joints that hang from the moving arm's last joint (the holding hand's gripper joints)."""
    model = humanoid.model
    last = model.getJointId(humanoid.arm_joint_names[-1])
    return {model.names[joint] for joint in range(1, model.njoints) if model.parents[joint] == last}


class Simulation:
    """A PyBullet world holding the humanoid in its posture.

    Parameters
    ----------
    humanoid : Humanoid
        Its URDF is loaded with the base fixed at the origin and every joint at the posture.
    renderer : {"auto", "egl", "tiny"}
        "egl" loads PyBullet's EGL plugin (OpenGL, on the CPU through Mesa where there is no GPU); "tiny" is
        PyBullet's software renderer; "auto" tries EGL and falls back to tiny.
    acting : bool
        The robot's own experiment (verification, OET): every link collides and the hand grasps with its
        fingers (see the module's description). False (teaching): only the moving arm collides, the fingers are
        fixed open, and :meth:`hold` is refused.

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
    contacts : dict of (str, str) to list of [float, float, float]
        For each pair of bodies (or robot links) that touched, sorted by name: the intervals they touched,
        [from, to [s], the largest normal force [N]].
    grasps : list of Grasp
        Every closing of the hand, in order.
    tracking : dict of str to [float, float]
        Per :attr:`phase`: the largest gap between the commanded and the simulated arm joints at a physics step
        [rad], and when [s].
    phase : str
        What the robot is doing, for :attr:`tracking` ("motion" unless the caller says otherwise).
    """

    def __init__(self, humanoid: Humanoid, *, renderer: str = "auto", acting: bool = False):
        if renderer not in RENDERERS:
            raise UnknownChoiceError("renderer", renderer, RENDERERS)
        self.humanoid = humanoid
        self.client = pybullet.connect(pybullet.DIRECT)
        try:
            # The EGL plugin only renders bodies created after it is loaded.
            self.renderer = self._load_renderer(renderer)
            urdf, mimics = (
                articulated_urdf(humanoid.urdf_path, _hand_joints(humanoid)) if acting else (humanoid.urdf_path, {})
            )
            with quiet():
                self.robot = pybullet.loadURDF(str(urdf), useFixedBase=True, physicsClientId=self.client)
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
        self.acting = acting
        self._held: tuple[int, int, np.ndarray, Grasp] | None = None  # (body, constraint, pose in hand, grasp)
        # A tool's handle's grip friction, by (body, link): the hold's constraint is that friction (Simulation.hold),
        # so PyBullet's own contact friction there is 0, or the fingers' contacts would add a second grip to it.
        self._grips: dict[tuple[int, int], float] = {}
        self._apart = 0  # steps in a row the held object's fingers have not touched it on both sides
        self._closed_at = np.zeros(0)  # the finger joints' angles [rad] where they closed on the held object
        self._carried: dict[int, int] = {}  # body -> constraint: objects a person's hand holds
        self.time = 0.0
        self.contacts: dict[tuple[str, str], list[list[float]]] = {}
        self._touching: set[tuple[str, str]] = set()  # the pairs whose last interval is still open
        self.grasps: list[Grasp] = []
        self.tracking: dict[str, list[float]] = {}
        self.phase = "motion"
        self._start_physics()
        self._fingers = self._finger_joints(mimics)
        self._finger_links = set().union(*(self.descendants(self._link_names[link]) for link in self._fingers))
        self._set_posture()
        self._jaw_of = self._jaws()
        self._reference = self.arm()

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
            if link not in moving and not self.acting:
                pybullet.setCollisionFilterGroupMask(self.robot, link, 0, 0, physicsClientId=client)
        self._link_names = {index: name for name, index in self.links.items()}
        self.arm_effort = np.array([self._effort[index] for index in self._arm])
        self.arm_speed = np.array([self._speed[index] for index in self._arm])

    def _finger_joints(self, mimics: dict[str, tuple[str, float, float]]) -> dict[int, tuple[float, float]]:
        """The holding hand's finger joints: PyBullet index -> (open, closed) angle [rad].

        The driving joint (a revolute joint below the hand's wrist that mimic joints follow) opens at its
        posture angle and closes at its limit farthest from it; each mimic joint follows it (multiplier, offset).
        """
        hand = self.descendants(self._link_names[self.parents[self.links[self.humanoid.hand_frame]]])
        fingers: dict[int, tuple[float, float]] = {}
        for driver in {driver for driver, _, _ in mimics.values()}:
            index = self.joints.get(driver)
            if index is None or index not in hand or index not in self._motorized:
                continue
            info = pybullet.getJointInfo(self.robot, index, physicsClientId=self.client)
            model, q = self.humanoid.model, self.humanoid.reference_configuration
            opened = float(q[model.idx_qs[model.getJointId(driver)]]) if model.existJointName(driver) else 0.0
            closed = info[8] if abs(info[8] - opened) > abs(info[9] - opened) else info[9]
            fingers[index] = (opened, closed)
            for name, (source, multiplier, offset) in mimics.items():
                if source == driver and name in self.joints:
                    follower = self.joints[name]
                    fingers[follower] = (multiplier * opened + offset, multiplier * closed + offset)
                    self._effort[follower], self._speed[follower] = self._effort[index], self._speed[index]
        return fingers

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
        self._reference = np.array(arm_q, dtype=float)

    def command_arm(self, arm_q: np.ndarray, velocities: np.ndarray | None = None) -> None:
        """Send the arm's motors towards ``arm_q`` (n_joints,) [rad] (and ``velocities`` [rad/s]); :meth:`step`
        moves it, within each joint's effort and velocity limits."""
        velocities = np.zeros(len(self._arm)) if velocities is None else np.asarray(velocities, dtype=float)
        for index, angle, velocity in zip(self._arm, np.asarray(arm_q, dtype=float), velocities):
            self._drive(index, angle, velocity)
        self._reference = np.array(arm_q, dtype=float)

    def step(self, n: int = 1) -> None:
        """Advance the physics by ``n`` time steps, noting after each the contacts, the arm's tracking error
        and how the held object's grasp holds."""
        for _ in range(n):
            pybullet.stepSimulation(physicsClientId=self.client)
            self.time += TIME_STEP
            self._note_contacts()
            gap = float(np.abs(self.arm() - self._reference).max())
            worst = self.tracking.setdefault(self.phase, [0.0, round(self.time, 6)])
            if gap > worst[0]:
                worst[:] = [gap, round(self.time, 6)]
            if self._held is not None:
                self._check_grasp()

    def _note_contacts(self) -> None:
        """Open, extend or close each pair's contact interval, with its largest normal force."""
        now: dict[tuple[str, str], float] = {}
        for contact in pybullet.getContactPoints(physicsClientId=self.client):
            if contact[8] > TOUCH_DISTANCE:
                continue
            first, second = sorted((self._name(contact[1], contact[3]), self._name(contact[2], contact[4])))
            now[first, second] = max(now.get((first, second), 0.0), float(contact[9]))
        time = round(self.time, 6)
        for pair, force in now.items():
            intervals = self.contacts.setdefault(pair, [])
            if pair in self._touching:
                intervals[-1][1], intervals[-1][2] = time, max(intervals[-1][2], force)
            else:
                intervals.append([time, time, force])
        self._touching = set(now)

    def contact_intervals(self) -> list[dict]:
        """Every contact interval so far, JSON-ready, by when it began: bodies, from_s, to_s, max_normal_n."""
        rows = [
            {"bodies": list(pair), "from_s": start, "to_s": end, "max_normal_n": round(force, 4)}
            for pair, intervals in self.contacts.items()
            for start, end, force in intervals
        ]
        return sorted(rows, key=lambda row: (row["from_s"], row["bodies"]))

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

    def notes(self) -> dict:
        """A copy of what the steps noted so far (clock, contacts, tracking, grasps, the hold), to
        :meth:`restore_notes` with the physics' snapshot of the same moment."""
        return {
            "time": self.time,
            "contacts": {pair: [list(row) for row in rows] for pair, rows in self.contacts.items()},
            "touching": tuple(sorted(self._touching)),  # a tuple: a checkpoint holds data, no sets
            "tracking": {phase: list(worst) for phase, worst in self.tracking.items()},
            "phase": self.phase,
            "grasps": [dataclasses.replace(grasp) for grasp in self.grasps],
            "grip": self.grip(),
        }

    def restore_notes(self, notes: dict) -> None:
        """Back to :meth:`notes` (after :meth:`restore_state` to the same moment): the hold is made again as it
        was, without closing the fingers (the restored physics put them where they were)."""
        self.time, self.phase = notes["time"], notes["phase"]
        self.contacts = {pair: [list(row) for row in rows] for pair, rows in notes["contacts"].items()}
        self._touching = set(notes["touching"])
        self.tracking = {phase: list(worst) for phase, worst in notes["tracking"].items()}
        self.regrip(notes["grip"], notes["grasps"])

    def restart_clock(self) -> None:
        """Time 0 from now: the notes of the steps so far are forgotten (the grasps' times count from now)."""
        for grasp in self.grasps:
            for key in ("closed_s", "slipped_s", "dropped_s", "released_s"):
                if getattr(grasp, key) is not None:
                    setattr(grasp, key, round(getattr(grasp, key) - self.time, 6) + 0.0)  # never -0.0
        self.time, self.contacts, self._touching, self.tracking = 0.0, {}, set(), {}

    def save_state(self) -> int:
        """A snapshot of the physics (poses, velocities, contacts) to :meth:`restore_state` later.

        Constraints are not part of it, nor what the steps noted: :meth:`notes` and :meth:`restore_notes`.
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
        states = pybullet.getJointStates(self.robot, self._arm, physicsClientId=self.client)
        return np.array([state[0] for state in states])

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

    def add_tool(
        self,
        name: str,
        radius: float,
        handle: Sequence[float],
        position: Sequence[float] | np.ndarray,
        rgba: Sequence[float],
        *,
        mass: float = 0.0,
        friction: float = 0.6,
        grip_friction: float = 1.0,
    ) -> int:
        """Add a tool: a spherical head of ``radius`` [m] centred at ``position`` [m] (the body's origin, where its
        mass is; its surface's ``friction``) and a box handle along the body's +z, of ``handle`` (length, width,
        thickness) [m] from the head's centre, for the fingers to close on (a rubber grip: ``grip_friction``, the
        friction of the hold's constraint, :meth:`hold`; PyBullet's contact friction on the handle is 0, so that the
        fingers' contacts, squeezed by their position motors, do not grip it a second time, beyond that limit).
        The grasp frame's +z points back to the wrist: hand the tool over turned as the hand is
        (:meth:`robots.world.TaskWorld.held_pose`). In a world that is not acting (teaching: a person's hand
        carries the tool, :meth:`carry`) it is its head alone, as the camera saw it taught."""
        if not self.acting:
            return self.add_sphere(name, radius, position, rgba, mass=mass, friction=friction)
        length, width, thickness = map(float, handle)
        client, half = self.client, [0.5 * thickness, 0.5 * width, 0.5 * length]
        visual = pybullet.createVisualShape(
            pybullet.GEOM_BOX, halfExtents=half, rgbaColor=list(rgba), physicsClientId=client
        )
        collision = pybullet.createCollisionShape(pybullet.GEOM_BOX, halfExtents=half, physicsClientId=client)
        head = pybullet.createCollisionShape(pybullet.GEOM_SPHERE, radius=radius, physicsClientId=client)
        look = pybullet.createVisualShape(
            pybullet.GEOM_SPHERE, radius=radius, rgbaColor=list(rgba), specularColor=[0.0] * 3, physicsClientId=client
        )
        body = self.add_with_handle(
            name,
            (head, look),
            (collision, visual),
            position,
            mass=mass,
            handle_mass=0.01 * mass,
            handle_position=(0.0, 0.0, 0.5 * length),
            friction=friction,
            handle_friction=0.0,
        )
        self._grips[body, 0] = grip_friction
        return body

    def add_with_handle(
        self,
        name: str,
        base: tuple[int, int],
        handle: tuple[int, int],
        position: Sequence[float] | np.ndarray,
        *,
        mass: float,
        handle_mass: float,
        handle_position: Sequence[float],
        handle_orientation: Sequence[float] = (0.0, 0.0, 0.0, 1.0),
        friction: float,
        handle_friction: float,
    ) -> int:
        """Add a body of ``mass`` [kg] (static if 0) at ``position`` [m] with a handle: one link fixed to it at
        ``handle_position`` [m] and ``handle_orientation`` (quaternion x y z w) in the body's frame, of
        ``handle_mass`` [kg] (each part's inertia about its own origin, from its collision shape). ``base`` and
        ``handle`` are each (collision, visual) PyBullet shape ids; ``friction`` and ``handle_friction`` their
        surfaces' lateral friction."""
        if name in self.bodies:
            raise SettingsError(f"an object named {name!r} exists already")
        client = self.client
        body = pybullet.createMultiBody(
            mass,
            base[0],
            base[1],
            list(position),
            linkMasses=[handle_mass],
            linkCollisionShapeIndices=[handle[0]],
            linkVisualShapeIndices=[handle[1]],
            linkPositions=[list(handle_position)],
            linkOrientations=[list(handle_orientation)],
            linkInertialFramePositions=[[0.0, 0.0, 0.0]],
            linkInertialFrameOrientations=[[0.0, 0.0, 0.0, 1.0]],
            linkParentIndices=[0],
            linkJointTypes=[pybullet.JOINT_FIXED],
            linkJointAxis=[[0.0, 0.0, 1.0]],
            physicsClientId=client,
        )
        pybullet.changeDynamics(body, -1, lateralFriction=friction, physicsClientId=client)
        pybullet.changeDynamics(body, 0, lateralFriction=handle_friction, physicsClientId=client)
        self.bodies[name] = body
        return body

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

    def ground(self, name: str) -> None:
        """The robot stands on object ``name`` (the floor): no contact between them. With the base fixed, the
        soles' contact would carry nothing and only push the legs against their motors, at a third of a step's
        cost; everything else of the robot still collides with it. In a world that is not acting nothing changes:
        only the moving arm collides there, and it cannot reach the floor (a filter would reorder PyBullet's
        contact pairs, and the taught sets would differ in the last digits)."""
        body = self._body(name)
        if not self.acting:
            return
        for link in self.links.values():
            pybullet.setCollisionFilterPair(self.robot, body, link, -1, 0, physicsClientId=self.client)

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

    def hold(self, name: str, *, force: float = GRIP_FORCE) -> Grasp:
        """Close the hand's fingers on an object where it is (stepping the physics, :data:`CLOSE_SECONDS` at
        most); it is held if the closed fingers touch it on both sides, by a fixed constraint made then, at its
        pose in the hand, pulling with at most the grip's friction and never more than ``force`` [N] (see the
        module's description). Whatever supports it meanwhile (a person's hand, :meth:`carry`) is the caller's.

        Returns
        -------
        Grasp
            Also appended to :attr:`grasps`; ``held`` False if the fingers closed on nothing (or one side).

        Raises
        ------
        SettingsError
            If the hand holds something already, or the world is not acting (its fingers are fixed).
        """
        if self._held is not None:
            raise SettingsError(f"the hand holds {self.held!r} already")
        if not self._fingers:
            raise SettingsError(
                f"the {self.humanoid.name} hand has no finger joints to close"
                + ("" if self.acting else " in a world that is not acting (Simulation(..., acting=True))")
            )
        body = self._body(name)
        self._drive_fingers(closed=True)
        closed = np.array([shut for _, shut in self._fingers.values()])
        still, both, previous = 0, 0, self._finger_angles()
        squeeze: list[float] = []  # the jaws' normal force [N] at each step both have pressed on the object
        for _ in range(int(round(CLOSE_SECONDS / TIME_STEP))):
            self.step()
            angles = self._finger_angles()
            # Closed once both jaws have pressed on the object for SQUEEZE_STEPS, or every finger stopped (on
            # something, or shut).
            jaws, normal, friction = self._finger_touch(body)
            both, squeeze = (both + 1, [*squeeze, normal]) if jaws == {1, -1} else (0, [])
            done = (np.abs(angles - previous) < 1e-4) | (np.abs(angles - closed) < 1e-3)
            still, previous = (still + 1 if done.all() else 0), angles
            if both >= SQUEEZE_STEPS or still >= 5:
                break
        grasp = Grasp(name, round(self.time, 6), held=both > 0)
        self.grasps.append(grasp)
        if grasp.held:
            # The fingers stay where they closed, their motors holding them on the object: pressed further, two
            # jaws driven each by its own motor would push the object about in the hand.
            self._closed_at = angles
            for index, angle in zip(self._fingers, angles):
                self._drive(index, angle)
            grasp.limit_n = float(min(force, friction * self._finger_friction() * np.mean(squeeze)))
            self._attach(body, grasp, np.linalg.inv(self._hand_link_pose()) @ self.pose(body))
        return grasp

    def _hand_link_pose(self) -> np.ndarray:
        """The hand link's centre-of-mass frame, shape (4, 4): a constraint's frame on a link is relative to it."""
        hand = self.links[self.humanoid.hand_frame]
        state = pybullet.getLinkState(self.robot, hand, computeForwardKinematics=True, physicsClientId=self.client)
        return pose_matrix(state[0], state[1])

    def _attach(self, body: int, grasp: Grasp, in_hand: np.ndarray) -> None:
        """The hold: a fixed constraint from the hand link to ``body`` at ``in_hand`` (4, 4), at most grasp.limit_n."""
        position, quaternion = pose_parts(in_hand)
        constraint = pybullet.createConstraint(
            self.robot,
            self.links[self.humanoid.hand_frame],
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
        pybullet.changeConstraint(constraint, maxForce=grasp.limit_n, physicsClientId=self.client)
        self._held, self._apart = (body, constraint, in_hand, grasp), 0

    def _finger_angles(self) -> np.ndarray:
        states = pybullet.getJointStates(self.robot, list(self._fingers), physicsClientId=self.client)
        return np.array([state[0] for state in states])

    def _drive_fingers(self, *, closed: bool) -> None:
        for index, (opened, shut) in self._fingers.items():
            self._drive(index, shut if closed else opened)

    def _finger_friction(self) -> float:
        link = next(iter(self._fingers))
        return float(pybullet.getDynamicsInfo(self.robot, link, physicsClientId=self.client)[1])

    def _finger_touch(self, body: int, within: float = TOUCH_DISTANCE) -> tuple[set[int], float, float]:
        """Which jaws of the hand are ``within`` [m] of ``body`` (+1, -1: :meth:`_jaws`), the sum of their normal
        forces [N], and the largest friction coefficient of the object's parts they touch."""
        sides, normal, friction = set(), 0.0, 0.0
        for contact in pybullet.getContactPoints(self.robot, body, physicsClientId=self.client):
            if contact[3] in self._jaw_of and contact[8] <= within:
                sides.add(self._jaw_of[contact[3]])
                normal += float(contact[9])
                part = self._grips.get((body, contact[4]))
                if part is None:
                    part = pybullet.getDynamicsInfo(body, contact[4], physicsClientId=self.client)[1]
                friction = max(friction, float(part))
        return sides, normal, friction

    def _jaws(self) -> dict[int, int]:
        """Each finger link's jaw: the sign of its origin's y in the hand frame with the fingers open (the axis
        they close along)."""
        to_hand = np.linalg.inv(self.link_pose(self.humanoid.hand_frame))
        return {
            link: 1 if (to_hand @ self.link_pose(self._link_names[link]))[1, 3] > 0 else -1
            for link in self._finger_links
        }

    def _check_grasp(self) -> None:
        """One step of the hold: its load, whether the object slid in the hand, whether the hold gives way."""
        assert self._held is not None
        body, constraint, in_hand, grasp = self._held
        load = float(np.linalg.norm(pybullet.getConstraintState(constraint, physicsClientId=self.client)[:3]))
        grasp.max_load_n = max(grasp.max_load_n, load)
        shift = np.linalg.norm((self._hand_link_pose() @ in_hand)[:3, 3] - self.position(body))
        if grasp.slipped_s is None and shift > SLIP_DISTANCE:
            grasp.slipped_s = round(self.time, 6)
        self._apart = 0 if self._finger_touch(body, GRIP_GAP)[0] == {1, -1} else self._apart + 1
        if self._apart >= DROP_STEPS:
            pybullet.removeConstraint(constraint, physicsClientId=self.client)
            grasp.dropped_s = round(self.time, 6)
            self._held = None

    def release(self) -> None:
        """Let go: the hold's constraint goes (if any) and the fingers open; the object falls when stepped."""
        if self._held is not None:
            pybullet.removeConstraint(self._held[1], physicsClientId=self.client)
            self._held[3].released_s = round(self.time, 6)
            self._held = None
        self._drive_fingers(closed=False)

    def open_hand(self) -> None:
        """Put the fingers open, at rest (a teleport, to set a world up), letting go of what they held."""
        self.release()
        for index, (opened, _) in self._fingers.items():
            pybullet.resetJointState(self.robot, index, opened, 0.0, physicsClientId=self.client)

    def grip(self) -> dict | None:
        """How the hand holds what it holds now, to :meth:`regrip` after a restored snapshot (None: nothing)."""
        if self._held is None:
            return None
        body, _, in_hand, grasp = self._held
        return {
            "body": self._name(body, -1),
            "in_hand": in_hand.tolist(),
            "grasp": len(self.grasps) - 1,
            "fingers": self._closed_at.tolist(),
        }

    def regrip(self, grip: dict | None, grasps: Sequence[Grasp]) -> None:
        """The hold of a :meth:`grip` record again (no closing, no stepping: the fingers are where a restored
        snapshot put them), with the grasp records as they were then."""
        if self._held is not None:
            pybullet.removeConstraint(self._held[1], physicsClientId=self.client)
            self._held = None
        self.grasps = [dataclasses.replace(grasp) for grasp in grasps]
        if grip is not None:
            grasp = self.grasps[grip["grasp"]]
            # The fingers' motors hold them where they closed, as before the snapshot.
            self._closed_at = np.array(grip["fingers"])
            for index, angle in zip(self._fingers, self._closed_at):
                self._drive(index, angle)
            self._attach(self._body(grip["body"]), grasp, np.array(grip["in_hand"]))

    @property
    def held(self) -> str | None:
        """Name of the object the hand holds, if any."""
        if self._held is None:
            return None
        return next(name for name, body in self.bodies.items() if body == self._held[0])

    # ------------------------------------------------------------------ a person's hand

    def carry(self, name: str, position: Sequence[float] | np.ndarray, *, force: float = GRIP_FORCE) -> None:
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
