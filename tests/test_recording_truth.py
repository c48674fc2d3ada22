"""Recordings read back from MCAP agree with the ground truth stored in their own metadata.

Rates, units, clocks and latent times are checked on the file's data, not the generator's arrays.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _params import config

from recording import vocabulary as fmt
from recording.reader import read_recording
from sim.human import CohortConfig
from stages.record import record_cohort

ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def recordings(tmp_path_factory):
    cohort = config("record", CohortConfig, n_subjects=2, n_trials=2, seed=11)
    out = tmp_path_factory.mktemp("raw")
    return [read_recording(p) for p in record_cohort(cohort, out)]


def _master(t_dev_s, clock):
    return (np.asarray(t_dev_s) - clock["offset_s"]) / (1.0 + clock["drift"])


def test_every_topic_present_and_rates(recordings):
    for rec in recordings:
        for topic, spec in fmt.TOPICS.items():
            assert topic in rec.frames, topic
            if spec.rate_hz is None:
                continue
            f = rec.frames[topic]
            t = f["log_time_ns"].to_numpy() * 1e-9
            seq = f["seq"].to_numpy()
            period = (t[-1] - t[0]) / (seq[-1] - seq[0])
            assert period == pytest.approx(1.0 / spec.rate_hz, rel=1e-3), topic
            assert (np.diff(seq) >= 1).all()


def test_units_and_ranges(recordings):
    for rec in recordings:
        st = rec.frames["/stereo/points"]
        hand = st[["hand_x", "hand_y", "hand_z"]].to_numpy()
        assert np.nanpercentile(np.abs(hand), 99) < 1.0  # metres, not millimetres
        angles = rec.frames["/imu/joints"][list(fmt.IMU_JOINTS)].to_numpy()
        assert np.abs(np.median(angles, axis=0)).max() < np.pi  # radians
        counts = rec.frames["/glove"][list(fmt.GLOVE_SENSORS)].to_numpy()
        assert counts.min() >= 0 and counts.max() <= fmt.GLOVE_MAX_COUNT
        g = rec.frames["/gaze"]
        w, h = rec.camera_intrinsics["width"], rec.camera_intrinsics["height"]
        assert g["target_u"].between(0, w).all() and g["target_v"].between(0, h).all()
        assert g["obstacle_u"].isna().all() == (rec.metadata["condition"] == "free")


def test_stored_clocks_are_what_sync_pulses_show(recordings):
    for rec in recordings:
        sync = rec.frames["/sync"]
        t0 = float(rec.metadata["sync_t0_master_s"])
        period = float(rec.metadata["sync_period_s"])
        for device, clock in rec.truth["clocks"].items():
            s = sync[sync["device"] == device]
            master = t0 + period * s["pulse"].to_numpy()
            slope, intercept = np.polyfit(master, s["log_time_ns"].to_numpy() * 1e-9, 1)
            assert intercept == pytest.approx(clock["offset_s"], abs=1e-3), device
            assert slope - 1.0 == pytest.approx(clock["drift"], abs=5e-4), device


def test_events_on_master_clock(recordings):
    for rec in recordings:
        ev = rec.frames["/events"]
        times = dict(zip(ev["event"], ev["log_time_ns"] * 1e-9, strict=True))
        assert times["start_cue"] == pytest.approx(rec.truth["t_start_cue"], abs=1e-6)
        assert times["grasped"] == pytest.approx(rec.truth["t_grasp"], abs=1e-6)
        assert rec.truth["t_start_cue"] < rec.truth["t_onset"] < rec.truth["t_grasp"]


def test_gaze_landing_time_is_where_error_falls_under_radius(recordings):
    for rec in recordings:
        g = rec.frames["/gaze"]
        clock = rec.truth["clocks"]["gaze"]
        t = _master(g["log_time_ns"].to_numpy() * 1e-9, clock)
        err = np.hypot(g["gaze_u"] - g["target_u"], g["gaze_v"] - g["target_v"]).to_numpy()
        # noise-free signal from truth: exactly the stored landing time, to one sample
        sig = rec.truth["signals"]["/gaze"]
        ts = np.asarray(sig["t_master"])
        clean = np.asarray(sig["gaze_px"])
        target = np.asarray(rec.truth["objects"]["target_px"])
        clean_err = np.linalg.norm(clean - target, axis=1)
        radius = rec.truth["fixation_radius_px"]
        after = ts > rec.truth["t_onset"]
        first_clean = ts[after][np.argmax(clean_err[after] < radius)]
        assert first_clean - rec.truth["t_gaze_target"] == pytest.approx(0.02, abs=0.021)
        # the noisy recorded gaze lands within a couple of samples of it
        after = t > rec.truth["t_onset"]
        under = (err < radius) & after
        first_noisy = t[np.argmax(under)]
        assert abs(first_noisy - rec.truth["t_gaze_target"]) < 0.1


def test_drops_and_duplicates_match_truth(recordings):
    for rec in recordings:
        for topic in ("/gaze", "/imu/joints", "/glove", "/stereo/points"):
            seq = rec.frames[topic]["seq"].to_numpy()
            missing = sorted(set(range(seq.min(), seq.max() + 1)) - set(seq.tolist()))
            expected = set(rec.truth["dropped"][topic]) | set(rec.truth["blinked"].get(topic, []))
            expected = sorted(s for s in expected if seq.min() <= s <= seq.max())
            assert missing == expected, topic
            assert len(np.unique(seq)) == len(seq)  # duplicates were dropped on ingest
            n_dup = len(rec.truth["duplicated"][topic])
            noted = [n for n in rec.notes if n.startswith(topic + ":")]
            assert (n_dup > 0) == bool(noted), topic


def test_stereo_hand_matches_truth_signal_up_to_noise(recordings):
    for rec in recordings:
        st = rec.frames["/stereo/points"]
        sig = rec.truth["signals"]["/stereo/points"]
        clean = np.asarray(sig["hand"])[st["seq"].to_numpy()]
        err = st[["hand_x", "hand_y", "hand_z"]].to_numpy() - clean
        spikes = {s for s, _ in rec.truth["spikes"]["/stereo/points"]}
        ok = ~np.isin(st["seq"].to_numpy(), list(spikes))
        assert np.sqrt(np.mean(err[ok] ** 2)) < 0.01  # a few mm of white noise
        if spikes:
            assert np.abs(err[~ok]).max() > 3 * np.std(err[ok])
