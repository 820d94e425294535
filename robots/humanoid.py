"""The humanoid: a robot model from example-robot-data in Pinocchio, base fixed, one arm free to move.

Everything except the moving arm stands still in a *posture*: the SRDF's half-sitting configuration (legs,
torso, the other arm, the head), with a few joints overridden by the scene (for example the head pitched
down to look at a table). Frames are expressed in the robot's base frame (Talos: ``base_link``, the pelvis;
with the base fixed it is Pinocchio's world frame): x forward, y to the robot's left, z up, metres.

Forward kinematics of the arm runs in two ways that must agree:

- :meth:`Humanoid.frame_pose`: Pinocchio on the full model (the reference, one configuration at a time);
- :meth:`Humanoid.hand_poses`: a numba product of exponentials over the arm chain, extracted once from the
  Pinocchio model under the posture. It is the inner loop of the evolutionary executor: about 0.5 us per
  configuration here, against 2 to 3.5 us for Pinocchio's forwardKinematics + updateFramePlacement driven
  from a Python loop.
"""

from __future__ import annotations

import sysconfig
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
from numba import njit

from cgda.errors import SettingsError, UnknownChoiceError


@dataclass(frozen=True)
class ArmSpec:
    """One arm of a model: its joints, root to tip, and where it holds things.

    Attributes
    ----------
    joints : tuple of str
        Revolute joints of the arm, from the shoulder to the wrist, forming one serial chain.
    hand_frame : str
        The URDF frame the held object is attached to.
    grasp_offset : tuple of 3 float
        The grasp point in ``hand_frame`` [m]: where a held object's centre sits (between the fingers).
    """

    joints: tuple[str, ...]
    hand_frame: str
    grasp_offset: tuple[float, float, float]


@dataclass(frozen=True)
class ModelSpec:
    """Where a model's files are (relative to example-robot-data's ``robots`` folder) and its named parts.

    Attributes
    ----------
    urdf, srdf : str
    reference : str
        The SRDF reference configuration every non-arm joint takes.
    arms : dict of str to ArmSpec
    camera_frame : str
        The head camera's frame.
    camera_to_optical : tuple of 9 float
        Row-major rotation whose columns are the optical axes (x right, y down, z forward) expressed in the
        camera frame: pose of the optical frame = pose of the camera frame @ it. Identity where the URDF has an
        optical frame already.
    """

    urdf: str
    srdf: str
    reference: str
    arms: dict[str, ArmSpec]
    camera_frame: str
    camera_to_optical: tuple[float, ...] = (1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0)


# ROS body frames (x forward, y left, z up) seen in the optical convention.
_BODY_TO_OPTICAL = (0.0, 0.0, 1.0, -1.0, 0.0, 0.0, 0.0, -1.0, 0.0)

MODELS: dict[str, ModelSpec] = {
    "talos": ModelSpec(
        urdf="talos_data/robots/talos_reduced.urdf",
        srdf="talos_data/srdf/talos.srdf",
        reference="half_sitting",
        arms={
            side: ArmSpec(
                joints=tuple(f"arm_{side}_{k}_joint" for k in range(1, 8)),
                hand_frame=f"gripper_{side}_base_link",
                # The fingertips reach 0.122 m along the gripper's -z; objects sit a little short of them.
                grasp_offset=(0.0, 0.0, -0.11),
            )
            for side in ("right", "left")
        },
        camera_frame="rgbd_optical_frame",
    ),
    "icub": ModelSpec(
        urdf="icub_description/robots/icub_reduced.urdf",
        srdf="icub_description/srdf/icub.srdf",
        reference="half_sitting",
        arms={
            side: ArmSpec(
                joints=tuple(
                    f"{side[0]}_{name}"
                    for name in (
                        "shoulder_pitch",
                        "shoulder_roll",
                        "shoulder_yaw",
                        "elbow",
                        "wrist_prosup",
                        "wrist_pitch",
                        "wrist_yaw",
                    )
                ),
                hand_frame=f"{side[0]}_hand",
                grasp_offset=(0.0, 0.0, 0.0),
            )
            for side in ("right", "left")
        },
        camera_frame="head",
        camera_to_optical=_BODY_TO_OPTICAL,
    ),
    "romeo": ModelSpec(
        urdf="romeo_description/urdf/romeo_small.urdf",
        srdf="romeo_description/srdf/romeo_small.srdf",
        reference="half_sitting",
        arms={
            side: ArmSpec(
                joints=tuple(
                    f"{side[0].upper()}{name}"
                    for name in (
                        "ShoulderPitch",
                        "ShoulderYaw",
                        "ElbowRoll",
                        "ElbowYaw",
                        "WristRoll",
                        "WristYaw",
                        "WristPitch",
                    )
                ),
                hand_frame=f"{side[0]}_wrist",
                grasp_offset=(0.0, 0.0, 0.0),
            )
            for side in ("right", "left")
        },
        camera_frame="CameraDepth_frame",
        camera_to_optical=_BODY_TO_OPTICAL,
    ),
}


