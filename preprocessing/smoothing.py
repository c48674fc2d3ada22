"""Moving-average smoothing in time (the paper's "moving average filter").

Each sample becomes the mean of the samples within +-window/2 seconds of it, computed with
cumulative sums and ``searchsorted`` (O(n) per channel, exact over gaps and jittered sampling).
"""

from __future__ import annotations

import numpy as np


def moving_average(t: np.ndarray, x: np.ndarray, window_s: float) -> np.ndarray:
    """Centred moving average of each column of x (n, k) over ``window_s`` seconds of ``t``.

    ``window_s <= 0`` returns a copy. All-NaN columns stay NaN.
    """
    x = np.asarray(x, dtype=float)
    if window_s <= 0 or x.shape[0] < 2:
        return x.copy()
    t = np.asarray(t, dtype=float)
    half = 0.5 * window_s
    lo = np.searchsorted(t, t - half, side="left")
    hi = np.searchsorted(t, t + half, side="right")
    csum = np.concatenate([np.zeros((1, *x.shape[1:])), np.cumsum(x, axis=0)], axis=0)
    count = (hi - lo).reshape((-1,) + (1,) * (x.ndim - 1))
    return (csum[hi] - csum[lo]) / count


def noise_reduction(t: np.ndarray, window_s: float) -> float:
    """Factor by which the moving average divides the sd of white noise (sqrt of the median
    number of samples in a window)."""
    if window_s <= 0 or len(t) < 2:
        return 1.0
    t = np.asarray(t, dtype=float)
    lo = np.searchsorted(t, t - 0.5 * window_s, side="left")
    hi = np.searchsorted(t, t + 0.5 * window_s, side="right")
    return float(np.sqrt(np.median(hi - lo)))
