"""The chain (record -> preprocess -> analyze) on a cohort the estimators were not shaped on.

Reaches that are not minimum jerk (a beta bell with a linear start, or a sigma-lognormal cut
against the target), sync pulses that are late (10-20 ms), jittered (0.5 ms) or lost, devices
without pulses, clock offsets up to 1 s, lost ``grasped`` events and gazes on the obstacle before
the motion onset (``sim.human`` options, all off in ``params.yaml``). Kept small (3 subjects x
2 trials x 2 conditions per profile) so that it runs in well under a minute per profile.

What must hold: the kept trials' sync residual is within ``clocks.max_residual_ms``; every
rejection names its reason; the truth metrics of ``out/metrics/preprocess.json`` meet the
targets of ``test_preprocess_stage``; no lag is missing without a flag, and no arrival is the
grasp in disguise (the old silent fallback of a tail fit on its bound); the per-subject lag
error is within 2 pp and the onset within 40 ms (the lognormal's: from a fitted sigma-lognormal,
of the sd pooled per condition, at its 1e-4 distance quantile, the rig's onset).
"""

import numpy as np
import pytest
from _chain import record_and_analyze
from _params import config

from preprocessing.cohort import metrics
from sim.human import CohortConfig

pytestmark = pytest.mark.slow

PROFILES = ("beta", "lognormal")

FAULTS = {
    "n_subjects": 3,
    "n_trials": 2,
    "timing.grasp_event_drop_fraction": 0.25,
    "clocks.sync.faults.late_fraction": 0.15,
    "clocks.sync.faults.missing_fraction": 0.15,
    "clocks.sync.faults.unsynced_fraction": 0.03,
    "clocks.sync.jitter_s": 0.0005,
    "clocks.offset_range_s": [0.02, 1.0],
    "gaze.obstacle_fixation.lag_bounds": [-0.25, 0.9],
}


def faulty_cohort(profile: str, **more) -> CohortConfig:
    """The default cohort with the rig's faults on and the reach profile ``profile``."""
    return config("record", CohortConfig, **{**FAULTS, "reach.profile": profile, **more})


@pytest.fixture(scope="module", params=PROFILES)
def chain(request, tmp_path_factory):
    raw = tmp_path_factory.mktemp(f"faults_{request.param}")
    c = record_and_analyze(faulty_cohort(request.param), raw)
    return request.param, c.cfg, metrics(c.results), c.trials, c.res, c.lags, c


def test_the_faults_are_there(chain):
    _, _, m, trials, _, _, _ = chain
    flags = " ".join(trials["flags"])
    assert "sync pulses off the clock line" in flags  # late pulses found and left out
    assert "no grasped event" in flags
    assert m["n_kept"] >= 0.5 * m["n_trials"]


def test_no_kept_trial_has_a_sync_residual_over_the_limit(chain):
    _, cfg, m, trials, _, _, _ = chain
    kept = trials[~trials["rejected"]]
    assert (kept["sync_residual_ms"] <= cfg.clocks.max_residual_ms).all()
    assert m["sync_residual_ms_max_kept"] <= cfg.clocks.max_residual_ms
    rejected = trials[trials["rejected"]]
    assert (rejected["reason"].str.len() > 10).all()


def test_preprocess_truth_metrics_meet_their_targets(chain):
    _, _, m, _, _, _, _ = chain
    assert m["clock_offset_error_ms"] <= 2.0
    assert m["spike_recall"] >= 0.97
    assert m["spike_false_positive_rate"] <= 0.01
    assert m["hand_rmse_ratio"] >= 3.0
    assert m["grasp_error_ms"] <= 40.0


def test_no_fit_on_its_bound_goes_unflagged(chain):
    _, _, _, _, res, lags, _ = chain
    missing = ~np.isfinite(lags["lag_target"].to_numpy(float))
    assert (lags.loc[missing, "lag_flags"].str.len() > 0).all()
    # an arrival is never the grasp (the end of the clean trial) in disguise
    arrival = lags["t_arm_at_target"].to_numpy(float)
    assert not np.any(np.isclose(arrival, lags["duration_s"].to_numpy(float), atol=1e-6))
    assert sum(res["n_trials"]["lag_flagged"].values()) >= int(missing.sum())


def test_onset_error(chain):
    profile, _, m, trials, _, _, _ = chain
    kept = trials[~trials["rejected"]]
    # the subject's start shape, chosen over all their trials: linear in speed for beta (2, 3),
    # the sigma-lognormal (start shape inf) for the lognormal
    want = {"beta": 2.0, "lognormal": np.inf, "minimum_jerk": 3.0}[profile]
    assert (kept["onset_start_shape"] == want).all()
    assert m["onset_error_ms"] <= 40.0
    # the beta bells of start shape 3 put the lognormal's onset 25 ms late on average
    assert abs(m["onset_error_ms_mean"]) <= 12.0


def test_per_subject_lag_error(chain):
    """The arrival fitted by the preprocessing to the raw hand samples (``analysis.lag.
    arm_arrival_from: trials``), its end shape (smooth or a stop) chosen per subject, the
    onset of the subject's start shape, and the gaze's entry between the eye tracker's samples
    (``analysis.lag.gaze_from: tracker``; between the clean samples it came ~12 ms late, which
    the lognormal cohort's unbiased onsets uncovered: 2.03 pp)."""
    profile, _, _, trials, res, lags, _ = chain
    kept = trials[~trials["rejected"]]
    assert set(kept["arrival_end"]) <= {"smooth", "stop"}
    # every missing arrival is flagged, in the trial and in its lag
    missing = ~np.isfinite(kept["t_arrival_s"].to_numpy(float))
    assert (kept.loc[missing, "flags"].str.contains("arrival fit")).all()
    no_lag = ~np.isfinite(lags["lag_target"].to_numpy(float))
    assert (lags.loc[no_lag, "lag_flags"].str.len() > 0).all()
    if profile == "lognormal":
        assert (kept["arrival_end"] == "stop").all()  # the cut sigma-lognormal stops
    assert res["truth"]["lag_error_pp_max"] <= 2.0
