"""Recordings without ground truth (a user's own data) go through reading, preprocessing and
the analysis; only the comparisons with the truth are left out."""

from __future__ import annotations

import pytest
from _params import config

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.report import render_html, render_markdown
from analysis.report_inputs import ReportInputs, ReportPaths
from analysis.report_sections import ReportConfig, build_report
from analysis.truth import read_truths
from artifacts import json_ready
from preprocessing import PreprocessConfig
from preprocessing.cohort import gaze_table, margin_table, metrics, process_paths, tables
from recording.check import check_recordings
from recording.reader import read_recording, read_truth
from recording.writer import output_path, write_recording
from sim.human import CohortConfig, generate_trial, trial_specs

COHORT = config("record", CohortConfig, n_subjects=2, n_trials=2)


@pytest.fixture(scope="module")
def raw(tmp_path_factory):
    d = tmp_path_factory.mktemp("raw")
    for spec in trial_specs(COHORT):
        trial = generate_trial(COHORT, spec)
        trial.truth = None  # as recorded from real people
        write_recording(output_path(d, trial.metadata), trial)
    return d


def test_files_hold_no_truth_and_are_valid(raw):
    files = sorted(raw.glob("*.mcap"))
    assert len(files) == 8
    assert all(read_recording(p).truth is None and read_truth(p) is None for p in files)
    assert check_recordings([raw]).ok


def test_preprocessing_and_analysis_run_without_truth(raw):
    cfg = config("preprocess", PreprocessConfig)
    results = process_paths([raw], cfg)
    (trials, samples), m = tables(results, cfg), metrics(results)
    assert not trials.rejected.any(), trials.reason.tolist()
    assert len(samples) > 0
    assert "spike_recall" not in m and "onset_error_ms" not in m
    result, lags = analyze(
        trials,
        samples,
        config("analysis.lag", LagParams),
        config("analysis.stats", StatsConfig),
        read_truths(trials, raw) or None,
        margins=margin_table(results),  # the hand at rest after the grasp, for the tail fit
        gaze=gaze_table(results),  # the gaze at the tracker's samples
    )
    assert len(lags) == 8 and lags["lag_target"].notna().all()
    # the report of these: the human sections drawn, the truth comparison absent, not failed
    paths = ReportPaths(raw, raw, raw / "none.json", raw, raw, None)
    inp = ReportInputs(
        paths, analysis=json_ready(result), lags=lags, trials=trials, samples=samples
    )
    _banner, sections = build_report(inp, config("report", ReportConfig))
    page = render_html(sections)
    assert "<table" in page and "ANOVA" in page
    assert "truth" not in (json_ready(result) or {})
    assert render_markdown(sections).count("|") > 10
