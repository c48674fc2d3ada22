"""Clock synchronisation: each device's offset and drift to the master clock.

Clock model (``recording.vocabulary``): ``t_device = t_master * (1 + drift) + offset``.

* From ``/sync`` pulses: pulse k fires at master time ``t0 + k * period`` and is stamped by each
  device on its own clock, so (master, device) pairs lie on a line whose slope is 1 + drift and
  whose intercept is the offset. A stamp can be late (a busy device) or lost, so the line is
  found by consensus (:func:`consensus_line`): every line through two pulses whose drift is
  plausible (``max_drift``) and every drift-free line through one pulse is a candidate, and
  the one that most pulses agree with (within ``outlier_ms``) wins; the line is then refitted by
  least squares to the pulses that agree with it. A stamp is late, never early (a device
  cannot see a pulse before it fires), so with ``late_only`` a line that has a pulse more than
  ``outlier_ms`` below it is no candidate: two late pulses that agree cannot outvote one good
  one. A tie between different sets of pulses (without ``late_only``, two pulses 15 ms apart:
  which one is late?) is an error that says so, never a guess. One pulse
  alone gives the offset with the drift taken as 0 (the drift of a clock moves it by well under
  a millisecond over a trial); so does a pair of pulses, whose slope is noisier than any drift.
* Without pulses: the device's motion signal is aligned to a synced reference signal by
  cross-correlation on a fine uniform grid (parabolic peak interpolation); drift is taken as 0.
  A peak on the search bound is an error (the true lag may lie beyond it). The residual
  reported is the disagreement between two estimates of the same lag, the cross-correlation's
  and the alignment of the two signals' motion onsets (the first time each exceeds a fraction
  of its peak): signals of different devices share their timing only roughly, and the
  disagreement says how roughly.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np
from scipy.signal import correlate


class ClockError(ValueError):
    """A device clock that cannot be placed on the master clock."""


@dataclass(frozen=True)
class ClockFit:
    """A device clock estimate: ``t_device = t_master * (1 + drift) + offset_s``.

    ``residual_ms``: pulses: max abs residual of the kept pulses (ms); xcorr: disagreement of
    the cross-correlation and motion-onset lags (ms). ``method``: "pulses" or "xcorr";
    ``n_pulses`` kept pulses, ``n_dropped`` pulses left out as off the line (late), the largest
    of their residuals ``dropped_ms`` (ms).
    """

    offset_s: float
    drift: float
    residual_ms: float
    method: str
    n_pulses: int = 0
    n_dropped: int = 0
    dropped_ms: float = 0.0

    def to_master(self, t_device_s: np.ndarray) -> np.ndarray:
        """Device times (s) on the master clock (s)."""
        return (np.asarray(t_device_s, dtype=float) - self.offset_s) / (1.0 + self.drift)


def consensus_line(
    t_master: np.ndarray, t_dev: np.ndarray, tol_s: float, max_drift: float, late_only: bool
) -> tuple[float, float, np.ndarray]:
    """(slope, intercept, agreeing) of the clock line most pulses agree with.

    Candidates: the line through each pair of pulses whose slope is within ``max_drift`` of 1,
    and the slope-1 line through each pulse. A pulse agrees with a line when its residual is at
    most ``tol_s``; each candidate is refitted by least squares to the pulses that agree with it
    until that set stops changing (:func:`_converge`). With ``late_only``, a candidate with a
    pulse more than ``tol_s`` below it is dropped (a stamp cannot be early). The candidate with
    the most agreeing pulses wins. Raises :class:`ClockError` when different sets of pulses
    tie.
    """
    n = t_dev.size
    cands: list[tuple[float, float]] = [(1.0, float(t_dev[i] - t_master[i])) for i in range(n)]
    for i, j in itertools.combinations(range(n), 2):
        dm = t_master[j] - t_master[i]
        if dm != 0:
            slope = (t_dev[j] - t_dev[i]) / dm
            if abs(slope - 1.0) <= max_drift:
                cands.append((float(slope), float(t_dev[i] - slope * t_master[i])))
    results: dict[bytes, tuple[float, float, np.ndarray, float]] = {}
    for slope, icpt in cands:
        agree = np.abs(t_dev - (slope * t_master + icpt)) <= tol_s
        if agree.any():
            slope, icpt, agree = _converge(t_master, t_dev, agree, tol_s, max_drift)
        r = t_dev - (slope * t_master + icpt)
        if late_only and np.any(r < -tol_s):
            continue
        results.setdefault(agree.tobytes(), (slope, icpt, agree, float(np.sum(r[agree] ** 2))))
    if not results:
        raise ClockError(
            f"{n} sync pulses: every clock line through them has a pulse stamped more than "
            f"{tol_s * 1e3:g} ms before it (a pulse cannot be early)"
        )
    most = max(int(v[2].sum()) for v in results.values())
    top = [v for v in results.values() if int(v[2].sum()) == most]
    if len(top) > 1:
        raise ClockError(
            f"{n} sync pulses split into {len(top)} equally large groups that agree with "
            f"different clock lines (within {tol_s * 1e3:g} ms): a late pulse cannot be told "
            "from a good one"
        )
    slope, icpt, agree, _ = top[0]
    return slope, icpt, agree


def _refit(
    t_master: np.ndarray, t_dev: np.ndarray, agree: np.ndarray, max_drift: float
) -> tuple[float, float]:
    """Least-squares line through the agreeing pulses; slope 1 (drift 0) through their mean
    offset when they are fewer than three (the slope of two pulses 1 s apart with 0.3 ms of
    jitter is uncertain by some 400 ppm, far more than a clock drifts, and extrapolating it
    moves the offset by as much) or the drift is beyond ``max_drift``."""
    tm, td = t_master[agree], t_dev[agree]
    if np.unique(tm).size >= 3:
        slope, icpt = np.polyfit(tm, td, 1)
        if abs(slope - 1.0) <= max_drift:
            return float(slope), float(icpt)
    return 1.0, float(np.mean(td - tm))


def _converge(
    t_master: np.ndarray, t_dev: np.ndarray, agree: np.ndarray, tol_s: float, max_drift: float
) -> tuple[float, float, np.ndarray]:
    """Refit to the agreeing pulses and re-choose them until the set stops changing (at most 5
    rounds). A pulse of the fitted set is judged by its leave-one-out residual (the residual
    against the line through the others, r / (1 - h) with h its leverage), so that a late pulse
    cannot pull the line towards itself and stay in; the others by their plain residual."""
    slope, icpt = _refit(t_master, t_dev, agree, max_drift)
    for _ in range(5):
        r = t_dev - (slope * t_master + icpt)
        judged = r.copy()
        tm, k = t_master[agree], int(agree.sum())
        if k > 2 and slope != 1.0:  # a least-squares line
            h = 1.0 / k + (t_master - tm.mean()) ** 2 / float(np.sum((tm - tm.mean()) ** 2))
            judged[agree] = r[agree] / (1.0 - h[agree])
        elif k > 1 and slope == 1.0:  # a mean offset
            judged[agree] = r[agree] / (1.0 - 1.0 / k)
        new = np.abs(judged) <= tol_s
        if np.array_equal(new, agree) or not new.any():
            break
        agree = new
        slope, icpt = _refit(t_master, t_dev, agree, max_drift)
    return slope, icpt, agree


def fit_pulses(
    t_device_s: np.ndarray,
    pulse: np.ndarray,
    t0_s: float,
    period_s: float,
    outlier_ms: float,
    min_pulses: int = 2,
    max_drift: float = 1e-3,
    late_only: bool = True,
    min_stamps: int = 1,
) -> ClockFit:
    """Offset and drift of one device from its pulse stamps (s, device clock) and indices.

    The consensus line of :func:`consensus_line`, least squares through the pulses that agree
    with it (within ``outlier_ms``); drift 0 when one pulse agrees (or the least-squares drift
    is beyond ``max_drift``). Raises :class:`ClockError`
    with the reason when fewer than ``min_pulses`` pulses agree, or when the device stamped
    fewer than ``min_stamps`` pulses (a lone stamp that is late agrees with itself: only a
    second one can show it).
    """
    t_dev = np.asarray(t_device_s, dtype=float)
    t_master = t0_s + period_s * np.asarray(pulse, dtype=float)
    n = t_dev.size
    if n == 0:
        raise ClockError("no sync pulses")
    if np.unique(t_master).size < min_pulses:
        raise ClockError(f"{n} sync pulse(s), need {min_pulses}")
    if np.unique(t_master).size < min_stamps:
        raise ClockError(
            f"{n} sync pulse(s), need {min_stamps} stamped (a late lone pulse cannot be seen)"
        )
    tol = outlier_ms * 1e-3
    slope, icpt, agree = consensus_line(t_master, t_dev, tol, max_drift, late_only)
    resid = t_dev - (slope * t_master + icpt)
    k = int(agree.sum())
    if k < min_pulses:
        raise ClockError(
            f"only {k} of {n} sync pulses agree with one clock line (within {outlier_ms:g} ms), "
            f"need {min_pulses}"
        )
    return ClockFit(
        offset_s=float(icpt),
        drift=float(slope - 1.0),
        residual_ms=float(np.max(np.abs(resid[agree])) * 1e3),
        method="pulses",
        n_pulses=k,
        n_dropped=n - k,
        dropped_ms=float(np.max(np.abs(resid[~agree])) * 1e3) if k < n else 0.0,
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
    its three grid values. Returns (L, peak normalised correlation). Raises
    :class:`ClockError` for a non-finite signal or a peak on the search bound.
    """
    if not (np.isfinite(y_ref).all() and np.isfinite(y_dev).all()):
        raise ClockError("cross-correlation: the motion signal has non-finite values")
    dt = 1.0 / rate_hz
    lo = min(t_ref[0], t_dev[0] - max_lag_s)
    hi = max(t_ref[-1], t_dev[-1] + max_lag_s)
    grid = np.arange(lo, hi, dt)
    a = np.interp(grid, t_ref, y_ref, left=y_ref[0], right=y_ref[-1])
    b = np.interp(grid, t_dev, y_dev, left=y_dev[0], right=y_dev[-1])
    a, b = _normalised(a), _normalised(b)
    c = correlate(b, a, mode="full", method="fft") / grid.size
    lags = (np.arange(c.size) - (grid.size - 1)) * dt
    idx = np.flatnonzero(np.abs(lags) <= max_lag_s)
    i = idx[np.argmax(c[idx])]
    if i in (idx[0], idx[-1]):
        raise ClockError(
            f"cross-correlation: the best alignment lies on the search bound "
            f"({lags[i]:+.3f} s of +-{max_lag_s:g} s); the offset may lie beyond it"
        )
    y0, y1, y2 = c[i - 1], c[i], c[i + 1]
    den = y0 - 2 * y1 + y2
    shift = 0.5 * (y0 - y2) / den if den < 0 else 0.0
    return float(lags[i] + shift * dt), float(c[i])


