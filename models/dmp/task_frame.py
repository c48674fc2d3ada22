r"""Supervisory controller of Kroemer et al., section 2.3: task frame and world mapping.

The transport DMPs are specified in a planar task frame ``X_p - Y_p - Z_p`` built from the
movement's start ``s``, goal ``g`` and approach direction ``a`` (world frame, m):

.. math::

    x_p = -a / \|a\|, \quad
    y_p = b^{-1} ((g - s) - x_p (g - s)^T x_p), \quad
    z_p = x_p \times y_p,

with ``b`` the normalisation. ``R`` has rows ``x_p, y_p, z_p`` and maps world to task
coordinates, ``y_task = R (p - s)``; ``p = R^T y_task + s`` maps back (the paper's
``R^T = [x_p, y_p, z_p]^T`` with the axes read as rows). Because DMPs are translation
invariant only ``R`` matters; we put the origin at the start. The approach direction is kept
when the demonstration's ``Y_p``, ``Z_p`` components reach their goal before ``X_p``.
"""

from dataclasses import KW_ONLY, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.dmp.dmp import Coupling, DMPBuilder


def _unit(v: NDArray[np.float64], name: str) -> NDArray[np.float64]:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise ValueError(f"{name} must be non-zero")
    return v / n


def task_frame_rotation(start: ArrayLike, goal: ArrayLike, approach: ArrayLike) -> NDArray:
    """Rotation ``R`` (..., 3, 3) with rows ``x_p, y_p, z_p`` (section 2.3, Fig. 3).

    ``start, goal, approach``: (..., 3), world frame. If ``g - s`` is parallel to the approach
    direction the plane is undefined; ``y_p`` is then the world axis least aligned with ``x_p``,
    orthogonalised (a deterministic choice; any in-plane axis gives the same straight motion).
    """
    s, g, a = (np.asarray(v, dtype=float) for v in (start, goal, approach))
    s, g, a = np.broadcast_arrays(s, g, a)
    x_p = -_unit(a, "approach direction")
    d = g - s
    y = d - x_p * np.sum(d * x_p, axis=-1, keepdims=True)
    ny = np.linalg.norm(y, axis=-1, keepdims=True)
    degenerate = ny[..., 0] < 1e-9 * np.maximum(1.0, np.linalg.norm(d, axis=-1))
    if np.any(degenerate):
        axis = np.eye(3)[np.argmin(np.abs(x_p), axis=-1)]
        alt = axis - x_p * np.sum(axis * x_p, axis=-1, keepdims=True)
        y = np.where(degenerate[..., None], alt, y)
    y_p = _unit(y, "in-plane axis")
    z_p = np.cross(x_p, y_p)
    return np.stack([x_p, y_p, z_p], axis=-2)


@dataclass(frozen=True)
class TaskFrames:
    """A batch of task frames: ``rotation`` (n_batch, 3, 3) rows ``x_p, y_p, z_p``; ``origin``
    (n_batch, 3) in world coordinates (m)."""

    rotation: NDArray[np.float64]
    origin: NDArray[np.float64]

    @classmethod
    def from_motion(cls, start: ArrayLike, goal: ArrayLike, approach: ArrayLike) -> "TaskFrames":
        """Frames of section 2.3 for (n_batch, 3) starts, goals and approach directions."""
        s = np.atleast_2d(np.asarray(start, dtype=float))
        R = np.atleast_3d(task_frame_rotation(start, goal, approach))
        if R.ndim == 2:
            R = R[None]
        R = R.reshape(-1, 3, 3)
        return cls(R, np.broadcast_to(s, (len(R), 3)).copy())

    def to_task(self, p: ArrayLike) -> NDArray[np.float64]:
        """World points (n_batch, ..., 3) to task coordinates ``R (p - origin)``."""
        p = np.asarray(p, dtype=float)
        extra = (1,) * (p.ndim - 2)
        o = self.origin.reshape(len(self.origin), *extra, 3)
        return np.einsum("bij,b...j->b...i", self.rotation, p - o)

    def to_world(self, y: ArrayLike) -> NDArray[np.float64]:
        """Task coordinates (n_batch, ..., 3) to world points ``R^T y + origin``."""
        y = np.asarray(y, dtype=float)
        extra = (1,) * (y.ndim - 2)
        o = self.origin.reshape(len(self.origin), *extra, 3)
        return np.einsum("bji,b...j->b...i", self.rotation, y) + o

    def vectors_to_task(self, v: ArrayLike) -> NDArray[np.float64]:
        """Free vectors (n_batch, ..., 3) to task coordinates ``R v`` (no translation)."""
        return np.einsum("bij,b...j->b...i", self.rotation, np.asarray(v, dtype=float))


