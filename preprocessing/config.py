"""Typed configuration of the preprocessing (``params.yaml`` section ``preprocess:``).

Frozen dataclasses without defaults, built by ``pipeline.config`` from ``params.yaml``; each checks
its own ranges (``outliers.threshold: must be > 0, got -1``). Per-device values are mappings over
exactly ``gaze``, ``imu``, ``glove``, ``stereo``. Units: seconds, Hz, metres, radians, counts.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from artifacts.checks import check, check_in
from recording.vocabulary import Device

PerDevice = dict[Device, float]


def _per_device(key: str, values: PerDevice, lo: float, lo_open: bool = False) -> None:
    for d, v in values.items():
        ok = v > lo if lo_open else v >= lo
        check(ok, f"{key}.{d}", f"must be {'>' if lo_open else '>='} {lo}", v)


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
        check(self.threshold > 0, "threshold", "must be > 0", self.threshold)
        check_in(self, "n_passes", 1, 10)
        _per_device("bandwidth_s", self.bandwidth_s, 0.0, lo_open=True)
        check(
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
        check(self.gap_factor > 1.0, "gap_factor", "must be > 1", self.gap_factor)
        _per_device("max_gap_s", self.max_gap_s, 0.0, lo_open=True)
        check(self.margin_s >= 0, "margin_s", "must be >= 0", self.margin_s)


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
    A device needs ``min_pulses`` pulses that agree with one clock line (the consensus fit of
    ``clocks.consensus_line``) within ``outlier_ms``; candidate lines through two pulses must
    have a drift within ``max_drift_ppm``; pulses off the line (late) are left out and flagged;
    ``late_only``: a stamp is never early, so a line with a pulse below it is no candidate;
    ``min_stamps``: the pulses a device must have stamped at all (a late lone stamp agrees with
    itself: on the rig with late pulses one device in 40 kept a 15 ms error so). Without
    pulses, the trial is rejected unless ``motion_fallback``; then a device is aligned to
    ``reference`` (or any pulse-synced device with motion) by cross-correlating motion
    signals (its errors on the synthetic rig: 7-90 ms for the IMU and the stereo tracker,
    200-500 ms for the glove, whose fingers move on their own time) on a ``xcorr_rate_hz`` grid
    over lags up to
    ``xcorr_max_lag_s`` (it must cover the largest clock offset), checked against the lag of
    the motion onsets at ``xcorr_onset_fraction`` of the peak. A trial whose largest clock
    residual exceeds ``max_residual_ms`` is rejected.
    """

    pulse_t0_s: float
    pulse_period_s: float
    min_pulses: int
    min_stamps: int
    outlier_ms: float
    max_drift_ppm: float
    late_only: bool
    max_residual_ms: float
    motion_fallback: bool
    reference: Device
    xcorr_rate_hz: float
    xcorr_max_lag_s: float
    xcorr_onset_fraction: float

    def __post_init__(self) -> None:
        check(self.pulse_period_s > 0, "pulse_period_s", "must be > 0", self.pulse_period_s)
        check(self.min_pulses >= 1, "min_pulses", "must be >= 1", self.min_pulses)
        check(self.min_stamps >= 1, "min_stamps", "must be >= 1", self.min_stamps)
        check(self.outlier_ms > 0, "outlier_ms", "must be > 0", self.outlier_ms)
        check(self.max_drift_ppm > 0, "max_drift_ppm", "must be > 0", self.max_drift_ppm)
        check(
            self.max_residual_ms >= self.outlier_ms,
            "max_residual_ms",
            "must be >= outlier_ms",
            self.max_residual_ms,
        )
        check_in(self, "xcorr_onset_fraction", 0, 1, lo_open=True, hi_open=True)
        check(
            self.xcorr_rate_hz >= 50,
            "xcorr_rate_hz",
            "must be >= 50 Hz",
            self.xcorr_rate_hz,
        )
        check(
            self.xcorr_max_lag_s > 0,
            "xcorr_max_lag_s",
            "must be > 0",
            self.xcorr_max_lag_s,
        )


