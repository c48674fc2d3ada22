"""Typed configuration of the preprocessing (``params.yaml`` section ``preprocess:``).

Frozen dataclasses without defaults, built by ``pipeline.config`` from ``params.yaml``; each checks
its own ranges (``outliers.threshold: must be > 0, got -1``). Per-device values are mappings over
exactly ``gaze``, ``imu``, ``glove``, ``stereo``. Units: seconds, Hz, metres, radians, counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal

from recording.vocabulary import Device

PerDevice = dict[Device, float]


def _check(cond: bool, key: str, what: str, value: Any) -> None:
    """Range check of a config field: ``ValueError("key: what, got value")`` (the params loader
    prefixes the file and the section)."""
    if not cond:
        raise ValueError(f"{key}: {what}, got {value!r}")


def _per_device(key: str, values: PerDevice, lo: float, lo_open: bool = False) -> None:
    for d, v in values.items():
        ok = v > lo if lo_open else v >= lo
        _check(ok, f"{key}.{d}", f"must be {'>' if lo_open else '>='} {lo}", v)


@dataclass(frozen=True)
class OutlierConfig:
    """Hampel-type spike filter: |x - running median| > ``threshold`` * robust noise scale.

    ``window_s``: running-median window per device (s; converted to an odd sample count at the
    device's nominal rate, at least 3). ``min_scale``: floor of the robust scale per device, in
    the channel's unit (guards constant channels). ``n_passes``: detect-replace rounds.
    """

    window_s: PerDevice
    threshold: float
    prepass_threshold: float
    bandwidth_s: PerDevice
    min_scale: PerDevice
    n_passes: int
    method: dict[Device, Literal["median", "quadratic", "spline"]]

    def __post_init__(self) -> None:
        _per_device("window_s", self.window_s, 0.0, lo_open=True)
        _per_device("min_scale", self.min_scale, 0.0, lo_open=True)
        _check(self.threshold > 0, "threshold", "must be > 0", self.threshold)
        _check(1 <= self.n_passes <= 10, "n_passes", "must be in [1, 10]", self.n_passes)
        _per_device("bandwidth_s", self.bandwidth_s, 0.0, lo_open=True)
        _check(
            self.prepass_threshold > 0,
            "prepass_threshold",
            "must be > 0",
            self.prepass_threshold,
        )


@dataclass(frozen=True)
class GapConfig:
    """Dropouts: an interval between samples longer than ``gap_factor`` nominal periods is a gap;
    gaps up to ``max_gap_s`` (per device; gaze covers blinks) are bridged by the spline, a longer
    gap inside the trial (start cue to grasp + ``margin_s``) rejects it."""

    gap_factor: float
    max_gap_s: PerDevice
    margin_s: float

    def __post_init__(self) -> None:
        _check(self.gap_factor > 1.0, "gap_factor", "must be > 1", self.gap_factor)
        _per_device("max_gap_s", self.max_gap_s, 0.0, lo_open=True)
        _check(self.margin_s >= 0, "margin_s", "must be >= 0", self.margin_s)


@dataclass(frozen=True)
class SmoothingConfig:
    """Centred moving average over ``window_s`` seconds per device (0 disables it)."""

    window_s: PerDevice

    def __post_init__(self) -> None:
        _per_device("window_s", self.window_s, 0.0)


@dataclass(frozen=True)
class SplineConfig:
    """Smoothing spline per channel (FITPACK, degree ``degree``): residual sum of squares
    ``smoothing`` * n * sigma^2, sigma the channel's robust noise sd after the moving average."""

    degree: Literal[3, 5]
    smoothing: PerDevice

    def __post_init__(self) -> None:
        _per_device("smoothing", self.smoothing, 0.0)


@dataclass(frozen=True)
class ClockSyncConfig:
    """Clock fit from ``/sync`` pulses and the motion cross-correlation fallback.

    Pulse k fires at master time ``pulse_t0_s + k * pulse_period_s`` (the sync box settings).
    A device needs ``min_pulses`` pulses for the robust (Theil-Sen) fit; pulses off the fit by
    more than ``outlier_ms`` are discarded. Without pulses, a device is aligned to ``reference``
    (or any pulse-synced device with motion) by cross-correlating motion signals on a
    ``xcorr_rate_hz`` grid over lags up to ``xcorr_max_lag_s``.
    """

    pulse_t0_s: float
    pulse_period_s: float
    min_pulses: int
    outlier_ms: float
    reference: Device
    xcorr_rate_hz: float
    xcorr_max_lag_s: float

    def __post_init__(self) -> None:
        _check(self.pulse_period_s > 0, "pulse_period_s", "must be > 0", self.pulse_period_s)
        _check(self.min_pulses >= 2, "min_pulses", "must be >= 2", self.min_pulses)
        _check(self.outlier_ms > 0, "outlier_ms", "must be > 0", self.outlier_ms)
        _check(
            self.xcorr_rate_hz >= 50,
            "xcorr_rate_hz",
            "must be >= 50 Hz",
            self.xcorr_rate_hz,
        )
        _check(
            self.xcorr_max_lag_s > 0,
            "xcorr_max_lag_s",
            "must be > 0",
            self.xcorr_max_lag_s,
        )


@dataclass(frozen=True)
class SegmentationConfig:
    """Motion onset and grasp.

    Onset: the smoothed hand speed first exceeds ``onset_speed_mps`` for ``min_motion_s`` after
    the start cue; the onset is refined by fitting a quadratic to sqrt(speed) between
    ``fit_fractions`` of the peak speed and taking its root (exact for a minimum-jerk start).
    End: the ``grasped`` event; without it, the first time the hand is within
    ``at_target_m`` of the target and the hand DoF have covered ``closed_fraction`` of their
    closing motion. ``speed_rate_hz``: grid of the speed evaluation. ``refine_onset``: then fit
    a minimum-jerk reach (straight or through a via-point, ``segmentation.fit_reach``) to the
    spike-free raw hand samples from ``reach_fit_pre_s`` before the cue to the grasp and take
    its onset, unless the fit's rms residual exceeds ``reach_fit_max_rms_m``; this removes the
    early bias of the speed-based root (smoothing leaves a non-zero speed at rest).
    """

    onset_speed_mps: float
    min_motion_s: float
    fit_fractions: tuple[float, float]
    at_target_m: float
    closed_fraction: float
    speed_rate_hz: float
    refine_onset: bool
    reach_fit_pre_s: float
    reach_fit_max_rms_m: float

    def __post_init__(self) -> None:
        _check(
            self.onset_speed_mps > 0,
            "onset_speed_mps",
            "must be > 0",
            self.onset_speed_mps,
        )
        _check(self.min_motion_s >= 0, "min_motion_s", "must be >= 0", self.min_motion_s)
        lo, hi = self.fit_fractions
        _check(
            0 < lo < hi < 1,
            "fit_fractions",
            "must be 0 < low < high < 1",
            self.fit_fractions,
        )
        _check(self.at_target_m > 0, "at_target_m", "must be > 0", self.at_target_m)
        _check(
            0 < self.closed_fraction <= 1,
            "closed_fraction",
            "must be in (0, 1]",
            self.closed_fraction,
        )
        _check(
            self.speed_rate_hz >= 50,
            "speed_rate_hz",
            "must be >= 50 Hz",
            self.speed_rate_hz,
        )


@dataclass(frozen=True)
class GloveConfig:
    """Glove calibration: a sensor whose counts vary by less than ``dead_sd_counts`` (sd), or sit
    at 0 / the maximum count for more than ``saturated_fraction`` of samples, is dead and left out
    of the least squares; the trial is rejected when the remaining sensors' gain matrix has a
    condition number above ``max_condition``."""

    dead_sd_counts: float
    saturated_fraction: float
    max_condition: float

    def __post_init__(self) -> None:
        _check(self.dead_sd_counts >= 0, "dead_sd_counts", "must be >= 0", self.dead_sd_counts)
        _check(
            0 < self.saturated_fraction <= 1,
            "saturated_fraction",
            "must be in (0, 1]",
            self.saturated_fraction,
        )
        _check(self.max_condition > 1, "max_condition", "must be > 1", self.max_condition)


@dataclass(frozen=True)
class PreprocessConfig:
    """The whole ``preprocess:`` section. ``grid_hz``: the common output rate on the master
    clock; ``rerun_trials``: how many trials (first in file order) the ``.rrd`` shows."""

    grid_hz: float
    rerun_trials: int
    outliers: OutlierConfig
    gaps: GapConfig
    smoothing: SmoothingConfig
    spline: SplineConfig
    clocks: ClockSyncConfig
    segmentation: SegmentationConfig
    glove: GloveConfig

    def __post_init__(self) -> None:
        _check(1 <= self.grid_hz <= 1000, "grid_hz", "must be in [1, 1000] Hz", self.grid_hz)
        _check(self.rerun_trials >= 0, "rerun_trials", "must be >= 0", self.rerun_trials)
