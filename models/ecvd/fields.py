r"""ECVD detractor fields (Kroemer et al., section 2.2).

Nadaraya-Watson mixture of per-descriptor forces ``c_i``:

.. math::  u = -s(x) \frac{\sum_i r_i c_i}{\sum_j r_j}, \quad
           r_i = \exp(-(v_i - p)^T \mathrm{diag}(h) (v_i - p)),

with the strength ``s(x) = sum_i psi_i(x) w_i x / sum_j psi_j(x)`` on the canonical system's
basis, so ``s -> 0`` with ``x`` and the goal is always reached. ``u`` enters the DMP as
``ydd = ... - tau^-2 u`` (:func:`models.dmp.dmp_integrate` with a ``coupling``).

- Fingers: potential ``rho (1 + exp(d_i / sigma_c^2))^-1`` of the distance ``d_i`` from the
  fingertip to the edge line, force ``c_i = rho exp(d_i/sigma_c^2) / (1 + exp(d_i/sigma_c^2))^2
  >= 0`` (as printed: the derivative with respect to ``d_i sigma_c^-2``, i.e. without the
  chain-rule factor ``sigma_c^-2``, which ``rho`` absorbs): with ``w >= 0`` it only opens the
  fingers (the finger DMP's ``y`` grows when the finger opens).
- Hand: potential ``rho exp(-0.5 d_i^T d_i / sigma_d^2)`` of the offset vector ``d_i`` from the
  edge line to the end effector ``q``; radial force ``c_i = rho d_i sigma_d^-2 exp(...)``, of
  which the paper keeps the ``Y`` component (``Y_p`` of the task frame, ``axis=1``).
  With a ``half_length`` the offset is to the descriptor's own segment (the edge within
  ``half_length`` of ``v_i``, an ECVD being a *small* line segment) instead of its infinite
  line: along the edge beyond the segment's end the push is radial from that end. Where
  descriptors are dense along an edge the nearest ones (the weights') give the line's offset,
  as in the paper; where they are sparse (an obstacle partly out of view, dropout) a lone
  descriptor's line would otherwise reach far past the obstacle, and a hand near that line,
  but well away from the obstacle, would be pushed across the line: towards the obstacle.

The weights ``r_i / sum_j r_j`` are a softmax of the exponents, so they never divide by an
underflowed sum far from all descriptors (where the forces ``c_i`` vanish anyway).
"""

from collections.abc import Callable
from dataclasses import KW_ONLY, dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import expit, softmax

from models.dmp.canonical_system import basis_centres, canonical_alpha
from models.dmp.forcing_term import design_matrix
from models.ecvd.descriptors import ECVDs


def nadaraya_watson_weights(v: NDArray, p: NDArray, h: ArrayLike) -> NDArray[np.float64]:
    """Normalised ``r_i / sum_j r_j`` for descriptors ``v`` (..., N, 3) around ``p`` (..., 3);
    ``h`` (3,) positive inverse squared length scales (1/m^2). Returns (..., N)."""
    h = np.asarray(h, dtype=float)
    if np.any(h <= 0.0):
        raise ValueError("h must be positive")
    diff = v - p[..., None, :]
    return softmax(-np.einsum("...k,k,...k->...", diff, h, diff), axis=-1)


def edge_offsets(
    q: NDArray, v: NDArray, e: NDArray, half_length: float | None = None
) -> NDArray[np.float64]:
    """Offset ``d_i = (q - v_i) - e_i (q - v_i)^T e_i`` from each edge line to ``q``,
    (..., N, 3) for ``q`` (..., 3) and ``v, e`` (..., N, 3). With ``half_length`` (m) the
    offset is to the segment ``v_i + t e_i``, ``|t| <= half_length``: the along-edge part
    ``(q - v_i)^T e_i`` is clipped to that range first."""
    diff = q[..., None, :] - v
    along = np.sum(diff * e, axis=-1, keepdims=True)
    if half_length is not None:
        if half_length < 0.0:
            raise ValueError(f"half_length must be >= 0, got {half_length}")
        along = np.clip(along, -half_length, half_length)
    return diff - e * along