@dataclass(frozen=True)
class ReachFitConfig:
    """The onset refinement (``segmentation.refine_onset``): a minimum-jerk reach (straight or
    through a via-point, ``segmentation.fit_reach``) fitted to the spike-free raw hand samples
    from ``pre_s`` before the cue to the grasp gives the onset; when its rms residual exceeds
    ``max_misfit`` times the samples' noise the reach is not minimum jerk (flagged), and the
    onset comes from a beta-bell speed profile of start shape 3 with a fitted end shape, fitted
    until the hand has covered ``onset_fraction`` of its way; a fit whose rms residual exceeds
    ``max_rms_m`` is not used (flagged). The start shape of each subject's reaches: the one of
    ``start_shapes`` (3 = minimum jerk among them) whose beta bells fit the subject's trials
    best, by ``shape_margin`` noise variances a trial to leave 3
    (:func:`preprocessing.cohort.choose_onset_shapes`), by fits until the hand has covered
    ``shape_fraction`` of its way. With ``lognormal_onset_quantile`` a sigma-lognormal speed
    (Plamondon 1995) is a candidate too (start shape inf: it rises from rest flatter than any
    power), its onset the time it has covered that fraction of its way, its sd pooled over the
    lognormal subjects' trials of a condition, fitted until ``shape_fraction`` of the way;
    None: not a candidate."""

    pre_s: float
    max_rms_m: float
    max_misfit: float
    onset_fraction: float
    start_shapes: tuple[float, ...]
    shape_margin: float
    lognormal_onset_quantile: float | None
    shape_fraction: float

    def __post_init__(self) -> None:
        check(self.max_misfit >= 1, "max_misfit", "must be >= 1", self.max_misfit)
        check_in(self, "onset_fraction", 0.2, 1)
        check_in(self, "shape_fraction", 0.2, 1)
        shapes = self.start_shapes
        check(
            3.0 in shapes and all(1 <= a <= 6 for a in shapes),
            "start_shapes",
            "must be start shapes in [1, 6] that include 3 (minimum jerk)",
            shapes,
        )
        check(self.shape_margin >= 0, "shape_margin", "must be >= 0", self.shape_margin)
        q = self.lognormal_onset_quantile
        check(q is None or 0 < q <= 0.01, "lognormal_onset_quantile", "must be in (0, 0.01]", q)

    @property
    def candidates(self) -> tuple[float, ...]:
        """The start shapes compared per subject: ``start_shapes``, and inf (the
        sigma-lognormal) with ``lognormal_onset_quantile``."""
        lognormal = () if self.lognormal_onset_quantile is None else (float("inf"),)
        return (*self.start_shapes, *lognormal)


@dataclass(frozen=True)
class ArrivalFitConfig:
    """The arm arrival fitted to the raw hand samples (``preprocessing.trial._arrival``), from
    the time the hand-target distance last exceeds ``fraction`` of its value at the onset to
    ``after_s`` after the grasp: a smooth end and a stop at a finite speed, of leading powers
    ``orders`` and ``terms`` terms (each [smooth, stop]); a subject's reaches stop when the
    pooled chi-square evidence exceeds its ``1 - stop_alpha`` quantile."""

    fraction: float
    orders: tuple[int, int]
    terms: tuple[int, int]
    after_s: float
    stop_alpha: float

    def __post_init__(self) -> None:
        check_in(self, "fraction", 0.05, 0.9)
        check(
            len(self.orders) == 2 and all(1 <= p <= 5 for p in self.orders),
            "orders",
            "must be [smooth, stop] leading powers in 1..5",
            self.orders,
        )
        check(
            len(self.terms) == 2 and all(2 <= k <= 5 for k in self.terms),
            "terms",
            "must be [smooth, stop] term counts in 2..5",
            self.terms,
        )
        check(self.after_s > 0, "after_s", "must be > 0", self.after_s)
        check_in(self, "stop_alpha", 0, 0.5, lo_open=True)