def motion_onset(t: np.ndarray, y: np.ndarray, fraction: float) -> float:
    """First time (s) the signal ``y`` (n,) at times ``t`` exceeds ``fraction`` of its maximum,
    interpolated linearly between samples."""
    thr = fraction * float(np.max(y))
    i = int(np.argmax(y > thr))
    if i == 0:
        return float(t[0])
    w = (thr - y[i - 1]) / (y[i] - y[i - 1])
    return float(t[i - 1] + w * (t[i] - t[i - 1]))


def fit_xcorr(
    t_ref_master: np.ndarray,
    y_ref: np.ndarray,
    t_dev: np.ndarray,
    y_dev: np.ndarray,
    rate_hz: float,
    max_lag_s: float,
    onset_fraction: float = 0.2,
) -> ClockFit:
    """Offset of a device without pulses from its motion signal ``y_dev`` at device times
    ``t_dev`` (s) and a synced reference ``y_ref`` at master times (s); drift 0. The residual
    is the difference (ms) between the cross-correlation lag and the lag between the two
    signals' motion onsets (:func:`motion_onset` at ``onset_fraction`` of the peak)."""
    lag, _ = xcorr_lag(t_ref_master, y_ref, t_dev, y_dev, rate_hz, max_lag_s)
    lag_onset = motion_onset(t_dev, y_dev, onset_fraction) - motion_onset(
        t_ref_master, y_ref, onset_fraction
    )
    return ClockFit(offset_s=lag, drift=0.0, residual_ms=abs(lag - lag_onset) * 1e3, method="xcorr")
