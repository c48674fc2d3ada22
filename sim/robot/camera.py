"""The eye camera: projection of world points, retinal error, and a gaze controller.

The camera sits at the ``r_eye`` link frame of the iCub URDF, whose axes follow the pinhole
convention: ``z`` along the optical axis, ``x`` to the image right, ``y`` to the image bottom.
Image coordinates ``(u, v)`` are pixels from the top-left corner; the retinal error of a point
is its projection minus the image centre (px), i.e. ``xi_e`` of the CDS (DESIGN.md; paper
section IV.B: the gaze is the image centre, so gaze point minus target = -(target - centre); we
keep the sign "target minus centre", whose attractor is the same, 0).

The gaze controller drives the eye (``eyes_tilt``; version: ``r_eye_pan_joint`` =
``l_eye_pan_joint``) and neck (``neck_pitch``, ``neck_yaw``) joints so that the retinal error
changes at a desired rate ``xi_e_dot`` (px/s), through the image Jacobian of the point
(interaction matrix) times the eye-link Jacobian, solved by weighted damped least squares (eyes
move more than the neck).
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np
import pybullet as pb
from numpy.typing import ArrayLike, NDArray

from sim.robot.icub_model import JointInfo, LinkJoints

#: Joints the gaze controller moves, in the order of its velocity vector.
GAZE_JOINTS: tuple[str, ...] = ("eyes_tilt", "r_eye_pan_joint", "neck_pitch", "neck_yaw")


_MINUS_EYE3 = -np.eye(3)
_MINUS_EYE3.flags.writeable = False


@functools.lru_cache(maxsize=8)
def _half_image(width: int, height: int) -> NDArray[np.float64]:
    """The image centre (2,), px (read only)."""
    c = np.array([width / 2.0, height / 2.0])
    c.flags.writeable = False
    return c


@dataclass(frozen=True)
class CameraConfig:
    """Pinhole intrinsics (iCub's 320 x 240 eye cameras, focal length in px)."""

    width: int
    height: int
    focal_px: float
    eye_weight: float
    neck_weight: float
    damping: float


def project(
    points_world: ArrayLike,
    cam_pos: ArrayLike,
    cam_rot: ArrayLike,
    config: CameraConfig,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Project world points (n, 3) into the image: pixels (n, 2) and depth (n,) along z (m).

    ``cam_rot`` (3, 3) has the camera axes as columns (world frame).
    """
    p = np.asarray(points_world, dtype=float)
    if p.ndim < 2:
        p = p.reshape(1, -1)
    local = (p - np.asarray(cam_pos, dtype=float)) @ np.asarray(cam_rot, dtype=float)
    z = local[:, 2]
    uv = config.focal_px * local[:, :2] / z[:, None]
    uv = uv + _half_image(config.width, config.height)
    return uv, z


def interaction_matrix(point_cam: ArrayLike, focal_px: float) -> NDArray[np.float64]:
    """d(u, v)/d(v_c, w_c) (2, 6) for a static point at ``point_cam`` (camera frame, m).

    The camera twist (linear ``v_c``, angular ``w_c``) is in the camera frame; the point moves
    as ``P_dot = -v_c - w_c x P`` relative to the camera.
    """
    x, y, z = np.asarray(point_cam, dtype=float)
    d_uv_dp = focal_px * np.array([[1.0 / z, 0.0, -x / z**2], [0.0, 1.0 / z, -y / z**2]])
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])  # [P]x
    # P_dot = -v + [P]x w
    return d_uv_dp @ np.hstack([_MINUS_EYE3, skew])


def _smallest_rotation(a: NDArray[np.float64], b: NDArray[np.float64]) -> NDArray[np.float64]:
    """The rotation (3, 3) of least angle taking unit vector ``a`` onto unit vector ``b``."""
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-9:
        raise ValueError("opposite directions: the fixation point is behind the camera")
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


class EyeCamera(LinkJoints):
    """Camera at the eye link of one body, with the gaze controller (see module docstring)."""

    names = GAZE_JOINTS
    config: CameraConfig

    def _prepare(self, joints: dict[str, JointInfo]) -> None:
        c = self.config
        self.weights = np.array([c.eye_weight, c.eye_weight, c.neck_weight, c.neck_weight])
        # the gaze solve's constant matrices, built once
        self._w = np.diag(self.weights)
        self._damping2 = c.damping**2 * np.eye(2)
        self._centre = np.array([c.width / 2.0, c.height / 2.0])

    def pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Camera position (3,) and axes (3, 3, columns) in the world frame."""
        pos, rot = self.memo.get(("camera", self.body, self.link), self._read_pose)
        return pos.copy(), rot.copy()

    def _read_pose(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        s = self.link_state()
        return np.asarray(s[4]), np.array(pb.getMatrixFromQuaternion(s[5])).reshape(3, 3)

    def project(self, points_world: ArrayLike) -> tuple[NDArray, NDArray]:
        """Pixels (n, 2) and depths (n,) of world points (n, 3) in the current eye image."""
        pos, rot = self.pose()
        return project(points_world, pos, rot, self.config)

    def retinal_error(self, point_world: ArrayLike) -> NDArray[np.float64]:
        """``xi_e`` (2,): projection of the point minus the image centre (px)."""
        uv, _ = self.project(point_world)
        return uv[0] - self._centre

    def retinal_error_fixating(
        self, point_world: ArrayLike, fixation_world: ArrayLike
    ) -> NDArray[np.float64]:
        """``xi_e`` (2,) of a point once the gaze is on ``fixation_world``: the camera turned
        about its centre by the smallest rotation that puts the fixation point on the optical
        axis (the eyes and neck move the camera centre by a few mm, neglected)."""
        pos, rot = self.pose()
        z = rot[:, 2]
        f = np.asarray(fixation_world, dtype=float) - pos
        f = f / np.linalg.norm(f)
        turn = _smallest_rotation(z, f)
        uv, _ = project(point_world, pos, turn @ rot, self.config)
        return uv[0] - self._centre

    def image_jacobian(self, point_world: ArrayLike) -> NDArray[np.float64]:
        """d xi_e / d q_gaze (2, 4) for a static world point, q_gaze in GAZE_JOINTS order."""
        s = self.link_state()
        pos, rot = self.pose()  # from the same link state
        twist_world = np.vstack(self.point_jacobian(pos, s))
        twist_cam = np.vstack([rot.T @ twist_world[:3], rot.T @ twist_world[3:]])
        p_cam = rot.T @ (np.asarray(point_world, dtype=float) - pos)
        return interaction_matrix(p_cam, self.config.focal_px) @ twist_cam

    def gaze_velocity(self, point_world: ArrayLike, xi_e_dot: ArrayLike) -> NDArray[np.float64]:
        """Joint velocities (4,) in GAZE_JOINTS order (rad/s) giving retinal-error rate
        ``xi_e_dot`` (2,) (px/s) for the point, by weighted damped least squares."""
        jac = self.image_jacobian(point_world)
        w = self._w
        a = jac @ w @ jac.T + self._damping2
        return w @ jac.T @ np.linalg.solve(a, np.asarray(xi_e_dot, dtype=float))