def finger_forces(p: NDArray, v: NDArray, e: NDArray, rho: float, sigma_c: float) -> NDArray:
    """Finger force ``c_i = rho exp(d_i/sigma_c^2) / (1 + exp(d_i/sigma_c^2))^2`` (..., N),
    ``d_i = ||edge_offsets||`` (m). Evaluated as ``rho sig(z)(1 - sig(z))``, overflow-free."""
    if rho < 0.0 or sigma_c <= 0.0:
        raise ValueError("need rho >= 0 and sigma_c > 0")
    z = np.linalg.norm(edge_offsets(p, v, e), axis=-1) / sigma_c**2
    sig = expit(z)
    return rho * sig * expit(-z)


def hand_forces(
    q: NDArray,
    v: NDArray,
    e: NDArray,
    rho: float,
    sigma_d: float,
    half_length: float | None = None,
) -> NDArray:
    """Hand force ``c_i = rho d_i sigma_d^-2 exp(-0.5 d_i^T d_i sigma_d^-2)`` (..., N, 3),
    ``d_i`` the offset from the edge line (or, with ``half_length``, from the descriptor's
    segment: :func:`edge_offsets`); either way the exact negative gradient of the potential."""
    if rho < 0.0 or sigma_d <= 0.0:
        raise ValueError("need rho >= 0 and sigma_d > 0")
    d = edge_offsets(q, v, e, half_length)
    g = np.exp(-0.5 * np.sum(d * d, axis=-1, keepdims=True) / sigma_d**2)
    return rho * d / sigma_d**2 * g


def detractor(s: ArrayLike, r: NDArray, c: NDArray) -> NDArray[np.float64]:
    """``u = -s(x) sum_i r_i c_i`` with normalised ``r`` (..., N) and ``c`` (..., N) or
    (..., N, k); ``s`` scalar or (...)."""
    s = np.asarray(s, dtype=float)
    if c.ndim == r.ndim:
        return -s * np.sum(r * c, axis=-1)
    return -s[..., None] * np.einsum("...n,...nk->...k", r, c)


@dataclass(frozen=True)
class StrengthProfile:
    """Strength ``s(x) = sum_i psi_i(x) w_i x / sum_j psi_j(x)`` (section 2.2), ``w >= 0``."""

    weights: NDArray[np.float64]
    centres: NDArray[np.float64]
    widths: NDArray[np.float64]

    def __post_init__(self) -> None:
        if np.any(np.asarray(self.weights) < 0.0):
            raise ValueError("strength weights must be >= 0 so that s(x) >= 0")

    def __call__(self, x: ArrayLike) -> NDArray[np.float64]:
        """``s(x)`` for any array of phases."""
        return design_matrix(x, self.centres, self.widths) @ np.asarray(self.weights, float)

    @classmethod
    def window(
        cls,
        start: float,
        end: float,
        peak: float = 1.0,
        *,
        n_basis: int = 20,
        alpha_x: float | None = None,
        overlap: float = 0.5,
    ) -> "StrengthProfile":
        """``s ~ peak`` while ``t / tau`` lies in ``[start, end]`` and ~0 elsewhere (section 3.1:
        first 70 % for transport, last 30 % for the fingers). ``w_j = peak / c_j`` on the basis
        functions whose centre time lies in the window; ``alpha_x`` must match the DMP's."""
        alpha_x = canonical_alpha(0.01) if alpha_x is None else alpha_x
        centres, widths = basis_centres(n_basis, alpha_x, overlap)
        t = -np.log(centres) / alpha_x
        w = np.where((t >= start) & (t <= end), peak / centres, 0.0)
        return cls(w, centres, widths)


def _as_batch(a: NDArray, n_batch: int) -> NDArray:
    return np.broadcast_to(a, (n_batch, *a.shape[-2:])) if a.ndim == 2 else a


