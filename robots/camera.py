"""The head RGB-D camera: PyBullet renders what the humanoid's head sees, in colour and metric depth.

Conventions (OpenCV's pinhole model):

- The camera's optical frame: x right, y down, z forward (along the optical axis).
- Pixel (u, v): column u from the left, row v from the top, pixel centres at integer coordinates; a point
  (X, Y, Z) in the optical frame projects to u = fx X / Z + cx, v = fy Y / Z + cy.
- Depth: the Z coordinate (distance along the optical axis, not along the ray) [m]; NaN where nothing is
  within the far plane.
- Poses: the optical frame in the robot's base frame, shape (4, 4); back-projected points are in the base frame.

Defaults follow Talos's head camera (an Orbbec Astra / Xtion-class sensor, as the lab's Kinect): 640 x 480,
horizontal field of view 1.0123 rad (58 deg, from the URDF's Gazebo sensor), hence fx = fy = 577 px.
Near plane 0.2 m: it clips the head's own shell around the lens, and a real structured-light sensor sees
nothing nearer than about 0.5 m anyway. Far plane 5 m: the room; farther is empty (NaN).
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass

import cv2
import numpy as np

from cgda.errors import SettingsError

# pybullet is imported where its start-up banner is silenced.
from robots.simulation import Simulation, pybullet, quiet

TALOS_HORIZONTAL_FOV = 1.01229096616  # [rad]
NEAR = 0.2  # [m]
FAR = 5.0  # [m]


@dataclass(frozen=True)
class Intrinsics:
    """A pinhole camera's intrinsics and clipping planes.

    Attributes
    ----------
    width, height : int
        [px]
    fx, fy : float
        Focal lengths [px].
    cx, cy : float
        Principal point [px] (pixel centres at integers).
    near, far : float
        Clipping planes [m].
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = NEAR
    far: float = FAR

    @classmethod
    def from_fov(
        cls,
        width: int = 640,
        height: int = 480,
        horizontal_fov: float = TALOS_HORIZONTAL_FOV,
        near: float = NEAR,
        far: float = FAR,
    ) -> Intrinsics:
        """Square pixels, principal point at the image centre, ``horizontal_fov`` [rad] across the width."""
        if width < 1 or height < 1:
            raise SettingsError(f"image size {width} x {height}: both must be >= 1")
        if not 0.0 < near < far:
            raise SettingsError(f"clipping planes near={near}, far={far}: need 0 < near < far")
        focal = 0.5 * width / np.tan(0.5 * horizontal_fov)
        return cls(width, height, focal, focal, 0.5 * (width - 1), 0.5 * (height - 1), near, far)

    @property
    def matrix(self) -> np.ndarray:
        """The camera matrix K, shape (3, 3)."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def gl_projection(self) -> np.ndarray:
        """OpenGL projection matrix, shape (4, 4), that renders these intrinsics exactly.

        Derived from u = fx X / Z + cx with the window's pixel u covering NDC [2u/w - 1, 2(u+1)/w - 1], and the
        image rows counted from the top as PyBullet returns them.
        """
        w, h, n, f = self.width, self.height, self.near, self.far
        return np.array(
            [
                [2.0 * self.fx / w, 0.0, (w - 2.0 * self.cx - 1.0) / w, 0.0],
                [0.0, 2.0 * self.fy / h, (2.0 * self.cy + 1.0 - h) / h, 0.0],
                [0.0, 0.0, -(f + n) / (f - n), -2.0 * f * n / (f - n)],
                [0.0, 0.0, -1.0, 0.0],
            ]
        )


# OpenGL's eye frame (x right, y up, looking along -z) seen from the optical frame.
_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def view_matrix(pose: np.ndarray) -> np.ndarray:
    """OpenGL view matrix, shape (4, 4), of a camera whose optical frame has ``pose`` (4, 4) in the world."""
    return _OPTICAL_TO_GL @ np.linalg.inv(pose)


def depth_from_buffer(buffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """Metric depth Z [m] from OpenGL's depth buffer values in [0, 1], same shape; NaN at the far plane."""
    buffer = np.asarray(buffer, dtype=np.float64)
    depth = far * near / (far - (far - near) * buffer)
    depth[buffer >= 1.0] = np.nan
    return depth


