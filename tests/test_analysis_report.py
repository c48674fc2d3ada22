"""Report pages: self-contained, escaped, with the tables; the analyze and report stages."""

import json
import re

import numpy as np
import pytest
from _params import config
from analysis_fixture import FixtureCohort, make_clean_tables

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.figures import report_figures
from analysis.lag import LagParams
from analysis.report import render_html, render_markdown
from artifacts import json_ready
from pipeline.cli import main as cli
from pipeline.config import ConfigError

LAG = config("analysis.lag", LagParams)
STATS = config("analysis.stats", StatsConfig)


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
    res, lags = analyze(trials, samples, LAG, STATS, _truths(truth))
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
    with pytest.raises(ConfigError, match=r"analysis\.lag\.fixation_px: unknown key"):
        config("analysis.lag", LagParams, fixation_px=3)
    with pytest.raises(ConfigError, match=r"analysis\.lag\.min_dwell_s: must be >= 0"):
        config("analysis.lag", LagParams, min_dwell_s=-1.0)
    with pytest.raises(ConfigError, match=r"analysis\.stats\.effort_test: must be one of"):
        config("analysis.stats", StatsConfig, effort_test="chi2")
    assert config("analysis.lag", LagParams, fixation_threshold_px=30).fixation_threshold_px == 30.0


def test_html_is_self_contained_and_escaped(clean):
    _, trials, samples, _ = clean
    evil = "<script>alert(1)</script>"
    trials = trials.assign(subject=trials["subject"].where(trials["subject"] != "S01", evil))
    samples = samples.assign(subject=samples["subject"].where(samples["subject"] != "S01", evil))
    res, lags = analyze(trials, samples, LAG, STATS)
    figs = report_figures(json_ready(res), samples, lags, 101)
    page = render_html(json_ready(res), figs)
    assert "<script" not in page
    assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page
    assert not re.search(r'(src|href)\s*=\s*"(https?:)?//', page)
    assert "http://" not in page and "https://" not in page
    assert page.count('src="data:image/png;base64,') == len(figs) >= 5
    assert page.count("<table") >= 5
    md = render_markdown(json_ready(res))
    assert "<script" not in md and "| source |" in md


def _params_file(tmp_path, **changes):
    """The repository's params with dotted-key changes, written to tmp_path."""
    import yaml
    from _params import PARAMS_FILE

    from pipeline.config import set_dotted

    data = yaml.safe_load(PARAMS_FILE.read_text())
    for k, v in changes.items():
        set_dotted(data, k, v)
    path = tmp_path / "params.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def test_stages_write_their_outputs(clean, tmp_path):
    clean_dir, *_ = clean
    out = tmp_path / "report"
    params = _params_file(tmp_path, **{"analysis.stats.effort_test": "mannwhitney"})
    assert (
        cli(["analyze", "--clean", str(clean_dir), "--out", str(out), "--params", str(params)]) == 0
    )
    a = json.loads((out / "analysis.json").read_text())
    assert "truth" not in a  # no raw folder: no truth
    assert a["params"]["effort_test"] == "mannwhitney"
    assert (out / "lags.parquet").is_file()
    ds = json.loads((out / "d_safety.json").read_text())
    assert ds["mean_m"] == pytest.approx(a["d_safety"]["mean"]) and ds["n_trials"] > 0
    argv = ["report", "--analysis", str(out / "analysis.json"), "--clean", str(clean_dir)]
    assert cli([*argv, "--out", str(out), "--params", str(params)]) == 0
    html = (out / "report.html").read_text()
    assert "Two-way ANOVA" in html and "Tukey" in html
    assert (out / "report.md").read_text().startswith("# ")
    assert not list(out.glob(".*tmp*"))


def test_stage_errors_are_one_line(tmp_path, capsys):
    assert cli(["analyze", "--clean", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "trials.parquet" in err and "Traceback" not in err
    bad = _params_file(tmp_path, **{"analysis.stats.alpha": 2.0})
    assert cli(["analyze", "--clean", str(tmp_path), "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "analysis.stats.alpha: must be in (0, 0.5)" in err and str(bad) in err


def test_nan_becomes_null():
    assert json_ready({"a": np.float64("nan"), "b": [np.int64(3), float("inf")]}) == {
        "a": None,
        "b": [3, None],
    }
