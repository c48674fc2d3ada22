"""A copy of this repository in a temporary folder, run with DVC as a user would: the helpers
shared by the graph tests (``test_pipeline_graph.py``, ``test_user_data_graph.py``)."""

from __future__ import annotations

import os
import re
import resource
import shutil
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from pipeline.config import get_dotted, set_dotted

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent

TINY = {
    "record.n_subjects": 2,
    "record.n_trials": 2,
    "preprocess.rerun_trials": 1,
    "analysis.stats.n_boot": 100,
    "train.selection.n_folds": 2,
    "train.selection.grid": {"n_components": [2], "objective": ["mse"], "max_iter": [30]},
    "train.cds.coupling_ea_components": 2,
    "train.cds.coupling_ah_components": 2,
    "train.rest_posture.n_components": 2,
    "train.rollout_factor": 1.0,
    "validate.n_trials": 1,
    "validate.trial.timeout_s": 2.0,
    "validate.trial.controller.planning.horizon_s": 2.0,  # the forward model's table
    "validate.trial.controller.planning.eye_grid_n": 9,
    "validate_dmp.scenes.n_scenes": 1,
    "validate_dmp.ablation_scenes": 1,
    "validate_dmp.rerun_scenes": [0],
    "validate_dmp.trial.timeout_s": 2.0,
    "report.rollout_demos": 1,
    "report.field_grid_points": 10,
}
"""The tiny configuration: counts and durations only, every key stays (the loader is strict).
It keeps the lists that shape the metrics (validate scenarios, clutter methods, ablations)."""

BELOW_RECORD = {"preprocess", "analyze", "train", "train_dmp", "validate", "validate_dmp",
                "report"}  # fmt: skip
"""Every stage but ``record``: what a run on a user's own recordings runs."""

TIMINGS: list[tuple[str, float, float]] = []
"""(command, wall s, CPU s) of every command run here (the graph test prints them)."""


def env(repo: Path, workers: int) -> dict[str, str]:
    return {
        "PIPELINE_WORKERS": str(workers),
        **os.environ,
        "PATH": f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}",
        "PYTHONPATH": str(repo),  # the copy's code, not the installed checkout's
        "DVC_NO_ANALYTICS": "1",
        "DVC_SITE_CACHE_DIR": str(repo.parent / "dvc-site-cache"),
        "CI": "true",
        "RERUN_ANALYTICS": "0",
        "GIT_AUTHOR_NAME": "test",
        "GIT_AUTHOR_EMAIL": "test@example.invalid",
        "GIT_COMMITTER_NAME": "test",
        "GIT_COMMITTER_EMAIL": "test@example.invalid",
    }


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(repo: Path, *cmd: str, stdout_only: bool = False, workers: int = 2) -> str:
    """Run a command in the copy; it must exit 0 (its output's tail is the failure message)."""
    exe = shutil.which(cmd[0], path=str(BIN)) or cmd[0]
    t0, cpu0 = time.perf_counter(), _children_cpu()
    res = subprocess.run(
        [exe, *cmd[1:]],
        cwd=repo,
        env=env(repo, workers),
        capture_output=True,
        text=True,
        timeout=900,
    )
    TIMINGS.append((" ".join(cmd), time.perf_counter() - t0, _children_cpu() - cpu0))
    assert res.returncode == 0, f"{' '.join(cmd)}:\n{res.stdout[-4000:]}\n{res.stderr[-4000:]}"
    return res.stdout if stdout_only else res.stdout + res.stderr


def copy_repo(dest: Path) -> Path:
    """The working tree's files that git knows or would add (tracked and untracked, not
    ignored), without the lock of the default run."""
    listed = subprocess.run(
        ["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
        cwd=ROOT, capture_output=True, check=True,
    ).stdout.decode().split("\0")  # fmt: skip
    for name in filter(None, listed):
        src = ROOT / name
        if src.is_file() and name != "dvc.lock":
            (dest / name).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(src, dest / name)
    assert (dest / ".dvc" / "config").is_file(), "the repository must hold .dvc/config"
    return dest


def set_params(repo: Path, values: dict[str, Any]) -> None:
    """Change existing ``params.yaml`` leaves (dotted keys); a key that does not exist fails."""
    path = repo / "params.yaml"
    data = yaml.safe_load(path.read_text())
    for key, value in values.items():
        get_dotted(data, key)  # the key exists: only values change
        set_dotted(data, key, value)
    path.write_text(yaml.safe_dump(data, sort_keys=False))


def init_git(repo: Path, message: str) -> None:
    run(repo, "git", "init", "-q")
    run(repo, "dvc", "config", "--local", "core.analytics", "false")
    commit(repo, message)


def commit(repo: Path, message: str) -> None:
    run(repo, "git", "add", "-A")
    run(repo, "git", "commit", "-q", "-m", message)


def stages_of(output: str) -> tuple[set[str], set[str]]:
    """(ran, skipped) stages of a ``dvc repro`` / ``dvc exp run`` output."""
    ran = set(re.findall(r"Running stage '([^']+)'", output))
    restored = set(re.findall(r"Stage '([^']+)' is cached - skipping run", output))
    skipped = set(re.findall(r"Stage '([^']+)' didn't change, skipping", output))
    return ran | restored, skipped
