"""Coupled Dynamical Systems for eye-arm-hand coordination (Lukic et al., section IV.B).

Five blocks, master -> slave: eye DS -> eye-arm coupling -> arm DS -> arm-hand coupling -> hand DS.
The three DS ``P(xi_dot, xi)`` are learned with SEDS; the couplings ``P(Psi_e, xi_a)`` and
``P(Psi_a, xi_h)`` with EM. Reproduction (Algorithm 1, with the eye's phase ``a``):

    if ||xi_e|| > eye_tol:  xi_e <- xi_e + g(a) f_e(xi_e) dt           (g = 1: first-order eye)
    a <- 1 - (1 - a) exp(-k dt)
    xi_a~ <- E[xi_a | Psi_e(xi_e, a)] - offset_a
    if ||xi_a|| > arm_tol:  xi_a <- xi_a + alpha_a s_a f_a(beta_a (xi_a - xi_a~)) dt
    xi_h~ <- E[xi_h | Psi_a(xi_a)] - offset_h
    if ||xi_h|| > hand_tol: xi_h <- xi_h + alpha_h f_h(beta_h (xi_h - xi_h~)) dt

What this adds to the paper, each a :class:`CDSConfig` option measured on the human cohort
(``benchmarks/eval_cds.py``) and off when set to the value in brackets; the train stage sets the
eye model, ``Psi_e``, the speed calibration and the speed profile in ``params.yaml``
``train.cds`` (all on), and keeps the defaults of the rest:

* the eye fixates, then saccades (``eye_model="gated"`` ["seds"]): a SEDS field gated by a phase
  accumulator, :class:`models.gated.GatedDS`; the gate opens at the demonstrations' mean saccade
  onset. A first-order field of the retinal error alone leaves the start at once: in the train
  stage's held-out rollouts of the default cohort the gaze lands at 6 % of the arm's time by the
  analysis definition (17 % by convergence), against the humans' 46 % (60 %); gated, with the
  ``Psi_e`` and speed profile below, 45 % (64 %).
* the eye-arm coupling sees the eye's phase and ignores residual fixation error:
  ``Psi_e = max(0, ||xi_e|| - r) (1 + lambda (1 - a))`` with ``r = coupling_deadzone`` times the
  mean start error [0] and ``lambda = coupling_phase_gain`` [0]. While the gaze holds, ``||xi_e||``
  is constant and the paper's ``Psi_e = ||xi_e||`` could only hold the arm at one point; after the
  saccade the few pixels of fixation error would pace the arm's last centimetres. Once the phase
  has run out (``a -> 1``) and outside the dead zone it is the paper's ``||xi_e||``.
* anchoring (``anchor_couplings``): the desired slave state is ``E[slave | Psi] - E[slave | Psi =
  0]``, zero when the master is at its attractor; without it the slave converges to
  ``E[slave | 0]`` (the mean of the rest of the reach), not the target. A master "at target"
  (norm under its tolerance) feeds ``Psi = 0``.
* time constants from the data: every SEDS is guaranteed to converge at a rate of at least
  ``<part>_min_rate`` over the mean demonstration duration (on by default, ``min_rate = 1``; [0]
  is the bare SEDS margin). The eye's fixation samples (zero velocity at the start error) and
  the resting hand teach components whose ``A_k`` is only ``stability_margin`` (0.01 / tau) from
  zero in some direction; without the guarantee a state outside the demonstrations can crawl
  there (on the robot the eye did, at ~0.02/s at 150-350 px, and the coupling held the arm
  14-30 cm short). The eye's SEDS keeps a small ``reg_covar`` (``eye_seds_reg_covar = 1e-6``;
  the arm and hand use ``seds_reg_covar = 0.1``): 0.1 widens its fixation component from a few
  px to about 30 px, and the robot then knocks the target over in 3 of 20 free reaches.
  The arm's speed follows
  the demonstrations' as a function of its distance (``speed_profile``, :class:`SEDS`'s
  ``speed_profile``), and its overall speed ``s_a = speed_a_`` is calibrated
  (``calibrate_speed``) so that a rollout from the mean start comes within
  ``calibration_fraction`` of its start distance when the demonstrations do on average.
* a learned quadratic Lyapunov function for the hand (``lyapunov="learned"``; the eye and the
  arm keep the Euclidean one, ``<part>_lyapunov="euclidean"``): the hand opens before it closes,
  which a Euclidean one forbids.

States are in the target frame (attractors at 0): xi_e (2,) retinal error, xi_a (3,) palm minus
target, xi_h (9,) hand joints minus grasp configuration; velocities per second; the phase
``a`` in [0, 1), 0 at motion onset.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np

from models.gated import GatedDS, gate
from models.gmr import GMR
from models.seds import SEDS

__all__ = [
    "CDS",
    "HUMAN_TIMING",
    "CDSConfig",
    "CDSRollout",
    "convergence_lag",
    "convergence_time",
]

State = tuple[np.ndarray, ...]
"""(xi_e, xi_a, xi_h) or (xi_e, xi_a, xi_h, phase); see :meth:`CDS.step`."""
_DIMS = {"xi_e": 2, "xi_a": 3, "xi_h": 9}
_EYE_MODELS = ("gated", "seds")


@dataclass(frozen=True)
class CDSConfig:
    """Hyper-parameters of :class:`CDS`.

    Tolerances are absolute norms in state units; ``None`` means ``rel_tol`` times the mean norm of
    that state at the start of the training demos. ``objective``, ``max_iter``, ``tol`` and
    ``stability_margin`` are the SEDS options of all three DS; ``<part>_objective`` and
    ``<part>_max_iter`` (part = eye, arm, hand) override them for one DS (None: the shared value),
    so that model selection can choose them per DS; ``direction_weight`` and ``lyapunov`` (with
    ``<part>_lyapunov`` overrides) are the SEDS options of the same names.

    ``eye_model``: ``"gated"`` (fixation, then a saccade: :class:`models.gated.GatedDS`, with the
    ``gate_*`` options as its ``phase_horizon``, ``onset_fraction`` and ``rise_time``) or
    ``"seds"`` (a first-order field of the retinal error alone, as in the paper).
    ``coupling_deadzone`` (fraction of the mean start ``||xi_e||``) and ``coupling_phase_gain``:
    ``Psi_e`` (module docstring). ``min_rate`` / ``<part>_min_rate``: guaranteed convergence rate
    of each SEDS in units of 1 / (mean demonstration duration); ``seds_reg_covar`` (with
    ``<part>_seds_reg_covar`` overrides): the SEDS ``reg_covar`` (normalised units; ``reg_covar``
    is that of the couplings, in state units);
    ``speed_profile``: the DS that get a :class:`SEDS` speed profile; ``calibrate_speed`` and
    ``calibration_fraction``: the arm's speed calibration. ``direction_weight`` and ``lyapunov``
    (with ``<part>_`` overrides) are the SEDS options of the same names.
    """

    eye_components: int = 3
    arm_components: int = 4
    hand_components: int = 3
    coupling_ea_components: int = 4
    coupling_ah_components: int = 4
    objective: str = "mse"
    max_iter: int = 1000
    tol: float = 1e-6
    stability_margin: float = 0.1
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
    eye_model: str = "seds"
    coupling_deadzone: float = 0.0
    coupling_phase_gain: float = 0.0
    calibrate_speed: bool = False
    calibration_fraction: float = 0.05
    min_rate: float = 1.0
    eye_min_rate: float | None = None
    arm_min_rate: float | None = None
    hand_min_rate: float | None = None
    seds_reg_covar: float = 0.1
    eye_seds_reg_covar: float | None = 1e-6
    arm_seds_reg_covar: float | None = None
    hand_seds_reg_covar: float | None = None
    speed_profile: tuple[str, ...] = ()
    gate_phase_horizon: float = 1.0
    gate_onset_fraction: float = 0.2
    gate_rise_time: float = 0.04
    direction_weight: float = 1.0
    eye_direction_weight: float | None = 0.0
    arm_direction_weight: float | None = None
    hand_direction_weight: float | None = None
    lyapunov: str = "learned"
    eye_lyapunov: str | None = "euclidean"
    arm_lyapunov: str | None = "euclidean"
    hand_lyapunov: str | None = None


_DEFAULT_CONFIG = CDSConfig()  # frozen: one instance serves every CDS without a config

HUMAN_TIMING: dict = {
    "eye_model": "gated",
    "coupling_deadzone": 0.1,
    "coupling_phase_gain": 1.0,
    "calibrate_speed": True,
    "min_rate": 1.0,
    "eye_min_rate": 10.0,
    "arm_min_rate": 5.0,
    "hand_min_rate": 5.0,
    "speed_profile": ("arm",),
}
"""The :class:`CDSConfig` options that turn on what this module adds to the paper for human
timing (gated eye, phase-aware ``Psi_e``, data time constants, arm speed calibration), as
measured by ``benchmarks/eval_cds.py``: ``CDSConfig(**HUMAN_TIMING, ...)``. The defaults of
:class:`CDSConfig` are the paper's CDS (first-order eye, ``Psi_e = ||xi_e||``)."""


