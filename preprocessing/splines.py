"""Piecewise smoothing splines per channel (FITPACK, Dierckx 1993), evaluated on any grid.

For each channel, the spline of degree k with the fewest knots whose residual sum of squares
stays below ``s = smoothing * n * sigma^2`` (sigma: the channel's noise sd) is fitted; velocities
come from the spline's analytic derivative. Gaps in the samples are bridged by the spline.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import UnivariateSpline


@dataclass(frozen=True)
class ChannelSplines:
    """One smoothing spline per channel over the sample times' span (s)."""

    splines: tuple[UnivariateSpline | None, ...]
    t0: float
    t1: float

    def __call__(self, t: np.ndarray, der: int = 0) -> np.ndarray:
        """Values (der = 0) or time derivatives at ``t`` (s): (len(t), n_channels); NaN for
        channels without data."""
        t = np.asarray(t, dtype=float)
        out = np.full((t.size, len(self.splines)), np.nan)
        for j, sp in enumerate(self.splines):
            if sp is not None:
                out[:, j] = sp(t, nu=der)
        return out


def fit_splines(
    t: np.ndarray, x: np.ndarray, sigma: np.ndarray, smoothing: float, degree: int = 3
) -> ChannelSplines:
    """Fit a smoothing spline to each column of x (n, k) sampled at times t (s).

    ``sigma`` (k,) is each channel's noise sd; ``smoothing`` scales the residual budget
    ``s = smoothing * n * sigma^2`` (0 interpolates). All-NaN columns get no spline.
    """
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    sigma = np.broadcast_to(np.asarray(sigma, dtype=float), (x.shape[1],))
    splines: list[UnivariateSpline | None] = []
    for j in range(x.shape[1]):
        y = x[:, j]
        ok = np.isfinite(y)
        if ok.sum() <= degree:
            splines.append(None)
            continue
        sd = sigma[j] if np.isfinite(sigma[j]) else 0.0
        s = smoothing * ok.sum() * sd**2
        splines.append(UnivariateSpline(t[ok], y[ok], k=degree, s=s, ext=3))
    return ChannelSplines(tuple(splines), float(t[0]), float(t[-1]))
