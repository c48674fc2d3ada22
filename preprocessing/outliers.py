"""Peak removal: a Hampel-type filter per channel (Pearson et al. 2016, "Generalized Hampel
filters"), with a per-channel robust noise scale.

A sample x_i is a spike when its residual ``r_i = x_i - p_i`` exceeds ``threshold * sigma``, where
``sigma`` = 1.4826 * MAD of the residuals of the whole channel (the noise of one sensor is
stationary within a trial; a window-local MAD over a few samples is too noisy a scale) and the
prediction ``p_i`` comes from the ``width - 1`` neighbours of i (i itself left out):

* ``"median"``: the neighbours' median; a sample is flagged only when its excursion also exceeds
  the jump between the medians of the left and right neighbours (a saccade is a step that stays,
  a spike comes back), so steps are not taken for spikes;
* ``"quadratic"``: the least-squares quadratic through the neighbours, evaluated at t_i
  (leave-one-out Savitzky-Golay, Savitzky & Golay 1964); unbiased for the curvature of smooth
  movements (at the first and last ``width // 2`` samples, where the window is one-sided, the
  neighbours' median). In each pass only the largest residual within a window is flagged, so a
  spike's pull on its neighbours' predictions never flags the neighbours.

* ``"spline"``: a neighbour-median pass at ``prepass_threshold`` marks the large spikes; then a
  penalised smoothing spline of kernel width ``bandwidth_s`` is fitted to the inliers (outliers
  imputed from the previous fit), and the inliers are re-chosen as the samples within
  ``threshold`` sds of it, until they stop changing. The spline averages over many more
  samples than a local window, so its prediction noise is small and a spike of a few sds
  stands out; the outliers never pull it.

Spikes are replaced by linear interpolation in time between the nearest clean samples, and the
filter runs again (``n_passes``) on the repaired series.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import sliding_window_view
from scipy.interpolate import make_smoothing_spline
from scipy.ndimage import maximum_filter1d

MAD_TO_SD = 1.4826
"""MAD of a normal distribution times this is its standard deviation."""

METHODS = ("median", "quadratic", "spline")


def robust_scale(r: np.ndarray, axis: int = 0, nan: bool = False) -> np.ndarray:
    """1.4826 * median absolute deviation along ``axis`` (an sd for normal data); ``nan``:
    ignore NaN entries."""
    median = np.nanmedian if nan else np.median
    med = median(r, axis=axis, keepdims=True)
    return MAD_TO_SD * median(np.abs(r - med), axis=axis)


def window_samples(window_s: float, rate_hz: float, minimum: int = 5) -> int:
    """An odd number of samples covering ``window_s`` at ``rate_hz`` (at least ``minimum``)."""
    n = max(round(window_s * rate_hz), minimum)
    return n if n % 2 == 1 else n + 1


def _neighbour_index(n: int, width: int) -> np.ndarray:
    """(n, width - 1) indices of each sample's neighbours: the centred window, shifted inwards
    at the ends, without the sample itself."""
    h = width // 2
    start = np.clip(np.arange(n) - h, 0, n - width)
    win = start[:, None] + np.arange(width)[None, :]
    not_self = win != np.arange(n)[:, None]
    # each row has exactly one self entry; drop it keeping the order
    return win[not_self].reshape(n, width - 1)


def neighbour_median(x: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Median of each sample's ``width - 1`` neighbours (n, k), and the absolute jump between
    the medians of its left and right neighbours (n, k); ends padded by reflection."""
    x = np.asarray(x, dtype=float)
    h = width // 2
    pad = np.pad(x, ((h, h), (0, 0)), mode="reflect")
    win = sliding_window_view(pad, width, axis=0)  # (n, k, width)
    left, right = win[..., :h], win[..., h + 1 :]
    med = np.median(np.concatenate([left, right], axis=-1), axis=-1)
    jump = np.abs(np.median(right, axis=-1) - np.median(left, axis=-1))
    return med, jump


