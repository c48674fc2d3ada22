"""Stages ``train_dmp`` and ``validate_dmp`` at reduced size: files, rows, metrics, view,
failed items as rows, and the CLI's wiring (params, DVC declarations)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _dmp import synthetic_demos, write_models
from _params import config, world_config

from learning.dmp_demos import TrainDmpConfig
from models.dmp import GraspPrimitives
from models.model_io import load_model, read_header
from pipeline.executors import Failure
from sim.robot.hand import MOTOR_RANGES
from sim.robot.trials import ROW_COLUMNS
from stages import SideOutputs
from stages.train_dmp import FILES
from stages.train_dmp import run as train_dmp
from stages.validate_dmp import ValidateDmpConfig, ablation_indices, scene_items
from stages.validate_dmp import run as validate_dmp
from tests.rrd import rrd_summary

ROOT = Path(__file__).resolve().parents[1]


def _clean(folder: Path) -> Path:
    """Clean tables holding the synthetic demonstrations as free trials (and one rejected)."""
    rows, trials = [], []
    for k, d in enumerate(synthetic_demos(4)):
        tid = f"S01_T{k:02d}_free"
        world = d["hand"]
        table = world @ np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
        closure = 1.0 - d["opening"]
        for i, t in enumerate(d["t"]):
            r = {"trial_id": tid, "condition": "free", "t": t}
            r.update(hand_x=table[i, 0], hand_y=table[i, 1], hand_z=table[i, 2])
            q = MOTOR_RANGES[:, 0] + closure[i] * (MOTOR_RANGES[:, 1] - MOTOR_RANGES[:, 0])
            r.update({f"q_h_{j}": q[j] for j in range(9)})
            rows.append(r)
        trials.append({"trial_id": tid, "condition": "free", "rejected": k == 3})
    folder.mkdir(parents=True, exist_ok=True)
    pd.DataFrame(trials).to_parquet(folder / "trials.parquet")
    pd.DataFrame(rows).to_parquet(folder / "samples.parquet")
    return folder


def test_train_dmp_writes_both_models_without_pickle(tmp_path):
    m = train_dmp(
        _clean(tmp_path / "clean"),
        tmp_path / "models",
        tmp_path / "m.json",
        config("train_dmp", TrainDmpConfig),
    )
    assert m["n_demos"] == 3  # the rejected trial is left out
    for key, name in FILES.items():
        head = read_header(tmp_path / "models" / name)
        assert head["class"] == "GraspPrimitives" and head["created_by"] == "stages.train_dmp"
        model = load_model(tmp_path / "models" / name)
        assert isinstance(model, GraspPrimitives) and model.task_frame == (key == "ecvd")
    assert json.loads((tmp_path / "m.json").read_text())["reproduction"]["ecvd"]


def _cfg(**changes) -> ValidateDmpConfig:
    base = {
        "scenes.n_scenes": 2,
        "methods": ["via_points"],
        "check_methods": [],
        "ablations": [],
        "ablation_scenes": 0,
        "rerun_scenes": [1],
    }
    return config("validate_dmp", ValidateDmpConfig, **{**base, **changes})


def test_items_cover_seeds_methods_and_ablations():
    cfg = config(
        "validate_dmp",
        ValidateDmpConfig,
        **{"scenes.n_scenes": 3, "ablation_scenes": 2, "rerun_scenes": [0]},
    )
    spread = sorted(ablation_indices(15, 45))
    assert ablation_indices(2, 3) == {0, 2} and len(spread) == 15 and spread[::14] == [0, 44]
    assert set(np.diff(spread)) <= {3, 4}
    assert ablation_indices(45, 45) == set(range(45)) and ablation_indices(0, 45) == set()
    items = scene_items(cfg, world_config(), "models")
    assert [(it.scene.seed, it.scene.index) for it in items] == [
        (cfg.seed, 0), (cfg.seed, 1), (cfg.seed, 2),
        (cfg.check_seed, 0), (cfg.check_seed, 1), (cfg.check_seed, 2),
    ]  # fmt: skip
    assert items[0].methods == (*cfg.methods, *cfg.ablations)
    assert items[1].methods == cfg.methods  # scene 1 is not among the ablated
    assert items[2].methods == (*cfg.methods, *cfg.ablations)
    assert items[3].methods == cfg.check_methods
    assert [it.keep_logs for it in items] == [True, False, False, False, False, False]


def test_a_failed_item_becomes_failed_rows(tmp_path):
    models = write_models(tmp_path)
    seen = {}

    def failing_map(fn, items, *, keys=None, on_failure=None):
        seen["keys"] = keys
        return [
            on_failure(it, Failure(k, "timeout", "ran too long"))
            for it, k in zip(items, keys, strict=True)
        ]

    m = validate_dmp(
        models, tmp_path, _cfg(methods=["via_points", "dmp"]), world_config(),
        SideOutputs(tmp_path / "m.json"), failing_map,
    )  # fmt: skip
    assert seen["keys"] == ["seed0/scene_00", "seed0/scene_01"]
    table = pd.read_parquet(tmp_path / "dmp.parquet")
    timing = pd.read_parquet(tmp_path / "timing" / "dmp.parquet")
    assert set(table.columns) | set(timing.columns) == set(ROW_COLUMNS) and len(table) == 4
    assert "wall_time_s" in timing.columns and "wall_time_s" not in table.columns
    assert (table["failure"] == "other").all() and table["cause"].str.contains("timeout").all()
    assert m["seeds"]["0"]["dmp"]["failures"]["other"] == 2


@pytest.mark.slow
def test_validate_dmp_writes_rows_metrics_and_view(tmp_path):
    models = write_models(tmp_path / "models")
    cfg = _cfg(methods=["via_points", "ecvd_dmp"], **{"scenes.n_scenes": 1, "rerun_scenes": [0]})
    side = SideOutputs(tmp_path / "m.json", rerun=tmp_path / "v.rrd")
    m = validate_dmp(models, tmp_path / "trials", cfg, world_config(), side)
    table = pd.read_parquet(tmp_path / "trials" / "dmp.parquet")
    assert set(table.columns) < set(ROW_COLUMNS) and len(table) == 2
    assert set(table["method"]) == {"via_points", "ecvd_dmp"}
    assert (table["experiment"] == "dmp").all() and (table["scenario"] == "scene_00").all()
    assert set(m["seeds"]["0"]) == {"via_points", "ecvd_dmp"}
    assert m["paper"]["ecvd_dmp"]["success_rate"] == pytest.approx(0.93)
    assert m["vision"]["n_scenes"] == 1 and m["vision"]["p90_error_m_max"] < 0.01
    assert m["timing"]["n_trials"] == 2 and m["timing"]["real_time_factor"] > 0
    head = json.loads((tmp_path / "m.json").read_text())  # the DVC metrics: headline figures
    assert (
        head["seeds"]["0"]["ecvd_dmp"]["success_rate"]
        == m["seeds"]["0"]["ecvd_dmp"]["success_rate"]
    )
    assert "paper" not in head and len(json.dumps(head)) < len(json.dumps(m)) / 3
    assert "timing" not in head  # machine figures stay out of what dvc.lock hashes
    summary = json.loads((tmp_path / "trials" / "dmp_summary.json").read_text())
    assert "timing" not in summary and summary["paper"] == m["paper"]
    ents = rrd_summary(tmp_path / "v.rrd")
    for e in (
        "/scene_00/camera_left/image",
        "/scene_00/descriptors/seen/target",
        "/scene_00/descriptors/oracle",
        "/scene_00/hand_field",
        "/scene_00/methods/ecvd_dmp/planned",
        "/scene_00/methods/via_points/executed",
        "/scene_00/methods/ecvd_dmp/palm",
    ):
        assert e in ents, sorted(ents)


def test_params_check_passes_and_dvc_declares_the_dmp_stages():
    import yaml

    from pipeline.cli import STAGES, stage_configs
    from pipeline.params_check import check_params

    assert "train_dmp" in STAGES and "validate_dmp" in STAGES and "dmp" not in STAGES
    _, problems = check_params(ROOT / "params.yaml", ROOT / "dvc.yaml", STAGES, stage_configs)
    assert problems == []
    dvc = yaml.safe_load((ROOT / "dvc.yaml").read_text())["stages"]
    assert "out/models/dmp_ecvd.npz" in dvc["train_dmp"]["outs"]
    assert "out/models/dmp_ecvd.npz" in dvc["validate_dmp"]["deps"]
    assert "out/trials/dmp.parquet" in dvc["validate_dmp"]["outs"]


def test_validate_dmp_checkpoints_its_scenes_salted_by_the_models(tmp_path):
    """The longest stage resumes an interrupted run: the CLI gives it a checkpoint of finished
    scenes (only stages that declare INPUTS get one), and retrained models miss it."""
    import argparse
    import os

    from pipeline.cli import _checkpoint, stage_module

    assert stage_module("validate_dmp").INPUTS == ("models",)
    models = write_models(tmp_path / "models")
    args = argparse.Namespace(models=models, checkpoint=tmp_path / "ck")
    before = _checkpoint("validate_dmp", args, {"cfg": _cfg()}).salt
    assert _checkpoint("validate_dmp", args, {"cfg": _cfg()}).salt == before
    f = next(Path(models).glob("*.npz"))
    os.utime(f, ns=(f.stat().st_atime_ns, f.stat().st_mtime_ns + 10**9))
    assert _checkpoint("validate_dmp", args, {"cfg": _cfg()}).salt != before
