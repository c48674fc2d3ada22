"""Tests of the synthetic human rig (sim.human): streams, clocks, truth against signals."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from _params import config

from pipeline.config import ConfigError
from recording import vocabulary as rf
from sim.human import CohortConfig, SyntheticTrial, generate_trial, trial_specs
from sim.human.arm_ik import forward_kinematics
from sim.human.hand import invert_glove

DEVICE_TOPIC = {
    "gaze": "/gaze",
    "imu": "/imu/joints",
    "glove": "/glove",
    "stereo": "/stereo/points",
}


@pytest.fixture(scope="module")
def cfg() -> CohortConfig:
    return config("record", CohortConfig)


@pytest.fixture(scope="module")
def cohort(cfg) -> list[tuple]:
    return [(s, generate_trial(cfg, s)) for s in trial_specs(cfg)]


def _first(cohort, condition: str) -> SyntheticTrial:
    return next(t for s, t in cohort if s.condition == condition)


def _unique(stream: dict) -> dict:
    """Stream without the repeated (duplicate) messages."""
    keep = np.concatenate([[True], np.diff(stream["seq"]) != 0])
    return {k: v[keep] for k, v in stream.items()}


# ------------------------------------------------------------------------------ format, config


def test_device_rates_agree_with_the_recording_format(cfg):
    for dev, topic in DEVICE_TOPIC.items():
        assert rf.TOPICS[topic].device == dev
        assert rf.TOPICS[topic].rate_hz == getattr(cfg.rates, dev)


def test_config_overrides_and_errors():
    cfg = config("record", CohortConfig, n_subjects=2, **{"gaze.fixation_radius_px": 30})
    assert cfg.n_subjects == 2 and cfg.gaze.fixation_radius_px == 30.0
    with pytest.raises(ConfigError, match=r"record\.gaze\.fixation_radius_px: must be > 0"):
        config("record", CohortConfig, **{"gaze.fixation_radius_px": -1})
    with pytest.raises(ConfigError, match=r"record\.gaze\.radius: unknown key; known: \["):
        config("record", CohortConfig, **{"gaze.radius": 3})
    with pytest.raises(ConfigError, match=r"record\.arm\.posture\.start: must have 10 entries"):
        config("record", CohortConfig, **{"arm.posture.start": [0.0] * 9})
    with pytest.raises(ConfigError, match=r"record\.seed: must be an integer"):
        config("record", CohortConfig, seed="x")
    with pytest.raises(ConfigError, match=r"record\.conditions\[1\]: must be one of"):
        config("record", CohortConfig, conditions=["free", "cluttered"])
    with pytest.raises(ConfigError, match=r"record\.handedness: must be one of \['right'\]"):
        config("record", CohortConfig, handedness="left")


def test_trial_specs_order_and_seeds(cfg):
    specs = trial_specs(cfg)
    assert len(specs) == 3 * 8 * 2
    assert [(s.subject_index, s.trial, s.condition) for s in specs[:3]] == [
        (0, 1, "free"),
        (0, 1, "obstacle"),
        (0, 2, "free"),
    ]
    assert len({s.seed for s in specs}) == len(specs)
    for subj in range(3):
        order = sorted(s.session_order for s in specs if s.subject_index == subj)
        assert order == list(range(16))
    orders = [[s.session_order for s in specs if s.subject_index == k] for k in range(3)]
    assert orders[0] != orders[1]  # randomised per subject
    assert trial_specs(cfg) == specs


# ------------------------------------------------------------------------------------ streams


def test_stream_fields_and_metadata(cohort):
    for cond in ("free", "obstacle"):
        tr = _first(cohort, cond)
        assert tr.metadata["condition"] == cond and tr.metadata["handedness"] == "right"
        assert tr.metadata["subject"] == "S01" and tr.metadata["trial"] == 1
        st = tr.streams
        assert ("obstacle_px" in st["/gaze"]) == (cond == "obstacle")
        assert ("obstacle" in st["/stereo/points"]) == (cond == "obstacle")
        assert st["/imu/joints"]["angles"].shape[1] == 10
        assert st["/glove"]["counts"].dtype == np.int64 and st["/glove"]["counts"].shape[1] == 14
        for topic in DEVICE_TOPIC.values():
            s = st[topic]
            assert s["log_time_ns"].dtype == np.int64 and s["seq"].dtype == np.int64
            assert np.all(np.diff(s["log_time_ns"]) >= 0)
            assert np.all(np.diff(s["seq"]) >= 0)
        assert list(st["/events"]["event"]) == ["start_cue", "grasped"]
        intr = tr.camera_intrinsics
        for name in ("target_px",):
            uv = st["/gaze"][name]
            assert np.all((uv[:, 0] > 0) & (uv[:, 0] < intr["width"]))
            assert np.all((uv[:, 1] > 0) & (uv[:, 1] < intr["height"]))
        text = json.dumps(tr.truth)  # JSON-ready
        assert len(text) < 80_000
        json.dumps(tr.metadata), json.dumps(tr.glove_calibration), json.dumps(intr)


def test_rates_on_device_clock(cohort, cfg):
    for _, tr in cohort[:6]:
        for dev, topic in DEVICE_TOPIC.items():
            s = _unique(tr.streams[topic])
            dt = np.diff(s["log_time_ns"]) / np.diff(s["seq"]) * 1e-9
            nominal = 1.0 / getattr(cfg.rates, dev)
            period = np.polyfit(s["seq"], s["log_time_ns"] * 1e-9, 1)[0]
            assert period == pytest.approx(nominal, rel=5e-4)
            assert np.all(np.abs(dt - nominal) < 0.2 * nominal)


def test_sync_pulses_show_the_clock_offsets(cohort, cfg):
    for _, tr in cohort[:8]:
        sync = tr.streams["/sync"]
        t_pulse = cfg.clocks.master_t0_s + cfg.clocks.sync.period_s * sync["pulse"]
        n_pulses = int(sync["pulse"].max()) + 1
        assert len(sync["pulse"]) == 4 * n_pulses
        assert t_pulse.min() < tr.truth["t_start_cue"] and t_pulse.max() > tr.truth["t_grasp"]
        for dev in rf.DEVICES:
            m = sync["device"] == dev
            assert m.sum() == n_pulses
            slope, intercept = np.polyfit(t_pulse[m], sync["log_time_ns"][m] * 1e-9, 1)
            truth = tr.truth["clocks"][dev]
            assert intercept == pytest.approx(truth["offset_s"], abs=5e-4)
            assert slope - 1.0 == pytest.approx(truth["drift"], abs=2e-4)
            assert 0.0 < truth["offset_s"] < 0.5 and abs(truth["drift"]) < 2e-4


def test_clock_mapping_of_samples(cohort):
    """Device log times are the truth master times mapped through the stored clock."""
    for _, tr in cohort[:4]:
        for dev, topic in DEVICE_TOPIC.items():
            s = _unique(tr.streams[topic])
            tm = np.asarray(tr.truth["signals"][topic]["t_master"])[s["seq"]]
            c = tr.truth["clocks"][dev]
            np.testing.assert_allclose(
                s["log_time_ns"] * 1e-9, tm * (1 + c["drift"]) + c["offset_s"], atol=2e-6
            )


def test_time_line(cohort):
    for _, tr in cohort:
        t = tr.truth
        assert t["t_record_start"] + 0.5 <= t["t_start_cue"] <= t["t_record_start"] + 1.0
        assert 0.2 <= t["t_onset"] - t["t_start_cue"] <= 0.4
        assert t["t_arm_at_target"] == pytest.approx(t["t_onset"] + t["movement_time"])
        assert t["t_arm_at_target"] < t["t_grasp"] < t["t_arm_at_target"] + 0.2
        assert t["t_record_end"] >= t["t_grasp"] + 0.5
        ev = tr.streams["/events"]["log_time_ns"] * 1e-9
        assert ev == pytest.approx([t["t_start_cue"], t["t_grasp"]], abs=1e-9)
        # the hand is quasi-stationary before onset and at the target after arrival
        sig = tr.truth["signals"]["/stereo/points"]
        tm, hand = np.asarray(sig["t_master"]), np.asarray(sig["hand"])
        pre, post = tm < t["t_onset"], tm > t["t_arm_at_target"]
        assert np.ptp(hand[pre], axis=0).max() < 1e-9
        np.testing.assert_allclose(
            hand[post], np.tile(t["objects"]["target"], (post.sum(), 1)), atol=2e-6
        )


# --------------------------------------------------------------------------------------- gaze


def _gaze_error(tr, key: str) -> tuple[np.ndarray, np.ndarray]:
    sig = tr.truth["signals"]["/gaze"]
    p = np.asarray(tr.truth["objects"][key])
    return np.asarray(sig["t_master"]), np.linalg.norm(np.asarray(sig["gaze_px"]) - p, axis=1)


def test_gaze_landing_time_is_first_fixation_radius_crossing(cohort):
    for _, tr in cohort:
        R = tr.truth["fixation_radius_px"]
        pairs = [("target_px", "t_gaze_target")]
        if "t_gaze_obstacle" in tr.truth:
            pairs.append(("obstacle_px", "t_gaze_obstacle"))
        for obj, tkey in pairs:
            t, err = _gaze_error(tr, obj)
            first = int(np.argmax(err < R))
            assert err[first] < R and np.all(err[:first] >= R)
            assert first == int(np.searchsorted(t, tr.truth[tkey] - 1e-6))
        # the gaze starts on the hand
        t, err = _gaze_error(tr, "hand_start_px")
        assert err[0] < 1e-6


def test_noisy_gaze_lands_close_to_truth(cohort):
    for _, tr in cohort:
        g = _unique(tr.streams["/gaze"])
        spiky = {s for s, ch in tr.truth["spikes"]["/gaze"] if ch < 2}
        ok = np.array([s not in spiky for s in g["seq"]])
        t = np.asarray(tr.truth["signals"]["/gaze"]["t_master"])[g["seq"][ok]]
        err = np.linalg.norm(g["gaze_px"][ok] - tr.truth["objects"]["target_px"], axis=1)
        t_noisy = t[np.argmax(err < tr.truth["fixation_radius_px"])]
        assert abs(t_noisy - tr.truth["t_gaze_target"]) <= 0.081  # within two 25 Hz samples


def test_lag_definitions(cohort):
    for _, tr in cohort:
        t = tr.truth
        lag = (t["t_gaze_target"] - t["t_onset"]) / (t["t_arm_at_target"] - t["t_onset"])
        assert t["gaze_lag_target"] == pytest.approx(lag)
        if "t_gaze_obstacle" in t:
            lag_o = (t["t_gaze_obstacle"] - t["t_onset"]) / (t["t_closest_obstacle"] - t["t_onset"])
            assert t["gaze_lag_obstacle"] == pytest.approx(lag_o)
            assert t["t_gaze_obstacle"] < t["t_gaze_target"]


def _lags(cfg, n_seeds: int):
    rows = []
    for seed in range(n_seeds):
        c = dataclasses.replace(cfg, seed=seed)
        for s in trial_specs(c):
            t = generate_trial(c, s).truth
            rows.append(
                (
                    s.subject_index,
                    s.condition,
                    t["gaze_lag_target"],
                    t.get("gaze_lag_obstacle", np.nan),
                    t["movement_time"],
                    t.get("d_safety", np.nan),
                    t.get("d_safety_intended", np.nan),
                )
            )
    return rows


@pytest.fixture(scope="module")
def many(cfg):
    return _lags(cfg, 6)


def test_lags_per_subject_and_condition_near_configured(many, cfg):
    sub = np.array([r[0] for r in many])
    cond = np.array([r[1] for r in many])
    lag = np.array([r[2] for r in many])
    lag_o = np.array([r[3] for r in many])
    for k, m in enumerate(cfg.gaze.subject_lag_means):
        for c, sd in (("free", cfg.gaze.lag_sd_free), ("obstacle", cfg.gaze.lag_sd_obstacle)):
            x = lag[(sub == k) & (cond == c)]
            assert x.mean() == pytest.approx(m, abs=3.5 * sd / np.sqrt(len(x)) + 0.01)
    free, obst = lag[cond == "free"], lag[cond == "obstacle"]
    assert free.mean() == pytest.approx(0.4669, abs=0.04)
    assert obst.mean() == pytest.approx(0.4445, abs=0.04)
    assert 0.10 < free.std(ddof=1) < 0.19 and 0.06 < obst.std(ddof=1) < 0.14
    lo = lag_o[cond == "obstacle"]
    assert lo.mean() == pytest.approx(0.4833, abs=0.04)
    assert 0.09 < lo.std(ddof=1) < 0.19
    # subject effect: subject means ordered as configured
    means = [lag[sub == k].mean() for k in range(3)]
    assert means[0] < means[1] < means[2]


def test_obstacle_lag_effect_is_configurable(cfg):
    c = config("record", CohortConfig, **{"gaze.obstacle_lag_effect": -0.1})
    rows = _lags(c, 2)
    lag = np.array([r[2] for r in rows])
    cond = np.array([r[1] for r in rows])
    diff = lag[cond == "obstacle"].mean() - lag[cond == "free"].mean()
    assert diff == pytest.approx(-0.1, abs=0.045)


def test_duration_cv(many, cfg):
    cond = np.array([r[1] for r in many])
    T = np.array([r[4] for r in many])
    for c, mt in cfg.timing.movement_time.items():
        x = T[cond == c]
        assert x.mean() == pytest.approx(mt.mean_s, rel=0.04)
        assert x.std(ddof=1) / x.mean() == pytest.approx(mt.cv, abs=0.03)


# ----------------------------------------------------------------------------- hand path, arm


def test_realised_safety_distance(cohort, many):
    for s, tr in cohort:
        if s.condition != "obstacle":
            continue
        t = tr.truth
        hand = np.asarray(t["signals"]["/stereo/points"]["hand"])
        d = np.linalg.norm(hand - t["objects"]["obstacle"], axis=1)
        assert d.min() >= t["d_safety"] - 2e-6
        assert d.min() == pytest.approx(t["d_safety"], abs=5e-4)
        assert t["d_safety"] == pytest.approx(t["d_safety_intended"], abs=1e-4)
        tm = np.asarray(t["signals"]["/stereo/points"]["t_master"])
        assert abs(tm[np.argmin(d)] - t["t_closest_obstacle"]) < 0.011
    ds = np.array([r[5] for r in many if r[1] == "obstacle"])
    assert ds.mean() == pytest.approx(0.142, abs=0.004)
    assert ds.std(ddof=1) == pytest.approx(0.01, abs=0.004)


def test_hand_path_is_minimum_jerk_like(cohort):
    for s, tr in cohort[:8]:
        sig = tr.truth["signals"]["/stereo/points"]
        tm, hand = np.asarray(sig["t_master"]), np.asarray(sig["hand"])
        speed = np.linalg.norm(np.gradient(hand, tm, axis=0), axis=1)
        t = tr.truth
        phase = (tm[np.argmax(speed)] - t["t_onset"]) / t["movement_time"]
        if s.condition == "free":
            assert phase == pytest.approx(0.5, abs=0.03)  # bell-shaped, symmetric
            # the peak speed of a minimum-jerk reach is 1.875 * distance / T
            dist = np.linalg.norm(np.subtract(t["objects"]["target"], t["objects"]["hand_start"]))
            assert speed.max() == pytest.approx(1.875 * dist / t["movement_time"], rel=0.02)
        assert speed.max() < 1.5


def test_forward_kinematics_of_angles_reproduce_hand_path(cohort, cfg):
    for _, tr in cohort:
        imu = tr.truth["signals"]["/imu/joints"]
        st = tr.truth["signals"]["/stereo/points"]
        h, _ = forward_kinematics(np.asarray(imu["angles"]), cfg.arm)
        ref = np.stack(
            [
                np.interp(imu["t_master"], st["t_master"], np.asarray(st["hand"])[:, k])
                for k in range(3)
            ],
            axis=1,
        )
        assert np.abs(h - ref).max() < 1e-3


def test_obstacle_trials_use_more_trunk_and_shoulder(cohort):
    amp = {"free": [], "obstacle": []}
    for s, tr in cohort:
        a = np.asarray(tr.truth["signals"]["/imu/joints"]["angles"])
        amp[s.condition].append(np.ptp(a, axis=0))
    free, obst = np.mean(amp["free"], axis=0), np.mean(amp["obstacle"], axis=0)
    for j in ("trunk_pitch", "trunk_yaw", "shoulder_abduction", "shoulder_flexion"):
        k = rf.IMU_JOINTS.index(j)
        assert obst[k] > 1.03 * free[k], j
    assert np.all(np.abs(np.concatenate(amp["obstacle"] + amp["free"])) < 2.0)  # plausible


# --------------------------------------------------------------------------------------- hand


def test_aperture_peaks_late_and_closes_at_grasp(cohort, cfg):
    for _, tr in cohort:
        t = tr.truth
        sig = t["signals"]["/glove"]
        tm, ap = np.asarray(sig["t_master"]), np.asarray(sig["aperture"])
        frac = (tm[np.argmax(ap)] - t["t_onset"]) / t["movement_time"]
        assert 0.55 <= frac <= 0.85
        assert 0.6 <= t["aperture_peak_fraction"] <= 0.8
        after = tm >= t["t_grasp"]
        q = np.asarray(sig["hand_dof"])
        np.testing.assert_allclose(q[after], np.tile(cfg.hand.grasp, (after.sum(), 1)), atol=1e-6)
        assert abs(ap[tm < t["t_onset"]]).max() < 1e-9  # at rest before onset
        assert ap.max() > 0.8


def test_glove_counts_in_range_and_invertible(cohort, cfg):
    for _, tr in cohort[:12]:
        g = _unique(tr.streams["/glove"])
        assert g["counts"].min() >= 0 and g["counts"].max() <= 4095
        off = np.asarray(tr.glove_calibration["offset"])
        gain = np.asarray(tr.glove_calibration["gain"])
        assert off.shape == (14,) and gain.shape == (14, 9)
        assert np.linalg.matrix_rank(gain) == 9
        spiky = {s for s, _ in tr.truth["spikes"]["/glove"]}
        ok = np.array([s not in spiky for s in g["seq"]])
        q_hat = invert_glove(g["counts"][ok], off, gain)
        q = np.asarray(tr.truth["signals"]["/glove"]["hand_dof"])[g["seq"][ok]]
        assert np.sqrt(np.mean((q_hat - q) ** 2)) < 0.01
    # per-subject calibration: same within a subject, different between subjects
    cal = {}
    for s, tr in cohort:
        cal.setdefault(s.subject_index, []).append(tr.glove_calibration["gain"])
    assert all(c == v[0] for v in cal.values() for c in v)
    assert cal[0][0] != cal[1][0]


# ------------------------------------------------------------------------------------ sensors


_NOISE = {
    "/gaze": ("gaze_px", "gaze_px"),
    "/imu/joints": ("angles", "imu_rad"),
    "/stereo/points": ("hand", "stereo_hand_m"),
}


def test_spikes_drops_and_duplicates_are_where_truth_says(cohort, cfg):
    totals = {"spikes": 0, "samples": 0, "dropped": 0, "dup": 0, "n": 0}
    spike_z: list[float] = []
    for _, tr in cohort:
        for topic in DEVICE_TOPIC.values():
            s = tr.streams[topic]
            n_all = len(tr.truth["signals"][topic]["t_master"])
            dropped = set(tr.truth["dropped"][topic])
            dup = tr.truth["duplicated"][topic]
            blinked = set(tr.truth["blinked"].get(topic, []))
            u = _unique(s)
            assert set(u["seq"].tolist()) == set(range(n_all)) - dropped - blinked
            assert len(u["seq"]) == len(set(u["seq"].tolist()))
            counts = np.bincount(s["seq"], minlength=n_all)
            assert sorted(np.flatnonzero(counts == 2).tolist()) == sorted(dup)
            for d in dup:  # a duplicate repeats time and payload exactly, right after
                i = np.flatnonzero(s["seq"] == d)
                assert i[1] == i[0] + 1
                for v in s.values():
                    np.testing.assert_array_equal(v[i[0]], v[i[1]])
            totals["dropped"] += len(dropped)
            totals["dup"] += len(dup)
            totals["n"] += n_all
        for topic, (fname, sd_name) in _NOISE.items():
            u = _unique(tr.streams[topic])
            clean = np.asarray(tr.truth["signals"][topic][fname])[u["seq"]]
            z = np.abs(u[fname] - clean) / getattr(cfg.sensors, sd_name)
            mask = np.zeros_like(z, bool)
            row = {q: i for i, q in enumerate(u["seq"].tolist())}
            for q, ch in tr.truth["spikes"][topic]:
                if ch < z.shape[1]:
                    mask[row[q], ch] = True
            # spikes are 6-12 sd on top of the noise; elsewhere the noise stays under 5.5 sd
            assert np.all(z[mask] > 2.0) and np.all(z[~mask] < 5.5)
            spike_z.extend(z[mask].tolist())
            totals["spikes"] += int(mask.sum())
            totals["samples"] += z.size
    assert 0.002 < totals["spikes"] / totals["samples"] < 0.01
    assert 7.5 < np.mean(spike_z) < 10.5
    assert 0.004 < totals["dropped"] / totals["n"] < 0.02
    assert 0.001 < totals["dup"] / totals["n"] < 0.01


def test_blinks_are_short_gaps(cohort):
    n_blinks = 0
    for _, tr in cohort:
        g = tr.streams["/gaze"]
        tm = np.asarray(tr.truth["signals"]["/gaze"]["t_master"])[g["seq"]]
        assert len(tr.truth["blinks"]) <= 3
        for a, b in tr.truth["blinks"]:
            assert 0.1 <= b - a <= 0.3
            assert not np.any((tm >= a) & (tm <= b))
            assert b < tr.truth["saccades"][0]["t_start"] or a > tr.truth["t_gaze_target"]
            n_blinks += 1
    assert n_blinks > 10


def test_stereo_noise_allows_smoothing(cohort, cfg):
    tr = _first(cohort, "free")
    u = _unique(tr.streams["/stereo/points"])
    clean = np.asarray(tr.truth["signals"]["/stereo/points"]["hand"])[u["seq"]]
    rmse = np.sqrt(np.mean((u["hand"] - clean) ** 2))
    assert 0.002 < rmse < 0.006  # a few mm


# -------------------------------------------------------------------------------- determinism


def _assert_same(a: SyntheticTrial, b: SyntheticTrial) -> None:
    assert json.dumps(a.truth) == json.dumps(b.truth)
    assert a.metadata == b.metadata and a.glove_calibration == b.glove_calibration
    assert a.streams.keys() == b.streams.keys()
    for topic in a.streams:
        for k in a.streams[topic]:
            np.testing.assert_array_equal(a.streams[topic][k], b.streams[topic][k])


def test_determinism_and_independence(cfg, cohort):
    specs = trial_specs(cfg)
    for spec in (specs[5], specs[30]):
        _assert_same(generate_trial(cfg, spec), generate_trial(cfg, spec))
        _assert_same(generate_trial(cfg, spec), dict(cohort)[spec])  # order-independent


def test_different_seeds_differ(cfg):
    a = generate_trial(cfg, trial_specs(cfg)[1])
    c2 = dataclasses.replace(cfg, seed=cfg.seed + 1)
    b = generate_trial(c2, trial_specs(c2)[1])
    assert a.truth["t_onset"] != b.truth["t_onset"]
    assert not np.array_equal(
        a.streams["/stereo/points"]["hand"][:50], b.streams["/stereo/points"]["hand"][:50]
    )
    other = generate_trial(cfg, trial_specs(cfg)[3])
    assert a.truth["movement_time"] != other.truth["movement_time"]


# ------------------------------------------------------------- options: profiles and faults


def _overrides(**kw):
    return config("record", CohortConfig, n_subjects=1, n_trials=2, **kw)


@pytest.mark.parametrize("profile", ["beta", "lognormal"])
def test_speed_profiles_peak_early_and_reach_the_target_at_T(profile):
    from sim.human.reach import profile_inverse, profile_progress

    cfg = _overrides(**{"reach.profile": profile})
    u = np.linspace(0, 1, 2001)
    p = profile_progress(u, cfg.reach)
    assert p[0] == 0.0 and p[-1] == pytest.approx(1.0) and np.all(np.diff(p) >= 0)
    np.testing.assert_allclose(profile_inverse(p[1:-1], cfg.reach), u[1:-1], atol=1e-8)
    for s in trial_specs(cfg):
        tr = generate_trial(cfg, s)
        t = tr.truth
        sig = t["signals"]["/stereo/points"]
        tm, hand = np.asarray(sig["t_master"]), np.asarray(sig["hand"])
        speed = np.linalg.norm(np.gradient(hand, tm, axis=0), axis=1)
        u_peak = (tm[np.argmax(speed)] - t["t_onset"]) / t["movement_time"]
        assert 0.2 < u_peak < 0.42  # skewed: a long deceleration
        assert t["reach_profile"]["profile"] == profile
        after = tm >= t["t_arm_at_target"]
        np.testing.assert_allclose(hand[after], np.tile(t["objects"]["target"], (after.sum(), 1)))
        before = tm < t["t_onset"]
        np.testing.assert_allclose(
            hand[before], np.tile(t["objects"]["hand_start"], (before.sum(), 1))
        )
        if s.condition == "free":  # a straight reach covers the profile's fraction of its way
            x0, xf = np.asarray(t["objects"]["hand_start"]), np.asarray(t["objects"]["target"])
            frac = (hand - x0) @ (xf - x0) / np.sum((xf - x0) ** 2)
            np.testing.assert_allclose(
                frac, profile_progress((tm - t["t_onset"]) / t["movement_time"], cfg.reach),
                atol=2e-5,  # the truth signals are rounded to 1 um
            )  # fmt: skip
        else:  # the via-point path keeps its shape: closest approach at the safety distance
            d = np.linalg.norm(hand - t["objects"]["obstacle"], axis=1)
            assert d.min() == pytest.approx(t["d_safety"], abs=5e-4)
            assert abs(tm[np.argmin(d)] - t["t_closest_obstacle"]) < 0.011


def test_lognormal_reach_stops_against_the_target_at_a_few_percent_of_its_peak_speed():
    from sim.human.reach import profile_progress

    cfg = _overrides(**{"reach.profile": "lognormal"})
    u = np.linspace(0, 1, 100001)
    v = np.gradient(profile_progress(u, cfg.reach), u)
    assert 0.02 < v[-2] / v.max() < 0.08 and v[1] / v.max() < 0.01


def test_sync_faults_change_only_the_sync_stream(cfg):
    sync = cfg.clocks.sync
    faults = dataclasses.replace(
        sync.faults, late_fraction=0.3, missing_fraction=0.2, unsynced_fraction=0.2
    )
    faulty = dataclasses.replace(
        cfg,
        clocks=dataclasses.replace(cfg.clocks, sync=dataclasses.replace(sync, faults=faults)),
        timing=dataclasses.replace(cfg.timing, grasp_event_drop_fraction=1.0),
    )
    n_late = n_missing = 0
    for spec in trial_specs(cfg)[:8]:
        a, b = generate_trial(cfg, spec), generate_trial(faulty, spec)
        for topic in DEVICE_TOPIC.values():
            for k in a.streams[topic]:
                np.testing.assert_array_equal(a.streams[topic][k], b.streams[topic][k])
        assert list(b.streams["/events"]["event"]) == ["start_cue"]
        f = b.truth["faults"]
        assert f["grasp_event_lost"] and "faults" not in a.truth
        sa, sb = a.streams["/sync"], b.streams["/sync"]
        key, got = (
            {
                (int(p), str(d)): t
                for p, d, t in zip(s["pulse"], s["device"], s["log_time_ns"], strict=True)
            }
            for s in (sa, sb)
        )
        missing = {(k, d) for k, d in f["missing_pulses"]}
        assert set(key) - set(got) == missing
        late = {(k, d): s for k, d, s in f["late_pulses"] if (k, d) not in missing}
        for kd, t in got.items():
            assert (t - key[kd]) * 1e-9 == pytest.approx(late.get(kd, 0.0), abs=1e-9)
            if kd in late:
                assert 0.01 <= late[kd] <= 0.02
        n_late, n_missing = n_late + len(late), n_missing + len(missing)
    assert n_late > 5 and n_missing > 5


def test_obstacle_gaze_can_land_before_the_motion_onset():
    cfg = config(
        "record",
        CohortConfig,
        n_subjects=1,
        n_trials=6,
        **{
            "gaze.obstacle_fixation.lag_bounds": [-0.3, 0.9],
            "gaze.obstacle_fixation.lag_offset": -0.5,
        },
    )
    lags = [
        generate_trial(cfg, s).truth["gaze_lag_obstacle"]
        for s in trial_specs(cfg)
        if s.condition == "obstacle"
    ]
    assert min(lags) < 0 and min(lags) >= -0.3
