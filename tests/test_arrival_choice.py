"""The per-subject choice of the arm arrival's end shape (``preprocessing.cohort.choose_arrivals``)
and the analysis's use of ``trials.parquet`` ``t_arrival_s`` (``analysis.lag.arm_arrival_from``) and
of ``gaze.parquet`` (``analysis.lag.gaze_from``)."""

import numpy as np
import pandas as pd
import pytest
from _params import config

from analysis.lag import LagParams, trial_lags
from preprocessing.cohort import choose_arrivals


def _trials(chi: dict[str, list[float]]) -> pd.DataFrame:
    rows = []
    for subj, values in chi.items():
        for k, c in enumerate(values):
            rows.append(
                dict(
                    trial_id=f"{subj}_T{k:02d}_free",
                    subject=subj,
                    rejected=False,
                    t_arrival_s=1.0,
                    arrival_end="smooth",
                    t_arrival_smooth_s=1.0,
                    t_arrival_stop_s=0.9 if k else np.nan,  # the first stop fit on its bound
                    arrival_stop_chi2=c,
                )
            )
    return pd.DataFrame(rows)


def test_a_subject_whose_trials_show_a_stop_gets_the_stop_fits():
    # 3 dof per trial: a smooth end gives about 3 per trial, a stop about 10
    out = choose_arrivals(
        _trials({"S01": [3.0, 2.0, 4.5, 1.0, 3.5], "S02": [np.nan, 9.0, 12.0, 8.0, 11.0]}), 0.01
    )
    s1, s2 = out[out.subject == "S01"], out[out.subject == "S02"]
    assert (s1.arrival_end == "smooth").all() and (s1.t_arrival_s == 1.0).all()
    assert (s2.arrival_end == "stop").all()
    assert np.isnan(s2.t_arrival_s.iloc[0]) and (s2.t_arrival_s.iloc[1:] == 0.9).all()


def test_rejected_trials_are_left_as_they_are():
    t = _trials({"S01": [30.0, 30.0]})
    t.loc[0, "rejected"] = True
    out = choose_arrivals(t, 0.01)
    assert out.arrival_end.tolist() == ["smooth", "stop"]


def test_the_trials_arrival_without_its_column_is_an_error():
    lag = config("analysis.lag", LagParams, arm_arrival_from="trials")
    trials = pd.DataFrame(
        dict(trial_id=["a"], subject=["S01"], trial=[1], condition=["free"], rejected=[False])
    )
    with pytest.raises(ValueError, match="t_arrival_s"):
        trial_lags(pd.DataFrame(columns=["trial_id", "t"]), trials, lag)


def test_the_trackers_gaze_without_its_table_is_an_error():
    lag = config("analysis.lag", LagParams, arm_arrival_from="samples", gaze_from="tracker")
    trials = pd.DataFrame(
        dict(trial_id=["a"], subject=["S01"], trial=[1], condition=["free"], rejected=[False])
    )
    with pytest.raises(ValueError, match=r"gaze_from.*gaze\.parquet"):
        trial_lags(pd.DataFrame(columns=["trial_id", "t"]), trials, lag)
