"""Glove calibration: 14 raw sensor counts -> the 9 hand DoF (rad, order ``HAND_DOF``).

The recording's calibration says ``counts = offset + gain @ q`` (gain (14, 9), counts/rad). The
DoF follow by least squares, q = G^+ (counts - offset), with G^+ the pseudo-inverse of the gain
rows of the sensors in use. Dead sensors (flat, or stuck at 0 / the maximum count) are left out;
the noise of q follows from the sensors' noise through G^+.
"""

from __future__ import annotations

import numpy as np

from recording.vocabulary import GLOVE_MAX_COUNT


def dead_sensors(counts: np.ndarray, dead_sd: float, saturated_fraction: float) -> np.ndarray:
    """Bool mask (14,) of sensors that carry no signal: sd below ``dead_sd`` counts, or at 0 or
    the maximum count for more than ``saturated_fraction`` of the samples."""
    counts = np.asarray(counts, dtype=float)
    flat = counts.std(axis=0) < dead_sd
    stuck = ((counts <= 0) | (counts >= GLOVE_MAX_COUNT)).mean(axis=0) > saturated_fraction
    return flat | stuck


def calibration_pinv(gain: np.ndarray, use: np.ndarray) -> tuple[np.ndarray, float]:
    """Pseudo-inverse (9, 14) of the gain over the sensors in ``use`` (zero columns for the
    others) and the condition number of the used gain rows."""
    gain = np.asarray(gain, dtype=float)
    sub = gain[use]
    pinv = np.zeros((gain.shape[1], gain.shape[0]))
    if sub.shape[0] < gain.shape[1]:
        return pinv, np.inf
    sv = np.linalg.svd(sub, compute_uv=False)
    cond = float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf
    pinv[:, use] = np.linalg.pinv(sub)
    return pinv, cond


def counts_to_dof(counts: np.ndarray, offset: np.ndarray, pinv: np.ndarray) -> np.ndarray:
    """Hand DoF (n, 9) rad from counts (n, 14): pinv @ (counts - offset)."""
    return (np.asarray(counts, dtype=float) - np.asarray(offset, dtype=float)) @ pinv.T


def dof_noise_sd(pinv: np.ndarray, sensor_sd: np.ndarray) -> np.ndarray:
    """Noise sd (9,) of the DoF for independent sensor noise ``sensor_sd`` (14,) counts."""
    sd = np.nan_to_num(np.asarray(sensor_sd, dtype=float))
    return np.sqrt((pinv**2) @ sd**2)