def share_directory() -> Path:
    """The ``share`` folder that holds ``example-robot-data`` (the package directory its URDFs refer to).

    example-robot-data 6 ships data only, inside the cmeel prefix that also holds Pinocchio.
    """
    candidates = [parent for parent in Path(pin.__file__).resolve().parents if parent.name == "cmeel.prefix"]
    candidates.append(Path(sysconfig.get_paths()["purelib"]) / "cmeel.prefix")
    for prefix in candidates:
        share = prefix / "share"
        if (share / "example-robot-data" / "robots").is_dir():
            return share
    raise SettingsError("example-robot-data not found: install it with `pip install example-robot-data`")


def robots_directory() -> Path:
    """example-robot-data's ``robots`` folder (one sub-folder per robot)."""
    return share_directory() / "example-robot-data" / "robots"


_CHECKED: set[str] = set()


def check_urdf(model: str) -> None:
    """Check, with yourdfpy, that a model's URDF is one a task can run: it has the head camera's frame, every arm
    joint has position, effort and velocity limits, and every mesh it names exists (once per model).

    Raises
    ------
    UnknownChoiceError
        For a model not in :data:`MODELS`.
    SettingsError
        Naming the URDF and what is missing.
    """
    if model in _CHECKED:
        return
    if model not in MODELS:
        raise UnknownChoiceError("robot model", model, MODELS)
    import yourdfpy

    spec = MODELS[model]
    path = robots_directory() / spec.urdf
    try:
        urdf = yourdfpy.URDF.load(str(path), load_meshes=False, build_scene_graph=False)
    except Exception as error:  # yourdfpy raises whatever its XML parser does
        raise SettingsError(f"{path}: not a readable URDF ({error})") from None
    problems = []
    if spec.camera_frame not in urdf.link_map:
        problems.append(f"no head camera frame {spec.camera_frame!r}")
    for arm in spec.arms.values():
        for name in arm.joints:
            joint = urdf.joint_map.get(name)
            limit = None if joint is None else joint.limit
            if limit is None or limit.lower is None or limit.upper is None or not limit.lower < limit.upper:
                problems.append(f"arm joint {name!r} without position limits")
            elif not (limit.effort or 0.0) > 0.0 or not (limit.velocity or 0.0) > 0.0:
                problems.append(f"arm joint {name!r} without effort or velocity limits")
    share = share_directory()
    for link in urdf.robot.links:
        for shape in [*link.visuals, *link.collisions]:
            mesh = shape.geometry.mesh
            if mesh is not None and not (share / mesh.filename.removeprefix("package://")).is_file():
                problems.append(f"missing mesh {mesh.filename}")
    if problems:
        raise SettingsError(f"{path}: robot {model!r} cannot run a task: {'; '.join(problems[:5])}")
    _CHECKED.add(model)


# Axis of each Pinocchio revolute joint type, in the joint's own frame.
_AXES = {"JointModelRX": (1.0, 0.0, 0.0), "JointModelRY": (0.0, 1.0, 0.0), "JointModelRZ": (0.0, 0.0, 1.0)}


def _joint_axis(joint: pin.JointModel) -> np.ndarray:
    kind = joint.shortname()
    if kind in _AXES:
        return np.array(_AXES[kind])
    if kind == "JointModelRevoluteUnaligned":
        return np.array(joint.extract().axis, dtype=float)
    raise SettingsError(f"arm joint of type {kind}: only revolute joints are supported")


