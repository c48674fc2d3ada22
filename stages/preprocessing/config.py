"""Typed configuration of the ``preprocess`` stage (``params.yaml`` section ``preprocess:``).

:meth:`PreprocessConfig.from_dict` builds the frozen tree from plain YAML data; unknown keys and
out-of-range values raise :class:`PreprocessConfigError` naming the key
(``preprocess.outliers.threshold: must be > 0, got -1``). Per-device values are mappings over
``gaze``, ``imu``, ``glove``, ``stereo``. Units: seconds, Hz, metres, radians, counts.
"""

from __future__ import annotations

import dataclasses
import math
import typing
from dataclasses import dataclass, field
from typing import Any

DEVICES: tuple[str, ...] = ("gaze", "imu", "glove", "stereo")


class PreprocessConfigError(ValueError):
    """A ``preprocess`` parameter is unknown, of the wrong type or out of range."""


def _check(cond: bool, where: str, what: str, value: Any) -> None:
    if not cond:
        raise PreprocessConfigError(f"{where}: {what}, got {value!r}")


def _per_device(where: str, values: dict[str, Any], lo: float, lo_open: bool = False) -> None:
    _check(set(values) == set(DEVICES), where, f"must give exactly {list(DEVICES)}", values)
    for d, v in values.items():
        ok = v > lo if lo_open else v >= lo
        _check(ok, f"{where}.{d}", f"must be {'>' if lo_open else '>='} {lo}", v)


@dataclass(frozen=True)
class OutlierConfig:
    """Hampel-type spike filter: |x - running median| > ``threshold`` * robust noise scale.

    ``window_s``: running-median window per device (s; converted to an odd sample count at the
    device's nominal rate, at least 3). ``min_scale``: floor of the robust scale per device, in
    the channel's unit (guards constant channels). ``n_passes``: detect-replace rounds.
    """

    window_s: dict[str, float] = field(
        default_factory=lambda: {"gaze": 0.28, "imu": 0.28, "glove": 0.28, "stereo": 0.09}
    )
    threshold: float = 3.5
    prepass_threshold: float = 3.0
    bandwidth_s: dict[str, float] = field(
        default_factory=lambda: {"gaze": 0.04, "imu": 0.02, "glove": 0.012, "stereo": 0.012}
    )
    min_scale: dict[str, float] = field(
        default_factory=lambda: {"gaze": 0.05, "imu": 1e-4, "glove": 0.5, "stereo": 5e-5}
    )
    n_passes: int = 6
    method: dict[str, str] = field(
        default_factory=lambda: {
            "gaze": "median",
            "imu": "spline",
            "glove": "spline",
            "stereo": "spline",
        }
    )

    def validate(self, where: str) -> None:
        _per_device(f"{where}.window_s", self.window_s, 0.0, lo_open=True)
        _per_device(f"{where}.min_scale", self.min_scale, 0.0, lo_open=True)
        _check(self.threshold > 0, f"{where}.threshold", "must be > 0", self.threshold)
        _check(1 <= self.n_passes <= 10, f"{where}.n_passes", "must be in [1, 10]", self.n_passes)
        _check(
            set(self.method) == set(DEVICES),
            f"{where}.method",
            f"must give exactly {list(DEVICES)}",
            self.method,
        )
        for d, m in self.method.items():
            _check(
                m in ("median", "quadratic", "spline"),
                f"{where}.method.{d}",
                "must be 'median', 'quadratic' or 'spline'",
                m,
            )
        _per_device(f"{where}.bandwidth_s", self.bandwidth_s, 0.0, lo_open=True)
        _check(
            self.prepass_threshold > 0,
            f"{where}.prepass_threshold",
            "must be > 0",
            self.prepass_threshold,
        )


@dataclass(frozen=True)
class GapConfig:
    """Dropouts: an interval between samples longer than ``gap_factor`` nominal periods is a gap;
    gaps up to ``max_gap_s`` (per device; gaze covers blinks) are bridged by the spline, a longer
    gap inside the trial (start cue to grasp + ``margin_s``) rejects it."""

    gap_factor: float = 1.5
    max_gap_s: dict[str, float] = field(
        default_factory=lambda: {"gaze": 0.4, "imu": 0.2, "glove": 0.2, "stereo": 0.1}
    )
    margin_s: float = 0.1

    def validate(self, where: str) -> None:
        _check(self.gap_factor > 1.0, f"{where}.gap_factor", "must be > 1", self.gap_factor)
        _per_device(f"{where}.max_gap_s", self.max_gap_s, 0.0, lo_open=True)
        _check(self.margin_s >= 0, f"{where}.margin_s", "must be >= 0", self.margin_s)


