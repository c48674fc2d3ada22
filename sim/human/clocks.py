"""Device clocks, device sample times and sync pulses.

Every device runs its own clock: ``t_device = t_master * (1 + drift) + offset_s``. A device
samples at its nominal rate on its own clock (small jitter); the signals are evaluated at the
master times of those samples. Sync pulse k fires at master time ``t0 + k * period`` and is
stamped by every device on its own clock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from recording.vocabulary import DEVICES

from .config import ClockConfig


@dataclass(frozen=True)
class DeviceClock:
    """Affine device clock: ``t_device = t_master * (1 + drift) + offset_s`` (s)."""

    offset_s: float
    drift: float

    def to_device(self, t_master: np.ndarray) -> np.ndarray:
        return np.asarray(t_master) * (1.0 + self.drift) + self.offset_s

    def to_master(self, t_device: np.ndarray) -> np.ndarray:
        return (np.asarray(t_device) - self.offset_s) / (1.0 + self.drift)


def draw_clocks(cfg: ClockConfig, rng: np.random.Generator) -> dict[str, DeviceClock]:
    """One clock per device: offset uniform in ``offset_range_s``, drift N(0, ``drift_sd``)."""
    lo, hi = cfg.offset_range_s
    offsets = rng.uniform(lo, hi, size=len(DEVICES))
    drifts = rng.normal(0.0, cfg.drift_sd, size=len(DEVICES))
    return {
        d: DeviceClock(float(o), float(r)) for d, o, r in zip(DEVICES, offsets, drifts, strict=True)
    }


def device_sample_times(
    clock: DeviceClock,
    rate_hz: float,
    t_start_master: float,
    t_end_master: float,
    jitter_s: float,
    rng: np.random.Generator,
) -> tuple[np.ndarray, np.ndarray]:
    """Sample times of one device between two master times.

    The first sample falls a uniform fraction of a period after ``t_start_master``; samples then
    follow every ``1 / rate_hz`` s of *device* time with N(0, ``jitter_s``) jitter (clipped so the
    times stay strictly increasing).

    Returns
    -------
    t_device : (n_samples,) device-clock times (s)
    t_master : (n_samples,) the same instants on the master clock (s)
    """
    dt = 1.0 / rate_hz
    t0_dev = float(clock.to_device(t_start_master)) + rng.uniform(0.0, dt)
    t1_dev = float(clock.to_device(t_end_master))
    n = int(np.floor((t1_dev - t0_dev) / dt)) + 1
    jitter = np.clip(rng.normal(0.0, jitter_s, size=n), -0.3 * dt, 0.3 * dt)
    t_dev = t0_dev + dt * np.arange(n) + jitter
    return t_dev, clock.to_master(t_dev)


def sync_pulse_times(cfg: ClockConfig, t_end_master: float) -> np.ndarray:
    """Master times of the sync pulses from ``master_t0_s`` up to ``t_end_master`` (s)."""
    period = cfg.sync.period_s
    n = int(np.floor((t_end_master - cfg.master_t0_s) / period)) + 1
    return cfg.master_t0_s + period * np.arange(n)


def to_ns(t_s: np.ndarray) -> np.ndarray:
    """Seconds to integer nanoseconds (int64, rounded)."""
    return np.round(np.asarray(t_s, dtype=float) * 1e9).astype(np.int64)
