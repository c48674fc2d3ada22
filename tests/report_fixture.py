"""Every input of the report, small and synthetic, written by the pipeline's own writers.

* clean tables: :mod:`analysis_fixture` (known lags), with the hand state and the velocities
  that :func:`learning.demos.build_demos` needs added, one rejected recording;
* ``analysis.json`` / ``lags.parquet``: the analysis of the analyze stage on them, with the
  fixture's truth as a synthetic cohort's ground truth (generator ``sim.human``);
* ``preprocess.json``: known figures;
* models: the train stage on them with a tiny grid (2 folds, K = 2, 20 iterations), which
  writes ``selection.json``, ``evaluation.json`` and the model files with ``save_model``;
* robot trials: two experiments (``cds`` and ``dmp``) as Parquet tables with the columns of
  :data:`sim.robot.trials.ROW_COLUMNS` and known outcomes, the summary by
  :func:`analysis.robot_trials.summarise`;
* benchmarks: one ``out/bench`` file.

``hostile`` is put into every data string the report shows: a subject id, a rejection reason,
a preprocess key, a robot method, scenario and cause, an experiment name, a benchmark metric and
peer name.
"""

from __future__ import annotations

import atexit
import functools
import re
import shutil
import tempfile
from dataclasses import dataclass
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pandas as pd
import yaml
from _params import PARAMS_FILE
from analysis_fixture import FixtureCohort, make_clean_tables

from pipeline.config import set_dotted

PREPROCESS = {
    "n_trials": 24,
    "n_kept": 23,
    "n_rejected": 1,
    "clock_offset_error_ms": 0.25,
    "spike_recall": 0.987,
    "rejected": {"no sync pulses": 1},
}

CDS_OUTCOMES = {  # scenario -> outcomes of its trials (None: success)
    "free": [None, None, None, None],
    "obstacle": [None, "obstacle_collision", None, None],
}
DMP_OUTCOMES = {
    ("via_points", "clutter"): ["obstacle_collision", "obstacle_collision", None],
    ("dmp", "clutter"): ["target_knocked", "target_knocked", "target_knocked"],
    ("ecvd_dmp", "clutter"): [None, None, None],
}


@dataclass(frozen=True)
class ReportFiles:
    """Where the fixture wrote each input (the arguments of ``pipeline report``)."""

    root: Path
    clean: Path
    analysis: Path
    preprocess: Path
    models: Path
    trials: Path
    bench: Path
    params: Path


def _with_demo_states(samples: pd.DataFrame) -> pd.DataFrame:
    """The hand state xi_h (closing with the arm's distance) and the spline-like velocities of
    xi_e, xi_a, xi_h, per trial (np.gradient over t)."""
    out = []
    h0 = 0.4 + 0.05 * np.arange(9)
    for _, g in samples.groupby("trial_id", sort=False):
        g = g.copy()
        t = g["t"].to_numpy(float)
        xa = g[["xi_a_x", "xi_a_y", "xi_a_z"]].to_numpy(float)
        r = np.linalg.norm(xa, axis=1) / np.linalg.norm(xa[0])
        for k in range(9):
            g[f"xi_h_{k}"] = r * h0[k]
        for state, axes in (("xi_e", "uv"), ("xi_a", "xyz"), ("xi_h", range(9))):
            for a in axes:
                g[f"{state}_dot_{a}"] = np.gradient(g[f"{state}_{a}"].to_numpy(float), t)
        out.append(g)
    return pd.concat(out, ignore_index=True)


def _clean(d: Path, hostile: str) -> pd.DataFrame:
    """The clean tables into ``d``; returns the truth table of the kept trials."""
    trials, samples, truth = make_clean_tables(FixtureCohort(seed=3, n_trials=4))
    if hostile:
        trials["subject"] = trials["subject"].replace("S01", hostile)
        samples["subject"] = samples["subject"].replace("S01", hostile)
    rejected = trials["trial_id"] == "S02_T04_obstacle"
    trials.loc[rejected, ["rejected", "reason"]] = [True, f"no sync pulses {hostile}"]
    samples = samples[samples["trial_id"] != "S02_T04_obstacle"]
    d.mkdir(parents=True)
    trials.to_parquet(d / "trials.parquet")
    _with_demo_states(samples).to_parquet(d / "samples.parquet")
    return truth[truth["trial_id"] != "S02_T04_obstacle"]