@dataclass(frozen=True)
class CDSRollout:
    """A reproduced reach: xi_e (n+1, 2), xi_a (n+1, 3), xi_h (n+1, 9), t (n+1,) in s, and the
    eye's phase (n+1,) (all ones for a first-order eye)."""

    xi_e: np.ndarray
    xi_a: np.ndarray
    xi_h: np.ndarray
    t: np.ndarray
    phase: np.ndarray | None = None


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


def _without_closure(ds):
    """A shallow copy of a SEDS (or of a gated eye and its field) without ``_predict_one``."""
    if isinstance(ds, GatedDS):
        out = copy.copy(ds)
        if hasattr(ds, "ds_"):
            out.ds_ = _without_closure(ds.ds_)
        return out
    out = copy.copy(ds)
    out.__dict__.pop("_predict_one", None)
    out.__dict__.pop("_predict_list", None)
    return out


def _fold(coupling: GMR, offset: np.ndarray, beta: float) -> np.ndarray:
    """The affine map ``[xi, w, 1] -> beta (xi - (w @ basis - offset))`` (rows: xi, w, 1) of a
    slave DS's input, with ``w`` the coupling's scalar weights (:meth:`CDS._bind_fast`)."""
    basis = coupling.conditional_.scalar_basis()
    return beta * np.vstack([np.eye(basis.shape[1]), -basis, np.asarray(offset)[None]])


