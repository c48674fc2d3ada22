"""``pipeline params --check``: every leaf of params.yaml is read by some stage (or by dvc.yaml's
templating), and every key a stage reads is declared for it in dvc.yaml."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from pipeline.config import set_dotted

ROOT = Path(__file__).resolve().parents[1]


def _copy(tmp_path: Path, params=None, dvc=None) -> Path:
    subprocess.run(["git", "init", "-q", str(tmp_path)], check=True)
    (tmp_path / ".dvc").mkdir()
    shutil.copy(ROOT / ".dvc" / "config", tmp_path / ".dvc" / "config")
    for name, data in (("params.yaml", params), ("dvc.yaml", dvc)):
        src = yaml.safe_load((ROOT / name).read_text())
        (tmp_path / name).write_text(yaml.safe_dump(data(src) if data else src, sort_keys=False))
    return tmp_path


def _check(root: Path) -> tuple[list[str], list[str]]:
    """(lines, problems) of the check of ``root``'s params.yaml and dvc.yaml, in this process."""
    from pipeline.cli import STAGES, stage_configs
    from pipeline.params_check import check_params

    return check_params(root / "params.yaml", root / "dvc.yaml", STAGES, stage_configs)


def test_the_cli_check_passes_on_the_repository():
    res = subprocess.run(
        [sys.executable, "-m", "pipeline", "params", "--check"],
        cwd=ROOT, capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert res.returncode == 0, res.stderr
    lines = dict(line.split("  <- ") for line in res.stdout.splitlines())
    # the lag definition: the humans', the models' and the robot's lags are measured by it
    assert lines["analysis.lag.fixation_threshold_px = 25.0"] == "analyze, train, validate"
    assert lines["validate.trial.controller.planning.margin = 0.03"] == "validate"
    assert lines["source.raw = 'data/raw'"] == "dvc.yaml, report"  # the report's banner


@pytest.mark.parametrize(
    "section",
    ["record.gaze", "preprocess.outliers", "train.selection.grid", "validate.trial.world",
     "source"],
)  # fmt: skip
def test_a_dead_leaf_anywhere_fails(tmp_path, section):
    def add(p):
        set_dotted(p, f"{section}.zz_unused", 1)
        return p

    _, problems = _check(_copy(tmp_path, params=add))
    assert any(f"{section}.zz_unused" in p for p in problems), problems


def test_a_new_section_no_stage_reads_fails(tmp_path):
    _, problems = _check(_copy(tmp_path, params=lambda p: {**p, "tuning": {"lr": 0.1}}))
    assert any(p.endswith("tuning.lr: read by no stage") for p in problems), problems


def test_an_undeclared_read_fails(tmp_path):
    def drop(d):
        d["stages"]["train"]["params"] = ["train"]  # train also reads analysis.lag
        return d

    _, problems = _check(_copy(tmp_path, dvc=drop))
    assert (
        "dvc.yaml: stage train reads analysis.lag.min_dwell_s but does not declare it" in problems
    )


def test_a_declared_key_not_read_fails(tmp_path):
    def extra(d):
        d["stages"]["validate"]["params"].append("analysis.stats")
        return d

    _, problems = _check(_copy(tmp_path, dvc=extra))
    assert any("validate declares analysis.stats" in p for p in problems), problems


def test_the_repository_has_no_problem():
    lines, problems = _check(ROOT)
    assert problems == []
    assert len(lines) > 250  # every leaf listed