@dataclass(frozen=True)
class SegmentationConfig:
    """Motion onset and grasp.

    Onset: the smoothed hand speed first exceeds ``onset_speed_mps`` for ``min_motion_s`` after
    the start cue; the onset is refined by fitting a quadratic to sqrt(speed) between
    ``fit_fractions`` of the peak speed and taking its root (exact for a minimum-jerk start).
    End: the ``grasped`` event; without it, the end of the fingers' closing: a motion-to-rest
    transition (``analysis.transitions.fit_transition``, leading powers ``grasp_fit_orders``)
    fitted to the hand DoF from their widest opening on; when that has no end in the data, the first
    time the hand is within ``at_target_m`` of the target and the hand DoF have covered
    ``closed_fraction`` of their closing motion (early by the rest of the closing; flagged).
    ``speed_rate_hz``: grid of the speed evaluation. ``refine_onset``: then refine the onset
    by the reach fit of ``reach_fit`` (:class:`ReachFitConfig`). This removes the bias of the
    speed-based root (smoothing leaves a non-zero speed at rest). ``arrival_fit``: the arm
    arrival from the raw hand samples (:class:`ArrivalFitConfig`).
    """

    onset_speed_mps: float
    min_motion_s: float
    fit_fractions: tuple[float, float]
    at_target_m: float
    closed_fraction: float
    speed_rate_hz: float
    refine_onset: bool
    reach_fit: ReachFitConfig
    grasp_fit_orders: tuple[int, ...]
    arrival_fit: ArrivalFitConfig

    def __post_init__(self) -> None:
        check(
            self.onset_speed_mps > 0,
            "onset_speed_mps",
            "must be > 0",
            self.onset_speed_mps,
        )
        check(self.min_motion_s >= 0, "min_motion_s", "must be >= 0", self.min_motion_s)
        lo, hi = self.fit_fractions
        check(
            0 < lo < hi < 1,
            "fit_fractions",
            "must be 0 < low < high < 1",
            self.fit_fractions,
        )
        check(self.at_target_m > 0, "at_target_m", "must be > 0", self.at_target_m)
        check_in(self, "closed_fraction", 0, 1, lo_open=True)
        check(
            self.speed_rate_hz >= 50,
            "speed_rate_hz",
            "must be >= 50 Hz",
            self.speed_rate_hz,
        )
        check(
            len(self.grasp_fit_orders) >= 1 and all(1 <= p <= 5 for p in self.grasp_fit_orders),
            "grasp_fit_orders",
            "must be a non-empty list of powers in 1..5",
            self.grasp_fit_orders,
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
        check(self.dead_sd_counts >= 0, "dead_sd_counts", "must be >= 0", self.dead_sd_counts)
        check_in(self, "saturated_fraction", 0, 1, lo_open=True)
        check(self.max_condition > 1, "max_condition", "must be > 1", self.max_condition)


@dataclass(frozen=True)
class PreprocessConfig:
    """The whole ``preprocess:`` section. ``grid_hz``: the common output rate on the master
    clock; ``rerun_trials``: how many trials (first in file order) the ``.rrd`` shows;
    ``margins_s``: (before the onset, after the grasp) s of samples in ``margins.parquet``."""

    grid_hz: float
    rerun_trials: int
    margins_s: tuple[float, float]
    outliers: OutlierConfig
    gaps: GapConfig
    smoothing: SmoothingConfig
    spline: SplineConfig
    clocks: ClockSyncConfig
    segmentation: SegmentationConfig
    glove: GloveConfig

    def __post_init__(self) -> None:
        check_in(self, "grid_hz", 1, 1000, unit="Hz")
        check(self.rerun_trials >= 0, "rerun_trials", "must be >= 0", self.rerun_trials)
        check(
            all(0 <= v <= 5 for v in self.margins_s),
            "margins_s",
            "must be [before, after] with 0 <= each <= 5 s",
            self.margins_s,
        )
