"""Stage ``train`` on a reduced cohort run through the real record -> preprocess chain.

2 subjects x 2 trials x 2 conditions are recorded by the synthetic rig and cleaned by the
``preprocess`` stage; the CDS learns from the 4 free trials (3 folds), the rest posture from all 8.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from _params import config

from analysis.lag import ConvergenceLag, LagParams, trial_lags
from learning.config import TrainConfig
from learning.demos import PARTS, build_demos
from learning.evaluation import LagDefinitions, analysis_window, lag_pair
from models.cds import CDS
from models.gated import GatedDS
from models.gmr import GMR
from models.model_io import load_model, read_header
from models.rest_posture import RestPostureModel
from models.seds import SEDS
from models.selection import kfold
from pipeline.config import ConfigError
from preprocessing.cohort import read_gaze, read_margins
from stages import SideOutputs
from stages.train import run
from tests.rrd import rrd_has_blueprint, rrd_summary

ROOT = Path(__file__).resolve().parents[1]
GRID = {"n_components": [2, 3], "objective": ["mse"], "max_iter": [150]}


LAGS = LagDefinitions(
    config("analysis.lag", LagParams), config("analysis.convergence", ConvergenceLag)
)


def _cfg() -> TrainConfig:
    return config(
        "train",
        TrainConfig,
        **{"rest_posture.n_components": 2, "selection.n_folds": 3, "selection.grid": GRID},
    )


@pytest.fixture(scope="module")
def clean_dir(tmp_path_factory) -> Path:
    from preprocessing import PreprocessConfig
    from sim.human import CohortConfig
    from stages.preprocess import run as preprocess
    from stages.record import record_cohort

    root = tmp_path_factory.mktemp("train_chain")
    record_cohort(config("record", CohortConfig, n_subjects=2, n_trials=2, seed=11), root / "raw")
    preprocess(
        root / "raw",
        root / "clean",
        root / "pre.json",
        None,
        config("preprocess", PreprocessConfig),
    )
    return root / "clean"


@pytest.fixture(scope="module")
def trained(clean_dir, tmp_path_factory):
    out = tmp_path_factory.mktemp("train_out")
    side = SideOutputs(out / "metrics" / "train.json", rerun=out / "train.rrd")
    metrics = run(clean_dir, out / "models", _cfg(), LAGS, side)
    return out, metrics


def test_demos_from_clean_tables(clean_dir):
    trials = pd.read_parquet(clean_dir / "trials.parquet")
    demos = build_demos(pd.read_parquet(clean_dir / "samples.parquet"), trials)
    assert len(demos) == int((~trials["rejected"]).sum()) == 8
    for d in demos:
        for state, cols in PARTS.values():
            assert d[state].shape == d[state + "_dot"].shape == (len(d["t"]), len(cols))
        assert d["q"].shape == (len(d["t"]), 4)
        # the attractors: palm at the target and hand at the grasp configuration at the grasp
        assert np.linalg.norm(d["xi_a"][-1]) < 0.02 * np.linalg.norm(d["xi_a"][0])
        assert np.linalg.norm(d["xi_h"][-1]) < 0.1 * np.linalg.norm(d["xi_h"][0])
        np.testing.assert_allclose(d["dt"], 0.04, rtol=1e-6)


def test_folds_split_trials_without_overlap():
    folds = kfold(23, 10, random_state=3)
    assert len(folds) == 10
    assert sorted(np.concatenate(folds).tolist()) == list(range(23))
    assert len(kfold(4, 10, 0)) == 4  # leave-one-trial-out with few trials


def test_metrics_keys_and_lag_reported(trained, clean_dir):
    out, m = trained
    on_disk = json.loads((out / "models" / "evaluation.json").read_text())
    assert on_disk["models"].keys() == m["models"].keys()
    # wall-clock times apart from the results (out/models is a function of the inputs alone)
    timing = json.loads((out / "models" / "timing" / "train.json").read_text())
    assert "fit_time_s" not in on_disk["models"]["arm"] and "timing_s" not in on_disk
    assert timing["evaluation"]["models"]["arm"]["fit_time_s"] == m["models"]["arm"]["fit_time_s"]
    selection = json.loads((out / "models" / "selection.json").read_text())
    assert "mean_fit_time_s" not in json.dumps(selection)
    assert "mean_fit_time_s" in json.dumps(timing["selection"])
    headline = json.loads((out / "metrics" / "train.json").read_text())  # the DVC metrics
    assert headline["models"]["arm"]["K"] == m["models"]["arm"]["K"]
    assert headline["cds"]["lag"]["human_conv_pct"] == pytest.approx(
        m["cds"]["lag"]["human_conv_pct"]
    )
    assert len(json.dumps(headline)) < len(json.dumps(on_disk)) / 5
    assert set(m["models"]) == {"eye", "arm", "hand", "coupling_ea", "coupling_ah", "rest_posture"}
    for part in PARTS:
        pm = m["models"][part]
        assert pm["K"] in GRID["n_components"]
        assert pm["stable"] and pm["max_eig_lyapunov"] < 0
        assert pm["fit_time_s"] > 0
        for split in ("train", "held_out"):
            assert np.isfinite(pm[split]["velocity_rmse"]) and pm[split]["velocity_rmse"] > 0
            # beside the all-samples figure, the one over moving samples (issue 13)
            assert 0.0 <= pm[split]["direction_error_moving"] < 2.0, (part, split)
        # the CDS's own DS in its CV folds (the gated eye at the human's phase), beside selection's
        assert 0.0 <= pm["cds_held_out"]["direction_error_moving"] < 2.0, part
        # mean |1 - cos| is 1 for directions at random: every model does better on its own
        # demonstrations, and the arm (smooth, no fixations) much better on held-out ones too
        assert pm["train"]["direction_error"] < 1.0, part
    assert max(m["models"]["arm"][s]["direction_error"] for s in ("train", "held_out")) < 0.4
    assert m["n_trials"] == {"cds": 4, "rest_posture": 8, "all": 8}
    rp = m["models"]["rest_posture"]
    assert rp["frame"] == "target" and len(rp["held_out"]["rmse_per_joint_rad"]) == 4
    assert 0 < rp["train"]["rmse_rad"] < 0.2
    lag = m["cds"]["lag"]
    # the human lag of train is the analyze stage's (with the margins), on the same free trials
    trials, samples = (pd.read_parquet(clean_dir / f) for f in ("trials.parquet",
                                                                 "samples.parquet"))  # fmt: skip
    lags = trial_lags(samples, trials, LAGS.analysis, read_margins(clean_dir), read_gaze(clean_dir))
    free = lags.loc[lags.condition == "free", "lag_target"]
    assert lag["human_analysis_pct"] == pytest.approx(free.mean(), abs=1e-9)
    assert np.isfinite(lag["rollout_held_out_conv_pct"]) and lag["rollout_held_out_conv_pct"] > 0
    # both lag definitions are defined for every rollout (no tail fit on its search bound)
    for split in ("held_out_rollouts", "train_rollouts"):
        r = m["cds"][split]
        assert r["lag_defined"] == {"analysis": r["n"], "conv": r["n"]}, split
    print(
        f"\n[train] lag: rollout {lag['rollout_held_out_conv_pct']:.1f} %, "
        f"human {lag['human_conv_pct']:.1f} % (5 % thresholds)"
    )


def test_the_analysis_lag_sees_a_rollout_up_to_its_grasp_and_a_rest_as_long_as_the_demo():
    """A rollout 30 demo durations long gives the arm-arrival tail fit too coarse a search
    grid (it lands on its bound); the window ends one demo length after the arm is within its
    tolerance, and the lag it gives does not depend on how long the rollout runs."""
    t = np.arange(0, 36.0, 0.04)
    s = np.clip(t / 1.2, 0.0, 1.0)
    r = 0.33 * (1.0 - (10 * s**3 - 15 * s**4 + 6 * s**5))  # minimum-jerk reach, then rest
    xi_a = np.column_stack([r, 0 * r, 0 * r])
    xi_e = np.column_stack([np.where(t < 0.5, 220.0, 0.0), 0 * t])  # saccade at 0.5 s
    n = analysis_window(xi_a, 1e-4, 31)
    assert t[n - 31] == pytest.approx(1.2) and n == 31 + 30
    assert analysis_window(xi_a, -1.0, 31) == len(t)  # never within tolerance: all of it
    _, lag_win = lag_pair(t, xi_e, xi_a, LAGS, n)
    _, lag_short = lag_pair(t[: n + 20], xi_e[: n + 20], xi_a[: n + 20], LAGS, n)
    assert lag_win == lag_short and lag_win == pytest.approx(100 * 0.5 / 1.2, abs=3)


def test_cds_reaches_all_three_attractors_on_cleaned_cohort(trained):
    _, m = trained
    for split in ("train_rollouts", "held_out_rollouts"):
        r = m["cds"][split]
        assert r["n"] == 4
        assert r["all_reached"], (split, r)
    tol = m["cds"]["tolerances"]  # of the final model (each fold model has its own)
    for part in PARTS:
        assert m["cds"]["train_rollouts"]["max_end_norm"][part] <= tol[part]


def test_model_files_load_back_and_agree(trained, clean_dir):
    out, _ = trained
    models = out / "models"
    cds = load_model(models / "cds.npz")
    assert isinstance(cds, CDS)
    assert read_header(models / "cds.npz")["created_by"] == "stages.train"
    for part in PARTS:
        ds = load_model(models / f"{part}.npz")
        if part == "eye":  # params.yaml train.cds.eye_model: gated (a SEDS field and its gate)
            assert isinstance(ds, GatedDS) and cds.gated
            assert (ds.rate_, ds.threshold_, ds.width_) == (
                cds.eye_.rate_,
                cds.eye_.threshold_,
                cds.eye_.width_,
            )
            ds, model_ds = ds.ds_, cds.eye_field_
        else:
            model_ds = getattr(cds, f"{part}_")
        assert isinstance(ds, SEDS)
        np.testing.assert_allclose(ds.A_, model_ds.A_)
    assert isinstance(load_model(models / "coupling_ea.npz"), GMR)
    rest = load_model(models / "rest_posture.npz")
    assert isinstance(rest, RestPostureModel)
    demos = build_demos(
        pd.read_parquet(clean_dir / "samples.parquet"),
        pd.read_parquet(clean_dir / "trials.parquet"),
    )
    q_hat = rest.predict(demos[0]["xi_a"])
    assert q_hat.shape == (len(demos[0]["t"]), 4) and np.all(np.isfinite(q_hat))
    d = demos[0]
    r = cds.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], 400)
    assert np.linalg.norm(r.xi_a[-1]) < 0.05 * np.linalg.norm(r.xi_a[0])


def test_selection_json(trained):
    out, _ = trained
    sel = json.loads((out / "models" / "selection.json").read_text())
    assert sel["metric"] == "trajectory_rmse" and sel["n_folds"] == 3
    ids = [t for f in sel["folds"] for t in f]
    assert len(ids) == len(set(ids)) == 4
    for part in PARTS:
        rows = sel["parts"][part]["results"]
        assert len(rows) == 2
        best = min(rows, key=lambda r: r["mean_rmse"])
        assert sel["parts"][part]["best_score"] == best["mean_rmse"]
        assert all(r["all_stable"] for r in rows)


def test_rerun_view(trained):
    out, _ = trained
    path = out / "train.rrd"
    assert rrd_has_blueprint(path)
    ents = rrd_summary(path)
    for e in (
        "/eye/data",
        "/eye/gaussians",
        "/eye/field",
        "/eye/reproductions",
        "/arm/gaussians",
        "/arm/streamlines",
        "/hand/gaussians",
        "/coupling_ea/regression",
        "/coupling_ah/gaussians",
        "/rest_posture/trunk_yaw/gaussians",
    ):
        assert e in ents, e
    assert any(e.startswith("/cds/arm/") and "t" in v["timelines"] for e, v in ents.items())


def test_bad_config_names_the_key():
    with pytest.raises(ConfigError, match=r"train\.selection\.grid\.bogus: unknown key"):
        config("train", TrainConfig, **{"selection.grid.bogus": [1]})
    with pytest.raises(ConfigError, match=r"train\.sedz: unknown key"):
        config("train", TrainConfig, sedz={})
    with pytest.raises(ConfigError, match=r"train\.rest_posture\.frame: must be one of"):
        config("train", TrainConfig, **{"rest_posture.frame": "camera"})
    # an option is chosen by the grid or fixed, never both (a value that would do nothing)
    with pytest.raises(ConfigError, match=r"train\.seds\.n_components: unknown key"):
        config("train", TrainConfig, **{"seds.n_components": 2})


def test_missing_clean_tables_clear_error(tmp_path):
    with pytest.raises(FileNotFoundError, match="run the preprocess stage"):
        run(tmp_path, tmp_path / "m", _cfg(), LAGS, SideOutputs(tmp_path / "t.json"))


@pytest.mark.slow
def test_the_trained_models_grasp_on_the_robot(trained, tmp_path):
    """The chain's own models, not a synthetic CDS, drive the simulated iCub: a free reach and
    an obstacle reach from the validate stage succeed with them (a model change that fits the
    demonstrations but stops short on the robot fails here)."""
    from analysis.lag import ConvergenceLag
    from stages.validate import ValidateConfig
    from stages.validate import run as validate

    out, _ = trained
    d_safety = tmp_path / "d_safety.json"
    d_safety.write_text(json.dumps({"mean_m": 0.142, "sd_m": 0.01, "n_trials": 24}))
    cfg = config(
        "validate",
        ValidateConfig,
        n_trials=1,
        seed=0,
        rerun_trials=0,
        scenarios=["free", "obstacle"],
    )
    m = validate(
        out / "models", tmp_path / "trials", cfg, config("analysis.convergence", ConvergenceLag),
        SideOutputs(tmp_path / "m.json"), "cds", d_safety,
    )  # fmt: skip
    rows = pd.read_parquet(tmp_path / "trials" / "cds.parquet").set_index("scenario")
    for scenario in ("free", "obstacle"):
        assert rows.loc[scenario, "success"], (scenario, rows.loc[scenario, "cause"])
        assert rows.loc[scenario, "final_arm_error_m"] < 0.03
    assert rows.loc["obstacle", "min_obstacle_clearance_m"] > 0.0
    assert m["n_trials"] == 2


def test_every_trained_ds_converges_from_starts_off_the_demos(trained, clean_dir):
    """Each DS of the trained CDS alone, from starts at 1.5 times its demos' mean start distance
    in seeded random directions, is within 5 % of its attractor (in its Lyapunov metric) after
    5 mean demonstration durations. The robot starts off the demos (another retinal error, a
    via-point); a DS that crawls there holds the arm short through the coupling (the eye of
    the models merge did, at ~0.02/s)."""
    out, _ = trained
    cds = load_model(out / "models" / "cds.npz")
    trials = pd.read_parquet(clean_dir / "trials.parquet")
    demos = [
        d
        for d in build_demos(pd.read_parquet(clean_dir / "samples.parquet"), trials)
        if d["condition"] == "free"
    ]
    duration = float(np.mean([d["t"][-1] - d["t"][0] for d in demos]))
    rng = np.random.default_rng(0)
    for part, (state, _) in PARTS.items():
        ds = cds.eye_field_ if part == "eye" else getattr(cds, f"{part}_")
        r0 = 1.5 * float(np.mean([np.linalg.norm(d[state][0]) for d in demos]))
        x0 = rng.normal(size=(16, ds.n_dims_))
        x0 *= r0 / np.linalg.norm(x0, axis=1, keepdims=True)
        h = ds.stable_dt()
        end = ds.rollout(x0, h, int(np.ceil(5.0 * duration / h)))[-1]
        ratio = np.sqrt(ds.lyapunov_value(end) / ds.lyapunov_value(x0))
        assert ratio.max() < 0.05, (part, ratio.max())
