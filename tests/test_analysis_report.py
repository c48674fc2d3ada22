"""The report: the analyze stage's results, the page renderer (self-contained, escaped), the
report stage over every input and over missing ones."""

import html
import json
import re

import numpy as np
import pytest
from _params import config
from analysis_fixture import FixtureCohort, make_clean_tables
from report_fixture import HOSTILE, built, elements, remote_references, report_argv, truths_of

from analysis.cohort_analysis import StatsConfig, analyze
from analysis.lag import LagParams
from analysis.report import Figure, Heading, Section, Table, Text, render_html, render_markdown
from analysis.report_sections import ReportConfig
from artifacts import json_ready
from pipeline.cli import main as cli
from pipeline.config import ConfigError

# the fixture's trials tables have no raw-sample arrival: the tail fit on the samples
LAG = config("analysis.lag", LagParams, arm_arrival_from="samples", gaze_from="grid")
STATS = config("analysis.stats", StatsConfig)
SECTIONS = ("provenance", "cohort", "human", "stats", "models", "robot", "bench", "inputs")
FIGURES = (
    "durations",
    "fig2a",
    "fig2b",
    "fig2c",
    "lags",
    "effort",
    "lag-intervals",
    "cv-curves",
    "fields",
    "rollouts",
    "robot-cds",
    "bench",
)


@pytest.fixture(scope="module")
def clean(tmp_path_factory):
    trials, samples, truth = make_clean_tables(FixtureCohort(seed=2, n_trials=6))
    d = tmp_path_factory.mktemp("clean")
    trials.to_parquet(d / "trials.parquet")
    samples.to_parquet(d / "samples.parquet")
    return d, trials, samples, truth


@pytest.fixture(scope="module")
def page():
    """The report over every input, with a hostile string in every data string it shows."""
    files, out = built(HOSTILE)
    return files, out, (out / "report.html").read_text(), (out / "report.md").read_text()


def _dotted(d, key):
    for k in key.split("."):
        d = d[k]
    return d


def test_analysis_keys_and_values(clean):
    _, trials, samples, truth = clean
    res, lags = analyze(trials, samples, LAG, STATS, truths_of(truth))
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
        "mixed_model.fixed.obstacle.estimate",
        "mixed_model.fixed.intercept.ci_low",
        "mixed_model.random.icc",
        "mixed_model.lrt_condition.p",
        "bootstrap.conditions.free.ci_low",
        "bootstrap.conditions.obstacle.ci_high",
        "bootstrap.differences.obstacle - free.mean",
    ):
        assert _dotted(res, key) is not None, key
    assert res["truth"]["lag_error_pp_max"] < 2.0
    assert res["truth"]["generator"] == "sim.human"
    assert res["anova"]["ss_type"] == 2
    assert "lag_target_true" in lags.columns
    # the bootstrap's point estimates are the pooled means of lag; its numbers from the params
    assert res["bootstrap"]["conditions"]["free"]["mean"] == pytest.approx(
        res["lag"]["free"]["mean"]
    )
    assert (res["bootstrap"]["n_boot"], res["bootstrap"]["seed"]) == (
        STATS.n_boot,
        STATS.bootstrap_seed,
    )
    assert res["params"]["n_boot"] == STATS.n_boot and res["params"]["ci_level"] == STATS.ci_level
    json.dumps(res, allow_nan=False)  # strict JSON


def test_config_rejects_unknown_and_bad_values():
    with pytest.raises(ConfigError, match=r"analysis\.lag\.fixation_px: unknown key"):
        config("analysis.lag", LagParams, fixation_px=3)
    with pytest.raises(ConfigError, match=r"analysis\.lag\.min_dwell_s: must be >= 0"):
        config("analysis.lag", LagParams, min_dwell_s=-1.0)
    with pytest.raises(ConfigError, match=r"analysis\.stats\.effort_test: must be one of"):
        config("analysis.stats", StatsConfig, effort_test="chi2")
    with pytest.raises(ConfigError, match=r"analysis\.stats\.ci_level: must be in"):
        config("analysis.stats", StatsConfig, ci_level=1.0)
    with pytest.raises(ConfigError, match=r"analysis\.stats\.n_boot: must be in"):
        config("analysis.stats", StatsConfig, n_boot=10)
    with pytest.raises(ConfigError, match=r"report\.success_ci_level: must be in"):
        config("report", ReportConfig, success_ci_level=1.2)
    with pytest.raises(ConfigError, match=r"report\.field_grid_points: must be in"):
        config("report", ReportConfig, field_grid_points=2)
    assert config("analysis.lag", LagParams, fixation_threshold_px=30).fixation_threshold_px == 30.0