def back_project(
    depth: np.ndarray, intrinsics: Intrinsics, pose: np.ndarray, mask: np.ndarray | None = None
) -> np.ndarray:
    """3-D points seen at the pixels of a mask, in the world (base) frame.

    Parameters
    ----------
    depth : array, shape (height, width)
        [m], NaN where nothing was seen.
    intrinsics : Intrinsics
    pose : array, shape (4, 4)
        The optical frame in the world frame.
    mask : array of bool, shape (height, width), optional
        Pixels to back-project (all by default); pixels without depth are skipped.

    Returns
    -------
    array, shape (n_points, 3) [m]
    """
    rows, columns = np.nonzero(np.ones(depth.shape, dtype=bool) if mask is None else mask)
    return back_project_pixels(depth, intrinsics, pose, rows, columns)


def back_project_pixels(
    depth: np.ndarray, intrinsics: Intrinsics, pose: np.ndarray, rows: np.ndarray, columns: np.ndarray
) -> np.ndarray:
    """3-D points seen at pixels (rows v and columns u, shapes (n,)), in the world frame, shape (m, 3) [m].

    Pixels without depth are skipped, so m <= n.
    """
    z = depth[rows, columns]
    seen = np.isfinite(z)
    rows, columns, z = rows[seen], columns[seen], z[seen]
    camera = np.stack(
        [(columns - intrinsics.cx) / intrinsics.fx * z, (rows - intrinsics.cy) / intrinsics.fy * z, z], axis=1
    )
    return camera @ pose[:3, :3].T + pose[:3, 3]


