"""The start shape of each subject's reaches, chosen over all their trials
(``preprocessing.cohort.choose_onset_shapes``), and the second pass it drives."""

import dataclasses

import pytest
from _params import config

from preprocessing import PreprocessConfig
from preprocessing.cohort import choose_onset_shapes
from preprocessing.trial import TrialResult

FIT = config("preprocess", PreprocessConfig).segmentation.reach_fit


def result(subject: str, evidence: dict[float, float], rejected: bool = False) -> TrialResult:
    row = {"subject": subject, "rejected": rejected}
    return TrialResult(row=row, samples=None, onset_evidence=evidence)


def test_a_subject_leaves_minimum_jerk_only_by_the_margin_a_trial():
    m = FIT.shape_margin
    results = [
        # S1: a linear start fits 2 margins a trial better; one trial alone would not tell
        *(result("S1", {2.0: 100.0 + (0.5 if i == 0 else -4 * m), 3.0: 100.0}) for i in range(4)),
        # S2: better, but by less than the margin a trial
        *(result("S2", {2.0: 100.0 - 0.5 * m, 3.0: 100.0}) for _ in range(4)),
        # S3: minimum jerk fits best
        *(result("S3", {2.0: 104.0, 3.0: 100.0}) for _ in range(4)),
        # a rejected trial's evidence does not count
        result("S3", {2.0: 0.0, 3.0: 1e6}, rejected=True),
    ]
    assert choose_onset_shapes(results, FIT) == {"S1": 2.0, "S2": 3.0, "S3": 3.0}


def test_trials_without_evidence_are_left_out_and_one_candidate_chooses_nothing():
    results = [result("S1", {}), result("S1", {2.0: 90.0, 3.0: 100.0})]
    assert choose_onset_shapes(results, FIT) == {"S1": 2.0}
    only_mj = dataclasses.replace(FIT, start_shapes=(3.0,))
    assert choose_onset_shapes(results, only_mj) == {}


def test_the_candidates_must_include_minimum_jerk():
    with pytest.raises(ValueError, match="start_shapes"):
        dataclasses.replace(FIT, start_shapes=(2.0, 4.0))