def truths_of(truth: pd.DataFrame) -> dict[str, dict]:
    """The rig's truth dict per trial_id, as the analyze stage reads it from the recordings."""
    return {
        r.trial_id: {
            "generator": "sim.human",
            "gaze_lag_target": r.gaze_lag_target,
            "gaze_lag_obstacle": r.gaze_lag_obstacle,
            "movement_time": r.movement_time,
            "d_safety": r.d_safety,
        }
        for r in truth.itertuples()
    }


def _analysis(f: ReportFiles, truth: pd.DataFrame) -> None:
    """``analysis.json`` and ``lags.parquet`` as the analyze stage writes them, with the
    generator's truth of a synthetic cohort (the fixture's known latent values)."""
    from analysis.cohort_analysis import StatsConfig, analyze
    from analysis.lag import LagParams
    from artifacts import json_ready, write_json, write_parquet
    from pipeline.config import load_params
    from preprocessing.cohort import read_tables

    params = load_params(f.params)
    lag = params.section("analysis.lag", LagParams, stage="test")
    stats = params.section("analysis.stats", StatsConfig, stage="test")
    result, lags = analyze(*read_tables(f.clean), lag, stats, truths_of(truth))
    write_json(f.analysis, json_ready(result), sort_keys=False)
    write_parquet(lags, f.analysis.with_name("lags.parquet"))


def _params(path: Path) -> None:
    """The repository's params with a tiny model-selection grid."""
    data = yaml.safe_load(PARAMS_FILE.read_text())
    for k, v in {
        "train.selection.n_folds": 2,
        "train.selection.grid": {"n_components": [2], "objective": ["mse"], "max_iter": [20]},
        "train.seds.max_samples": 300,
        "train.cds.coupling_ea_components": 2,
        "train.cds.coupling_ah_components": 2,
        "train.rest_posture.n_components": 2,
        "train.rollout_factor": 3.0,
        "analysis.stats.n_boot": 200,
        # the fixture's tables have no raw-sample arrival (t_arrival_s): the tail fit on them
        "analysis.lag.arm_arrival_from": "samples",
        "analysis.lag.gaze_from": "grid",
        "report.profile_points": 51,
        "report.field_grid_points": 12,
        "report.rollout_demos": 2,
    }.items():
        set_dotted(data, k, v)
    path.write_text(yaml.safe_dump(data))


def _trial_rows(experiment: str, outcomes: dict, hostile: str) -> pd.DataFrame:
    from sim.robot.trials import ROW_COLUMNS

    rows = []
    for key, results in outcomes.items():
        method, scenario = key if isinstance(key, tuple) else (experiment, key)
        for seed, failure in enumerate(results):
            row = dict.fromkeys(ROW_COLUMNS, np.nan)
            obstacle = scenario != "free"
            row.update(
                experiment=experiment,
                method=method + (hostile if method == "ecvd_dmp" else ""),
                scenario=scenario,
                seed=seed,
                success=failure is None,
                failure=failure,
                cause=None if failure is None else f"{failure} at step {10 + seed} {hostile}",
                min_obstacle_clearance_m=0.01 * (seed + 1) if obstacle else np.nan,
                replan_latency_steps=1.0 if obstacle else np.nan,
                gaze_arm_lag_pct=40.0 + seed,
                completion_time_s=5.0 + seed,
                n_replans=int(obstacle),
            )
            rows.append(row)
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    table["success"] = table["success"].astype(bool)
    return table


def _trials(d: Path, hostile: str) -> None:
    from analysis.robot_trials import summarise
    from artifacts import write_json, write_parquet
    from sim.robot.grasp_check import FAILURE_CLASSES

    in_name = hostile.replace("/", "")  # a file name holds no slash
    for name, outcomes in (("cds", CDS_OUTCOMES), (f"dmp{in_name}", DMP_OUTCOMES)):
        table = _trial_rows("cds" if name == "cds" else "dmp", outcomes, hostile)
        write_parquet(table, d / f"{name}.parquet")
        summary = summarise(table, FAILURE_CLASSES, control_period_s=4 / 240)
        summary["d_safety_m"] = 0.07
        write_json(d / f"{name}_summary.json", summary)