def test_renderer_escapes_every_block_kind():
    evil = HOSTILE + "</table><script>x()</script>[a](http://evil.invalid) | **b**"
    blocks = (
        *(Text(evil, kind) for kind in ("p", "note", "missing", "banner")),
        Heading(evil),
        Table((evil, "b"), ((evil, evil),), caption=evil),
        Figure(evil, b"\x89PNG fake", evil),
    )
    sections = [Section(evil, evil, blocks)]
    page = render_html(sections, title=evil, subtitle=evil, banner=[Text(evil, "banner")])
    assert remote_references(page) == []
    tags = {t for t, _ in elements(page)}
    assert not tags & {"script", "b"} and "img" in tags
    assert [a["src"][:22] for t, a in elements(page) if t == "img"] == ["data:image/png;base64,"]
    # every place the string went shows it as text
    n = page.count(html.escape(HOSTILE, quote=True))
    assert n >= 12, n
    md = render_markdown(sections, title=evil, subtitle=evil, banner=[Text(evil, "banner")])
    assert "<" not in md.replace("\\<", "") and not re.search(r"(?<!\\)\]\(", md)
    assert "\\| \\*\\*b\\*\\*" in md  # table pipes and emphasis neutralised


def test_every_section_and_figure_is_on_the_page(page):
    _, _, page_html, md = page
    ids = {a.get("id") for _, a in elements(page_html)}
    for s in SECTIONS:
        assert s in ids, s
    for f in (*FIGURES, "robot-dmp"):
        assert any(i and i.startswith(f"fig-{f}") for i in ids), f
    imgs = [a["src"] for t, a in elements(page_html) if t == "img"]
    assert len(imgs) >= len(FIGURES) + 1 and all(len(s) > 3000 for s in imgs)
    assert page_html.count("<table") >= 25
    for title in re.findall(r"<h2>(.*?)</h2>", page_html):
        assert f"## {html.unescape(title)}" in html.unescape(md).replace("\\", ""), title
    assert 'class="banner"' in page_html and "SYNTHETIC DATA" in page_html


def test_page_loads_nothing_remote(page):
    _, _, page_html, _ = page
    assert remote_references(page_html) == []
    assert not re.search(r"https?://", page_html)


def test_hostile_strings_are_escaped_in_every_section(page):
    _, _, page_html, md = page
    assert HOSTILE not in page_html and "<img src=//" not in md
    escaped = html.escape(HOSTILE, quote=True)
    chunks = dict(re.findall(r'<section id="([a-z]+)">(.*?)</section>', page_html, flags=re.S))
    for sid, where in (
        ("cohort", "subject id and rejection reason"),
        ("human", "subject id in the Tukey and truth tables"),
        ("robot", "experiment name, method and failure cause"),
        ("bench", "metric and peer name"),
        ("inputs", "experiment file name"),
    ):
        assert escaped in chunks[sid] or escaped.replace("/", "") in chunks[sid], (sid, where)
    assert chunks["robot"].count(escaped) >= 3  # the dmp experiment's name, its method, a cause


def test_tables_show_the_known_inputs(page):
    files, _, page_html, _ = page
    text = html.unescape(re.sub(r"<[^>]+>", " ", page_html))
    text = re.sub(r"\s+", " ", text)
    assert "no sync pulses" in text and "S02_T04_obstacle" in text  # the rejected recording
    assert "spike recall spike_recall 0.9870" in text  # preprocess metric with its label
    assert "cds free 4 4/4 = 100%" in text  # robot outcomes per method and scenario
    assert "obstacle_collision: 1" in text
    assert "via_points clutter 3 1/3 = 33%" in text and "dmp clutter 3 0/3 = 0%" in text
    assert "seds fit s 0.5 2 gmr 0.25" in text  # a benchmark row
    sel = json.loads((files.models / "selection.json").read_text())
    best = sel["parts"]["arm"]["best_params"]
    assert f"arm {best['n_components']} {best['objective']} {best['max_iter']}" in text


def test_missing_inputs_leave_notes(tmp_path, clean):
    clean_dir, *_ = clean
    argv = [
        "report",
        "--analysis",
        str(tmp_path / "none.json"),
        "--clean",
        str(clean_dir),
        "--preprocess-metrics",
        str(tmp_path / "p.json"),
        "--models",
        str(tmp_path / "m"),
        "--trials",
        str(tmp_path / "t"),
        "--out",
        str(tmp_path / "out"),
    ]
    assert cli(argv) == 0
    page = (tmp_path / "out" / "report.html").read_text()
    notes = [html.unescape(m) for m in re.findall(r'<p class="missing">(.*?)</p>', page)]
    for what, stage in (
        ("none.json", "analyze"),
        ("p.json", "preprocess"),
        ("selection.json", "train"),
        ("evaluation.json", "train"),
        ("cds.npz", "train"),
    ):
        assert any(what in n and f"run the {stage} stage" in n for n in notes), what
    assert any("No robot trials" in n for n in notes)
    assert any("Not included" in n for n in notes)  # benchmarks not requested
    assert "Provenance unknown" in page
    assert remote_references(page) == []


