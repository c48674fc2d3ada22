"""Comparison with the generator's truth."""

import numpy as np
import pandas as pd
import pytest

from analysis.truth import compare_with_truth, truth_table


def _truths():
    return {
        "S01_T01_free": {
            "gaze_lag_target": 0.40,
            "movement_time": 1.0,
            "subject_params": {"lag_mean": 0.39},
        },
        "S01_T01_obstacle": {
            "gaze_lag_target": 0.44,
            "gaze_lag_obstacle": 0.5,
            "movement_time": 1.2,
            "d_safety": 0.14,
        },
        "S02_T01_free": {"gaze_lag_target": 0.50, "movement_time": 1.1},
        "S02_T02_free": {"gaze_lag_target": 0.54, "movement_time": 1.1},
    }


def test_truth_table_in_percent():
    tt = truth_table(_truths()).set_index("trial_id")
    assert tt.loc["S01_T01_free", "lag_target_true"] == pytest.approx(40.0)
    assert tt.loc["S01_T01_obstacle", "lag_obstacle_true"] == pytest.approx(50.0)
    assert np.isnan(tt.loc["S01_T01_free", "lag_obstacle_true"])
    assert tt.loc["S01_T01_free", "subject_lag_mean_true"] == pytest.approx(39.0)


def test_per_subject_error_is_the_largest_mean_difference():
    lags = pd.DataFrame(
        {
            "trial_id": list(_truths()),
            "subject": ["S01", "S01", "S02", "S02"],
            "condition": ["free", "obstacle", "free", "free"],
            "lag_target": [41.0, 45.0, 49.0, 52.0],  # S01: +1, +1; S02: -1, -2
            "lag_obstacle": [np.nan, 51.0, np.nan, np.nan],
            "movement_time_s": [1.0, 1.21, 1.1, 1.1],
        }
    )
    safety = pd.DataFrame({"trial_id": ["S01_T01_obstacle"], "d_min": [0.141]})
    c = compare_with_truth(lags, truth_table(_truths()), safety)
    assert c["subjects"]["S01"]["error_pp"] == pytest.approx(1.0)
    assert c["subjects"]["S02"]["error_pp"] == pytest.approx(-1.5)
    assert c["lag_error_pp_max"] == pytest.approx(1.5)
    assert c["lag_obstacle_pp"]["bias"] == pytest.approx(1.0)
    assert c["movement_time_ms"]["max_abs"] == pytest.approx(10.0)
    assert c["d_safety_mm"]["bias"] == pytest.approx(1.0)


def test_no_overlap_means_no_truth():
    lags = pd.DataFrame(
        {
            "trial_id": ["x"],
            "subject": ["S01"],
            "condition": ["free"],
            "lag_target": [40.0],
            "lag_obstacle": [np.nan],
            "movement_time_s": [1.0],
        }
    )
    assert compare_with_truth(lags, truth_table(_truths())) == {"available": False}
