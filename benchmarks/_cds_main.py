# ruff: noqa
"""Frozen copy of ``models/cds.py`` as of commit 96f29cb (before issue 13), on the frozen SEDS of
``_seds_main.py``, for side-by-side benchmarks only (``eval_cds.py``): "today's" CDS.

Original docstring:

Coupled Dynamical Systems for eye-arm-hand coordination (Lukic et al., section IV.B).

Five blocks, master -> slave: eye DS -> eye-arm coupling -> arm DS -> arm-hand coupling -> hand DS.
The three DS ``P(xi_dot, xi)`` are learned with SEDS; the couplings ``P(Psi_e(xi_e), xi_a)`` and
``P(Psi_a(xi_a), xi_h)`` with EM, ``Psi = ||.||`` (Euclidean norm). Reproduction (Algorithm 1):

    if ||xi_e|| > eye_tol:  xi_e <- xi_e + f_e(xi_e) dt
    xi_a~ <- E[xi_a | Psi_e(xi_e)]
    if ||xi_a|| > arm_tol:  xi_a <- xi_a + alpha_a f_a(beta_a (xi_a - xi_a~)) dt
    xi_h~ <- E[xi_h | Psi_a(xi_a)]
    if ||xi_h|| > hand_tol: xi_h <- xi_h + alpha_h f_h(beta_h (xi_h - xi_h~)) dt

Two choices, needed for the reproduction to end exactly at the three attractors, are explicit
(both on by default, ``CDSConfig.anchor_couplings``):

* anchoring: the desired slave state is ``E[slave | Psi] - E[slave | Psi = 0]``, so it is zero when
  the master is at its attractor. Without it the slave converges to ``E[slave | 0]``, which for
  demonstrations where the gaze arrives early (at ~45 % of the reach) is the mean of the rest of
  the reach, not the target.
* a master that is "at target" (norm under its tolerance) feeds ``Psi = 0`` to its coupling.

States are in the target frame (attractors at 0): xi_e (2,) retinal error, xi_a (3,) palm minus
target, xi_h (9,) hand joints minus grasp configuration; velocities per second.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from models.gmr import GMR
from _seds_main import SEDS

__all__ = ["CDS", "CDSConfig", "CDSRollout", "convergence_lag", "convergence_time"]

State = tuple[np.ndarray, np.ndarray, np.ndarray]
_DIMS = {"xi_e": 2, "xi_a": 3, "xi_h": 9}


@dataclass(frozen=True)
class CDSConfig:
    """Hyper-parameters of :class:`CDS`.

    Tolerances are absolute norms in state units; ``None`` means ``rel_tol`` times the mean norm of
    that state at the start of the training demos. ``objective``, ``max_iter``, ``tol`` and
    ``stability_margin`` are the SEDS options of all three DS; ``<part>_objective`` and
    ``<part>_max_iter`` (part = eye, arm, hand) override them for one DS (None: the shared value),
    so that model selection can choose them per DS.
    """

    eye_components: int = 3
    arm_components: int = 4
    hand_components: int = 3
    coupling_ea_components: int = 4
    coupling_ah_components: int = 4
    objective: str = "mse"
    max_iter: int = 300
    tol: float = 1e-9
    stability_margin: float = 1e-2
    eye_objective: str | None = None
    arm_objective: str | None = None
    hand_objective: str | None = None
    eye_max_iter: int | None = None
    arm_max_iter: int | None = None
    hand_max_iter: int | None = None
    alpha_a: float = 1.0
    alpha_h: float = 1.0
    beta_a: float = 1.0
    beta_h: float = 1.0
    eye_tol: float | None = None
    arm_tol: float | None = None
    hand_tol: float | None = None
    rel_tol: float = 1e-3
    anchor_couplings: bool = True
    reg_covar: float = 1e-6
    max_samples: int = 2000


@dataclass(frozen=True)
class CDSRollout:
    """A reproduced reach: xi_e (n+1, 2), xi_a (n+1, 3), xi_h (n+1, 9), t (n+1,) in s."""

    xi_e: np.ndarray
    xi_a: np.ndarray
    xi_h: np.ndarray
    t: np.ndarray


def convergence_time(traj: np.ndarray, dt: float, rel_threshold: float = 0.05) -> float:
    """First time (s) at which ||traj_t|| <= rel_threshold * ||traj_0||; inf if never."""
    norms = np.linalg.norm(np.asarray(traj, dtype=float), axis=1)
    below = np.flatnonzero(norms <= rel_threshold * norms[0])
    return float(below[0] * dt) if below.size else math.inf


def convergence_lag(
    xi_e: np.ndarray, xi_a: np.ndarray, dt: float, rel_threshold: float = 0.05
) -> float:
    """Gaze convergence time in % of the arm's convergence time (the paper's ~45 % in humans)."""
    t_e = convergence_time(xi_e, dt, rel_threshold)
    t_a = convergence_time(xi_a, dt, rel_threshold)
    if not math.isfinite(t_a) or t_a <= 0:
        return math.nan
    return 100.0 * t_e / t_a


def _demo_arrays(demo: Mapping, i: int) -> tuple[dict[str, np.ndarray], float]:
    try:
        dt = float(demo["dt"])
    except (KeyError, TypeError, ValueError) as exc:
        raise ValueError(f"demo {i}: needs a scalar 'dt'") from exc
    if not dt > 0:
        raise ValueError(f"demo {i}: dt must be positive, got {dt}")
    out = {}
    n = None
    for key, d in _DIMS.items():
        if key not in demo:
            raise ValueError(f"demo {i}: missing '{key}'")
        arr = np.asarray(demo[key], dtype=float)
        if arr.ndim != 2 or arr.shape[1] != d or arr.shape[0] < 3:
            raise ValueError(f"demo {i}: '{key}' must be (T >= 3, {d}), got {arr.shape}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"demo {i}: '{key}' contains NaN or infinite values")
        if n is not None and arr.shape[0] != n:
            raise ValueError(f"demo {i}: '{key}' has {arr.shape[0]} samples, expected {n}")
        n = arr.shape[0]
        out[key] = arr
        vel_key = key + "_dot"
        out[vel_key] = (
            np.asarray(demo[vel_key], dtype=float)
            if vel_key in demo
            else np.gradient(arr, dt, axis=0, edge_order=2)
        )
    return out, dt


class CDS:
    """Coupled eye-arm-hand dynamical systems (see module docstring).

    Parameters
    ----------
    config : :class:`CDSConfig` (defaults if None).
    random_state : seed for every sub-model.

    Attributes
    ----------
    eye_, arm_, hand_ : fitted :class:`~models.seds.SEDS`.
    coupling_ea_, coupling_ah_ : fitted :class:`~models.gmr.GMR` over (Psi, slave), conditioned
        on Psi.
    offset_a_ (3,), offset_h_ (9,) : ``E[slave | Psi = 0]`` (zero when not anchoring).
    eye_tol_, arm_tol_, hand_tol_ : tolerances in use.
    max_dt_ : largest Euler sub-step (s) :meth:`rollout` takes, ``0.5 / max_k (gain ||A_k||_2)``.
    """

    def __init__(self, config: CDSConfig | None = None, *, random_state: int = 0) -> None:
        self.config = config
        self.random_state = random_state

    @property
    def _cfg(self) -> CDSConfig:
        return self.config if self.config is not None else CDSConfig()

    def fit(self, demos: Sequence[Mapping]) -> CDS:
        """Fit from demos: mappings with xi_e (T, 2), xi_a (T, 3), xi_h (T, 9), dt (s)."""
        if len(demos) == 0:
            raise ValueError("need at least one demonstration")
        cfg = self._cfg
        parsed = [_demo_arrays(d, i) for i, d in enumerate(demos)]
        cat = {k: np.vstack([p[0][k] for p in parsed]) for k in parsed[0][0]}
        rs = self.random_state

        for part, key in (("eye", "xi_e"), ("arm", "xi_a"), ("hand", "xi_h")):
            setattr(self, f"{part}_", self.seds_for(part).fit(cat[key], cat[key + "_dot"]))
        psi_e = np.linalg.norm(cat["xi_e"], axis=1, keepdims=True)
        psi_a = np.linalg.norm(cat["xi_a"], axis=1, keepdims=True)
        self.coupling_ea_ = GMR(
            cfg.coupling_ea_components, random_state=rs, reg_covar=cfg.reg_covar
        ).fit(np.hstack([psi_e, cat["xi_a"]]))
        self.coupling_ah_ = GMR(
            cfg.coupling_ah_components, random_state=rs, reg_covar=cfg.reg_covar
        ).fit(np.hstack([psi_a, cat["xi_h"]]))
        starts = {k: np.mean([np.linalg.norm(p[0][k][0]) for p in parsed]) for k in _DIMS}
        self.eye_tol_ = cfg.eye_tol if cfg.eye_tol is not None else cfg.rel_tol * starts["xi_e"]
        self.arm_tol_ = cfg.arm_tol if cfg.arm_tol is not None else cfg.rel_tol * starts["xi_a"]
        self.hand_tol_ = cfg.hand_tol if cfg.hand_tol is not None else cfg.rel_tol * starts["xi_h"]
        self._finalize()
        return self

    def seds_for(self, part: str) -> SEDS:
        """The unfitted SEDS estimator of one DS (``part`` in eye, arm, hand) from the config."""
        cfg = self._cfg
        if part not in ("eye", "arm", "hand"):
            raise ValueError(f"part must be 'eye', 'arm' or 'hand', got {part!r}")
        objective = getattr(cfg, f"{part}_objective")
        max_iter = getattr(cfg, f"{part}_max_iter")
        return SEDS(
            n_components=getattr(cfg, f"{part}_components"),
            objective=cfg.objective if objective is None else objective,
            max_iter=cfg.max_iter if max_iter is None else max_iter,
            tol=cfg.tol,
            random_state=self.random_state,
            stability_margin=cfg.stability_margin,
            max_samples=cfg.max_samples,
        )

    def _finalize(self) -> None:
        """Precompute the couplings' conditionals and offsets (after fit or loading)."""
        cfg = self._cfg
        self.coupling_ea_.precompute([0], [1, 2, 3])
        self.coupling_ah_.precompute([0], list(range(1, 10)))
        zero = np.zeros(1)
        if cfg.anchor_couplings:
            self.offset_a_ = self.coupling_ea_.predict_one(zero)
            self.offset_h_ = self.coupling_ah_.predict_one(zero)
        else:
            self.offset_a_ = np.zeros(3)
            self.offset_h_ = np.zeros(9)
        self.max_dt_ = self.stable_dt()
        self._fast = (
            self.eye_.conditional_.predict_one,
            self.coupling_ea_.conditional_.predict_one,
            self.arm_.conditional_.predict_one,
            self.coupling_ah_.conditional_.predict_one,
            self.hand_.conditional_.predict_one,
        )

    def stable_dt(self, parts: Sequence[str] = ("eye", "arm", "hand")) -> float:
        """Largest Euler step (s) that keeps every named DS's forward-Euler map monotone, with
        its Algorithm 1 gain (``alpha * beta``): the minimum of :meth:`SEDS.stable_dt`."""
        cfg = self._cfg
        gains = {
            "eye": 1.0,
            "arm": cfg.alpha_a * cfg.beta_a,
            "hand": cfg.alpha_h * cfg.beta_h,
        }
        return min(getattr(self, f"{p}_").stable_dt(gains[p]) for p in parts)

    def _check_fitted(self) -> None:
        if not hasattr(self, "_fast"):
            raise RuntimeError("CDS is not fitted; call fit(demos) first")

    def desired_arm(self, xi_e: np.ndarray) -> np.ndarray:
        """xi_a~ = E[xi_a | ||xi_e||] - offset_a_ (eye-arm coupling)."""
        self._check_fitted()
        return self._fast[1](np.array([math.sqrt(float(xi_e @ xi_e))])) - self.offset_a_

    def desired_hand(self, xi_a: np.ndarray) -> np.ndarray:
        """xi_h~ = E[xi_h | ||xi_a||] - offset_h_ (arm-hand coupling)."""
        self._check_fitted()
        return self._fast[3](np.array([math.sqrt(float(xi_a @ xi_a))])) - self.offset_h_

    def step(self, state: State, dt: float) -> State:
        """One control step of Algorithm 1; state = (xi_e (2,), xi_a (3,), xi_h (9,)), dt in s.

        Returns new arrays; the inputs are not modified.
        """
        self._check_fitted()
        cfg = self._cfg
        f_e, c_ea, f_a, c_ah, f_h = self._fast
        xi_e, xi_a, xi_h = state
        if not (type(xi_e) is np.ndarray and type(xi_a) is np.ndarray and type(xi_h) is np.ndarray):
            xi_e, xi_a, xi_h = (np.asarray(s, dtype=float) for s in state)
        # gaze
        n_e = math.sqrt(float(xi_e @ xi_e))
        if n_e > self.eye_tol_:
            xi_e = xi_e + dt * f_e(xi_e)
            n_e = math.sqrt(float(xi_e @ xi_e))
        psi_e = n_e if n_e > self.eye_tol_ else 0.0
        # eye-arm coupling and arm
        n_a = math.sqrt(float(xi_a @ xi_a))
        if n_a > self.arm_tol_:
            xa_des = c_ea(np.array([psi_e])) - self.offset_a_
            xi_a = xi_a + (cfg.alpha_a * dt) * f_a(cfg.beta_a * (xi_a - xa_des))
            n_a = math.sqrt(float(xi_a @ xi_a))
        psi_a = n_a if n_a > self.arm_tol_ else 0.0
        # arm-hand coupling and hand
        if math.sqrt(float(xi_h @ xi_h)) > self.hand_tol_:
            xh_des = c_ah(np.array([psi_a])) - self.offset_h_
            xi_h = xi_h + (cfg.alpha_h * dt) * f_h(cfg.beta_h * (xi_h - xh_des))
        return xi_e, xi_a, xi_h

    def rollout(
        self,
        xi_e0: np.ndarray,
        xi_a0: np.ndarray,
        xi_h0: np.ndarray,
        dt: float,
        n_steps: int,
        substeps: int | None = None,
    ) -> CDSRollout:
        """Repeat :meth:`step` n_steps times from the given initial states; states every dt.

        Each dt is split into ``substeps`` Euler steps of Algorithm 1 (None: the fewest with a
        sub-step under ``max_dt_``). SEDS makes the continuous-time field stable, not the forward
        Euler map: a stiff DS (e.g. the hand, fitted on fast closing) diverges at dt = 40 ms.
        """
        self._check_fitted()
        if substeps is None:
            substeps = max(1, math.ceil(dt / self.max_dt_))
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        h = dt / int(substeps)
        state = tuple(np.asarray(s, dtype=float).copy() for s in (xi_e0, xi_a0, xi_h0))
        for s, (key, d) in zip(state, _DIMS.items(), strict=True):
            if s.shape != (d,):
                raise ValueError(f"{key}0 must have shape ({d},), got {s.shape}")
        out = [np.empty((n_steps + 1, d)) for d in _DIMS.values()]
        for o, s in zip(out, state, strict=True):
            o[0] = s
        for t in range(n_steps):
            for _ in range(int(substeps)):
                state = self.step(state, h)
            for o, s in zip(out, state, strict=True):
                o[t + 1] = s
        return CDSRollout(*out, t=np.arange(n_steps + 1) * dt)

    @staticmethod
    def lag(rollout: CDSRollout, rel_threshold: float = 0.05) -> float:
        """Gaze-arm lag of a rollout: gaze convergence time in % of the arm's (see
        :func:`convergence_lag`)."""
        dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 1.0
        return convergence_lag(rollout.xi_e, rollout.xi_a, dt, rel_threshold)

    def get_config(self) -> dict:
        """Hyper-parameters as a JSON-able dict."""
        return asdict(self._cfg)