def _bench(d: Path, hostile: str) -> None:
    from artifacts import write_json

    write_json(
        d / "models.json",
        [
            {
                "metric": "seds fit",
                "unit": "s",
                "ours": 0.5,
                "peer": 2.0,
                "peer_name": "gmr",
                "ratio": 0.25,
            },
            {
                "metric": f"gmr predict {hostile}",
                "unit": "s",
                "ours": 3.0,
                "peer": 1.5,
                "peer_name": f"peer {hostile}",
                "ratio": 2.0,
            },
            {
                "metric": "no peer",
                "unit": "MB",
                "ours": 12.0,
                "peer": None,
                "peer_name": None,
                "ratio": None,
            },
        ],
    )


def write_report_inputs(root: Path, hostile: str = "") -> ReportFiles:
    """Write every input of the report under ``root``; returns where."""
    from artifacts import write_json
    from pipeline.cli import main as cli

    f = ReportFiles(
        root,
        root / "clean",
        root / "report" / "analysis.json",
        root / "metrics.json",
        root / "models",
        root / "trials",
        root / "bench",
        root / "params.yaml",
    )
    truth = _clean(f.clean, hostile)
    _params(f.params)
    _analysis(f, truth)
    common = ["--params", str(f.params), "--clean", str(f.clean)]
    assert (
        cli(
            [
                "train",
                *common,
                "--models",
                str(f.models),
                "--metrics",
                str(root / "train.json"),
                "--executor",
                "serial",
            ]
        )
        == 0
    )
    write_json(f.preprocess, {**PREPROCESS, f"custom {hostile}": 1.5})
    _trials(f.trials, hostile)
    _bench(f.bench, hostile)
    return f


@functools.cache
def built(hostile: str = "") -> tuple[ReportFiles, Path]:
    """The fixture's inputs and the report built from them (with ``--bench``), once per test
    session and hostile string; in a temporary folder removed at exit."""
    from pipeline.cli import main as cli

    root = Path(tempfile.mkdtemp(prefix="report_fixture_"))
    atexit.register(shutil.rmtree, root, True)
    files = write_report_inputs(root / "inputs", hostile)
    assert cli(report_argv(files, root / "out")) == 0
    return files, root / "out"


def report_argv(f: ReportFiles, out: Path, bench: bool = True) -> list[str]:
    """The ``pipeline report`` command line over the fixture's files."""
    argv = [
        "report",
        "--params",
        str(f.params),
        "--analysis",
        str(f.analysis),
        "--clean",
        str(f.clean),
        "--preprocess-metrics",
        str(f.preprocess),
        "--models",
        str(f.models),
        "--trials",
        str(f.trials),
        "--out",
        str(out),
    ]
    return [*argv, "--bench", str(f.bench)] if bench else argv


HOSTILE = "<img src=//evil.invalid/x onerror=alert(1)>"
"""A data string that would load a remote image and run script if it reached the page as
markup."""


class _Elements(HTMLParser):
    def __init__(self) -> None:
        super().__init__(convert_charrefs=True)
        self.found: list[tuple[str, dict[str, str]]] = []

    def handle_starttag(self, tag: str, attrs: list) -> None:
        self.found.append((tag, {k: v or "" for k, v in attrs}))


def elements(page: str) -> list[tuple[str, dict[str, str]]]:
    """Every start tag of a page with its attributes, as a browser's parser sees them."""
    p = _Elements()
    p.feed(page)
    return p.found


def remote_references(page: str) -> list[str]:
    """Attributes and style rules of the page that would load something: anything but an
    inline ``data:`` image or an in-page ``#anchor``; script, link, iframe, object, embed,
    base elements; ``url(`` or ``@import`` in style."""
    bad = []
    for tag, attrs in elements(page):
        if tag in ("script", "link", "iframe", "object", "embed", "base", "frame"):
            bad.append(f"<{tag}>")
        for k, v in attrs.items():
            inline = v.startswith("data:image/png;base64,") or v.startswith("#")
            if (
                k in ("src", "href", "srcset", "poster", "action", "data", "background")
                and not inline
            ):
                bad.append(f"{tag}.{k}={v[:60]}")
            if k.startswith("on"):
                bad.append(f"{tag}.{k}")
            if k == "style" and ("url(" in v or "@import" in v):
                bad.append(f"{tag}.style")
    styles = re.findall(r"<style>(.*?)</style>", page, flags=re.S)
    bad += [f"style: {s[:40]}" for s in styles if "url(" in s or "@import" in s]
    return bad
