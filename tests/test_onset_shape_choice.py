"""The start shape of each subject's reaches, chosen over all their trials
(``preprocessing.cohort.choose_onset_shapes``), and the second pass it drives."""

import dataclasses

import numpy as np
import pytest
from _params import config

from preprocessing import PreprocessConfig
from preprocessing.cohort import choose_onset_shapes
from preprocessing.trial import TrialResult

FIT = config("preprocess", PreprocessConfig).segmentation.reach_fit
BETA = dataclasses.replace(FIT, lognormal_onset_quantile=None)  # the beta bells only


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
    assert choose_onset_shapes(results, BETA) == {"S1": 2.0, "S2": 3.0, "S3": 3.0}


def test_trials_without_evidence_are_left_out_and_one_candidate_chooses_nothing():
    results = [result("S1", {}), result("S1", {2.0: 90.0, 3.0: 100.0})]
    assert choose_onset_shapes(results, BETA) == {"S1": 2.0}
    only_mj = dataclasses.replace(BETA, start_shapes=(3.0,))
    assert choose_onset_shapes(results, only_mj) == {}


def test_the_candidates_must_include_minimum_jerk():
    with pytest.raises(ValueError, match="start_shapes"):
        dataclasses.replace(FIT, start_shapes=(2.0, 4.0))


def test_the_lognormal_is_a_candidate_of_its_own_start_shape():
    from preprocessing.segmentation import LOGNORMAL

    assert FIT.candidates == (*FIT.start_shapes, LOGNORMAL)
    results = [result("S1", {2.0: 104.0, 3.0: 100.0, LOGNORMAL: 99.0 - FIT.shape_margin})] * 3
    assert choose_onset_shapes(results, FIT) == {"S1": LOGNORMAL}
    assert dataclasses.replace(FIT, lognormal_onset_quantile=None).candidates == FIT.start_shapes


def test_the_pooled_sd_is_the_least_summed_residual():
    from preprocessing.segmentation import SIGMA_GRID, pooled_sd

    def parabola(sd_min: float, scale: float) -> dict[float, float]:
        return {g: 50.0 + scale * np.log(g / sd_min) ** 2 for g in SIGMA_GRID}

    # two trials: sums of parabolas in log sd have their minimum at the weighted mean of logs
    sd = pooled_sd([parabola(0.3, 10.0), parabola(0.5, 30.0)])
    assert sd == pytest.approx(np.exp((10 * np.log(0.3) + 30 * np.log(0.5)) / 40), rel=1e-9)
    assert pooled_sd([parabola(2.0, 1.0)]) == SIGMA_GRID[-1]  # beyond the grid: its end


@pytest.mark.parametrize("via", [False, True])
def test_a_lognormal_fit_of_the_known_sd_recovers_the_rigs_onset(via):
    """A sigma-lognormal reach of the rig (``sim.human.reach``; its onset is its 1e-4 distance
    quantile), straight or through a via-point, 3 mm noise at 100 Hz, fitted to 90 % of the way:
    the onset within 40 ms, and 15 ms on average (the beta bells of start shape 3 put it 25 ms
    late on average in the rig's cohorts)."""
    from preprocessing.segmentation import LOGNORMAL, fit_reach
    from sim.human.config import ReachConfig
    from sim.human.reach import free_reach, path_parameter, via_reach

    cfg = ReachConfig("lognormal", (2.0, 3.0), 0.4, (1e-4, 0.98))
    p0, pf = np.array([0.0, 0.0, 0.03]), np.array([0.05, 0.32, 0.08])
    path = via_reach(p0, np.array([0.12, 0.16, 0.12]), pf) if via else free_reach(p0, pf)
    rng = np.random.default_rng(3)
    t0, T = 1.0, 1.2
    t = np.arange(0.4, t0 + T, 0.01)
    clean = path.position(path_parameter(np.clip((t - t0) / T, 0.0, 1.0), cfg))
    errors = []
    for _ in range(4):
        noisy = clean + rng.normal(0, 0.003, clean.shape)
        way = np.linalg.norm(clean - p0, axis=1) / np.linalg.norm(pf - p0)
        head = t <= t[np.flatnonzero(way >= 0.9)[0]]
        est, *_ = fit_reach(t[head], noisy[head], t0 + 0.08, T, (LOGNORMAL,), 1e-4, 0.4)
        errors.append(est - t0)
    assert np.max(np.abs(errors)) < 0.04 and abs(np.mean(errors)) < 0.015
