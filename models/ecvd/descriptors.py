"""The ECVD type: small 3D edge segments with a position, a unit direction and an object label.

Kroemer et al., Fig. 2 and appendix: descriptor ``j`` has position ``v_j`` (m) and edge
direction ``e_j`` of unit length; we add the label of the object it belongs to so that the
grasped object's descriptors can be told from the clutter's.
"""

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray


@dataclass(frozen=True)
class ECVDs:
    """A set of N descriptors as arrays.

    ``positions`` (N, 3) in m; ``directions`` (N, 3), normalised on construction (the sign of an
    edge direction carries no meaning); ``labels`` (N,) integer object ids.
    """

    positions: NDArray[np.float64]
    directions: NDArray[np.float64]
    labels: NDArray[np.int64]

    def __post_init__(self) -> None:
        v = np.array(self.positions, dtype=float).reshape(-1, 3)
        e = np.array(self.directions, dtype=float).reshape(-1, 3)
        lab = np.broadcast_to(np.asarray(self.labels, dtype=np.int64), (len(v),)).copy()
        if e.shape != v.shape:
            raise ValueError(f"positions {v.shape} and directions {e.shape} must match")
        n = np.linalg.norm(e, axis=1, keepdims=True)
        if np.any(n < 1e-12):
            raise ValueError("every edge direction must be non-zero")
        object.__setattr__(self, "positions", v)
        object.__setattr__(self, "directions", e / n)
        object.__setattr__(self, "labels", lab)

    def __len__(self) -> int:
        return len(self.positions)

    def select(self, label: int, keep: bool = True) -> "ECVDs":
        """Descriptors with (``keep``) or without (``not keep``) the given object label."""
        m = (self.labels == label) if keep else (self.labels != label)
        return ECVDs(self.positions[m], self.directions[m], self.labels[m])

    def transformed(self, rotation: ArrayLike, origin: ArrayLike) -> "ECVDs":
        """Descriptors in a frame with axes ``rotation`` (rows, 3x3) and origin (3,):
        ``v' = R (v - o)``, ``e' = R e``."""
        R = np.asarray(rotation, dtype=float)
        return ECVDs((self.positions - origin) @ R.T, self.directions @ R.T, self.labels)

    def segments(self, half_length: float = 0.005) -> NDArray[np.float64]:
        """Line segments (N, 2, 3) of length ``2 half_length`` (m) centred on each descriptor."""
        d = half_length * self.directions
        return np.stack([self.positions - d, self.positions + d], axis=1)

    @staticmethod
    def concatenate(parts: "list[ECVDs]") -> "ECVDs":
        """One set from several."""
        return ECVDs(
            np.concatenate([p.positions for p in parts]),
            np.concatenate([p.directions for p in parts]),
            np.concatenate([p.labels for p in parts]),
        )


def edge_descriptors(
    start: ArrayLike,
    end: ArrayLike,
    n: int,
    label: int = 0,
    rng: np.random.Generator | None = None,
    position_noise: float = 0.0,
    direction_noise: float = 0.0,
) -> ECVDs:
    """``n`` descriptors evenly along the segment ``start -> end`` (m), with optional Gaussian
    noise (standard deviations in m and on the unit direction's components)."""
    a, b = np.asarray(start, dtype=float), np.asarray(end, dtype=float)
    s = np.linspace(0.0, 1.0, n)[:, None]
    v = a + s * (b - a)
    e = np.broadcast_to(b - a, v.shape).copy()
    e /= np.linalg.norm(b - a)
    if position_noise > 0.0 or direction_noise > 0.0:
        if rng is None:
            raise ValueError("noise needs a seeded numpy Generator (rng)")
        v = v + rng.normal(0.0, position_noise, v.shape)
        e = e + rng.normal(0.0, direction_noise, e.shape)
    return ECVDs(v, e, np.full(n, label))


def box_descriptors(
    centre: ArrayLike, size: ArrayLike, spacing: float = 0.01, label: int = 0
) -> ECVDs:
    """Descriptors along the 12 edges of an axis-aligned box (``size`` full extents, m)."""
    c, h = np.asarray(centre, dtype=float), 0.5 * np.asarray(size, dtype=float)
    corners = c + h * np.array([[i, j, k] for i in (-1, 1) for j in (-1, 1) for k in (-1, 1)])
    parts = []
    for i in range(8):
        for j in range(i + 1, 8):
            d = corners[j] - corners[i]
            if np.count_nonzero(np.abs(d) > 1e-12) == 1:  # an edge, not a diagonal
                n = max(2, int(np.ceil(np.linalg.norm(d) / spacing)) + 1)
                parts.append(edge_descriptors(corners[i], corners[j], n, label))
    return ECVDs.concatenate(parts)
