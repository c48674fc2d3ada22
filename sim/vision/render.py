r"""Stereo rendering from the iCub's eye cameras with PyBullet's CPU renderer.

Camera frame (as :mod:`sim.robot.camera`): the eye link's axes, ``z`` along the optical axis,
``x`` to the image right, ``y`` to the image bottom; image coordinates ``(u, v)`` in px from the
image's top-left corner. Pinhole intrinsics with the principal point at the image centre:

.. math::  u = f x / z + W / 2, \quad v = f y / z + H / 2 .

PyBullet's TinyRenderer samples pixel (row ``i``, column ``j``) at the image point
``(u, v) = (j, i + 1)`` (:data:`PIXEL_SAMPLE`; it rasterises bottom-up rows at integer
coordinates): its depth back-projects onto the surface to 1e-7 m there, and up to a pixel off
with the naive pixel centre ``(j + 0.5, i + 0.5)``. :meth:`View.pixel_to_image` applies it.

OpenGL's camera looks along its ``-z`` with ``y`` up, so the view matrix uses the axes
``(x, -y, -z)``; the projection is the symmetric frustum of the same focal length (px), and the
depth buffer ``d`` in [0, 1] is linearised to the distance along the optical axis,
``z = f n / (f - (f - n) d)`` (near ``n``, far ``f``; background at ``d = 1`` becomes ``inf``).
Everything is in the world frame of :mod:`sim.robot.world` (m); every PyBullet call names its
client.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from sim.robot.camera import GAZE_JOINTS, CameraConfig

#: the URDF links of the iCub's eyes (left, right)
EYE_LINKS: tuple[str, str] = ("l_eye", "r_eye")
#: image point (u, v) - (column, row) of a pixel's sample with ER_TINY_RENDERER (module doc)
PIXEL_SAMPLE: tuple[float, float] = (0.0, 1.0)


@dataclass(frozen=True)
class RenderConfig:
    """Clipping planes (m) and the renderer's light; the image size (px) and focal length (px)
    of the camera being rendered.

    ``light_direction`` (world) points towards the light; no shadows (cheaper; cast shadows
    would add edges that belong to no object). The intrinsics are not params of their own: they
    are the eye cameras' (:class:`sim.robot.camera.CameraConfig` of the World), bound at run
    time with :meth:`with_camera` (``0`` until then, which :func:`render_view` refuses).
    """

    near: float
    far: float
    light_direction: tuple[float, float, float]
    ambient: float
    diffuse: float
    specular: float
    width: int = field(default=0, metadata={"param": False})
    height: int = field(default=0, metadata={"param": False})
    focal_px: float = field(default=0.0, metadata={"param": False})

    def with_camera(self, camera: CameraConfig) -> RenderConfig:
        """The same rendering with the intrinsics of a :class:`~sim.robot.camera.CameraConfig`."""
        return replace(self, width=camera.width, height=camera.height, focal_px=camera.focal_px)


@dataclass(frozen=True)
class View:
    """One rendered camera image with its pose.

    ``rgb`` (H, W, 3) uint8; ``depth`` (H, W) distance along the optical axis (m, ``inf`` where
    nothing was drawn); ``segmentation`` (H, W) int PyBullet unique id of the body seen (-1:
    none); ``position`` (3,) camera centre and ``rotation`` (3, 3) camera axes as columns, world
    frame; ``focal_px`` (px); ``sample_offset`` the image point of pixel (0, 0) (px).
    """

    rgb: NDArray[np.uint8]
    depth: NDArray[np.float64]
    segmentation: NDArray[np.int64]
    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    focal_px: float
    sample_offset: tuple[float, float] = PIXEL_SAMPLE

    def pixel_to_image(self, xy: ArrayLike) -> NDArray[np.float64]:
        """Image coordinates (..., 2) of pixel-grid positions ``(x, y) = (column, row)``."""
        return np.asarray(xy, dtype=float) + np.asarray(self.sample_offset)

    def image_to_pixel(self, uv: ArrayLike) -> NDArray[np.int64]:
        """Nearest pixel (..., 2) as (column, row) of image points ``uv``, clipped to the image."""
        h, w = self.shape
        xy = np.rint(np.asarray(uv, dtype=float) - np.asarray(self.sample_offset)).astype(int)
        return np.clip(xy, 0, [w - 1, h - 1])

    @property
    def shape(self) -> tuple[int, int]:
        """(height, width) in px."""
        return self.depth.shape

    @property
    def principal_point(self) -> NDArray[np.float64]:
        """(cx, cy) = (W / 2, H / 2), px."""
        h, w = self.shape
        return np.array([w / 2.0, h / 2.0])

    def to_camera(self, points: ArrayLike) -> NDArray[np.float64]:
        """World points (..., 3) in the camera frame (..., 3)."""
        return (np.asarray(points, dtype=float) - self.position) @ self.rotation

    def project(self, points: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Pixels (..., 2) and depths along the optical axis (...,) of world points (..., 3)."""
        local = self.to_camera(points)
        z = local[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            uv = self.focal_px * local[..., :2] / z[..., None] + self.principal_point
        return uv, z

    def back_project(self, uv: ArrayLike, z: ArrayLike) -> NDArray[np.float64]:
        """World points (..., 3) of pixels ``uv`` (..., 2) at optical-axis depths ``z`` (...)."""
        z = np.asarray(z, dtype=float)
        xy = (np.asarray(uv, dtype=float) - self.principal_point) * (z / self.focal_px)[..., None]
        local = np.concatenate([xy, z[..., None]], axis=-1)
        return local @ self.rotation.T + self.position


@dataclass(frozen=True)
class StereoPair:
    """The two eye views (left, right) rendered at the same instant."""

    left: View
    right: View

    @property
    def baseline(self) -> float:
        """Distance between the camera centres (m)."""
        return float(np.linalg.norm(self.left.position - self.right.position))

    @property
    def centre(self) -> NDArray[np.float64]:
        """Cyclopean viewpoint (3,): midway between the camera centres (world, m)."""
        return 0.5 * (self.left.position + self.right.position)

    def eye(self, name: str) -> View:
        """``"left"`` or ``"right"``."""
        if name not in ("left", "right"):
            raise ValueError(f"eye must be 'left' or 'right', not {name!r}")
        return self.left if name == "left" else self.right

    def other(self, name: str) -> View:
        """The view of the other eye than ``name``."""
        return self.eye("right" if name == "left" else "left")


def view_matrix(position: ArrayLike, rotation: ArrayLike) -> list[float]:
    """OpenGL view matrix (16, column-major) of a camera at ``position`` with pinhole axes
    ``rotation`` (3, 3, columns; world frame)."""
    r = np.asarray(rotation, dtype=float) * np.array([1.0, -1.0, -1.0])  # (x, -y, -z)
    m = np.eye(4)
    m[:3, :3] = r.T
    m[:3, 3] = -r.T @ np.asarray(position, dtype=float)
    return m.flatten(order="F").tolist()


def projection_matrix(config: RenderConfig) -> list[float]:
    """OpenGL projection matrix (16, column-major): symmetric frustum of ``focal_px``."""
    c = config
    n, f = c.near, c.far
    m = np.zeros((4, 4))
    m[0, 0] = 2.0 * c.focal_px / c.width
    m[1, 1] = 2.0 * c.focal_px / c.height
    m[2, 2] = -(f + n) / (f - n)
    m[2, 3] = -2.0 * f * n / (f - n)
    m[3, 2] = -1.0
    return m.flatten(order="F").tolist()


def linearise_depth(buffer: ArrayLike, near: float, far: float) -> NDArray[np.float64]:
    """Optical-axis distance (m) from the OpenGL depth buffer (values in [0, 1]); ``inf`` at 1."""
    d = np.asarray(buffer, dtype=float)
    z = far * near / (far - (far - near) * d)
    return np.where(d >= 1.0 - 1e-7, np.inf, z)


def render_view(
    client: int, position: ArrayLike, rotation: ArrayLike, config: RenderConfig
) -> View:
    """Render RGB, depth and segmentation from one camera pose with ``ER_TINY_RENDERER``."""
    c = config
    if c.width <= 0 or c.height <= 0 or c.focal_px <= 0.0:
        raise ValueError(
            "RenderConfig has no camera intrinsics: bind them with "
            "config.with_camera(world.config.camera)"
        )
    pos = np.asarray(position, dtype=float)
    rot = np.asarray(rotation, dtype=float)
    _, _, rgba, depth, seg = pb.getCameraImage(
        c.width,
        c.height,
        viewMatrix=view_matrix(pos, rot),
        projectionMatrix=projection_matrix(c),
        lightDirection=list(c.light_direction),
        lightAmbientCoeff=c.ambient,
        lightDiffuseCoeff=c.diffuse,
        lightSpecularCoeff=c.specular,
        shadow=0,
        renderer=pb.ER_TINY_RENDERER,
        physicsClientId=client,
    )
    rgb = np.asarray(rgba, dtype=np.uint8).reshape(c.height, c.width, 4)[..., :3]
    z = linearise_depth(np.asarray(depth, dtype=float).reshape(c.height, c.width), c.near, c.far)
    segmentation = np.asarray(seg, dtype=np.int64).reshape(c.height, c.width)
    return View(rgb.copy(), z, segmentation, pos, rot, float(c.focal_px))


def look_at_rig(
    centre: ArrayLike,
    target: ArrayLike,
    baseline: float = 0.068,
    up: ArrayLike = (0.0, 0.0, 1.0),
) -> tuple[tuple[NDArray, NDArray], tuple[NDArray, NDArray]]:
    """Poses ((position, rotation) left, right) of two parallel pinhole cameras ``baseline``
    (m) apart about ``centre`` (world), both looking at ``target``, image rows along
    ``-up`` (default: iCub's 68 mm interocular distance)."""
    c = np.asarray(centre, dtype=float)
    z = np.asarray(target, dtype=float) - c
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-9:
        raise ValueError("the viewing direction is parallel to 'up': choose another 'up'")
    x /= np.linalg.norm(x)
    r = np.column_stack([x, np.cross(z, x), z])
    return (c - 0.5 * baseline * x, r), (c + 0.5 * baseline * x, r)


def render_stereo_poses(
    client: int,
    poses: tuple[tuple[ArrayLike, ArrayLike], tuple[ArrayLike, ArrayLike]],
    config: RenderConfig,
) -> StereoPair:
    """Render a stereo pair at given ((position, rotation) left, right) camera poses."""
    return StereoPair(*(render_view(client, p, r, config) for p, r in poses))


def link_pose(client: int, body: int, link: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Position (3,) and axes (3, 3, columns) of a link frame, world frame."""
    s = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=client)
    return np.asarray(s[4], dtype=float), np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)


def render_stereo(
    client: int,
    body: int,
    left_link: int,
    right_link: int,
    config: RenderConfig,
) -> StereoPair:
    """Render both eyes of ``body`` (the eye links' frames are the cameras)."""
    poses = (link_pose(client, body, left_link), link_pose(client, body, right_link))
    return render_stereo_poses(client, poses, config)


def eye_poses(world) -> tuple[tuple[NDArray, NDArray], tuple[NDArray, NDArray]]:
    """Camera poses (left, right) of the eye links of a :class:`sim.robot.world.World`."""
    return tuple(link_pose(world.client, world.robot, world.links[n]) for n in EYE_LINKS)


def render_world_stereo(world, config: RenderConfig) -> StereoPair:
    """Render the two eyes (``l_eye``, ``r_eye``) of a :class:`sim.robot.world.World` (robot
    included) with the world camera's intrinsics."""
    cfg = config.with_camera(world.config.camera)
    return render_stereo_poses(world.client, eye_poses(world), cfg)


def fixate(world, point: ArrayLike, iterations: int = 30, tolerance_px: float = 0.5) -> float:
    """Turn the world's gaze (eyes and neck, as its gaze controller) so that ``point`` (world,
    m) projects to the right eye's image centre; the joints are set kinematically and
    ``world.q_gaze`` holds them. Returns the remaining retinal error (px)."""
    p = np.asarray(point, dtype=float)
    cam = world.camera
    c = world.client
    # the left eye pans with the right (version) where the model has the joint; the reduced
    # model of sim.robot.icub_model freezes it, and eye_poses reads the links as they are
    version = "l_eye_pan_joint" in world.joints
    names = (*GAZE_JOINTS, "l_eye_pan_joint")[: len(GAZE_JOINTS) + version]
    err = float("inf")
    for _ in range(iterations):
        xi = cam.retinal_error(p)
        err = float(np.linalg.norm(xi))
        if err < tolerance_px:
            break
        q = np.clip(world.q_gaze + cam.gaze_velocity(p, -xi), cam.lower, cam.upper)
        world.q_gaze = q
        for n, v in zip(names, (*q, q[1])[: len(names)], strict=True):
            pb.resetJointState(world.robot, world.joints[n].index, float(v), 0.0, physicsClientId=c)
    return err
