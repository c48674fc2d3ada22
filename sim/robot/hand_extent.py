"""The hand's extent for the planner: a horizontal footprint of the palm, fingers and wrist.

Lukic et al. (section IV.B.3) model the end-effector as a point that passes the obstacle at
``d_safety`` from its axis. The iCub's hand is not a point: with the palm facing the reach
(side grasp, palm normal along +y) the open fingers reach 8 cm in front of the palm centre
(+x), the palm box and the wrist 9 cm behind it, the back of the hand 4.5 cm to its -y side,
flexed fingers 3.5 cm to its +y side. During a reach the palm orientation is held at the grasp
orientation (:meth:`sim.robot.world.World.grasp_rotation`), so the space the hand occupies is a
fixed shape translated with the palm centre.

:class:`Footprint` is that shape projected on the horizontal plane: the convex hull (an
over-approximation of the concave flexed hand) of the robot's own collision primitives of the
hand links and the wrist (:mod:`sim.robot.collision_shapes`) at a given hand closure, relative
to the palm centre (world axes, m), and their height range. The horizontal clearance between
the hand at palm centre ``p`` and an upright cylinder of axis ``c`` and radius ``r`` is the
distance from ``c - p`` to the polygon, minus ``r`` (:func:`cylinder_clearance`); it counts only
where the hand's height range overlaps the cylinder's.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import ConvexHull

__all__ = [
    "Footprint",
    "cylinder_clearance",
    "footprint_of",
    "polygon_distance",
    "prepare",
    "tabulated_distance",
    "union",
]


@dataclass(frozen=True)
class Footprint:
    """A convex polygon (vertices (m, 2), counter-clockwise; m, relative to the palm centre,
    world x-y axes) and the height range ``z_lo .. z_hi`` (m, relative to the palm centre) of
    the hand at one closure; ``points`` (n, 3) the samples it was made of."""

    vertices: NDArray[np.float64]
    z_lo: float
    z_hi: float
    points: NDArray[np.float64]


def footprint_of(points: ArrayLike) -> Footprint:
    """The footprint of sample points (n, 3) of the hand's surface (relative to the palm)."""
    p = np.asarray(points, dtype=float)
    hull = ConvexHull(p[:, :2])
    v = p[hull.vertices, :2]  # scipy: counter-clockwise in 2-D
    return Footprint(v, float(p[:, 2].min()), float(p[:, 2].max()), p)


def union(*footprints: Footprint) -> Footprint:
    """The footprint covering all of ``footprints`` (the hand while it changes closure)."""
    return footprint_of(np.vstack([f.points for f in footprints]))


