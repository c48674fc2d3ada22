"""The geometric oracle: ECVDs sampled from the known shapes, and extraction errors against it.

For each :class:`~sim.shapes.Part`: a box gives its 12 edges; an upright cylinder its top and
bottom rims (circles, tangent directions) and, seen from a ``viewpoint`` (a camera centre), its
two silhouette generators: the vertical lines where the viewing rays graze the side, at the
angles ``phi_0 +- arccos(r / d)`` about the axis (``phi_0`` towards the viewpoint, ``d`` its
horizontal distance from the axis). Samples are ``spacing`` apart along every edge and carry
their body's label. The oracle knows nothing of occlusion: it lists every edge of every body.

Frames and units: world frame, m, rad.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from models.ecvd import ECVDs
from sim.shapes import Body, Part


def _line(a: NDArray, b: NDArray, spacing: float) -> tuple[NDArray, NDArray]:
    n = max(2, int(np.ceil(np.linalg.norm(b - a) / spacing)) + 1)
    s = np.linspace(0.0, 1.0, n)[:, None]
    return a + s * (b - a), np.broadcast_to(b - a, (n, 3))


def _circle(centre: NDArray, r: float, spacing: float) -> tuple[NDArray, NDArray]:
    n = max(8, int(np.ceil(2 * np.pi * r / spacing)))
    phi = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    c, s = np.cos(phi), np.sin(phi)
    pos = centre + r * np.stack([c, s, np.zeros(n)], axis=1)
    return pos, np.stack([-s, c, np.zeros(n)], axis=1)


def part_edges(
    part: Part, spacing: float, viewpoint: ArrayLike | None = None
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Edge samples of one part: positions (n, 3) and (unnormalised) directions (n, 3)."""
    pieces: list[tuple[NDArray, NDArray]] = []
    if part.shape == "box":
        k = part.box_corners()
        for i in range(8):
            for bit in (4, 2, 1):
                if not i & bit:
                    pieces.append(_line(k[i], k[i | bit], spacing))
    else:
        c = np.asarray(part.centre, dtype=float)
        r, h = part.size[0], part.height
        up = np.array([0.0, 0.0, 0.5 * h])
        pieces += [_circle(c + up, r, spacing), _circle(c - up, r, spacing)]
        if viewpoint is not None:
            v = np.asarray(viewpoint, dtype=float)
            d = float(np.hypot(*(v[:2] - c[:2])))
            if d > r:
                phi0 = np.arctan2(v[1] - c[1], v[0] - c[0])
                for phi in phi0 + np.array([-1.0, 1.0]) * np.arccos(r / d):
                    rim = c + r * np.array([np.cos(phi), np.sin(phi), 0.0])
                    pieces.append(_line(rim - up, rim + up, spacing))
    return np.concatenate([p for p, _ in pieces]), np.concatenate([e for _, e in pieces])


def body_edges(body: Body, spacing: float, viewpoint: ArrayLike | None = None) -> ECVDs:
    """Oracle ECVDs of one body (every part's edges, labelled with the body's label)."""
    parts = [part_edges(p, spacing, viewpoint) for p in body.parts]
    pos = np.concatenate([p for p, _ in parts])
    return ECVDs(pos, np.concatenate([e for _, e in parts]), np.full(len(pos), body.label))


def scene_edges(
    bodies: Iterable[Body], spacing: float = 0.001, viewpoint: ArrayLike | None = None
) -> ECVDs:
    """Oracle ECVDs of several bodies."""
    return ECVDs.concatenate([body_edges(b, spacing, viewpoint) for b in bodies])


def nearest_errors(
    extracted: ECVDs, oracle: ECVDs
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per extracted descriptor, the distance (m) to the nearest oracle sample of the same
    label and the angle (rad, in [0, pi/2]; edge directions carry no sign) between their
    directions. ``inf`` / ``nan`` for labels the oracle lacks."""
    pos_err = np.full(len(extracted), np.inf)
    dir_err = np.full(len(extracted), np.nan)
    for label in np.unique(extracted.labels):
        mine = extracted.labels == label
        ref = oracle.labels == label
        if not np.any(ref):
            continue
        dist, k = cKDTree(oracle.positions[ref]).query(extracted.positions[mine])
        cos = np.abs(np.sum(extracted.directions[mine] * oracle.directions[ref][k], axis=1))
        pos_err[mine] = dist
        dir_err[mine] = np.arccos(np.clip(cos, 0.0, 1.0))
    return pos_err, dir_err


def coverage(extracted: ECVDs, oracle: ECVDs, radius: float) -> float:
    """Fraction of oracle samples with an extracted descriptor of their label within
    ``radius`` (m): a recall that occlusion and the field of view keep below 1."""
    if len(oracle) == 0:
        return float("nan")
    hit = np.zeros(len(oracle), dtype=bool)
    for label in np.unique(oracle.labels):
        ref = oracle.labels == label
        mine = extracted.labels == label
        if np.any(mine):
            d, _ = cKDTree(extracted.positions[mine]).query(oracle.positions[ref])
            hit[ref] = d <= radius
    return float(hit.mean())
