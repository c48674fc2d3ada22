"""Hand preshape (9 hand DoF, rad, order ``HAND_DOF``) and the data-glove calibration.

Preshape: from motion onset the hand opens from the rest posture q_rest towards
q_peak = q_rest + a (q_open - q_rest) (a ~ 1, per trial), reaching it at the aperture peak
t_peak (a fraction of the movement time, late in the reach), then closes to the grasp posture
q_grasp by the ``grasped`` event; both phases are minimum-jerk blends. The *aperture* is the
projection on the opening direction, (q - q_rest) . u / |u|^2 with u = q_open - q_rest: 0 at
rest, a at the peak, and it decreases while the hand closes (the grasp is more flexed).

Glove: counts = offset + gain @ hand_dof (counts per rad), 14 sensors, rounded and clipped to
0..4095. The nominal gains map each flexure sensor to its finger's DoF and the abduction sensors
to thumb opposition / finger adduction; each subject's glove scales them, adds cross talk and its
own offsets. ``gain`` has full column rank, so least squares inverts the calibration.
"""

from __future__ import annotations

import numpy as np

from models.min_jerk import min_jerk
from recording.vocabulary import GLOVE_MAX_COUNT, GLOVE_SENSORS, HAND_DOF

from .config import HandConfig

# Nominal gains (counts/rad): sensor -> {dof: gain}.
_NOMINAL: dict[str, dict[str, float]] = {
    "thumb_flex_1": {"thumb_proximal": 1100.0, "thumb_oppose": 200.0},
    "thumb_flex_2": {"thumb_distal": 1100.0},
    "index_flex_1": {"index_proximal": 1100.0},
    "index_flex_2": {"index_distal": 1000.0},
    "middle_flex_1": {"middle_proximal": 1100.0},
    "middle_flex_2": {"middle_distal": 1000.0},
    "ring_flex_1": {"ring_little": 1000.0},
    "ring_flex_2": {"ring_little": 900.0},
    "little_flex_1": {"ring_little": 950.0},
    "little_flex_2": {"ring_little": 850.0},
    "thumb_index_abd": {"thumb_oppose": 900.0, "finger_adduction": 300.0},
    "index_middle_abd": {"finger_adduction": 1200.0},
    "middle_ring_abd": {"finger_adduction": 1000.0},
    "ring_little_abd": {"finger_adduction": 1100.0},
}


def nominal_gain() -> np.ndarray:
    """Nominal glove gain matrix (14, 9), counts/rad."""
    G = np.zeros((len(GLOVE_SENSORS), len(HAND_DOF)))
    for i, s in enumerate(GLOVE_SENSORS):
        for dof, g in _NOMINAL[s].items():
            G[i, HAND_DOF.index(dof)] = g
    return G


def draw_glove_calibration(
    cfg: HandConfig, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """One subject's glove: (offset (14,), gain (14, 9)) in counts and counts/rad."""
    G0 = nominal_gain()
    scale = 1.0 + cfg.glove_gain_sd * rng.standard_normal(G0.shape)
    crosstalk = cfg.glove_crosstalk_sd * rng.standard_normal(G0.shape)
    gain = np.where(G0 != 0, G0 * scale, crosstalk)
    offset = rng.uniform(*cfg.glove_offset_range, size=len(GLOVE_SENSORS))
    return np.round(offset, 3), np.round(gain, 3)


def glove_counts(hand_dof: np.ndarray, offset: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Real-valued counts (n, 14) of hand DoF (n, 9): offset + gain @ q."""
    return offset[None, :] + np.asarray(hand_dof) @ gain.T


def quantise_counts(counts: np.ndarray) -> np.ndarray:
    """Integer counts clipped to the 12-bit range (int64)."""
    return np.clip(np.round(counts), 0, GLOVE_MAX_COUNT).astype(np.int64)


def invert_glove(counts: np.ndarray, offset: np.ndarray, gain: np.ndarray) -> np.ndarray:
    """Least-squares hand DoF (n, 9) from counts (n, 14)."""
    sol, *_ = np.linalg.lstsq(gain, (np.asarray(counts, float) - offset[None, :]).T, rcond=None)
    return sol.T


def preshape(
    t: np.ndarray,
    cfg: HandConfig,
    t_onset: float,
    t_peak: float,
    t_grasp: float,
    peak_scale: float,
) -> np.ndarray:
    """Hand DoF (n, 9) rad at master times t: open until ``t_peak``, closed at ``t_grasp``."""
    q_rest = np.asarray(cfg.rest, float)
    q_peak = q_rest + peak_scale * (np.asarray(cfg.open, float) - q_rest)
    q_grasp = np.asarray(cfg.grasp, float)
    t = np.asarray(t, float)
    h_open = min_jerk((t - t_onset) / (t_peak - t_onset))[:, None]
    h_close = min_jerk((t - t_peak) / (t_grasp - t_peak))[:, None]
    opening = q_rest + (q_peak - q_rest) * h_open
    closing = q_peak + (q_grasp - q_peak) * h_close
    return np.where((t <= t_peak)[:, None], opening, closing)


def aperture(hand_dof: np.ndarray, cfg: HandConfig) -> np.ndarray:
    """Aperture (n,): projection of q - q_rest on the opening direction (0 rest, ~1 open)."""
    q_rest = np.asarray(cfg.rest, float)
    u = np.asarray(cfg.open, float) - q_rest
    return (np.atleast_2d(hand_dof) - q_rest) @ u / float(u @ u)