def polygon_distance(q: ArrayLike, vertices: ArrayLike) -> NDArray[np.float64]:
    """Signed distance (n,) from points ``q`` (n, 2) to a convex polygon (m, 2, counter-
    clockwise): positive outside, negative inside (minus the distance to the boundary)."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    a = np.asarray(vertices, dtype=float)
    e = np.roll(a, -1, axis=0) - a  # (m, 2)
    rel = q[:, None, :] - a[None]  # (n, m, 2)
    t = np.clip((rel * e).sum(axis=2) / (e * e).sum(axis=1), 0.0, 1.0)
    d = np.sqrt(((rel - t[..., None] * e) ** 2).sum(axis=2)).min(axis=1)
    cross = e[None, :, 0] * rel[..., 1] - e[None, :, 1] * rel[..., 0]
    inside = (cross >= 0.0).all(axis=1)
    return np.where(inside, -d, d)


#: grid step (m) of the tabulated signed distance of a footprint (:func:`tabulated_distance`)
SDF_STEP = 0.001
_SDF: dict[bytes, tuple[NDArray[np.float64], float]] = {}


def _sdf_table(vertices: NDArray[np.float64], half: float) -> tuple[NDArray[np.float64], float]:
    key = vertices.tobytes() + np.float64(half).tobytes()
    hit = _SDF.get(key)
    if hit is None:
        n = math.ceil(2.0 * half / SDF_STEP) + 1
        lo = -half
        g = lo + SDF_STEP * np.arange(n)
        gx, gy = np.meshgrid(g, g, indexing="ij")
        q = np.column_stack([gx.ravel(), gy.ravel()])
        d = np.concatenate([polygon_distance(c, vertices) for c in np.array_split(q, 64)])
        hit = _SDF[key] = (d.reshape(n, n), lo)
    return hit


def tabulated_distance(q: ArrayLike, vertices: ArrayLike, half: float) -> NDArray[np.float64]:
    """:func:`polygon_distance`, read from a table of it on a ``SDF_STEP`` grid over
    ``[-half, half]^2`` (built once per polygon) by bilinear interpolation, less the
    interpolation's error bound ``SDF_STEP / sqrt(2)`` (the signed distance is 1-Lipschitz, so
    the value is never above the exact one, and at most ``sqrt(2) * SDF_STEP`` below it).
    Points outside the grid are computed exactly."""
    q = np.atleast_2d(np.asarray(q, dtype=float))
    a = np.asarray(vertices, dtype=float)
    table, lo = _sdf_table(a, half)
    n = table.shape[0]
    f = (q - lo) / SDF_STEP
    i = np.floor(f).astype(int)
    inside = ((i >= 0) & (i < n - 1)).all(axis=1)
    out = np.empty(len(q))
    if not inside.all():
        out[~inside] = polygon_distance(q[~inside], a)
    i, f = i[inside], f[inside] - i[inside]
    ix, iy, fx, fy = i[:, 0], i[:, 1], f[:, 0], f[:, 1]
    v = (
        table[ix, iy] * (1 - fx) * (1 - fy)
        + table[ix + 1, iy] * fx * (1 - fy)
        + table[ix, iy + 1] * (1 - fx) * fy
        + table[ix + 1, iy + 1] * fx * fy
    )
    out[inside] = v - SDF_STEP / math.sqrt(2.0)
    return out


def _table_half(fp: Footprint) -> float:
    """Half side (m) of the distance table of ``fp``: its reach from the palm centre plus 6 cm
    (the near points of :func:`cylinder_clearance` for radii up to 3 cm)."""
    return float(np.sqrt((fp.vertices**2).sum(axis=1)).max()) + 0.06


def prepare(fp: Footprint) -> None:
    """Build the distance table of ``fp`` now (a planner does it before its first plan)."""
    _sdf_table(np.asarray(fp.vertices, dtype=float), _table_half(fp))


def cylinder_clearance(
    path: ArrayLike,
    fp: Footprint,
    centre: ArrayLike,
    radius: float,
    half_height: float,
    margin_z: float = 0.0,
) -> NDArray[np.float64]:
    """Horizontal clearance (n,) between the hand at each palm centre of ``path`` (n, 3) and
    an upright cylinder (m; negative = overlap), ``inf`` where the hand's height range misses
    the cylinder's (extended by ``margin_z`` at both ends). Beyond 3 cm it is a lower bound
    (the distance to the axis less the hand's largest reach from the palm centre)."""
    p = np.atleast_2d(np.asarray(path, dtype=float))
    c = np.asarray(centre, dtype=float)
    lo = c[2] - half_height - margin_z
    hi = c[2] + half_height + margin_z
    rel = c[None, :2] - p[:, :2]
    out = np.full(len(p), np.inf)
    # only palm positions whose hand can reach the axis need the polygon: elsewhere the
    # distance to the farthest vertex bounds the clearance from below
    reach = float(np.sqrt((fp.vertices**2).sum(axis=1)).max())
    far = np.sqrt((rel * rel).sum(axis=1)) - reach
    overlap = (p[:, 2] + fp.z_lo <= hi) & (p[:, 2] + fp.z_hi >= lo)
    near = overlap & (far < radius + 0.03)
    out[overlap] = far[overlap] - radius
    if near.any():  # the footprint's signed distance, tabulated (at most 1.4 mm low)
        out[near] = tabulated_distance(rel[near], fp.vertices, _table_half(fp)) - radius
    return out
