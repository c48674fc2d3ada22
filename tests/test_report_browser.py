"""The HTML report rendered in headless Chromium: figures and tables are there, nothing remote."""

import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from analysis_fixture import FixtureCohort, make_clean_tables

from pipeline.cli import main as cli

CHROMIUM = next(
    (
        p
        for p in (
            shutil.which("chromium"),
            "/usr/bin/chromium",
            shutil.which("chromium-browser"),
            shutil.which("google-chrome"),
        )
        if p and Path(p).is_file()
    ),
    None,
)

pytestmark = [
    pytest.mark.browser,
    pytest.mark.skipif(CHROMIUM is None, reason="no chromium binary (apt-get install chromium)"),
]

FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-quic",
    "--hide-scrollbars",
]


def _chromium(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    profile = tmp_path / f"profile{len(list(tmp_path.glob('profile*')))}"
    profile.mkdir()
    return subprocess.run(
        [CHROMIUM, *FLAGS, f"--user-data-dir={profile}", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


@pytest.fixture(scope="module")
def report_html(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("browser")
    trials, samples, _ = make_clean_tables(FixtureCohort(seed=5, n_trials=6))
    (d / "clean").mkdir()
    trials.to_parquet(d / "clean" / "trials.parquet")
    samples.to_parquet(d / "clean" / "samples.parquet")
    assert cli(["analyze", "--clean", str(d / "clean"), "--out", str(d / "out")]) == 0
    argv = ["report", "--analysis", str(d / "out" / "analysis.json"), "--clean", str(d / "clean")]
    assert cli([*argv, "--out", str(d / "out")]) == 0
    return d / "out" / "report.html"


def test_screenshot_shows_the_page(report_html, tmp_path):
    shot = tmp_path / "report.png"
    r = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,4000", report_html.as_uri())
    assert shot.is_file(), r.stderr[-2000:]
    from PIL import Image

    img = Image.open(shot).convert("RGB")
    assert img.size == (1280, 4000)
    px = np.asarray(img)

    def n_colours(a: np.ndarray) -> int:
        return len(np.unique(a.reshape(-1, 3), axis=0))

    assert n_colours(px) > 500  # figures drawn (anti-aliased curves, bands), not a blank page
    assert n_colours(px[:1400]) > 200  # the summary table and Fig. 2 at the top
    assert (px < 128).any(axis=2).mean() > 0.005  # dark text and lines


def test_dom_has_figures_and_tables_and_no_remote_url(report_html, tmp_path):
    r = _chromium(tmp_path, "--dump-dom", report_html.as_uri())
    dom = r.stdout
    assert "</html>" in dom, r.stderr[-2000:]
    imgs = re.findall(r'<img[^>]+src="data:image/png;base64,([A-Za-z0-9+/=]+)"', dom)
    assert len(imgs) >= 5 and all(len(b) > 5000 for b in imgs)
    assert dom.count("<table") >= 5
    for heading in (
        "Two-way ANOVA",
        "Tukey HSD",
        "Joint effort",
        "Safety distance",
        "Fig. 2a",
        "Fig. 2b",
        "Fig. 2c",
    ):
        assert heading in dom
    assert not re.search(r'(?:src|href|url\()\s*=?\s*["\']?(?:https?:)?//', dom)
