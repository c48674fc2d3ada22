"""Object positions from the robot's eye camera (Algorithm 1: "query frames from cameras ...
estimate the position of the target in both retinal and Cartesian coordinates").

The controller does not read the simulator's object poses. At the camera's frame rate
(``camera_hz``) the eye camera (:class:`sim.robot.camera.EyeCamera`) takes a frame: the image
position of every object in view (its centre projected through the pinhole model; an object
outside the detector's field, behind the camera or parked away is not detected in that frame).
The detector's field is ``field_px`` (width, height), centred on the image centre at the eye
camera's focal length: wider than the 320 x 240 image the gaze servo works on (a peripheral
view), so that the whole workspace and the obstacle beside the start posture are seen from the
home gaze (from it the cube's corners and the obstacles on the way to them lie up to about
225 px right of and 212 px below the image centre); the retinal errors are the same pixels
either way. A frame's
detections reach the controller ``delay_frames`` frames later (detection takes one frame).

Cartesian positions come from one camera and what the robot knows of its scene: every object
stands upright on the table, whose top plane (height) is known, and its height is known, so its
centre lies on the horizontal plane ``z = support_top + height / 2``. The pixel's viewing ray,
from the camera pose of the frame (the robot's own head kinematics), is intersected with that
plane. (Triangulation with the second eye would need no table model but a second camera; with
noise-free projections both give the object's centre.) An object not detected keeps its last
estimate; one never detected is unknown to the controller.

The retinal error ``xi_e`` of an object is the projection of its estimated centre through the
camera's current pose (the eyes and neck keep moving between frames; their pose is known from
the joints), so the eye DS, the planner and the gaze servo all run on the camera's delayed
view of the objects.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from artifacts.checks import check
from sim.robot.camera import project
from sim.robot.world import OBJECT_NAMES, World

__all__ = ["Frame", "PerceptionConfig", "Tracker", "ray_plane_point"]


@dataclass(frozen=True)
class PerceptionConfig:
    """Camera frame rate (Hz), the detection delay (frames) and the detector's field (px:
    width, height, centred on the image centre)."""

    camera_hz: float
    delay_frames: int
    field_px: tuple[float, float]

    def __post_init__(self) -> None:
        check(self.camera_hz > 0, "camera_hz", "must be > 0", self.camera_hz)
        check(self.delay_frames >= 0, "delay_frames", "must be >= 0", self.delay_frames)
        field_ok = len(self.field_px) == 2 and min(self.field_px) > 0
        check(field_ok, "field_px", "must be (width, height) > 0", self.field_px)


@dataclass(frozen=True)
class Frame:
    """One camera frame: its time (s), the camera pose (position (3,), axes (3, 3)), and the
    pixel (2,) of every detected object by name."""

    t: float
    cam_pos: NDArray[np.float64]
    cam_rot: NDArray[np.float64]
    pixels: dict[str, NDArray[np.float64]]


def ray_plane_point(
    pixel: NDArray[np.float64],
    cam_pos: NDArray[np.float64],
    cam_rot: NDArray[np.float64],
    focal_px: float,
    centre_px: NDArray[np.float64],
    z: float,
) -> NDArray[np.float64] | None:
    """The point (3,) where the viewing ray of ``pixel`` meets the plane ``z`` (world m), or
    None when the ray does not reach it (parallel, or the plane behind the camera)."""
    d = cam_rot @ np.array([*(np.asarray(pixel, float) - centre_px) / focal_px, 1.0])
    if abs(d[2]) < 1e-12:
        return None
    t = (z - cam_pos[2]) / d[2]
    return None if t <= 0 else cam_pos + t * d


class Tracker:
    """The camera's view of the objects of one :class:`World` (module docstring); call
    :meth:`update` once per control step, before the controller reads it."""

    def __init__(self, world: World, config: PerceptionConfig) -> None:
        self.world = world
        self.config = config
        self.period = 1.0 / config.camera_hz
        cam = world.config.camera
        self._centre = np.array([cam.width / 2.0, cam.height / 2.0])
        self._half = np.asarray(config.field_px, dtype=float) / 2.0
        self.reset()

    def reset(self) -> None:
        """Forget every frame (a new trial)."""
        self._frames: list[Frame] = []
        self._next = 0.0
        self.frame: Frame | None = None  # the delivered one
        self.estimates: dict[str, NDArray[np.float64]] = {}
        #: simulated time at which each object's estimate last changed by more than 1 mm
        self.changed_at: dict[str, float] = {}

    def _capture(self) -> Frame:
        w = self.world
        pos, rot = w.camera.pose()
        cfg = w.config.camera
        pixels = {}
        for name in OBJECT_NAMES:
            if not w.object_present(name):
                continue
            uv, depth = project(w.object_position(name), pos, rot, cfg)
            off = np.abs(uv[0] - self._centre)
            if depth[0] > 0 and off[0] <= self._half[0] and off[1] <= self._half[1]:
                pixels[name] = uv[0]
        return Frame(w.time, pos, rot, pixels)

    def update(self) -> bool:
        """Take the frame that is due and deliver the one ``delay_frames`` older; True when a
        frame was delivered at this call."""
        w = self.world
        if w.time + 1e-9 < self._next:
            return False
        self._frames.append(self._capture())
        self._next += self.period * max(1, round((w.time - self._next) / self.period + 1))
        if len(self._frames) <= self.config.delay_frames:
            return False
        self.frame = self._frames[-1 - self.config.delay_frames]
        self._frames = self._frames[-1 - self.config.delay_frames :]
        self._estimate(self.frame)
        return True

    def _estimate(self, frame: Frame) -> None:
        w = self.world
        for name, px in frame.pixels.items():
            oc = w.config.target if name == "target" else w.config.obstacle
            p = ray_plane_point(
                px, frame.cam_pos, frame.cam_rot, w.config.camera.focal_px, self._centre,
                w.support_top + oc.height / 2.0,
            )  # fmt: skip
            if p is None:
                continue
            old = self.estimates.get(name)
            if old is None or float(np.linalg.norm(p - old)) > 1e-3:
                self.changed_at[name] = frame.t
            self.estimates[name] = p

    def objects(self) -> dict[str, NDArray[np.float64]]:
        """Estimated object centres (world m) by name: the objects seen so far."""
        return {k: v.copy() for k, v in self.estimates.items()}

    def prime(self) -> None:
        """Look at the still scene before the motion starts, until a frame is delivered."""
        while self.frame is None:
            self._next = self.world.time
            self.update()

    def delivered_after(self, t: float) -> bool:
        """Whether the delivered frame was taken at or after time ``t`` (s)."""
        return self.frame is not None and self.frame.t >= t - 1e-9