@dataclass(eq=False)
class SupervisedReach(DMPBuilder):
    """Transport DMPs in the task frame of section 2.3, mapped to the world frame.

    Parameters are those of :class:`models.dmp.DMP`; ``eta`` defaults to the paper's 0.25
    (Figs. 4 and 5).

    Attributes
    ----------
    dmp_ : the fitted 3-D :class:`DMP` in task coordinates.
    frame_ : :class:`TaskFrames` of the demonstration (batch of one).
    """

    _: KW_ONLY
    n_weights_per_dim: int = 10
    alpha_z: float = 25.0
    alpha_x: float | None = None
    eta: float | None = 0.25
    regression: str = "lwr"

    def fit(self, T: ArrayLike, Y: ArrayLike, approach: ArrayLike) -> "SupervisedReach":
        """Imitate a world-frame demonstration ``Y`` (n_steps, 3) with approach direction (3,)."""
        Y = np.asarray(Y, dtype=float)
        if Y.ndim != 2 or Y.shape[1] != 3:
            raise ValueError(f"Y must be (n_steps, 3) world positions, got {Y.shape}")
        self.frame_ = TaskFrames.from_motion(Y[0], Y[-1], approach)
        Y_task = self.frame_.to_task(Y[None])[0]
        self.dmp_ = self._dmp().fit(T, Y_task)
        return self

    def fit_task(self, T: ArrayLike, Y_task: ArrayLike) -> "SupervisedReach":
        """Imitate a demonstration already expressed in task coordinates (n_steps, 3)."""
        Y_task = np.asarray(Y_task, dtype=float)
        self.frame_ = TaskFrames(np.eye(3)[None], Y_task[:1].copy())
        self.dmp_ = self._dmp().fit(T, Y_task)
        return self

    def rollout(
        self,
        start: ArrayLike,
        goal: ArrayLike,
        approach: ArrayLike,
        *,
        dt: float = 0.01,
        run_time: float | None = None,
        coupling: Coupling | None = None,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], TaskFrames]:
        """World trajectories (n_batch, n_steps, 3) for (n_batch, 3) starts/goals/approaches.

        ``coupling`` acts in task coordinates; an object with a ``bind(frames)`` method (e.g.
        :class:`models.ecvd.HandDetractor`) is first bound to this batch's frames.
        Returns ``T, Y_world, frames``.
        """
        s = np.atleast_2d(np.asarray(start, dtype=float))
        g = np.atleast_2d(np.asarray(goal, dtype=float))
        a = np.atleast_2d(np.asarray(approach, dtype=float))
        s, g, a = np.broadcast_arrays(s, g, a)
        frames = TaskFrames.from_motion(s, g, a)
        g_task = frames.to_task(g[:, None])[:, 0]
        if coupling is not None and hasattr(coupling, "bind"):
            coupling = coupling.bind(frames)
        T, Y_task = self.dmp_.rollout(
            np.zeros_like(g_task), g_task, dt=dt, run_time=run_time, coupling=coupling
        )
        return T, frames.to_world(Y_task), frames
