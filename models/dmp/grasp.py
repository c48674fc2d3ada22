r"""Hand transport and finger posture DMPs on one canonical system (Kroemer et al., 2 and 3.1).

Human grasping is modelled as two components, transport and finger posture, synchronised by a
shared timer (section 2). Here both are :class:`~models.dmp.DMP` s with the same ``alpha_x``
and the same duration ``tau``, rolled out on the same time grid, so they run on one phase
``x(t) = exp(-alpha_x t / tau)`` and one strength profile ``s(x)`` can time their detractors.

* Transport: 3-D palm positions. With ``task_frame`` it is learned and replayed in the
  supervisor's task frame ``X_p - Y_p - Z_p`` of each movement (section 2.3,
  :class:`~models.dmp.TaskFrames`): every demonstration in its own frame (built from its start,
  goal and final approach direction), a new movement in the frame of its start, goal and the
  grasp's approach direction, so the approach direction is the grasp's whatever the start.
  Without it (the standard DMP) the demonstrations and the movement share fixed axes.
* Fingers: ``n_fingers`` homogeneous finger DMPs (section 3.1: the same learned shape for every
  finger, which side-steps mapping five human fingers onto the robot's), each a finger
  *opening* that grows as the finger opens (the sign the finger detractor of
  :class:`~models.ecvd.FingerDetractor` assumes), learned from one demonstrated opening.

``eta`` selects the amplitude of both (None: ``a = g - y0``; a value: the supervisory
``|eta (g - y0) + (1 - eta)(g_T - y0_T)|``).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import KW_ONLY, dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.dmp.dmp import Coupling, DMPBuilder
from models.dmp.task_frame import TaskFrames


@dataclass(eq=False)
class GraspPrimitives(DMPBuilder):
    """Transport (3-D) and finger (``n_fingers``) DMPs sharing one canonical system.

    Parameters
    ----------
    n_weights_per_dim, alpha_z, alpha_x, regression, min_amplitude : those of
        :class:`~models.dmp.DMP`, for both components.
    eta : None for the standard amplitude, a value in [0, 1] for the supervisory one.
    task_frame : learn and replay the transport in the supervisor's task frame (section 2.3).
    n_fingers : number of homogeneous finger DMPs.

    Attributes
    ----------
    transport_ : fitted 3-D :class:`~models.dmp.DMP` (task or fixed coordinates, m).
    fingers_ : fitted ``n_fingers``-D :class:`~models.dmp.DMP` (finger openings).
    tau_ : the demonstrations' mean duration (s); alpha_x_ : the shared canonical constant.
    n_demos_ : number of demonstrations.
    """

    _: KW_ONLY
    n_weights_per_dim: int = 15
    alpha_z: float = 25.0
    alpha_x: float | None = None
    eta: float | None = None
    task_frame: bool = False
    n_fingers: int = 3
    regression: str = "lwr"
    min_amplitude: float = 1e-3

    def fit(
        self,
        T: Sequence[ArrayLike],
        hand: Sequence[ArrayLike],
        fingers: Sequence[ArrayLike],
        approach: Sequence[ArrayLike] | None = None,
    ) -> GraspPrimitives:
        """Imitate demonstrations: per demonstration ``T`` (n_steps,) s, ``hand`` (n_steps, 3)
        palm positions (m, the movement's fixed axes), ``fingers`` (n_steps,) finger opening
        and, with ``task_frame``, its final ``approach`` direction (3,)."""
        T = [np.asarray(t, dtype=float) for t in T]
        hand = [np.asarray(h, dtype=float) for h in hand]
        fingers = [np.asarray(f, dtype=float).reshape(-1) for f in fingers]
        if not (len(T) == len(hand) == len(fingers)) or not T:
            raise ValueError("need as many time grids, hand paths and finger openings (>= 1)")
        if self.n_fingers < 1:
            raise ValueError(f"n_fingers must be >= 1, got {self.n_fingers}")
        if self.task_frame:
            if approach is None or len(approach) != len(T):
                raise ValueError("task_frame needs one approach direction per demonstration")
            hand = [demo_in_task_frame(h, a) for h, a in zip(hand, approach, strict=True)]
        self.transport_ = self._dmp().fit(T, hand)
        openings = [np.repeat(f[:, None], self.n_fingers, axis=1) for f in fingers]
        self.fingers_ = self._dmp().fit(T, openings)
        self.tau_ = self.transport_.tau_
        self.alpha_x_ = self.transport_.alpha_x_
        self.n_demos_ = len(T)
        return self

    def transport(
        self,
        T: ArrayLike,
        start: ArrayLike,
        goal: ArrayLike,
        approach: ArrayLike | None = None,
        *,
        tau: float | None = None,
        coupling: Coupling | None = None,
        n_substeps: int = 1,
    ) -> tuple[NDArray[np.float64], TaskFrames | None]:
        """Palm paths (n_batch, n_steps, 3) on the grid ``T`` (s) from ``start`` to ``goal``
        (n_batch, 3), with the movements' task frames (None without ``task_frame``).

        With ``task_frame`` the ``approach`` directions (n_batch, 3) are required and a
        ``coupling`` with a ``bind(frames)`` method (:class:`~models.ecvd.HandDetractor`) is
        bound to the batch's frames first, so it acts in task coordinates.
        """
        s = np.atleast_2d(np.asarray(start, dtype=float))
        g = np.atleast_2d(np.asarray(goal, dtype=float))
        s, g = np.broadcast_arrays(s, g)
        if not self.task_frame:
            Y = self.transport_.predict(T, s, g, tau=tau, coupling=coupling, n_substeps=n_substeps)
            return np.asarray(Y).reshape(len(s), -1, 3), None
        if approach is None:
            raise ValueError("a task-frame transport needs the approach directions")
        a = np.broadcast_to(np.atleast_2d(np.asarray(approach, dtype=float)), s.shape)
        frames = TaskFrames.from_motion(s, g, a)
        g_task = frames.to_task(g[:, None])[:, 0]
        if coupling is not None and hasattr(coupling, "bind"):
            coupling = coupling.bind(frames)
        Y = self.transport_.predict(
            T, np.zeros_like(g_task), g_task, tau=tau, coupling=coupling, n_substeps=n_substeps
        )
        return frames.to_world(np.asarray(Y).reshape(len(s), -1, 3)), frames

    def fingers(
        self,
        T: ArrayLike,
        start: ArrayLike,
        goal: ArrayLike,
        *,
        tau: float | None = None,
        coupling: Coupling | None = None,
        n_substeps: int = 1,
    ) -> NDArray[np.float64]:
        """Finger openings (n_batch, n_steps, n_fingers) on the grid ``T`` (s) from ``start``
        to ``goal`` (n_batch, n_fingers) or (n_fingers,)."""
        s = np.atleast_2d(np.asarray(start, dtype=float))
        g = np.atleast_2d(np.asarray(goal, dtype=float))
        s, g = np.broadcast_arrays(s, g)
        Y = self.fingers_.predict(T, s, g, tau=tau, coupling=coupling, n_substeps=n_substeps)
        return np.asarray(Y).reshape(len(s), -1, self.n_fingers)


def final_direction(path: ArrayLike, fraction: float) -> NDArray[np.float64]:
    """Unit direction (3,) of the last ``fraction`` of a path's length (n_steps, 3): the
    demonstration's approach direction, along which it moves into the grasp."""
    Y = np.asarray(path, dtype=float)
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"fraction must lie in (0, 1], got {fraction}")
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(Y, axis=0), axis=1))])
    if arc[-1] <= 0.0:
        raise ValueError("the path does not move")
    k = int(np.searchsorted(arc, (1.0 - fraction) * arc[-1], side="right")) - 1
    d = Y[-1] - Y[min(max(k, 0), len(Y) - 2)]
    return d / np.linalg.norm(d)


def demo_in_task_frame(path: ArrayLike, approach: ArrayLike) -> NDArray[np.float64]:
    """A demonstration (n_steps, 3) in the task frame of its own start, goal and approach
    direction (section 2.3), origin at its start."""
    Y = np.asarray(path, dtype=float)
    frames = TaskFrames.from_motion(Y[0], Y[-1], approach)
    return frames.to_task(Y[None])[0]