def test_unreadable_input_is_named_and_skipped(tmp_path, page):
    files, *_ = page
    import shutil

    models = tmp_path / "models"
    shutil.copytree(files.models, models)
    (models / "selection.json").write_text("{not json")
    argv = report_argv(files, tmp_path / "out", bench=False)
    argv[argv.index("--models") + 1] = str(models)
    assert cli(argv) == 0
    page_html = (tmp_path / "out" / "report.html").read_text()
    assert "JSONDecodeError" in page_html and "No model selection" in page_html
    assert 'id="fig-fields"' in page_html  # the other model files still drawn


def test_stages_write_their_outputs(clean, tmp_path):
    from report_fixture import _params

    clean_dir, *_ = clean
    out = tmp_path / "report"
    params = tmp_path / "params.yaml"
    _params(params)
    argv = ["analyze", "--clean", str(clean_dir), "--out", str(out), "--params", str(params)]
    assert cli(argv) == 0
    a = json.loads((out / "analysis.json").read_text())
    assert "truth" not in a  # no raw folder: no truth
    assert a["bootstrap"]["n_boot"] == 200 and a["mixed_model"]["n_groups"] == 3
    ds = json.loads((out / "d_safety.json").read_text())
    assert ds["mean_m"] == pytest.approx(a["d_safety"]["mean"]) and ds["n_trials"] > 0
    human_lag = json.loads((out / "human_lag.json").read_text())
    assert set(human_lag) == {"free", "obstacle"}
    assert human_lag["obstacle"]["mean"] == pytest.approx(a["lag"]["obstacle"]["mean"])
    argv = ["report", "--analysis", str(out / "analysis.json"), "--clean", str(clean_dir)]
    argv += ["--models", str(tmp_path / "none"), "--trials", str(tmp_path / "none")]
    assert cli([*argv, "--out", str(out), "--params", str(params)]) == 0
    page = (out / "report.html").read_text()
    assert "Two-way ANOVA" in page and "Tukey" in page and "Linear mixed model" in page
    assert "cannot be confirmed" in page  # params name a synthetic cohort, no truth in the data
    assert (out / "report.md").read_text().startswith("# ")
    assert not list(out.glob(".*tmp*"))


def test_stage_errors_are_one_line(tmp_path, capsys):
    from report_fixture import _params

    assert cli(["analyze", "--clean", str(tmp_path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "trials.parquet" in err and "Traceback" not in err
    bad = tmp_path / "bad.yaml"
    _params(bad)
    bad.write_text(bad.read_text().replace("alpha: 0.05", "alpha: 2.0"))
    assert cli(["analyze", "--clean", str(tmp_path), "--params", str(bad)]) == 2
    err = capsys.readouterr().err
    assert "analysis.stats.alpha: must be in (0, 0.5)" in err and str(bad) in err


def test_nan_becomes_null():
    assert json_ready({"a": np.float64("nan"), "b": [np.int64(3), float("inf")]}) == {
        "a": None,
        "b": [3, None],
    }


def test_figures_are_shown_at_most_at_their_natural_width():
    from analysis.figures import panels_png
    from analysis.report import png_width

    narrow = panels_png([lambda ax: ax.plot([0, 1])], size=(4.0, 3.0), dpi=100)
    wide = panels_png([lambda ax: ax.plot([0, 1])] * 3, size=(12.0, 3.0), dpi=100)
    assert (png_width(narrow), png_width(wide), png_width(b"not a png")) == (400, 1200, None)
    page = render_html([Section("s", "s", (Figure("a", narrow, "a"), Figure("b", wide, "b")))])
    figs = {a["id"]: a for t, a in elements(page) if t == "figure"}
    assert figs["fig-a"]["style"] == "max-width:400px" and "class" not in figs["fig-a"]
    assert figs["fig-b"]["class"] == "wide"  # a row of its own


def test_contents_names_the_sections_and_the_inputs_it_read(tmp_path):
    """``contents.json``, the report stage's DVC output: the sections of the page and the
    sha256 of every input (None where missing); the same bytes when the report is built again."""
    import hashlib
    from pathlib import Path

    files, out = built()
    contents = json.loads((out / "contents.json").read_text())
    page = (out / "report.html").read_text()
    assert len(contents["sections"]) > 3
    assert all(html.escape(title) in page for title in contents["sections"])
    assert any(label.startswith("trials/") for label in contents["inputs"])
    for entry in contents["inputs"].values():
        path = Path(entry["path"])
        digest = hashlib.sha256(path.read_bytes()).hexdigest() if path.is_file() else None
        assert entry["sha256"] == digest, entry
    assert cli(report_argv(files, tmp_path / "again")) == 0
    assert (tmp_path / "again" / "contents.json").read_bytes() == (
        out / "contents.json"
    ).read_bytes()
