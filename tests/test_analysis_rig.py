"""The analysis on the synthetic rig through the real chain: record -> preprocess -> analyze.

The default cohort (3 subjects x 8 trials x 2 conditions, ~15 s end to end) must show the subject
effect the generator plants and no obstacle effect; a cohort generated with an obstacle effect
must show that effect. Uses ``preprocessing.preprocess_trial`` trial by trial, with the
margins (samples before the onset and after the grasp) that the stage writes.
"""

import pytest
from _chain import record_and_analyze
from _params import config

from sim.human import CohortConfig

pytestmark = pytest.mark.slow


def _chain(tmp_path, cohort: CohortConfig):
    c = record_and_analyze(cohort, tmp_path / "raw")
    return c.res, c.lags


@pytest.fixture(scope="module")
def default_cohort(tmp_path_factory):
    return _chain(tmp_path_factory.mktemp("rig"), config("record", CohortConfig))


def test_default_cohort_subject_effect_and_no_obstacle_effect(default_cohort):
    res, _ = default_cohort
    assert res["n_trials"]["analysed"] == 48
    assert res["anova"]["subject"]["p"] < 0.05
    assert res["anova"]["obstacle"]["p"] > 0.05
    assert res["d_safety"]["mean"] == pytest.approx(0.142, abs=0.01)
    assert abs(res["truth"]["d_safety_mm"]["bias"]) < 2.0


def test_default_cohort_effort_finds_the_posture_joints(default_cohort):
    res, _ = default_cohort
    # the rig's rest posture differs between conditions in trunk pitch/yaw and shoulder
    # flexion/abduction (sim.human ArmConfig), the joints the paper found
    assert {"trunk_pitch", "trunk_yaw", "shoulder_flexion", "shoulder_abduction"} <= set(
        res["effort"]["joints_differ"]
    )


def test_default_cohort_lag_matches_the_truth(default_cohort):
    res, lags = default_cohort
    assert res["truth"]["lag_error_pp_max"] <= 2.0
    # the gaze's entry placed between the eye tracker's samples (analysis.lag.gaze_from:
    # tracker) is unbiased; between the clean 25 Hz samples it came ~12 ms late
    t_true = lags["lag_target_true"] / 100.0 * lags["movement_time_true"]
    error_ms = 1e3 * (lags["t_gaze_target"] - lags["t_onset"] - t_true)
    assert abs(error_ms.mean()) < 5.0, error_ms.describe()


def test_cohort_with_an_obstacle_effect(tmp_path):
    cohort = config("record", CohortConfig, **{"gaze.obstacle_lag_effect": 0.12})
    res, _ = _chain(tmp_path, cohort)
    assert res["anova"]["obstacle"]["p"] < 0.05
    assert res["lag"]["obstacle"]["mean"] > res["lag"]["free"]["mean"] + 5.0