@dataclass(frozen=True)
class SmoothingConfig:
    """Centred moving average over ``window_s`` seconds per device (0 disables it)."""

    window_s: dict[str, float] = field(
        default_factory=lambda: {"gaze": 0.0, "imu": 0.09, "glove": 0.09, "stereo": 0.035}
    )

    def validate(self, where: str) -> None:
        _per_device(f"{where}.window_s", self.window_s, 0.0)


@dataclass(frozen=True)
class SplineConfig:
    """Smoothing spline per channel (FITPACK, degree ``degree``): residual sum of squares
    ``smoothing`` * n * sigma^2, sigma the channel's robust noise sd after the moving average."""

    degree: int = 3
    smoothing: dict[str, float] = field(
        default_factory=lambda: {"gaze": 1.0, "imu": 1.0, "glove": 1.0, "stereo": 1.0}
    )

    def validate(self, where: str) -> None:
        _check(self.degree in (3, 5), f"{where}.degree", "must be 3 or 5", self.degree)
        _per_device(f"{where}.smoothing", self.smoothing, 0.0)


@dataclass(frozen=True)
class ClockSyncConfig:
    """Clock fit from ``/sync`` pulses and the motion cross-correlation fallback.

    Pulse k fires at master time ``pulse_t0_s + k * pulse_period_s`` (the sync box settings).
    A device needs ``min_pulses`` pulses for the robust (Theil-Sen) fit; pulses off the fit by
    more than ``outlier_ms`` are discarded. Without pulses, a device is aligned to ``reference``
    (or any pulse-synced device with motion) by cross-correlating motion signals on a
    ``xcorr_rate_hz`` grid over lags up to ``xcorr_max_lag_s``.
    """

    pulse_t0_s: float = 0.0
    pulse_period_s: float = 1.0
    min_pulses: int = 2
    outlier_ms: float = 5.0
    reference: str = "stereo"
    xcorr_rate_hz: float = 500.0
    xcorr_max_lag_s: float = 0.5

    def validate(self, where: str) -> None:
        _check(
            self.pulse_period_s > 0, f"{where}.pulse_period_s", "must be > 0", self.pulse_period_s
        )
        _check(self.min_pulses >= 2, f"{where}.min_pulses", "must be >= 2", self.min_pulses)
        _check(self.outlier_ms > 0, f"{where}.outlier_ms", "must be > 0", self.outlier_ms)
        _check(
            self.reference in DEVICES,
            f"{where}.reference",
            f"must be one of {DEVICES}",
            self.reference,
        )
        _check(
            self.xcorr_rate_hz >= 50,
            f"{where}.xcorr_rate_hz",
            "must be >= 50 Hz",
            self.xcorr_rate_hz,
        )
        _check(
            self.xcorr_max_lag_s > 0,
            f"{where}.xcorr_max_lag_s",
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

    onset_speed_mps: float = 0.05
    min_motion_s: float = 0.1
    fit_fractions: tuple[float, float] = (0.2, 0.5)
    at_target_m: float = 0.03
    closed_fraction: float = 0.9
    speed_rate_hz: float = 500.0
    refine_onset: bool = True
    reach_fit_pre_s: float = 0.3
    reach_fit_max_rms_m: float = 0.01

    def validate(self, where: str) -> None:
        _check(
            self.onset_speed_mps > 0,
            f"{where}.onset_speed_mps",
            "must be > 0",
            self.onset_speed_mps,
        )
        _check(self.min_motion_s >= 0, f"{where}.min_motion_s", "must be >= 0", self.min_motion_s)
        lo, hi = self.fit_fractions
        _check(
            0 < lo < hi < 1,
            f"{where}.fit_fractions",
            "must be 0 < low < high < 1",
            self.fit_fractions,
        )
        _check(self.at_target_m > 0, f"{where}.at_target_m", "must be > 0", self.at_target_m)
        _check(
            0 < self.closed_fraction <= 1,
            f"{where}.closed_fraction",
            "must be in (0, 1]",
            self.closed_fraction,
        )
        _check(
            self.speed_rate_hz >= 50,
            f"{where}.speed_rate_hz",
            "must be >= 50 Hz",
            self.speed_rate_hz,
        )


@dataclass(frozen=True)
class GloveConfig:
    """Glove calibration: a sensor whose counts vary by less than ``dead_sd_counts`` (sd), or sit
    at 0 / the maximum count for more than ``saturated_fraction`` of samples, is dead and left out
    of the least squares; the trial is rejected when the remaining sensors' gain matrix has a
    condition number above ``max_condition``."""

    dead_sd_counts: float = 1.0
    saturated_fraction: float = 0.5
    max_condition: float = 1e3

    def validate(self, where: str) -> None:
        _check(
            self.dead_sd_counts >= 0, f"{where}.dead_sd_counts", "must be >= 0", self.dead_sd_counts
        )
        _check(
            0 < self.saturated_fraction <= 1,
            f"{where}.saturated_fraction",
            "must be in (0, 1]",
            self.saturated_fraction,
        )
        _check(self.max_condition > 1, f"{where}.max_condition", "must be > 1", self.max_condition)


@dataclass(frozen=True)
class PreprocessConfig:
    """The whole ``preprocess:`` section. ``grid_hz``: the common output rate on the master
    clock; ``rerun_trials``: how many trials (first in file order) the ``.rrd`` shows."""

    grid_hz: float = 25.0
    rerun_trials: int = 2
    outliers: OutlierConfig = field(default_factory=OutlierConfig)
    gaps: GapConfig = field(default_factory=GapConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    spline: SplineConfig = field(default_factory=SplineConfig)
    clocks: ClockSyncConfig = field(default_factory=ClockSyncConfig)
    segmentation: SegmentationConfig = field(default_factory=SegmentationConfig)
    glove: GloveConfig = field(default_factory=GloveConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str = "preprocess") -> None:
        _check(
            1 <= self.grid_hz <= 1000, f"{where}.grid_hz", "must be in [1, 1000] Hz", self.grid_hz
        )
        _check(self.rerun_trials >= 0, f"{where}.rerun_trials", "must be >= 0", self.rerun_trials)
        for f in dataclasses.fields(self):
            sub = getattr(self, f.name)
            if dataclasses.is_dataclass(sub):
                sub.validate(f"{where}.{f.name}")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> PreprocessConfig:
        """Build from the ``preprocess:`` mapping; missing keys take their defaults."""
        return _build(cls, {} if data is None else data, "preprocess")

    def to_dict(self) -> dict[str, Any]:
        """Plain mapping; ``from_dict(to_dict())`` round-trips."""
        return _plain(dataclasses.asdict(self))


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    return x


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    if origin is dict:
        if not isinstance(value, dict):
            raise PreprocessConfigError(f"{where}: must be a mapping, got {value!r}")
        _, vt = typing.get_args(tp)
        return {str(k): _coerce(vt, v, f"{where}.{k}") for k, v in value.items()}
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise PreprocessConfigError(f"{where}: must be a list, got {value!r}")
        args = typing.get_args(tp)
        if len(value) != len(args):
            raise PreprocessConfigError(f"{where}: must have {len(args)} entries, got {value!r}")
        return tuple(
            _coerce(a, v, f"{where}[{i}]")
            for i, (a, v) in enumerate(zip(args, value, strict=False))
        )
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise PreprocessConfigError(f"{where}: must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise PreprocessConfigError(f"{where}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise PreprocessConfigError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if tp is bool:
        if not isinstance(value, bool):
            raise PreprocessConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if tp is str:
        if not isinstance(value, str):
            raise PreprocessConfigError(f"{where}: must be a string, got {value!r}")
        return value
    raise PreprocessConfigError(f"{where}: unsupported type {tp}")  # pragma: no cover


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise PreprocessConfigError(f"{where}: must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise PreprocessConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    # Per-device mappings given partially keep the defaults of the other devices.
    for f in dataclasses.fields(cls):
        if (
            f.name in kwargs
            and isinstance(kwargs[f.name], dict)
            and not dataclasses.is_dataclass(hints[f.name])
        ):
            default = f.default_factory() if f.default_factory is not dataclasses.MISSING else {}
            kwargs[f.name] = {**default, **kwargs[f.name]}
    obj = cls(**kwargs)
    if cls is not PreprocessConfig:
        obj.validate(where)
    return obj
