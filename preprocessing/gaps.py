"""Dropouts: gaps between consecutive samples of one device (blinks, lost samples).

A gap is an interval between two consecutive samples longer than ``gap_factor`` nominal sample
periods. Gaps up to the device's maximum are bridged by the spline that is fitted through the
samples around them (``preprocessing.splines``); a longer gap within the trial window
rejects the trial. All times in seconds on the master clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Gaps:
    """Gaps of one stream: ``start``/``end`` are the bracketing sample times (s)."""

    start: np.ndarray
    end: np.ndarray

    @property
    def duration(self) -> np.ndarray:
        return self.end - self.start

    def within(self, t0: float, t1: float) -> Gaps:
        """The gaps that overlap the window [t0, t1]."""
        keep = (self.end > t0) & (self.start < t1)
        return Gaps(self.start[keep], self.end[keep])

    def max_duration(self) -> float:
        return float(self.duration.max()) if self.start.size else 0.0

    def covers(self, t: np.ndarray) -> np.ndarray:
        """Bool mask of the times ``t`` that fall strictly inside a gap (bridged samples)."""
        t = np.asarray(t, dtype=float)
        if not self.start.size:
            return np.zeros(t.shape, dtype=bool)
        i = np.clip(np.searchsorted(self.start, t, side="right") - 1, 0, None)
        return (t > self.start[i]) & (t < self.end[i])


def find_gaps(t: np.ndarray, period_s: float, gap_factor: float) -> Gaps:
    """Intervals between consecutive samples ``t`` (s) longer than ``gap_factor * period_s``."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return Gaps(np.empty(0), np.empty(0))
    dt = np.diff(t)
    i = np.flatnonzero(dt > gap_factor * period_s)
    return Gaps(t[i], t[i + 1])


def edge_gaps(t: np.ndarray, t0: float, t1: float) -> float:
    """How much of the window [t0, t1] lies before the first or after the last sample (s)."""
    if t.size == 0:
        return t1 - t0
    return max(float(t[0]) - t0, 0.0) + max(t1 - float(t[-1]), 0.0)
