"""Unit tests of the preprocessing signal functions on synthesised signals."""

import numpy as np
import pytest

from stages.preprocessing import clocks, outliers, segmentation, smoothing
from stages.preprocessing.config import PreprocessConfig, PreprocessConfigError
from stages.preprocessing.gaps import find_gaps


def _signal(n=300, rate=100.0, seed=0, sd=0.003):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / rate
    clean = np.c_[0.2 * np.sin(2 * t), 0.1 * t**2, np.full(n, 0.05)]
    return t, clean, clean + sd * rng.standard_normal(clean.shape), rng


@pytest.mark.parametrize("method", ["quadratic", "spline"])
def test_hampel_finds_spikes_and_few_false_positives(method):
    t, clean, x, rng = _signal()
    spikes = rng.random(x.shape) < 0.01
    x = x + np.where(spikes, 0.003 * rng.uniform(7, 12, x.shape) * rng.choice([-1, 1], x.shape), 0)
    cleaned, mask, _ = outliers.hampel(t, x, 9, 3.5, 1e-5, 6, method, 3.0, 0.012)
    assert (mask & spikes).sum() >= 0.95 * spikes.sum()
    assert (mask & ~spikes).sum() <= 0.01 * (~spikes).sum()
    assert np.abs(cleaned - clean)[spikes].max() < 0.02


def test_hampel_keeps_a_step():
    t = np.arange(100) / 25.0
    x = np.where(t < 2, 0.0, 100.0)[:, None] + np.random.default_rng(1).normal(0, 1, (100, 1))
    _, mask, _ = outliers.hampel(t, x, 7, 3.5, 0.05, 3, "median")
    assert not mask.any()


def test_moving_average_of_a_line_is_the_line():
    t = np.arange(50) * 0.01
    x = (3 * t + 1)[:, None]
    y = smoothing.moving_average(t, x, 0.05)
    assert np.allclose(y[5:-5], x[5:-5])


def test_find_gaps():
    t = np.r_[np.arange(10), np.arange(15, 20)] * 0.04
    g = find_gaps(t, 0.04, 1.5)
    assert g.start.size == 1 and g.max_duration() == pytest.approx(0.24)


def test_pulse_fit_recovers_offset_and_drift():
    k = np.arange(5)
    t_dev = (k * 1.0) * (1 + 4e-5) + 0.123 + np.random.default_rng(0).normal(0, 1e-4, 5)
    fit = clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0)
    assert abs(fit.offset_s - 0.123) < 5e-4
    assert fit.to_master(np.array([0.123]))[0] == pytest.approx(0.0, abs=5e-4)


def test_xcorr_recovers_a_shift():
    t = np.arange(0, 3, 0.01)
    y = np.exp(-((t - 1.3) ** 2) / 0.05)
    lag, _ = clocks.xcorr_lag(t, y, t + 0.137, y, 500.0, 0.5)
    assert lag == pytest.approx(0.137, abs=2e-3)


def test_onset_of_minimum_jerk_speed():
    t = np.arange(0, 3, 0.002)
    t0, T, D = 1.0, 1.2, 0.3
    s = np.clip((t - t0) / T, 0, 1)
    v = 30 * D / T * s**2 * (1 - s) ** 2
    onset = segmentation.detect_onset(t, v, 0.7, 0.05, 0.1, (0.2, 0.5))
    assert onset == pytest.approx(t0, abs=2e-3)


def test_no_motion_raises_segmentation_error():
    t = np.arange(0, 3, 0.002)
    with pytest.raises(segmentation.SegmentationError, match="no motion"):
        segmentation.detect_onset(t, np.zeros_like(t), 0.7, 0.05, 0.1, (0.2, 0.5))


def test_config_rejects_unknown_and_bad_values():
    assert PreprocessConfig.from_dict({}).grid_hz == 25.0
    with pytest.raises(PreprocessConfigError, match="unknown"):
        PreprocessConfig.from_dict({"nope": 1})
    with pytest.raises(PreprocessConfigError, match="threshold"):
        PreprocessConfig.from_dict({"outliers": {"threshold": -1}})
    cfg = PreprocessConfig.from_dict({"smoothing": {"window_s": {"gaze": 0.1}}})
    assert cfg.smoothing.window_s["stereo"] == PreprocessConfig().smoothing.window_s["stereo"]