class Humanoid:
    """A humanoid standing with its base fixed, in a posture, moving one arm.

    Parameters
    ----------
    model : str
        A key of :data:`MODELS` ("talos", "icub", "romeo").
    arm : {"right", "left"}
    posture : mapping of joint name to angle [rad], optional
        Overrides of the SRDF reference configuration (for example ``{"head_1_joint": 0.785}``).
    reach : float
        How far beyond the arm's grasp point a held tool's centre is [m], along the grasp offset (a brush on a
        handle, whose head is clear of the fingers); 0 holds objects at the grasp point.

    Attributes
    ----------
    name : str
    spec : ModelSpec
    urdf_path : Path
    model : pinocchio.Model
    arm_joint_names : tuple of str, length n_joints
    lower, upper : array, shape (n_joints,)
        The arm's joint limits from the URDF [rad].
    speed : array, shape (n_joints,)
        The arm's velocity limits from the URDF [rad/s].
    hand_frame : str
        The URDF frame that holds objects; the grasp point is ``grasp_offset`` in it.
    grasp_offset : array, shape (3,)
        [m] in ``hand_frame``.
    camera_frame : str
    camera_to_optical : array, shape (3, 3)
        The optical axes in ``camera_frame``, as columns (identity for Talos).
    reference_configuration : array, shape (nq,)
        The posture, with the arm at its reference angles too.
    """

    def __init__(
        self,
        model: str = "talos",
        *,
        arm: str = "right",
        posture: Mapping[str, float] | None = None,
        reach: float = 0.0,
    ):
        if model not in MODELS:
            raise UnknownChoiceError("robot model", model, MODELS)
        spec = MODELS[model]
        if arm not in spec.arms:
            raise UnknownChoiceError("arm", arm, spec.arms)
        self.name, self.spec, self.arm = model, spec, arm
        robots = robots_directory()
        self.urdf_path = robots / spec.urdf
        self.model = pin.buildModelFromUrdf(str(self.urdf_path))
        self._data = self.model.createData()
        pin.loadReferenceConfigurations(self.model, str(robots / spec.srdf), False)
        q = np.array(self.model.referenceConfigurations[spec.reference], dtype=float)
        for joint, angle in (posture or {}).items():
            q[self._q_index(joint)] = angle
        self.reference_configuration = q
        self.posture = dict(posture or {})

        arm_spec = spec.arms[arm]
        self.arm_joint_names = arm_spec.joints
        self._arm_q = np.array([self._q_index(joint) for joint in arm_spec.joints])
        self.lower = np.array(self.model.lowerPositionLimit[self._arm_q], dtype=float)
        self.upper = np.array(self.model.upperPositionLimit[self._arm_q], dtype=float)
        arm_v = [int(self.model.idx_vs[self.model.getJointId(joint)]) for joint in arm_spec.joints]
        self.speed = np.array(self.model.velocityLimit[arm_v], dtype=float)
        self.hand_frame = arm_spec.hand_frame
        offset = np.array(arm_spec.grasp_offset, dtype=float)
        length = np.linalg.norm(offset)
        self.grasp_offset = offset * (1.0 + reach / length) if length > 0 else offset + [0.0, 0.0, -reach]
        self.camera_frame = spec.camera_frame
        self.camera_to_optical = np.array(spec.camera_to_optical, dtype=float).reshape(3, 3)
        self._chain = self._extract_chain()

    # ------------------------------------------------------------------ Pinocchio on the full model

    def _q_index(self, joint: str) -> int:
        if not self.model.existJointName(joint):
            names = [n for n in self.model.names if n != "universe"]
            raise SettingsError(f"{self.name} has no joint {joint!r}; joints: {', '.join(names)}")
        joint_id = self.model.getJointId(joint)
        if self.model.nqs[joint_id] != 1:
            raise SettingsError(f"joint {joint!r} has {self.model.nqs[joint_id]} coordinates, expected 1")
        return int(self.model.idx_qs[joint_id])

    def _frame_id(self, frame: str) -> int:
        if not self.model.existFrame(frame):
            raise SettingsError(f"{self.name} has no frame {frame!r}")
        return int(self.model.getFrameId(frame))

    @property
    def n_joints(self) -> int:
        return len(self.arm_joint_names)

    @property
    def arm_reference(self) -> np.ndarray:
        """The arm's angles in the posture, shape (n_joints,) [rad]."""
        return self.reference_configuration[self._arm_q].copy()

    def configuration(self, arm_q: np.ndarray | None = None) -> np.ndarray:
        """The full configuration, shape (nq,): the posture with the arm at ``arm_q`` (n_joints,) [rad]."""
        q = self.reference_configuration.copy()
        if arm_q is not None:
            q[self._arm_q] = arm_q
        return q

    def frame_pose(self, frame: str, arm_q: np.ndarray | None = None) -> np.ndarray:
        """Pose of a URDF frame in the base frame by Pinocchio, shape (4, 4), for one arm configuration."""
        frame_id = self._frame_id(frame)
        pin.forwardKinematics(self.model, self._data, self.configuration(arm_q))
        return np.array(pin.updateFramePlacement(self.model, self._data, frame_id).homogeneous)

    def camera_pose(self, arm_q: np.ndarray | None = None) -> np.ndarray:
        """Pose of the head camera in the optical convention (x right, y down, z forward), shape (4, 4)."""
        pose = self.frame_pose(self.camera_frame, arm_q)
        pose[:3, :3] = pose[:3, :3] @ self.camera_to_optical
        return pose

    # ------------------------------------------------------------------ the arm chain, compiled

    def _extract_chain(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The arm as a product of exponentials under the posture.

        Returns
        -------
        base : array, shape (4, 4)
            Pose of the first arm joint's frame at zero angle, in the base frame.
        placements : array, shape (n_joints, 4, 4)
            Placement k: from joint k's frame (after its rotation) to joint k+1's frame; the last one goes
            from the last joint to the grasp point.
        axes : array, shape (n_joints, 3)
            Each joint's rotation axis in its own frame (unit).
        """
        model = self.model
        ids = [model.getJointId(joint) for joint in self.arm_joint_names]
        for parent, child in zip(ids, ids[1:]):
            if model.parents[child] != parent:
                raise SettingsError(f"arm joints of {self.name} do not form one chain at {model.names[child]}")
        pin.forwardKinematics(model, self._data, self.reference_configuration)
        base = self._data.oMi[model.parents[ids[0]]] * model.jointPlacements[ids[0]]
        hand = model.frames[self._frame_id(self.hand_frame)]
        if hand.parentJoint != ids[-1]:
            raise SettingsError(f"hand frame {self.hand_frame!r} does not hang from {self.arm_joint_names[-1]}")
        grasp = hand.placement * pin.SE3(np.eye(3), self.grasp_offset)
        placements = [model.jointPlacements[j].homogeneous for j in ids[1:]] + [grasp.homogeneous]
        axes = np.array([_joint_axis(model.joints[j]) for j in ids])
        return (
            np.array(base.homogeneous),
            np.ascontiguousarray(placements),
            axes / np.linalg.norm(axes, axis=1)[:, None],
        )

    def hand_poses(self, arm_q: np.ndarray) -> np.ndarray:
        """Batch forward kinematics: poses of the grasp point in the base frame.

        Parameters
        ----------
        arm_q : array, shape (n, n_joints) or (n_joints,)
            Arm configurations [rad].

        Returns
        -------
        array, shape (n, 4, 4) (or (4, 4) for one configuration)
        """
        q = np.asarray(arm_q, dtype=float)
        single = q.ndim == 1
        q = np.ascontiguousarray(np.atleast_2d(q))
        if q.shape[1] != self.n_joints:
            raise ValueError(f"arm configurations have {q.shape[1]} angles, the arm has {self.n_joints} joints")
        out = np.empty((q.shape[0], 4, 4))
        _chain_poses(q, *self._chain, out)
        return out[0] if single else out

    def hand_positions(self, arm_q: np.ndarray) -> np.ndarray:
        """Grasp-point positions, shape (..., 3) [m], for configurations of shape (..., n_joints)."""
        q = np.asarray(arm_q, dtype=float)
        flat = np.ascontiguousarray(q.reshape(-1, self.n_joints))
        out = np.empty((flat.shape[0], 4, 4))
        _chain_poses(flat, *self._chain, out)
        return out[:, :3, 3].reshape(q.shape[:-1] + (3,))


@njit(cache=True, nogil=True)
def _times(a, b):
    """The product of 3 x 3 matrices ``a`` and ``b``, each a 9-tuple row by row: element (r, c) is
    ``a[r, 0] * b[0, c] + a[r, 1] * b[1, c] + a[r, 2] * b[2, c]``, summed in that order."""
    return (
        a[0] * b[0] + a[1] * b[3] + a[2] * b[6],
        a[0] * b[1] + a[1] * b[4] + a[2] * b[7],
        a[0] * b[2] + a[1] * b[5] + a[2] * b[8],
        a[3] * b[0] + a[4] * b[3] + a[5] * b[6],
        a[3] * b[1] + a[4] * b[4] + a[5] * b[7],
        a[3] * b[2] + a[4] * b[5] + a[5] * b[8],
        a[6] * b[0] + a[7] * b[3] + a[8] * b[6],
        a[6] * b[1] + a[7] * b[4] + a[8] * b[7],
        a[6] * b[2] + a[7] * b[5] + a[8] * b[8],
    )


@njit(cache=True, nogil=True)
def _chain_poses(q, base, placements, axes, out):
    """out[i] = base * R(axis_0, q[i,0]) * P_0 * R(axis_1, q[i,1]) * P_1 * ... (homogeneous transforms)."""
    n_joints = axes.shape[0]
    # Each joint's sine and cosine are kept while its angle repeats (the joints a search does not move, an arm
    # at rest): the same angle gives the same values, without the cost of computing them.
    angles, sines, cosines = np.full(n_joints, np.nan), np.empty(n_joints), np.empty(n_joints)
    for i in range(q.shape[0]):
        rotation = (
            base[0, 0],
            base[0, 1],
            base[0, 2],
            base[1, 0],
            base[1, 1],
            base[1, 2],
            base[2, 0],
            base[2, 1],
            base[2, 2],
        )
        p0, p1, p2 = base[0, 3], base[1, 3], base[2, 3]
        for k in range(n_joints):
            angle = q[i, k]
            if angle != angles[k]:
                angles[k], sines[k], cosines[k] = angle, np.sin(angle), np.cos(angle)
            s, c = sines[k], cosines[k]
            # Rodrigues: exp([axis] q) = I + sin q [axis] + (1 - cos q) [axis]^2.
            x, y, z = axes[k, 0], axes[k, 1], axes[k, 2]
            v = 1.0 - c
            rotation = _times(
                rotation,
                (
                    c + x * x * v,
                    x * y * v - z * s,
                    x * z * v + y * s,
                    y * x * v + z * s,
                    c + y * y * v,
                    y * z * v - x * s,
                    z * x * v - y * s,
                    z * y * v + x * s,
                    c + z * z * v,
                ),
            )
            # Then the fixed placement to the next joint (or to the grasp point).
            placement = placements[k]
            p0 += rotation[0] * placement[0, 3] + rotation[1] * placement[1, 3] + rotation[2] * placement[2, 3]
            p1 += rotation[3] * placement[0, 3] + rotation[4] * placement[1, 3] + rotation[5] * placement[2, 3]
            p2 += rotation[6] * placement[0, 3] + rotation[7] * placement[1, 3] + rotation[8] * placement[2, 3]
            rotation = _times(
                rotation,
                (
                    placement[0, 0],
                    placement[0, 1],
                    placement[0, 2],
                    placement[1, 0],
                    placement[1, 1],
                    placement[1, 2],
                    placement[2, 0],
                    placement[2, 1],
                    placement[2, 2],
                ),
            )
        for r in range(3):
            out[i, r, 0], out[i, r, 1], out[i, r, 2] = rotation[3 * r], rotation[3 * r + 1], rotation[3 * r + 2]
        out[i, 0, 3], out[i, 1, 3], out[i, 2, 3] = p0, p1, p2
        out[i, 3, :3] = 0.0
        out[i, 3, 3] = 1.0
