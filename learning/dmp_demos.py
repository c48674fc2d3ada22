"""Demonstrations of the grasping DMPs (Kroemer et al., section 3.1), from the clean cohort.

One demonstration per kept trial of the chosen conditions (``data/clean/samples.parquet``,
25 Hz, motion onset to grasp):

* ``t`` (n,) s from the onset;
* ``hand`` (n, 3): the hand centre relative to its start, in the robot's axes (m): the human's
  table frame (x right, y away from the subject, z up) turned onto the robot's world frame
  (x forward, y left, z up) by :data:`TABLE_TO_WORLD`, so that "away from the body" is forward
  for both (a rotation: DMPs are translation invariant, and the transport is task-space, which
  is why the correspondence problem does not arise);
* ``approach`` (3,): the unit direction of the hand over the last ``approach_fraction`` of its
  path, the demonstration's approach direction (the ``x_p`` of its task frame);
* ``opening`` (n,): the finger opening ``1 - mean closure`` of the finger motors (the glove's
  hand DoF are iCub motor angles, so their closure is that of the robot's motors; the same
  opening drives every robot finger: homogeneous finger DMPs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
import pandas as pd
from numpy.typing import NDArray

from models.dmp import GraspPrimitives, canonical_alpha, final_direction

#: rows are the robot's world axes in table coordinates: x_w = y_t, y_w = -x_t, z_w = z_t
TABLE_TO_WORLD: NDArray[np.float64] = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
HAND_COLUMNS: tuple[str, ...] = ("hand_x", "hand_y", "hand_z")
N_HAND_DOF = 9


@dataclass(frozen=True)
class DmpDemoConfig:
    """Which trials demonstrate (``conditions``), the final part of the path that gives the
    approach direction (``approach_fraction`` of its length) and the hand DoF (indices of the
    9 iCub motors) whose mean closure is the finger opening."""

    conditions: tuple[str, ...]
    approach_fraction: float
    finger_motors: tuple[int, ...]

    def __post_init__(self) -> None:
        if not 0.0 < self.approach_fraction <= 1.0:
            raise ValueError(f"approach_fraction: must lie in (0, 1], got {self.approach_fraction}")
        if not self.finger_motors or not all(0 <= k < N_HAND_DOF for k in self.finger_motors):
            raise ValueError(f"finger_motors: indices in [0, 9), got {self.finger_motors}")
        if not self.conditions:
            raise ValueError("conditions: at least one condition")


def finger_opening(q_h: NDArray, motor_ranges: NDArray, motors: tuple[int, ...]) -> NDArray:
    """``1 - mean closure`` (n,) of the given motors; ``q_h`` (n, 9) motor angles (rad),
    ``motor_ranges`` (9, 2) the angles of closure 0 and 1 (rad)."""
    lo, hi = motor_ranges[:, 0], motor_ranges[:, 1]
    closure = (np.asarray(q_h, dtype=float) - lo) / (hi - lo)
    return 1.0 - closure[:, list(motors)].mean(axis=1)


def grasp_demos(
    samples: pd.DataFrame,
    trials: pd.DataFrame,
    config: DmpDemoConfig,
    motor_ranges: NDArray,
) -> list[dict[str, Any]]:
    """The demonstrations (module docstring) of the kept trials of ``config.conditions``, in
    trial_id order; trials with non-finite samples or a hand that does not move are skipped."""
    kept = trials.loc[~trials["rejected"].astype(bool)]
    kept = set(kept.loc[kept["condition"].isin(config.conditions), "trial_id"].astype(str))
    q_cols = [f"q_h_{k}" for k in range(N_HAND_DOF)]
    demos = []
    for tid, g in samples.groupby("trial_id", sort=True):
        if str(tid) not in kept or len(g) < 4:
            continue
        g = g.sort_values("t")
        t = g["t"].to_numpy(float)
        hand_t = g[list(HAND_COLUMNS)].to_numpy(float)
        q_h = g[q_cols].to_numpy(float)
        if not (np.isfinite(t).all() and np.isfinite(hand_t).all() and np.isfinite(q_h).all()):
            continue
        hand = (hand_t - hand_t[0]) @ TABLE_TO_WORLD.T
        if np.linalg.norm(hand[-1]) < 1e-3:
            continue
        demos.append(
            {
                "trial_id": str(tid),
                "condition": str(g["condition"].iloc[0]),
                "t": t - t[0],
                "hand": hand,
                "approach": final_direction(hand, config.approach_fraction),
                "opening": finger_opening(q_h, motor_ranges, config.finger_motors),
            }
        )
    if not demos:
        raise ValueError(
            f"no usable demonstrations of conditions {list(config.conditions)} in the clean "
            "tables: check train_dmp.demos.conditions or rerun the preprocess stage"
        )
    return demos


@dataclass(frozen=True)
class PrimitivesConfig:
    """Hyper-parameters of both methods' DMPs (:class:`models.dmp.GraspPrimitives`): basis
    functions per dimension, spring gain ``alpha_z``, the phase reached at ``tau``
    (``phase_end``, which fixes ``alpha_x``), the regression, the smallest training amplitude
    that is scaled, the number of homogeneous finger DMPs, and the ECVD-DMP's supervisory
    amplitude weight ``eta`` (the standard DMP uses ``a = g - y0``)."""

    n_weights_per_dim: int
    alpha_z: float
    phase_end: float
    regression: Literal["lwr", "least_squares"]
    min_amplitude: float
    n_fingers: int
    eta: float

    def __post_init__(self) -> None:
        if not 0.0 <= self.eta <= 1.0:
            raise ValueError(f"eta: must lie in [0, 1], got {self.eta}")
        if not 0.0 < self.phase_end < 1.0:
            raise ValueError(f"phase_end: must lie in (0, 1), got {self.phase_end}")


@dataclass(frozen=True)
class TrainDmpConfig:
    """The ``train_dmp:`` section: the demonstrations and the primitives."""

    demos: DmpDemoConfig
    primitives: PrimitivesConfig


def fit_primitives(
    demos: list[dict[str, Any]], cfg: PrimitivesConfig
) -> dict[str, GraspPrimitives]:
    """Both methods' DMPs from the same demonstrations, by locally weighted regression:
    ``standard`` (fixed axes, ``a = g - y0``) and ``ecvd`` (the supervisor's task frame and
    amplitude, section 2.3)."""
    common = {
        "n_weights_per_dim": cfg.n_weights_per_dim,
        "alpha_z": cfg.alpha_z,
        "alpha_x": canonical_alpha(cfg.phase_end),
        "n_fingers": cfg.n_fingers,
        "regression": cfg.regression,
        "min_amplitude": cfg.min_amplitude,
    }
    T = [d["t"] for d in demos]
    hand = [d["hand"] for d in demos]
    fingers = [d["opening"] for d in demos]
    approach = [d["approach"] for d in demos]
    return {
        "standard": GraspPrimitives(eta=None, task_frame=False, **common).fit(T, hand, fingers),
        "ecvd": GraspPrimitives(eta=cfg.eta, task_frame=True, **common).fit(
            T, hand, fingers, approach
        ),
    }


def reproduction_errors(
    demos: list[dict[str, Any]], models: dict[str, GraspPrimitives]
) -> dict[str, dict[str, float]]:
    """Per model: RMS (m) of the transport and of the finger opening over the demonstrations,
    each reproduced from its own start to its own goal on its own duration."""
    out = {}
    for name, m in models.items():
        e_hand, e_fing = [], []
        for d in demos:
            t, h, o = d["t"], d["hand"], d["opening"]
            tau = float(t[-1] - t[0])
            y, _ = m.transport(t, h[0], h[-1], d["approach"], tau=tau)
            f = m.fingers(t, np.full(m.n_fingers, o[0]), np.full(m.n_fingers, o[-1]), tau=tau)
            e_hand.append(np.mean(np.sum((y[0] - h) ** 2, axis=1)))
            e_fing.append(np.mean((f[0, :, 0] - o) ** 2))
        out[name] = {
            "transport_rms_m": float(np.sqrt(np.mean(e_hand))),
            "fingers_rms": float(np.sqrt(np.mean(e_fing))),
        }
    return out
