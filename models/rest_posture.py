"""Rest-posture model P(q | x) for the IK secondary task (Lukic et al., section IV.B.3).

A GMM over ``(x, q)`` with ``x`` the Cartesian hand position (3,) in m and ``q`` the rest posture
(4,) in rad: torso pitch, torso yaw, shoulder abduction, shoulder flexion. The favourable rest
posture is the GMR posterior mean ``E[q | x]`` (eq. 5 applied to this joint distribution).
"""

from __future__ import annotations

import numpy as np

from models.gmr import GMR

__all__ = ["JOINT_NAMES", "RestPostureModel"]

JOINT_NAMES = ("torso_pitch", "torso_yaw", "shoulder_abduction", "shoulder_flexion")


class RestPostureModel:
    """GMR of the rest posture q (4,) on the hand position x (3,).

    Parameters: n_components (K), random_state, reg_covar (EM diagonal regulariser).
    Attributes: gmr_ (fitted :class:`~models.gmr.GMR` over (x, q), conditioned on x).
    """

    n_x = 3
    n_q = 4

    def __init__(
        self, n_components: int = 4, *, random_state: int = 0, reg_covar: float = 1e-6
    ) -> None:
        self.n_components = n_components
        self.random_state = random_state
        self.reg_covar = reg_covar

    def fit(self, x: np.ndarray, q: np.ndarray) -> RestPostureModel:
        """Fit on hand positions x (n, 3) and rest postures q (n, 4)."""
        x = np.asarray(x, dtype=float)
        q = np.asarray(q, dtype=float)
        if x.ndim != 2 or x.shape[1] != self.n_x or q.ndim != 2 or q.shape[1] != self.n_q:
            raise ValueError(f"x must be (n, 3) and q (n, 4); got {x.shape} and {q.shape}")
        if x.shape[0] != q.shape[0]:
            raise ValueError(f"x and q have {x.shape[0]} and {q.shape[0]} samples")
        gmr = GMR(self.n_components, random_state=self.random_state, reg_covar=self.reg_covar)
        self.gmr_ = gmr.fit(np.hstack([x, q]))
        self._finalize()
        return self

    def _finalize(self) -> None:
        self.gmr_.precompute([0, 1, 2], [3, 4, 5, 6])

    def predict(self, x: np.ndarray) -> np.ndarray:
        """E[q | x]: x (n, 3) -> (n, 4), or x (3,) -> (4,)."""
        if not hasattr(self, "gmr_"):
            raise RuntimeError("RestPostureModel is not fitted; call fit(x, q) first")
        x = np.asarray(x, dtype=float)
        if x.shape == (self.n_x,):
            return self.gmr_.predict_one(x)
        if x.ndim != 2 or x.shape[1] != self.n_x:
            raise ValueError(f"x must be (n, 3) or (3,), got {x.shape}")
        return self.gmr_.predict(x)
