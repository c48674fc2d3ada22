"""Clock synchronisation: each device's offset and drift to the master clock.

Clock model (``recording.vocabulary``): ``t_device = t_master * (1 + drift) + offset``.

* From ``/sync`` pulses: pulse k fires at master time ``t0 + k * period`` and is stamped by each
  device on its own clock, so (master, device) pairs lie on a line whose slope is 1 + drift and
  whose intercept is the offset; the line is fitted robustly (Theil-Sen, Sen 1968), pulses more
  than ``outlier_ms`` off the line are dropped and the line refitted by least squares.
* Without pulses: the device's motion signal is aligned to a synced reference signal by
  cross-correlation on a fine uniform grid (parabolic peak interpolation); drift is taken as 0.
  The residual reported is the misfit time of the two signals' peaks after alignment.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate
from scipy.stats import theilslopes


class ClockError(ValueError):
    """A device clock that cannot be placed on the master clock."""


@dataclass(frozen=True)
class ClockFit:
    """A device clock estimate: ``t_device = t_master * (1 + drift) + offset_s``.

    ``residual_ms``: pulses: max abs residual of the kept pulses (ms); xcorr: time between the
    aligned signals' peaks (ms). ``method``: "pulses" or "xcorr"; ``n_pulses`` kept pulses.
    """

    offset_s: float
    drift: float
    residual_ms: float
    method: str
    n_pulses: int = 0

    def to_master(self, t_device_s: np.ndarray) -> np.ndarray:
        """Device times (s) on the master clock (s)."""
        return (np.asarray(t_device_s, dtype=float) - self.offset_s) / (1.0 + self.drift)


def fit_pulses(
    t_device_s: np.ndarray,
    pulse: np.ndarray,
    t0_s: float,
    period_s: float,
    outlier_ms: float,
    min_pulses: int = 2,
) -> ClockFit:
    """Offset and drift of one device from its pulse stamps (s, device clock) and indices."""
    t_dev = np.asarray(t_device_s, dtype=float)
    t_master = t0_s + period_s * np.asarray(pulse, dtype=float)
    if t_dev.size < min_pulses or np.unique(pulse).size < min_pulses:
        raise ClockError(f"{t_dev.size} sync pulses, need {min_pulses}")
    if t_dev.size == 2:
        slope = (t_dev[1] - t_dev[0]) / (t_master[1] - t_master[0])
        intercept = t_dev[0] - slope * t_master[0]
    else:
        slope, intercept, _, _ = theilslopes(t_dev, t_master)
    resid = t_dev - (slope * t_master + intercept)
    keep = np.abs(resid) <= outlier_ms * 1e-3
    if keep.sum() < min_pulses:
        raise ClockError(f"only {int(keep.sum())} sync pulses agree with a clock line")
    if keep.sum() >= 2 and not keep.all():
        slope, intercept = np.polyfit(t_master[keep], t_dev[keep], 1)
        resid = t_dev - (slope * t_master + intercept)
    return ClockFit(
        offset_s=float(intercept),
        drift=float(slope - 1.0),
        residual_ms=float(np.max(np.abs(resid[keep])) * 1e3),
        method="pulses",
        n_pulses=int(keep.sum()),
    )


def _normalised(x: np.ndarray) -> np.ndarray:
    x = x - x.mean()
    sd = x.std()
    return x / sd if sd > 0 else x


def xcorr_lag(
    t_ref: np.ndarray,
    y_ref: np.ndarray,
    t_dev: np.ndarray,
    y_dev: np.ndarray,
    rate_hz: float,
    max_lag_s: float,
) -> tuple[float, float]:
    """Lag L (s) that best aligns ``y_dev(t_dev)`` with ``y_ref(t_ref)``: y_dev(t + L) ~ y_ref(t).

    Both signals are linearly resampled on a grid of ``rate_hz``, normalised, and
    cross-correlated over lags |L| <= ``max_lag_s``; the peak is refined by a parabola through
    its three grid values. Returns (L, peak normalised correlation).
    """
    dt = 1.0 / rate_hz
    lo = min(t_ref[0], t_dev[0] - max_lag_s)
    hi = max(t_ref[-1], t_dev[-1] + max_lag_s)
    grid = np.arange(lo, hi, dt)
    a = np.interp(grid, t_ref, y_ref, left=y_ref[0], right=y_ref[-1])
    b = np.interp(grid, t_dev, y_dev, left=y_dev[0], right=y_dev[-1])
    a, b = _normalised(a), _normalised(b)
    c = correlate(b, a, mode="full", method="fft") / grid.size
    lags = (np.arange(c.size) - (grid.size - 1)) * dt
    ok = np.abs(lags) <= max_lag_s
    idx = np.flatnonzero(ok)
    i = idx[np.argmax(c[ok])]
    shift = 0.0
    if 0 < i < c.size - 1:
        y0, y1, y2 = c[i - 1], c[i], c[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            shift = 0.5 * (y0 - y2) / den
    return float(lags[i] + shift * dt), float(c[i])


def fit_xcorr(
    t_ref_master: np.ndarray,
    y_ref: np.ndarray,
    t_dev: np.ndarray,
    y_dev: np.ndarray,
    rate_hz: float,
    max_lag_s: float,
) -> ClockFit:
    """Offset of a device without pulses from its motion signal ``y_dev`` at device times
    ``t_dev`` (s) and a synced reference ``y_ref`` at master times (s); drift 0."""
    lag, _ = xcorr_lag(t_ref_master, y_ref, t_dev, y_dev, rate_hz, max_lag_s)
    t_peak_ref = t_ref_master[int(np.argmax(y_ref))]
    t_peak_dev = t_dev[int(np.argmax(y_dev))] - lag
    return ClockFit(
        offset_s=lag, drift=0.0, residual_ms=abs(t_peak_dev - t_peak_ref) * 1e3, method="xcorr"
    )