def project(points: np.ndarray, intrinsics: Intrinsics, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels where world points appear.

    Parameters
    ----------
    points : array, shape (n, 3) [m], in the world frame
    pose : array, shape (4, 4), the optical frame in the world frame

    Returns
    -------
    pixels : array, shape (n, 2)
        (u, v) [px].
    depth : array, shape (n,)
        Z [m]; points behind the camera have depth <= 0 and meaningless pixels.
    """
    camera = (np.asarray(points, dtype=float) - pose[:3, 3]) @ pose[:3, :3]
    z = camera[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        pixels = np.stack(
            [intrinsics.fx * camera[:, 0] / z + intrinsics.cx, intrinsics.fy * camera[:, 1] / z + intrinsics.cy], axis=1
        )
    return pixels, z


def polygon_pixels(corners: np.ndarray, intrinsics: Intrinsics, pose: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows and columns, each shape (n_pixels,), of the pixels inside a convex polygon in the world (its
    ``corners``, shape (k, 3) [m], in order); none where a corner is behind the camera (``pose``, as in
    :func:`project`)."""
    pixels, depth = project(corners, intrinsics, pose)
    mask = np.zeros((intrinsics.height, intrinsics.width), dtype=np.uint8)
    if np.all(depth > 0.0):
        cv2.fillConvexPoly(mask, np.round(pixels).astype(np.int32), 1)
    rows, columns = np.nonzero(mask)
    return rows, columns


@dataclass(frozen=True)
class Frame:
    """One capture of the camera.

    Attributes
    ----------
    rgb : array of uint8, shape (height, width, 3)
    depth : array of float, shape (height, width)
        [m], NaN where nothing was seen.
    pose : array, shape (4, 4)
        The optical frame in the base frame at capture time.
    intrinsics : Intrinsics
    """

    rgb: np.ndarray
    depth: np.ndarray
    pose: np.ndarray
    intrinsics: Intrinsics


class Camera:
    """An RGB-D camera fixed to a frame of the humanoid (its head camera by default).

    Parameters
    ----------
    simulation : Simulation
    width, height : int
        [px]
    horizontal_fov : float
        [rad]
    near, far : float
        Clipping planes [m].
    cull : bool
        Hide the robot's static links (everything but the moving arm) that lie wholly outside this camera's
        view: the renderers transform every mesh whether it is seen or not, and Talos's legs and torso are
        most of its 160 000 triangles. The images do not change; other cameras in the same world would not see
        those links.
    frame : str, optional
        The robot frame it is attached to (the humanoid's camera frame by default); its axes must follow the
        optical convention or the humanoid's ``camera_to_optical`` rotation.

    Attributes
    ----------
    intrinsics : Intrinsics
    hidden_links : tuple of int
        Robot links hidden by culling.
    """

    def __init__(
        self,
        simulation: Simulation,
        *,
        width: int = 640,
        height: int = 480,
        horizontal_fov: float = TALOS_HORIZONTAL_FOV,
        near: float = NEAR,
        far: float = FAR,
        cull: bool = True,
        frame: str | None = None,
    ):
        self.simulation = simulation
        self.frame = frame or simulation.humanoid.camera_frame
        if self.frame not in simulation.links:
            raise SettingsError(f"the robot has no frame {self.frame!r} to attach a camera to")
        self.intrinsics = Intrinsics.from_fov(width, height, horizontal_fov, near, far)
        self._projection = self.intrinsics.gl_projection().T.ravel().tolist()
        self._renderer = (
            pybullet.ER_BULLET_HARDWARE_OPENGL if simulation.renderer == "egl" else pybullet.ER_TINY_RENDERER
        )
        self.hidden_links = self._cull() if cull else ()
        self._captures = 0

    def pose(self) -> np.ndarray:
        """The optical frame in the base frame, shape (4, 4)."""
        pose = self.simulation.link_pose(self.frame)
        pose[:3, :3] = pose[:3, :3] @ self.simulation.humanoid.camera_to_optical
        return pose

    def capture(self) -> Frame:
        """Render colour and depth from the camera's current pose."""
        pose = self.pose()
        view = view_matrix(pose).T.ravel().tolist()
        width, height = self.intrinsics.width, self.intrinsics.height
        # The EGL plugin prints its OpenGL vendor during its first two renders.
        with quiet() if self._captures < 2 else contextlib.nullcontext():
            _, _, rgba, depth_buffer, _ = pybullet.getCameraImage(
                width,
                height,
                view,
                self._projection,
                renderer=self._renderer,
                shadow=0,
                lightSpecularCoeff=0.0,
                flags=pybullet.ER_NO_SEGMENTATION_MASK,
                physicsClientId=self.simulation.client,
            )
        self._captures += 1
        rgb = np.ascontiguousarray(np.reshape(rgba, (height, width, 4))[:, :, :3], dtype=np.uint8)
        depth = depth_from_buffer(np.reshape(depth_buffer, (height, width)), self.intrinsics.near, self.intrinsics.far)
        return Frame(rgb, depth, pose, self.intrinsics)

    def _cull(self, margin: float = 0.05) -> tuple[int, ...]:
        """Hide static robot links whose bounding box, grown by ``margin`` [m], is outside the view frustum."""
        sim, k = self.simulation, self.intrinsics
        pose = self.pose()
        moving = sim.arm_links()
        with_visuals = {shape[1] for shape in pybullet.getVisualShapeData(sim.robot, physicsClientId=sim.client)}
        hidden = []
        for link in sorted(with_visuals - moving):
            low, high = (np.array(corner) for corner in pybullet.getAABB(sim.robot, link, physicsClientId=sim.client))
            if np.any(high - low <= 0.0):
                continue  # no collision shape to bound the visual: keep it
            low, high = low - margin, high + margin
            corners = np.array(
                [[x, y, z] for x in (low[0], high[0]) for y in (low[1], high[1]) for z in (low[2], high[2])]
            )
            X, Y, Z = ((corners - pose[:3, 3]) @ pose[:3, :3]).T
            # Each frustum side plane passes through the optical centre; a box is out if all corners are beyond one.
            outside = (
                np.all(Z < k.near)
                or np.all(Z > k.far)
                or np.all(k.fx * X + (k.cx + 0.5) * Z < 0.0)
                or np.all(k.fx * X - (k.width - 0.5 - k.cx) * Z > 0.0)
                or np.all(k.fy * Y + (k.cy + 0.5) * Z < 0.0)
                or np.all(k.fy * Y - (k.height - 0.5 - k.cy) * Z > 0.0)
            )
            if outside:
                sim.set_link_visible(link, False)
                hidden.append(link)
        return tuple(hidden)
