"""Extraction error against the geometric oracle, per body kind and per edge type.

For every extracted descriptor: the distance (m) to the nearest oracle sample of its own body
and the angle (rad) between their directions (:func:`sim.vision.oracle.nearest_errors`), the
oracle's cylinder silhouettes taken from the cyclopean viewpoint of the stereo pair. Edge types
are read from the nearest oracle sample: ``vertical`` (cylinder silhouettes, vertical box
edges), ``rim`` (cylinder rims), ``box`` (horizontal box edges).
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from models.ecvd import ECVDs
from sim.shapes import Body
from sim.vision.oracle import nearest_errors, scene_edges


def edge_types(extracted: ECVDs, oracle: ECVDs, bodies: Iterable[Body]) -> NDArray[np.str_]:
    """``vertical`` / ``rim`` / ``box`` per descriptor (``none`` where its body has no oracle)."""
    shape = {b.label: b.parts[0].shape for b in bodies}
    out = np.full(len(extracted), "none", dtype=object)
    for label in np.unique(extracted.labels):
        mine, ref = extracted.labels == label, oracle.labels == label
        if not np.any(ref):
            continue
        _, k = cKDTree(oracle.positions[ref]).query(extracted.positions[mine])
        vertical = np.abs(oracle.directions[ref][k, 2]) > 0.9
        flat = "box" if shape.get(int(label)) == "box" else "rim"
        out[mine] = np.where(vertical, "vertical", flat)
    return out.astype(str)


def error_table(
    extracted: ECVDs, bodies: Iterable[Body], viewpoint: ArrayLike, spacing: float = 0.001
) -> dict[str, NDArray]:
    """Per descriptor: ``position_error`` (m), ``direction_error`` (rad), body ``kind`` and
    ``edge_type`` (arrays of length N)."""
    bodies = tuple(bodies)
    oracle = scene_edges(bodies, spacing, viewpoint)
    pos, ang = nearest_errors(extracted, oracle)
    kind = {b.label: b.kind for b in bodies}
    return {
        "position_error": pos,
        "direction_error": ang,
        "kind": np.array([kind.get(int(lab), "unknown") for lab in extracted.labels]),
        "edge_type": edge_types(extracted, oracle, bodies),
    }


def summarise(tables: Iterable[dict[str, NDArray]], by: str = "kind") -> dict[str, dict]:
    """Median position error (mm), median direction error (deg) and count per value of
    ``by`` (``kind`` or ``edge_type``) over several error tables, and ``all``."""
    tables = list(tables)
    pos = np.concatenate([t["position_error"] for t in tables])
    ang = np.concatenate([t["direction_error"] for t in tables])
    key = np.concatenate([t[by] for t in tables])
    out = {}
    for k in [*sorted(set(key.tolist())), "all"]:
        m = np.ones(len(key), bool) if k == "all" else key == k
        if np.any(m):
            out[k] = {
                "n": int(m.sum()),
                "median_position_mm": float(1e3 * np.median(pos[m])),
                "median_direction_deg": float(np.rad2deg(np.median(ang[m]))),
            }
    return out