def _override(cfg: CDSConfig, part: str, name: str):
    """``cfg.<part>_<name>`` if it is set, else the shared ``cfg.<name>``."""
    value = getattr(cfg, f"{part}_{name}", None)
    return getattr(cfg, name) if value is None else value


class CDS:
    """Coupled eye-arm-hand dynamical systems (see module docstring).

    Parameters
    ----------
    config : :class:`CDSConfig` (defaults if None).
    random_state : seed for every sub-model.

    Attributes
    ----------
    eye_ : fitted :class:`~models.gated.GatedDS` (``eye_model="gated"``) or
        :class:`~models.seds.SEDS`; eye_field_ its SEDS field.
    arm_, hand_ : fitted :class:`~models.seds.SEDS`.
    coupling_ea_, coupling_ah_ : fitted :class:`~models.gmr.GMR` over (Psi, slave), conditioned
        on Psi.
    offset_a_ (3,), offset_h_ (9,) : ``E[slave | Psi = 0]`` (zero when not anchoring).
    eye_tol_, arm_tol_, hand_tol_ : tolerances in use.
    eye_deadzone_ : r of ``Psi_e`` (px); speed_a_ : the arm's calibrated speed factor ``s_a``.
    max_dt_ : largest Euler sub-step (s) :meth:`rollout` takes, ``0.5 / max_k (gain ||A_k||_P)``.
    """

    def __init__(self, config: CDSConfig | None = None, *, random_state: int = 0) -> None:
        self.config = config
        self.random_state = random_state

    @property
    def _cfg(self) -> CDSConfig:
        return self.config if self.config is not None else _DEFAULT_CONFIG

    def fit(self, demos: Sequence[Mapping]) -> CDS:
        """Fit from demos: mappings with xi_e (T, 2), xi_a (T, 3), xi_h (T, 9), dt (s); the
        first sample of each is its motion onset (the gated eye's phase starts there)."""
        if len(demos) == 0:
            raise ValueError("need at least one demonstration")
        cfg = self._cfg
        if cfg.eye_model not in _EYE_MODELS:
            raise ValueError(f"eye_model must be one of {_EYE_MODELS}, got {cfg.eye_model!r}")
        parsed = [_demo_arrays(d, i) for i, d in enumerate(demos)]
        cat = {k: np.vstack([p[0][k] for p in parsed]) for k in parsed[0][0]}
        self._duration = float(np.mean([(len(p[0]["xi_e"]) - 1) * p[1] for p in parsed]))
        t = np.concatenate([np.arange(len(p[0]["xi_e"])) * p[1] for p in parsed])
        rs = self.random_state

        eye = self.ds_for("eye")
        if isinstance(eye, GatedDS):
            self.eye_ = eye.fit(cat["xi_e"], cat["xi_e_dot"], t)
        else:
            self.eye_ = eye.fit(cat["xi_e"], cat["xi_e_dot"])
        for part, key in (("arm", "xi_a"), ("hand", "xi_h")):
            setattr(self, f"{part}_", self.ds_for(part).fit(cat[key], cat[key + "_dot"]))
        starts = {k: np.mean([np.linalg.norm(p[0][k][0]) for p in parsed]) for k in _DIMS}
        self.eye_deadzone_ = cfg.coupling_deadzone * starts["xi_e"]
        phase = self.eye_.phase(t) if isinstance(self.eye_, GatedDS) else np.ones(len(t))
        psi_e = self._psi_e(np.linalg.norm(cat["xi_e"], axis=1), phase)[:, None]
        psi_a = np.linalg.norm(cat["xi_a"], axis=1, keepdims=True)
        self.coupling_ea_ = GMR(
            cfg.coupling_ea_components, random_state=rs, reg_covar=cfg.reg_covar
        ).fit(np.hstack([psi_e, cat["xi_a"]]))
        self.coupling_ah_ = GMR(
            cfg.coupling_ah_components, random_state=rs, reg_covar=cfg.reg_covar
        ).fit(np.hstack([psi_a, cat["xi_h"]]))
        self.eye_tol_ = cfg.eye_tol if cfg.eye_tol is not None else cfg.rel_tol * starts["xi_e"]
        self.arm_tol_ = cfg.arm_tol if cfg.arm_tol is not None else cfg.rel_tol * starts["xi_a"]
        self.hand_tol_ = cfg.hand_tol if cfg.hand_tol is not None else cfg.rel_tol * starts["xi_h"]
        self.speed_a_ = 1.0
        self._finalize()
        if cfg.calibrate_speed:
            self._calibrate_speeds(parsed)
        return self

    def _calibrate_speeds(self, parsed: list) -> None:
        """Scale the arm's speed (``speed_a_``) so that a rollout from the mean start comes within
        ``calibration_fraction`` of its start distance when the demonstrations do on average
        (:func:`convergence_time`, bisection on the log of the factor in [1/8, 8])."""
        cfg = self._cfg
        dt = float(np.mean([p[1] for p in parsed]))
        starts = [np.mean([p[0][k][0] for p in parsed], axis=0) for k in _DIMS]
        n = math.ceil(4.0 * np.mean([len(p[0]["xi_e"]) for p in parsed]))
        frac = cfg.calibration_fraction
        times = {
            k: [convergence_time(p[0][k], p[1], frac) for p in parsed] for k in ("xi_a", "xi_h")
        }
        target = {
            k: float(np.mean([x for x in v if math.isfinite(x)] or [math.inf]))
            for k, v in times.items()
        }
        for attr, key in (("speed_a_", "xi_a"),):
            if not math.isfinite(target[key]):
                continue
            lo, hi = math.log(1.0 / 8.0), math.log(8.0)
            for _ in range(8):
                mid = 0.5 * (lo + hi)
                setattr(self, attr, math.exp(mid))
                self.max_dt_ = self.stable_dt()
                r = self.rollout(*starts, dt, n)
                t_conv = convergence_time(getattr(r, key), dt, frac)
                if t_conv > target[key]:
                    lo = mid
                else:
                    hi = mid
            setattr(self, attr, math.exp(0.5 * (lo + hi)))
            self.max_dt_ = self.stable_dt()

    def seds_for(self, part: str) -> SEDS:
        """The unfitted SEDS estimator of one DS (``part`` in eye, arm, hand) from the config
        (for a gated eye: its field)."""
        if part not in ("eye", "arm", "hand"):
            raise ValueError(f"part must be 'eye', 'arm' or 'hand', got {part!r}")
        return SEDS(**self._seds_params(part))

    def _seds_params(self, part: str) -> dict:
        cfg = self._cfg
        objective = getattr(cfg, f"{part}_objective")
        max_iter = getattr(cfg, f"{part}_max_iter")
        lyapunov = getattr(cfg, f"{part}_lyapunov")
        return {
            "n_components": getattr(cfg, f"{part}_components"),
            "objective": cfg.objective if objective is None else objective,
            "max_iter": cfg.max_iter if max_iter is None else max_iter,
            "tol": cfg.tol,
            "random_state": self.random_state,
            "stability_margin": cfg.stability_margin,
            "max_samples": cfg.max_samples,
            "direction_weight": _override(cfg, part, "direction_weight"),
            "lyapunov": cfg.lyapunov if lyapunov is None else lyapunov,
            "min_convergence_rate": self._min_rate_for(part),
            "reg_covar": _override(cfg, part, "seds_reg_covar"),
            "speed_profile": part in cfg.speed_profile,
        }

    def _min_rate_for(self, part: str) -> float:
        """``min_rate`` (or ``<part>_min_rate``) over the mean demonstration duration (1/s)."""
        cfg = self._cfg
        rate = getattr(cfg, f"{part}_min_rate", None)
        rate = cfg.min_rate if rate is None else rate
        return rate / getattr(self, "_duration", math.inf)

    def ds_for(self, part: str) -> SEDS | GatedDS:
        """The unfitted estimator of one DS: :meth:`seds_for`, or for ``eye_model="gated"``
        the eye's :class:`~models.gated.GatedDS`."""
        cfg = self._cfg
        if part == "eye" and cfg.eye_model == "gated":
            return GatedDS(
                phase_horizon=cfg.gate_phase_horizon,
                onset_fraction=cfg.gate_onset_fraction,
                rise_time=cfg.gate_rise_time,
                **self._seds_params("eye"),
            )
        return self.seds_for(part)

    @property
    def eye_field_(self) -> SEDS:
        """The SEDS field of the eye (the eye DS itself when it is not gated)."""
        return self.eye_.ds_ if isinstance(self.eye_, GatedDS) else self.eye_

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
        if isinstance(self.eye_, GatedDS):
            self._gate = (self.eye_.rate_, self.eye_.threshold_, self.eye_.width_)
        else:
            self._gate = None
        self.max_dt_ = self.stable_dt()
        self._bind_fast()

    def _bind_fast(self) -> None:
        """Build :meth:`step`'s single-state path: one closure, the weights on Python floats and
        one numpy product per DS plus one for its weighted sum (numpy's per-call overhead is
        the whole cost on 2, 3 and 9 numbers, and the control loop steps at 100 Hz times a few
        sub-steps, the planner's forward model many times more).

        Its parts: the eye field's Euler step ``xi_e + h f_e(xi_e)``; the eye-arm coupling's
        weights ``w_ea(Psi_e)`` and the arm's ``alpha_a``-free Euler step at ``beta_a (xi_a -
        xi_a~)`` as a function of ``[xi_a, w_ea, 1]`` (the desired state is linear in the
        weights, ``w @ basis - offset``, so the map folds into the arm's one numpy product);
        the same for the arm-hand coupling and the hand. The config, tolerances, dead zone,
        offsets and gate are taken as they are now (``fit``, loading and :meth:`_finalize` call
        this; :meth:`step` calls it again when ``config`` is replaced); ``speed_a_`` is read at
        each step (the calibration varies it).
        """
        cfg = self._cfg
        f_e = self.eye_field_._make_predict_list(euler=True)
        w_ea = self.coupling_ea_.conditional_.make_scalar_weights()
        w_ah = self.coupling_ah_.conditional_.make_scalar_weights()
        fold_a = _fold(self.coupling_ea_, self.offset_a_, cfg.beta_a)
        fold_h = _fold(self.coupling_ah_, self.offset_h_, cfg.beta_h)
        f_a = self.arm_._make_predict_list(fold_a, euler=True)
        f_h = self.hand_._make_predict_list(fold_h, euler=True)
        eye_tol, arm_tol, hand_tol = (
            float(t) for t in (self.eye_tol_, self.arm_tol_, self.hand_tol_)
        )
        deadzone, lam = float(self.eye_deadzone_), float(cfg.coupling_phase_gain)
        alpha_a, alpha_h = cfg.alpha_a, cfg.alpha_h
        gated = self._gate is not None
        rate, threshold, width = self._gate if gated else (0.0, 0.0, 1.0)
        top = 1.0 + math.exp(-(1.0 - threshold) / width)  # g(1) = 1
        hypot, exp, ndarray, one = math.hypot, math.exp, np.ndarray, [1.0]

        def step(state, dt, speed_a):
            if len(state) == 4:
                xi_e, xi_a, xi_h, phase = state
            else:
                xi_e, xi_a, xi_h = state
                phase = None
            if not (type(xi_e) is ndarray and type(xi_a) is ndarray and type(xi_h) is ndarray):
                xi_e, xi_a, xi_h = (np.asarray(s, dtype=float) for s in (xi_e, xi_a, xi_h))
            # gaze; a phase without a gate (a first-order eye) is carried along unchanged
            xe = xi_e.tolist()
            n_e = hypot(*xe)
            timed = phase is not None and gated
            if n_e > eye_tol:
                g = 1.0
                if timed:
                    z = (threshold - phase) / width
                    g = top / (1.0 + exp(z)) if z < 700.0 else 0.0
                xi_e = f_e(xe, g * dt)  # xi_e + g dt f_e(xi_e)
                n_e = hypot(*xi_e.tolist())
            a = 1.0
            if timed:
                phase = a = 1.0 - (1.0 - phase) * exp(-rate * dt)
            psi_e = n_e - deadzone if n_e > eye_tol else 0.0
            psi_e = psi_e * (1.0 + lam * (1.0 - a)) if psi_e > 0.0 else 0.0
            # eye-arm coupling and arm: f_a at beta_a (xi_a - xi_a~(Psi_e))
            xa = xi_a.tolist()
            n_a = hypot(*xa)
            if n_a > arm_tol:
                xi_a = f_a(xa + w_ea(psi_e) + one, alpha_a * speed_a * dt)
                n_a = hypot(*xi_a.tolist())
            psi_a = n_a if n_a > arm_tol else 0.0
            # arm-hand coupling and hand: f_h at beta_h (xi_h - xi_h~(Psi_a))
            xh = xi_h.tolist()
            if hypot(*xh) > hand_tol:
                xi_h = f_h(xh + w_ah(psi_a) + one, alpha_h * dt)
            return (xi_e, xi_a, xi_h, phase) if len(state) == 4 else (xi_e, xi_a, xi_h)

        self._fast = (step, self.config)

    def __getstate__(self) -> dict:
        """Picklable state (a fitted CDS crosses process boundaries in the train stage's
        executors): without the bound fast paths, and each SEDS without its ``_predict_one``,
        a closure when it has a speed profile; :meth:`__setstate__` rebuilds them from the
        same arrays."""
        state = self.__dict__.copy()
        state.pop("_fast", None)
        for key in ("eye_", "arm_", "hand_"):
            if key in state:
                state[key] = _without_closure(state[key])
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        for key in ("eye_", "arm_", "hand_"):
            ds = self.__dict__.get(key)
            field = ds.ds_ if isinstance(ds, GatedDS) else ds
            if field is not None and hasattr(field, "conditional_"):
                field._predict_list = field._make_predict_list()
                field._predict_one = field._make_predict_one()
        if all(hasattr(self, k) for k in ("eye_", "arm_", "hand_", "coupling_ah_", "offset_h_")):
            self._bind_fast()

    def stable_dt(self, parts: Sequence[str] = ("eye", "arm", "hand")) -> float:
        """Largest Euler step (s) that keeps every named DS's forward-Euler map monotone, with
        its Algorithm 1 gain (``alpha * beta``): the minimum of :meth:`SEDS.stable_dt` (the gate
        of a gated eye is at most 1)."""
        cfg = self._cfg
        gains = {
            "eye": 1.0,
            "arm": cfg.alpha_a * self.speed_a_ * cfg.beta_a,
            "hand": cfg.alpha_h * cfg.beta_h,
        }
        ds = {"eye": self.eye_field_, "arm": self.arm_, "hand": self.hand_}
        return min(ds[p].stable_dt(gains[p]) for p in parts)

    def _check_fitted(self) -> None:
        if not hasattr(self, "_fast"):
            raise RuntimeError("CDS is not fitted; call fit(demos) first")

    @property
    def gated(self) -> bool:
        """True if the eye DS has a phase and a gate (``eye_model="gated"``)."""
        self._check_fitted()
        return self._gate is not None

    def eye_gate(self, phase: np.ndarray | float) -> np.ndarray:
        """The eye's gate g(phase) (ones for a first-order eye)."""
        self._check_fitted()
        phase = np.asarray(phase, dtype=float)
        if self._gate is None:
            return np.ones_like(phase)
        _, threshold, width = self._gate
        return gate(phase, threshold, width)

    def _psi_e(self, norm_e: np.ndarray, phase: np.ndarray) -> np.ndarray:
        """Psi_e = max(0, ||xi_e|| - r) (1 + lambda (1 - a)) for norms and phases (arrays)."""
        lam = self._cfg.coupling_phase_gain
        return np.maximum(norm_e - self.eye_deadzone_, 0.0) * (1.0 + lam * (1.0 - phase))

    def desired_arm(self, xi_e: np.ndarray, phase: float = 1.0) -> np.ndarray:
        """xi_a~ = E[xi_a | Psi_e(xi_e, phase)] - offset_a_ (eye-arm coupling)."""
        self._check_fitted()
        n_e = math.sqrt(float(xi_e @ xi_e))
        if n_e <= self.eye_tol_:
            n_e = 0.0
        psi = self._psi_e(np.array([n_e]), np.array([float(phase)]))
        return self.coupling_ea_.conditional_.predict_one(psi) - self.offset_a_

    def desired_hand(self, xi_a: np.ndarray) -> np.ndarray:
        """xi_h~ = E[xi_h | ||xi_a||] - offset_h_ (arm-hand coupling)."""
        self._check_fitted()
        psi = np.array([math.sqrt(float(xi_a @ xi_a))])
        return self.coupling_ah_.conditional_.predict_one(psi) - self.offset_h_

    def predict_velocities(
        self,
        xi_e: np.ndarray,
        xi_a: np.ndarray,
        xi_h: np.ndarray,
        phase: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Algorithm 1's velocities at a batch of states, without the at-target switches:
        ``g(a) f_e(xi_e)``, ``alpha_a f_a(beta_a (xi_a - xi_a~))``, ``alpha_h f_h(beta_h (xi_h -
        xi_h~))``. xi_e (n, 2), xi_a (n, 3), xi_h (n, 9), phase (n,) (None: gate open)."""
        self._check_fitted()
        cfg = self._cfg
        xi_e, xi_a, xi_h = (np.asarray(x, dtype=float) for x in (xi_e, xi_a, xi_h))
        v_e = self.eye_field_.predict(xi_e)
        if phase is not None:
            v_e = v_e * self.eye_gate(phase)[:, None]
        psi_e = self._psi_e(
            np.linalg.norm(xi_e, axis=1), np.ones(len(xi_e)) if phase is None else phase
        )
        xa_des = self.coupling_ea_.predict(psi_e[:, None]) - self.offset_a_
        xh_des = self.coupling_ah_.predict(np.linalg.norm(xi_a, axis=1)[:, None]) - self.offset_h_
        v_a = cfg.alpha_a * self.speed_a_ * self.arm_.predict(cfg.beta_a * (xi_a - xa_des))
        v_h = cfg.alpha_h * self.hand_.predict(cfg.beta_h * (xi_h - xh_des))
        return v_e, v_a, v_h

    def step(self, state: State, dt: float) -> State:
        """One control step of Algorithm 1; state = (xi_e (2,), xi_a (3,), xi_h (9,)[, phase]),
        dt in s. Returns a state of the same form; the inputs are not modified.

        The phase (a float in [0, 1)) is the gated eye's accumulator, 0 at motion onset; it
        advances in closed form, ``1 - (1 - a) exp(-k dt)``. Without it (a 3-tuple) the gate is
        taken as open (phase 1): the eye moves as its field alone.
        """
        fast = self.__dict__.get("_fast")
        if fast is None or fast[1] is not self.config:  # unfitted, or a new config (beta)
            self._check_fitted()
            self._bind_fast()
            fast = self._fast
        return fast[0](state, dt, self.speed_a_)

    def rollout(
        self,
        xi_e0: np.ndarray,
        xi_a0: np.ndarray,
        xi_h0: np.ndarray,
        dt: float,
        n_steps: int,
        substeps: int | None = None,
        phase0: float = 0.0,
    ) -> CDSRollout:
        """Repeat :meth:`step` n_steps times from the given initial states; states every dt.

        Each dt is split into ``substeps`` Euler steps of Algorithm 1 (None: the fewest with a
        sub-step under ``max_dt_``). SEDS makes the continuous-time field stable, not the forward
        Euler map: a stiff DS (e.g. the hand, fitted on fast closing) diverges at dt = 40 ms.
        ``phase0``: the gated eye's phase at the start (0: motion onset).
        """
        self._check_fitted()
        if substeps is None:
            substeps = max(1, math.ceil(dt / self.max_dt_))
        if int(substeps) < 1:
            raise ValueError(f"substeps must be >= 1, got {substeps}")
        h = dt / int(substeps)
        xs = tuple(np.asarray(s, dtype=float).copy() for s in (xi_e0, xi_a0, xi_h0))
        for s, (key, d) in zip(xs, _DIMS.items(), strict=True):
            if s.shape != (d,):
                raise ValueError(f"{key}0 must have shape ({d},), got {s.shape}")
        gated = self._gate is not None
        state = (*xs, float(phase0)) if gated else xs
        out = [np.empty((n_steps + 1, d)) for d in _DIMS.values()]
        phase = np.ones(n_steps + 1)
        for o, s in zip(out, xs, strict=True):
            o[0] = s
        phase[0] = phase0 if gated else 1.0
        tols = (self.eye_tol_, self.arm_tol_, self.hand_tol_)
        for t in range(n_steps):
            for _ in range(int(substeps)):
                state = self.step(state, h)
            for o, s in zip(out, state[:3], strict=True):
                o[t + 1] = s
            if gated:
                phase[t + 1] = state[3]
            if all(math.sqrt(float(s @ s)) <= tol for s, tol in zip(state[:3], tols, strict=True)):
                # Algorithm 1 leaves a state under its tolerance where it is: from here on the
                # rollout is this state (the phase alone goes on, by the same recurrence)
                for o, s in zip(out, state[:3], strict=True):
                    o[t + 2 :] = s
                if gated:
                    a, decay = state[3], math.exp(-self._gate[0] * h)
                    for i in range(t + 2, n_steps + 1):
                        for _ in range(int(substeps)):
                            a = 1.0 - (1.0 - a) * decay
                        phase[i] = a
                break
        return CDSRollout(*out, t=np.arange(n_steps + 1) * dt, phase=phase)

    @staticmethod
    def lag(rollout: CDSRollout, rel_threshold: float = 0.05) -> float:
        """Gaze-arm lag of a rollout: gaze convergence time in % of the arm's (see
        :func:`convergence_lag`)."""
        dt = float(rollout.t[1] - rollout.t[0]) if rollout.t.size > 1 else 1.0
        return convergence_lag(rollout.xi_e, rollout.xi_a, dt, rel_threshold)

    def get_config(self) -> dict:
        """Hyper-parameters as a JSON-able dict."""
        return asdict(self._cfg)