@dataclass(eq=False)
class HandDetractor:
    """Hand detractor ``u(x, q)`` of section 2.2 as a DMP coupling (positions in m).

    ``axis``: keep only this component of the radial force (the paper's ``[.]_Y``; ``1`` is
    ``Y_p`` once bound to task frames), ``None`` keeps the full 3-D force. ``half_length``:
    offsets to each descriptor's segment of this half-length (m), ``None`` to its infinite
    line (:func:`edge_offsets`). The descriptors are in the coordinates of the DMP state;
    :meth:`bind` re-expresses them per task frame.
    """

    descriptors: ECVDs
    _: KW_ONLY
    strength: StrengthProfile
    rho: float = 1.0
    sigma_d: float = 0.03
    h: ArrayLike = (400.0, 400.0, 400.0)
    axis: int | None = 1
    half_length: float | None = None

    def __post_init__(self) -> None:
        self._v = self.descriptors.positions
        self._e = self.descriptors.directions

    def replace(self, **changes: Any) -> "HandDetractor":
        """An unbound copy on the same descriptors, with ``changes`` to the keyword arguments."""
        kwargs = {
            k: getattr(self, k) for k in ("strength", "rho", "sigma_d", "h", "axis", "half_length")
        }
        return HandDetractor(self.descriptors, **{**kwargs, **changes})

    def bind(self, frames) -> "HandDetractor":
        """A copy acting in task coordinates of ``frames`` (a :class:`models.dmp.TaskFrames`)."""
        n = len(frames.rotation)
        bound = self.replace()
        bound._v = frames.to_task(np.broadcast_to(self.descriptors.positions, (n, len(self._v), 3)))
        bound._e = frames.vectors_to_task(
            np.broadcast_to(self.descriptors.directions, (n, len(self._e), 3))
        )
        return bound

    def force(self, q: NDArray, x: ArrayLike) -> NDArray[np.float64]:
        """Push ``-u`` (n_batch, 3) on end effectors ``q`` (n_batch, 3) at phase ``x``."""
        q = np.asarray(q, dtype=float)
        v, e = _as_batch(self._v, len(q)), _as_batch(self._e, len(q))
        c = hand_forces(q, v, e, self.rho, self.sigma_d, self.half_length)
        if self.axis is not None:
            mask = np.zeros(3)
            mask[self.axis] = 1.0
            c = c * mask
        r = nadaraya_watson_weights(v, q, self.h)
        return -detractor(self.strength(x), r, c)

    def __call__(self, x: float, y: NDArray, yd: NDArray) -> NDArray[np.float64]:
        """Coupling protocol of :func:`models.dmp.dmp_integrate`: ``u`` (n_batch, 3)."""
        return -self.force(y, x)


@dataclass(eq=False)
class FingerDetractor:
    """Finger detractor of section 2.2 as a coupling on finger DMPs (one per dimension).

    ``fingertip`` maps the finger DMP state ``y`` (n_batch, n_fingers) to fingertip positions
    (n_batch, n_fingers, 3) in the descriptors' frame (the hand's kinematics). The state grows
    when a finger opens, so the non-negative force can only open the fingers further.
    """

    descriptors: ECVDs
    fingertip: Callable[[NDArray], NDArray]
    _: KW_ONLY
    strength: StrengthProfile
    rho: float = 1.0
    sigma_c: float = 0.1
    h: ArrayLike = (400.0, 400.0, 400.0)

    def force(self, y: NDArray, x: ArrayLike) -> NDArray[np.float64]:
        """Opening push ``-u >= 0`` (n_batch, n_fingers) for finger states ``y``."""
        p = np.asarray(self.fingertip(np.asarray(y, dtype=float)), dtype=float)
        v, e = self.descriptors.positions, self.descriptors.directions
        c = finger_forces(p, v, e, self.rho, self.sigma_c)  # (n_batch, n_fingers, N)
        r = nadaraya_watson_weights(np.broadcast_to(v, (*p.shape[:-1], *v.shape)), p, self.h)
        return -detractor(self.strength(x), r, c)

    def __call__(self, x: float, y: NDArray, yd: NDArray) -> NDArray[np.float64]:
        """Coupling protocol of :func:`models.dmp.dmp_integrate`: ``u`` (n_batch, n_fingers)."""
        return -self.force(y, x)
