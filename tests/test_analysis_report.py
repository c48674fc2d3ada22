"""Report pages: self-contained, escaped, with the tables; the analyze and report stages."""

import json
import re

import numpy as np
import pytest
from analysis_fixture import FixtureCohort, make_clean_tables

from analysis.report import render_html, render_markdown
from stages import analyze as stage_analyze
from stages import report as stage_report
from stages.analyze import AnalysisConfig, AnalysisConfigError, analyze, json_ready


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    trials, samples, truth = make_clean_tables(FixtureCohort(seed=2, n_trials=6))
    d = tmp_path_factory.mktemp("clean")
    trials.to_parquet(d / "trials.parquet")
    samples.to_parquet(d / "samples.parquet")
    return d, trials, samples, truth


def _truths(truth):
    return {
        r.trial_id: {
            "gaze_lag_target": r.gaze_lag_target,
            "gaze_lag_obstacle": r.gaze_lag_obstacle,
            "movement_time": r.movement_time,
            "d_safety": r.d_safety,
        }
        for r in truth.itertuples()
    }


def test_analysis_keys_and_values(clean):
    _, trials, samples, truth = clean
    res, lags = analyze(trials, samples, AnalysisConfig(), _truths(truth))
    res = json_ready(res)
    for key in (
        "lag.free.mean",
        "lag.free.sd",
        "lag.obstacle.mean",
        "lag.obstacle.sd",
        "lag.to_obstacle.mean",
        "anova.subject.F",
        "anova.subject.p",
        "anova.obstacle.F",
        "anova.obstacle.p",
        "d_safety.mean",
        "d_safety.sd",
        "truth.lag_error_pp_max",
        "effort.joints_differ",
    ):
        cur = res
        for k in key.split("."):
            cur = cur[k]
        assert cur is not None, key
    assert res["truth"]["lag_error_pp_max"] < 2.0
    assert res["anova"]["ss_type"] == 2
    assert "lag_target_true" in lags.columns
    json.dumps(res, allow_nan=False)  # strict JSON


def test_config_rejects_unknown_and_bad_values():
    with pytest.raises(AnalysisConfigError, match="unknown"):
        AnalysisConfig.from_dict({"fixation_px": 3})
    with pytest.raises(AnalysisConfigError, match="min_dwell_s"):
        AnalysisConfig.from_dict({"min_dwell_s": -1.0})
    with pytest.raises(AnalysisConfigError, match="effort_test"):
        AnalysisConfig.from_dict({"effort_test": "chi2"})
    assert AnalysisConfig.from_dict({"fixation_threshold_px": 30}).fixation_threshold_px == 30.0


def test_html_is_self_contained_and_escaped(clean):
    _, trials, samples, _ = clean
    evil = "<script>alert(1)</script>"
    trials = trials.assign(subject=trials["subject"].where(trials["subject"] != "S01", evil))
    samples = samples.assign(subject=samples["subject"].where(samples["subject"] != "S01", evil))
    res, lags = analyze(trials, samples)
    figs = stage_report.make_figures(json_ready(res), samples, lags)
    page = render_html(json_ready(res), figs)
    assert "<script" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', page)
    assert "http://" not in page and "https://" not in page
    assert page.count('src="data:image/png;base64,') == len(figs) >= 5
    assert page.count("<table") >= 5
    md = render_markdown(json_ready(res))
    assert "<script" not in md and "| source |" in md


def test_stages_write_their_outputs(clean, tmp_path):
    clean_dir, *_ = clean
    out = tmp_path / "report"
    params = tmp_path / "params.yaml"
    params.write_text("analysis:\n  fixation_threshold_px: 25.0\n  effort_test: welch\n")
    assert (
        stage_analyze.main(["--clean", str(clean_dir), "--out", str(out), "--params", str(params)])
        == 0
    )
    a = json.loads((out / "analysis.json").read_text())
    assert "truth" not in a  # no raw folder: no truth
    assert a["params"]["effort_test"] == "welch"
    assert (out / "lags.parquet").is_file()
    assert (
        stage_report.main(
            [
                "--analysis",
                str(out / "analysis.json"),
                "--clean",
                str(clean_dir),
                "--out",
                str(out),
                "--params",
                str(params),
            ]
        )
        == 0
    )
    html = (out / "report.html").read_text()
    assert "Two-way ANOVA" in html and "Tukey" in html
    assert (out / "report.md").read_text().startswith("# ")
    assert not list(out.glob(".*tmp*"))


def test_stage_errors_are_one_line(tmp_path, capsys):
    assert stage_analyze.main(["--clean", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "trials.parquet" in err and "Traceback" not in err
    bad = tmp_path / "p.yaml"
    bad.write_text("analysis:\n  alpha: 2.0\n")
    assert stage_analyze.main(["--clean", str(tmp_path), "--params", str(bad)]) == 2
    assert "analysis.alpha" in capsys.readouterr().err


def test_nan_becomes_null():
    assert json_ready({"a": np.float64("nan"), "b": [np.int64(3), float("inf")]}) == {
        "a": None,
        "b": [3, None],
    }
