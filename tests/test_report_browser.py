"""The HTML report rendered in headless Chromium: figures and tables are there, nothing remote."""

import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from report_fixture import HOSTILE, built, elements, remote_references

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
def report_html() -> Path:
    """The report over every input (clean tables, analysis, models, two robot experiments,
    benchmarks), with a hostile string in every data string it shows."""
    _, out = built(HOSTILE)
    return out / "report.html"


def test_screenshot_shows_the_page(report_html, tmp_path):
    shot = tmp_path / "report.png"
    r = _chromium(tmp_path, f"--screenshot={shot}", "--window-size=1280,6000", report_html.as_uri())
    assert shot.is_file(), r.stderr[-2000:]
    from PIL import Image

    img = Image.open(shot).convert("RGB")
    assert img.size == (1280, 6000)
    px = np.asarray(img)

    def n_colours(a: np.ndarray) -> int:
        return len(np.unique(a.reshape(-1, 3), axis=0))

    assert n_colours(px) > 500  # figures drawn (anti-aliased curves, bands), not a blank page
    assert n_colours(px[:1400]) > 50  # banner, contents and the first tables at the top
    banner = px[60:400]  # the red-bordered banner box near the top
    assert ((banner[..., 0] > 150) & (banner[..., 1] < 90) & (banner[..., 2] < 90)).sum() > 500
    assert (px < 128).any(axis=2).mean() > 0.005  # dark text and lines


def test_dom_has_every_section_figure_and_table_and_nothing_remote(report_html, tmp_path):
    r = _chromium(tmp_path, "--dump-dom", report_html.as_uri())
    dom = r.stdout
    assert "</html>" in dom, r.stderr[-2000:]
    found = elements(dom)
    imgs = [a.get("src", "") for t, a in found if t == "img"]
    # every image is an inline PNG: the hostile <img src=//...> stayed text
    assert len(imgs) >= 13 and all(s.startswith("data:image/png;base64,") for s in imgs)
    assert all(len(s) > 5000 for s in imgs)
    assert remote_references(dom) == []
    assert not {t for t, _ in found} & {"script", "iframe", "link", "object"}
    ids = {a.get("id") for _, a in found}
    for sid in (
        "banner",
        "provenance",
        "cohort",
        "human",
        "stats",
        "models",
        "robot",
        "bench",
        "inputs",
        "fig-fields",
        "fig-rollouts",
        "fig-cv-curves",
        "fig-lag-intervals",
        "fig-robot-cds",
        "fig-bench",
        "fig-durations",
    ):
        assert sid in ids, sid
    assert any(i and i.startswith("fig-robot-dmp") for i in ids)
    assert dom.count("<table") >= 25
    for heading in (
        "Two-way ANOVA",
        "Tukey HSD",
        "Joint effort",
        "Safety distance",
        "Fig. 2a",
        "Fig. 2b",
        "Fig. 2c",
        "Linear mixed model",
        "Cluster bootstrap",
        "Model selection",
        "Cross-validation table",
        "Learned fields",
        "CDS rollouts",
        "Experiment cds",
        "Benchmarks",
        "Rejected and flagged recordings",
        "SYNTHETIC DATA",
    ):
        assert heading in dom, heading
    assert "&lt;img src=//evil.invalid/x onerror=alert(1)&gt;" in dom
