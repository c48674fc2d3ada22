"""Joint effort (amplitudes, per-joint tests with Holm correction) and the safety distance."""

import numpy as np
import pandas as pd
import pytest
from analysis_fixture import OBSTACLE, FixtureCohort, make_clean_tables

from analysis.effort import _holm, effort_table, joint_amplitudes
from analysis.safety import min_obstacle_distance, safety_summary
from recording.vocabulary import IMU_JOINTS


def test_amplitude_is_max_minus_min():
    df = pd.DataFrame(
        {
            "trial_id": ["a"] * 3 + ["b"] * 3,
            "subject": "S01",
            "condition": ["free"] * 3 + ["obstacle"] * 3,
            "j": [0.1, 0.5, 0.3, -0.2, 0.0, 0.4],
        }
    )
    amp = joint_amplitudes(df, ["j"]).set_index("trial_id")
    assert amp.loc["a", "j"] == pytest.approx(0.4)
    assert amp.loc["b", "j"] == pytest.approx(0.6)


def test_holm_matches_the_step_down_definition():
    p = np.array([0.01, 0.04, 0.03, 0.005, np.nan])
    adj = _holm(p)
    # sorted: 0.005*4, 0.01*3, 0.03*2, 0.04*1, made monotone
    assert adj[3] == pytest.approx(0.02)
    assert adj[0] == pytest.approx(0.03)
    assert adj[2] == pytest.approx(0.06)
    assert adj[1] == pytest.approx(0.06)
    assert np.isnan(adj[4])
    from statsmodels.stats.multitest import multipletests

    assert np.allclose(adj[:4], multipletests(p[:4], method="holm")[1])


@pytest.mark.parametrize("test", ["welch", "mannwhitney", "anova"])
def test_effort_finds_the_planted_joints(test):
    cohort = FixtureCohort(seed=10, effort_joints=("trunk_pitch", "shoulder_flexion"))
    _, samples, _ = make_clean_tables(cohort)
    res = effort_table(samples, IMU_JOINTS, test=test, alpha=0.05)
    assert res["joints_differ"] == ["trunk_pitch", "shoulder_flexion"]
    row = res["joints"]["trunk_pitch"]
    assert row["obstacle_mean"] - row["free_mean"] == pytest.approx(0.15, abs=0.04)
    assert all(res["joints"][j]["p_holm"] >= res["joints"][j]["p"] for j in IMU_JOINTS)


def test_effort_without_an_effect_finds_none():
    _, samples, _ = make_clean_tables(FixtureCohort(seed=9, effort_joints=()))
    assert effort_table(samples, IMU_JOINTS)["joints_differ"] == []


def test_safety_distance_matches_the_fixture_truth():
    _, samples, truth = make_clean_tables(FixtureCohort(seed=10))
    d = min_obstacle_distance(samples).merge(truth[["trial_id", "d_safety"]], on="trial_id")
    assert len(d) == (truth["condition"] == "obstacle").sum()
    assert np.allclose(d["d_min"], d["d_safety"], atol=1.5e-3)
    s = safety_summary(d)
    assert s["mean"] == pytest.approx(d["d_safety"].mean(), abs=1e-3)
    assert s["n"] == len(d)


def test_safety_of_a_known_path():
    t = np.arange(0, 1, 0.04)
    hand = np.stack([0.1 + 0.0 * t, t - 0.5, 0.0 * t], 1) + OBSTACLE  # passes at 0.1 m, t = 0.5
    df = pd.DataFrame(
        {
            "trial_id": "x",
            "subject": "S01",
            "t": t,
            **{f"hand_{c}": hand[:, k] for k, c in enumerate("xyz")},
            **{f"obstacle_{c}": OBSTACLE[k] for k, c in enumerate("xyz")},
        }
    )
    d = min_obstacle_distance(df)
    assert d["d_min"].iloc[0] == pytest.approx(0.1, abs=1e-4)
    assert d["t_min"].iloc[0] == pytest.approx(0.5, abs=0.01)
