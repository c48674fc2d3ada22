"""Unit tests of the preprocessing signal functions on synthesised signals."""

import numpy as np
import pytest
from _params import config

from pipeline.config import ConfigError
from preprocessing import clocks, outliers, segmentation, smoothing
from preprocessing.config import PreprocessConfig
from preprocessing.gaps import find_gaps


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
    assert config("preprocess", PreprocessConfig).grid_hz == 25.0
    with pytest.raises(ConfigError, match=r"preprocess\.nope: unknown key; known: \["):
        config("preprocess", PreprocessConfig, nope=1)
    with pytest.raises(ConfigError, match=r"preprocess\.outliers\.threshold: must be > 0"):
        config("preprocess", PreprocessConfig, **{"outliers.threshold": -1})
    cfg = config("preprocess", PreprocessConfig, **{"smoothing.window_s.gaze": 0.1})
    assert cfg.smoothing.window_s["gaze"] == 0.1
    with pytest.raises(ConfigError, match=r"smoothing\.window_s: must give exactly the keys"):
        config("preprocess", PreprocessConfig, **{"smoothing.window_s.eeg": 0.1})


# --- minimum-jerk reach fit (onset refinement) ----------------------------------------------


def _via_path(t, t0, T, p0, pf, pv, u_v):
    from preprocessing.segmentation import min_jerk, via_shape

    u = (t - t0) / T
    g = via_shape(u, u_v)
    # choose P so that the path passes pv at u_v
    base = p0 + np.outer(min_jerk(np.array([u_v])), pf - p0)[0]
    P = (pv - base) / via_shape(np.array([u_v]), u_v)[0]
    return p0 + np.outer(min_jerk(u), pf - p0) + np.outer(g, P)


def test_via_shape_rests_at_both_ends():
    from preprocessing.segmentation import via_shape

    u = np.linspace(0, 1, 20001)
    for u_v in (0.3, 0.5, 0.7):
        g = via_shape(u, u_v)
        d1 = np.gradient(g, u)
        d2 = np.gradient(d1, u)
        assert abs(g[0]) < 1e-12 and abs(g[-1]) < 1e-9
        assert abs(d1[-1]) < 1e-3 and abs(d2[-5]) < 1e-2 and abs(d1[0]) < 1e-3


@pytest.mark.parametrize("via", [False, True])
def test_fit_reach_recovers_onset_from_noisy_samples(via):
    from preprocessing.segmentation import fit_reach, min_jerk

    rng = np.random.default_rng(4)
    errors = []
    for _ in range(6):
        t0, T = rng.uniform(0.8, 1.2), rng.uniform(1.0, 1.5)
        t = np.arange(0.3, t0 + T + 0.2, 0.01)
        p0, pf = np.array([0.0, 0.0, 0.03]), np.array([0.05, 0.32, 0.08])
        if via:
            clean = _via_path(t, t0, T, p0, pf, np.array([-0.1, 0.15, 0.15]), 0.5)
        else:
            clean = p0 + np.outer(min_jerk((t - t0) / T), pf - p0)
        noisy = clean + rng.normal(0, 0.003, clean.shape)
        est, T_est, rms = fit_reach(t, noisy, t0 + rng.uniform(-0.08, 0.08), T)
        errors.append(est - t0)
        assert rms == pytest.approx(0.003, rel=0.3)
        assert abs(est + T_est - (t0 + T)) < 0.03
    assert np.max(np.abs(errors)) < 0.025
