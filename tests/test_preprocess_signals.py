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


@pytest.mark.parametrize("n", [3, 4, 5, 8])
def test_pulse_fit_survives_one_late_pulse(n):
    # scipy's theilslopes intercept (the middle pulse's) failed 100/48/20/28 % of such trials
    rng = np.random.default_rng(n)
    for _ in range(100):
        k = np.arange(n)
        offset, drift = rng.uniform(0.02, 1.0), rng.normal(0, 3e-5)
        t_dev = k * (1 + drift) + offset + rng.normal(0, 1e-4, n)
        late = rng.integers(n)
        t_dev[late] += rng.uniform(0.01, 0.02)
        fit = clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0, 1, 1e-3)
        assert abs(fit.offset_s - offset) < 1e-3
        assert fit.n_dropped == 1 and fit.n_pulses == n - 1 and fit.dropped_ms > 5.0
        assert fit.residual_ms < 1.0


def test_pulse_fit_with_one_pulse_or_an_undecidable_pair():
    fit = clocks.fit_pulses(np.array([2.5]), np.array([2]), 0.0, 1.0, 5.0, 1, 1e-3)
    assert fit.offset_s == pytest.approx(0.5) and fit.drift == 0.0 and fit.n_pulses == 1
    with pytest.raises(clocks.ClockError, match="need 2"):
        clocks.fit_pulses(np.array([2.5]), np.array([2]), 0.0, 1.0, 5.0, 2, 1e-3)
    # two pulses 15 ms off any plausible common line: which one is late? A stamp is never
    # early, so the earlier-implied offset is the clock's; without that rule it is undecidable
    t_dev, k = np.array([0.3, 1.315]), np.array([0, 1])
    fit = clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0, 1, 1e-3, late_only=True)
    assert fit.offset_s == pytest.approx(0.3) and fit.n_dropped == 1
    assert fit.dropped_ms == pytest.approx(15.0)
    with pytest.raises(clocks.ClockError, match="late pulse cannot be told"):
        clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0, 1, 1e-3, late_only=False)


def test_a_lone_pulse_is_refused_with_min_stamps():
    # one stamp, 15 ms late: it agrees with itself, so the fit is 15 ms off and says nothing
    fit = clocks.fit_pulses(np.array([2.515]), np.array([2]), 0.0, 1.0, 5.0, 1, 1e-3)
    assert fit.offset_s == pytest.approx(0.515) and fit.residual_ms == 0.0
    with pytest.raises(clocks.ClockError, match="need 2 stamped"):
        clocks.fit_pulses(np.array([2.515]), np.array([2]), 0.0, 1.0, 5.0, 1, 1e-3, True, 2)
    # two stamps, one late: the late one shows, the clock rests on the good one
    fit = clocks.fit_pulses(
        np.array([1.5, 2.515]), np.arange(1, 3), 0.0, 1.0, 5.0, 1, 1e-3, True, 2
    )
    assert fit.offset_s == pytest.approx(0.5) and fit.n_pulses == 1 and fit.n_dropped == 1


def test_two_late_pulses_that_agree_do_not_outvote_a_good_one():
    k = np.arange(3)
    t_dev = k + 0.5 + np.array([0.0, 0.014, 0.015])
    fit = clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0, 1, 1e-3, late_only=True)
    assert fit.offset_s == pytest.approx(0.5) and fit.n_pulses == 1
    bad = clocks.fit_pulses(t_dev, k, 0.0, 1.0, 5.0, 1, 1e-3, late_only=False)
    assert bad.n_pulses == 2  # the majority, wrong by 14 ms


def test_xcorr_peak_on_the_search_bound_is_an_error():
    t = np.arange(0, 3, 0.01)
    y = np.exp(-((t - 1.3) ** 2) / 0.05)
    with pytest.raises(clocks.ClockError, match="search bound"):
        clocks.xcorr_lag(t, y, t + 0.8, y, 500.0, 0.5)
    with pytest.raises(clocks.ClockError, match="non-finite"):
        clocks.xcorr_lag(t, np.where(t > 2, np.nan, y), t, y, 500.0, 0.5)
    assert clocks.xcorr_lag(t, y, t + 0.8, y, 500.0, 1.5)[0] == pytest.approx(0.8, abs=2e-3)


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
        est, T_est, rms, shape = fit_reach(t, noisy, t0 + rng.uniform(-0.08, 0.08), T)
        assert shape == (3.0, 3.0)
        errors.append(est - t0)
        assert rms == pytest.approx(0.003, rel=0.3)
        assert abs(est + T_est - (t0 + T)) < 0.03
    assert np.max(np.abs(errors)) < 0.025


def test_fit_reach_with_a_beta_bell_recovers_a_skewed_reach():
    from preprocessing.segmentation import fit_reach, reach_progress

    rng = np.random.default_rng(5)
    t0, T = 1.0, 1.2
    t = np.arange(0.4, t0 + T + 0.2, 0.01)
    p0, pf = np.array([0.0, 0.0, 0.03]), np.array([0.05, 0.32, 0.08])
    clean = p0 + np.outer(reach_progress((t - t0) / T, (3.0, 4.5)), pf - p0)  # peaks at 0.36
    noisy = clean + rng.normal(0, 0.001, clean.shape)
    est, T_est, rms, shape = fit_reach(t, noisy, t0 + 0.03, T, start_shapes=(3.0,))
    assert shape[0] == 3.0 and shape[1] == pytest.approx(4.5, rel=0.1)
    assert est == pytest.approx(t0, abs=0.01) and T_est == pytest.approx(T, rel=0.03)
    assert rms == pytest.approx(0.001, rel=0.15)
    # the minimum-jerk family fits the skewed reach about as well (its via-point takes up the
    # skew), but trades the onset for it
    est_mj, _, rms_mj, _ = fit_reach(t, noisy, t0 + 0.03, T)
    assert rms_mj >= rms and abs(est_mj - t0) > 2 * abs(est - t0) + 0.002


# --- transitions: where a movement comes to rest ---------------------------------------------


@pytest.mark.parametrize("order", [1, 3])
def test_transition_fit_finds_the_end_of_a_smooth_or_a_stopped_approach(order):
    from analysis.transitions import fit_transition

    rng = np.random.default_rng(order)
    t = np.arange(0.0, 1.6, 0.04)
    t_end = 1.213
    tau = np.clip(t_end - t, 0, None)
    shape = tau**3 * (10 - 15 * tau + 6 * tau**2) if order == 3 else 0.05 * tau + 0.2 * tau**2
    x = np.outer(shape, [0.3, 1.0, 0.2]) + rng.normal(0, 2e-4, (t.size, 3))
    fit = fit_transition(t, x, "end", (0.3, t[-1]), (1, 2, 3), 3, 0.0)
    assert fit.order == order and not fit.on_bound
    assert fit.t == pytest.approx(t_end, abs=0.01)
    if order == 1:  # the minimum-jerk-like model, forced on a stopped approach, ends late
        late = fit_transition(t, x, "end", (0.3, t[-1]), (3,))
        assert late.t > t_end + 0.02


def test_transition_fit_says_when_the_data_hold_no_end():
    from analysis.transitions import fit_transition

    t = np.arange(0.0, 1.0, 0.04)
    x = np.outer(np.clip(1.3 - t, 0, None) ** 3, [1.0, 0.5, 0.0])  # ends at 1.3 s, after the data
    fit = fit_transition(t, x, "end", (0.1, t[-1] + 0.02), (3,))
    assert fit.on_bound and fit.t == pytest.approx(t[-1] + 0.02, abs=1e-3)