def loo_quadratic_weights(t: np.ndarray, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Neighbour indices (n, w-1) and weights (n, w-1) such that ``sum(weights * x[idx])`` is the
    least-squares quadratic through the neighbours evaluated at each sample's own time."""
    t = np.asarray(t, dtype=float)
    idx = _neighbour_index(t.size, width)
    dt = t[idx] - t[:, None]
    scale = np.median(np.abs(dt)) or 1.0
    u = dt / scale
    V = np.stack([np.ones_like(u), u, u * u], axis=-1)  # (n, w-1, 3)
    A = np.einsum("nwi,nwj->nij", V, V)
    e0 = np.zeros((t.size, 3))
    e0[:, 0] = 1.0
    c = np.linalg.solve(A, e0[..., None])[..., 0]  # (n, 3): row of (V^T V)^-1 for a0
    return idx, np.einsum("nwi,ni->nw", V, c)


def interpolate_masked(t: np.ndarray, x: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Copy of x (n, k) with masked entries replaced by linear interpolation in time ``t`` (s)
    between the column's unmasked samples (constant beyond the first / last one)."""
    out = np.array(x, dtype=float, copy=True)
    for j in np.flatnonzero(mask.any(axis=0)):
        bad = mask[:, j]
        good = ~bad
        if good.any():
            out[bad, j] = np.interp(t[bad], t[good], out[good, j])
    return out


def second_difference_sd(x: np.ndarray) -> np.ndarray:
    """Robust white-noise sd of each column of x (n, k) from second differences
    (var(x[i-1] - 2 x[i] + x[i+1]) = 6 sigma^2 for white noise)."""
    d2 = x[2:] - 2 * x[1:-1] + x[:-2]
    return robust_scale(d2) / np.sqrt(6.0)


def robust_spline_outliers(
    t: np.ndarray,
    x: np.ndarray,
    init_mask: np.ndarray,
    init_fill: np.ndarray,
    threshold: float,
    n_passes: int,
    bandwidth_s: float,
    min_scale: float = 0.0,
    n_pad: int = 5,
) -> tuple[np.ndarray, np.ndarray]:
    """Outliers of each column of x (n, k) against a penalised smoothing spline of the inliers.

    The spline minimises sum (y_i - f(t_i))^2 + lam * int f''^2 with lam = rate * bandwidth^4
    (its equivalent kernel is about ``bandwidth_s`` wide, Silverman 1984), all channels at once.
    Outliers (starting from ``init_mask``, valued ``init_fill``) are replaced by the current
    spline's value before each fit, and re-chosen as the samples more than ``threshold`` robust
    sds off it, until the set stops changing (at most ``n_passes`` fits). The ends are
    continued by point reflection about the median of the first / last samples, so the spline
    cannot bend to an end spike.
    Returns the outlier mask and the residual scale of each column.
    """
    n = t.size
    h = min(n_pad, n - 2)
    rate = (n - 1) / (t[-1] - t[0])
    lam = rate * bandwidth_s**4
    tp = np.concatenate([2 * t[0] - t[h:0:-1], t, 2 * t[-1] - t[-2 : -h - 2 : -1]])
    mask = init_mask.copy()
    fill = init_fill
    scale = np.zeros(x.shape[1])
    for _ in range(n_passes):
        y = np.where(mask, fill, x)
        a, b = np.median(y[:h], axis=0), np.median(y[-h:], axis=0)
        yp = np.concatenate([2 * a - y[h:0:-1], y, 2 * b - y[-2 : -h - 2 : -1]])
        fit = make_smoothing_spline(tp, yp, lam=lam)(t)
        r = x - fit
        scale = np.maximum(robust_scale(np.where(mask, np.nan, r), nan=True), min_scale)
        new = np.abs(r) > threshold * scale
        fill = fit
        if np.array_equal(new, mask):
            break
        mask = new
    return mask, scale


def hampel(
    t: np.ndarray,
    x: np.ndarray,
    width: int,
    threshold: float,
    min_scale: float = 0.0,
    n_passes: int = 3,
    method: str = "median",
    prepass_threshold: float = 3.0,
    bandwidth_s: float = 0.05,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Detect and replace spikes in each column of x (see the module docstring).

    Parameters
    ----------
    t : (n_samples,) sample times (s), increasing
    x : (n_samples, n_channels) signal; columns with NaN (absent objects) are passed through
    width : window (samples, odd): the prediction uses the ``width - 1`` neighbours
    threshold : spike threshold in robust noise sds of the residual
    min_scale : floor of the robust scale (channel units)
    n_passes : detect-replace rounds
    method : "median", "quadratic" or "spline"
    prepass_threshold : threshold of the neighbour-median pre-pass of the "spline" method
    bandwidth_s : kernel width (s) of the "spline" method's penalised spline

    Returns
    -------
    cleaned : (n_samples, n_channels) x with spikes interpolated
    mask : (n_samples, n_channels) bool, True where a spike was removed
    scale : (n_channels,) robust scale of the first pass's residuals (NaN for skipped columns)
    """
    if method not in METHODS:
        raise ValueError(f"unknown outlier method {method!r}; choose one of {METHODS}")
    x = np.asarray(x, dtype=float)
    t = np.asarray(t, dtype=float)
    n, k = x.shape
    mask = np.zeros((n, k), dtype=bool)
    scale_out = np.full(k, np.nan)
    cols = np.flatnonzero(np.isfinite(x).all(axis=0))
    cleaned = x.copy()
    width = min(width, n - 1 if n % 2 == 0 else n - 2)
    if width < 3 or cols.size == 0:
        return cleaned, mask, scale_out
    xs = x[:, cols]
    work = xs.copy()
    m = np.zeros(xs.shape, dtype=bool)
    if method == "spline":
        pred, _ = neighbour_median(xs, width)
        r0 = xs - pred
        init = np.abs(r0) > prepass_threshold * np.maximum(robust_scale(r0), min_scale)
        m, scale = robust_spline_outliers(
            t, xs, init, pred, threshold, n_passes, bandwidth_s, min_scale
        )
        mask[:, cols] = m
        cleaned[:, cols] = interpolate_masked(t, xs, m)
        scale_out[cols] = scale
        return cleaned, mask, scale_out
    if method == "quadratic":
        idx, wts = loo_quadratic_weights(t, width)
        edges = np.r_[0 : width // 2, n - width // 2 : n]
    scale = None
    for _ in range(n_passes):
        if method == "median":
            pred, jump = neighbour_median(work, width)
            resid = work - pred
        else:
            pred = np.einsum("nw,nwk->nk", wts, work[idx])
            # at the ends the window is one-sided: extrapolating a quadratic is too noisy, the
            # neighbours' median (the ends of a recording are at rest) is not
            pred[edges] = np.median(work[idx[edges]], axis=1)
            resid = work - pred
        if scale is None:
            scale = np.maximum(robust_scale(resid), min_scale)
        z = np.abs(resid) / scale
        new = (z > threshold) & ~m
        if method == "median":
            new &= np.abs(resid) > jump
        else:
            new &= z >= maximum_filter1d(z, size=width, axis=0, mode="nearest")
        if not new.any():
            break
        m |= new
        work = interpolate_masked(t, xs, m)
    mask[:, cols] = m
    cleaned[:, cols] = work
    scale_out[cols] = scale
    return cleaned, mask, scale_out
