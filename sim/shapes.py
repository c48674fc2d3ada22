"""Rigid bodies made of upright primitives: the one shape vocabulary of scenes, worlds and oracles.

A :class:`Body` is a named, labelled set of :class:`Part` s, each an upright cylinder or a box
turned about the vertical by ``yaw``. Everything is in the world frame (m, rad, z up; see
:mod:`sim.robot.world`). Scene specs (:mod:`sim.robot.clutter_scene`) are made of them, the
PyBullet builder (:mod:`sim.robot.clutter_world`) turns them into bodies, and the geometric
edge sampler (:mod:`sim.vision.oracle`) reads their edges from them. No PyBullet here.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

SHAPES: tuple[str, ...] = ("cylinder", "box")


@dataclass(frozen=True)
class Part:
    """One primitive: ``shape`` "cylinder" (``size`` = (radius, radius, height)) or "box"
    (``size`` = full extents along its own x, y and z), centre ``centre`` (world, m), turned by
    ``yaw`` (rad) about the world z axis. Parts are always upright."""

    shape: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def __post_init__(self) -> None:
        if self.shape not in SHAPES:
            raise ValueError(f"part shape must be one of {SHAPES}, not {self.shape!r}")
        if min(self.size) <= 0.0:
            raise ValueError(f"part size must be positive, got {self.size}")
        if self.shape == "cylinder" and self.size[0] != self.size[1]:
            raise ValueError("a cylinder's size is (radius, radius, height)")

    @property
    def height(self) -> float:
        """Vertical extent (m)."""
        return float(self.size[2])

    @property
    def top(self) -> float:
        """Height of the top face (world z, m)."""
        return float(self.centre[2] + 0.5 * self.size[2])

    @property
    def bottom(self) -> float:
        """Height of the bottom face (world z, m)."""
        return float(self.centre[2] - 0.5 * self.size[2])

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of the smallest vertical cylinder about the centre containing the part."""
        if self.shape == "cylinder":
            return float(self.size[0])
        return float(0.5 * np.hypot(self.size[0], self.size[1]))

    def rotation(self) -> NDArray[np.float64]:
        """Part axes (3, 3, columns) in the world frame."""
        c, s = np.cos(self.yaw), np.sin(self.yaw)
        return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])

    def quaternion(self) -> tuple[float, float, float, float]:
        """Orientation as PyBullet's (x, y, z, w) quaternion."""
        return (0.0, 0.0, float(np.sin(0.5 * self.yaw)), float(np.cos(0.5 * self.yaw)))

    def box_corners(self) -> NDArray[np.float64]:
        """The 8 corners (8, 3) of a box part (world, m), index bits (x, y, z) = (4, 2, 1)."""
        if self.shape != "box":
            raise ValueError("box_corners needs a box part")
        signs = np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)], float)
        return np.asarray(self.centre) + (0.5 * signs * np.asarray(self.size)) @ self.rotation().T


@dataclass(frozen=True)
class Body:
    """A rigid object: ``name``, ``kind`` (target, stand, table, glass, box, bottle), integer
    ``label`` (the ECVD label of its descriptors), its parts, colour ``rgba`` and ``mass``
    (kg; 0 = static)."""

    name: str
    kind: str
    label: int
    parts: tuple[Part, ...]
    rgba: tuple[float, float, float, float]
    mass: float = 0.0

    @property
    def position(self) -> NDArray[np.float64]:
        """Centre of the first (main) part (3,), world, m."""
        return np.asarray(self.parts[0].centre, dtype=float)

    @property
    def footprint_radius(self) -> float:
        """Radius (m) of the vertical cylinder about the main part's axis containing the body."""
        c = self.position[:2]
        return max(
            float(np.hypot(*(np.asarray(p.centre[:2]) - c))) + p.footprint_radius
            for p in self.parts
        )

    @property
    def top(self) -> float:
        """Highest point (world z, m)."""
        return max(p.top for p in self.parts)

    @property
    def bottom(self) -> float:
        """Lowest point (world z, m)."""
        return min(p.bottom for p in self.parts)


def bottle_parts(
    base: tuple[float, float, float],
    radius: float,
    body_height: float,
    neck_radius: float,
    neck_height: float,
) -> tuple[Part, Part]:
    """A bottle standing with its bottom centre at ``base`` (world, m): a body cylinder of
    ``radius`` and ``body_height`` and, on top of it, a neck of ``neck_radius`` and
    ``neck_height``."""
    x, y, z0 = base
    body = Part("cylinder", (x, y, z0 + body_height / 2), (radius, radius, body_height))
    neck_z = z0 + body_height + neck_height / 2
    return body, Part("cylinder", (x, y, neck_z), (neck_radius, neck_radius, neck_height))


def horizontal_gap(a: Body, b: Body) -> float:
    """Distance (m) between the footprint circles of two bodies (negative: they may overlap)."""
    d = float(np.hypot(*(a.position[:2] - b.position[:2])))
    return d - a.footprint_radius - b.footprint_radius
