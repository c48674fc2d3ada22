"""Held-out evaluation of the CDS on a clean cohort (issue 13, items 1-2): ours beside the paper's.

Standalone, so that the train stage can be rewritten around it. On the free trials of
``<clean>/samples.parquet`` (kept trials of ``trials.parquet``), with the train stage's folds
(seeded k-fold over trials), each model is fitted once per fold and rolled out from each held-out
trial's first sample (Algorithm 1, ``factor`` times the trial's duration); one more fit on all
trials gives the training rollouts. Models: ``ours`` (:class:`models.cds.CDS` with
``HUMAN_TIMING``: gated eye, phase-aware coupling, data time constants) and ``paper`` (the same
library with the :class:`~models.cds.CDSConfig` defaults: the paper's first-order eye, the
peer). Main's CDS before issue 13 is not kept as code; its figures on the default cohort are
those of its ``out/metrics/train.json`` (held-out lag 11.9 % by the analysis definition, 23.1 %
by convergence, against 45.8 % / 60.3 % for the humans; see the issue).

Figures (mean over trials unless said):

* gaze-arm lag, the analysis stage's definition (gaze entry under ``fixation_threshold_px`` for
  ``min_dwell_s``; arm arrival by the quintic-tail fit; :mod:`analysis.lag`) and the 5 %
  convergence definition, of the rollouts and of the same human trials;
* peak aperture time in % of the reach (arm arrival); aperture = projection of the hand state on
  the opening direction ``open - rest`` of ``params.yaml`` ``record.hand``;
* direction error (mean ``|1 - cos|``) and velocity RMSE at the human samples, all samples and
  moving samples (speed over ``moving_fraction`` of the trial's peak), of each DS's own field
  (``ds``: the eye field times its gate at the human's phase; what the train stage reports) and of
  Algorithm 1 at the human's states (``cds``: the slaves driven through their couplings);
* rollouts that reach all three attractors (norm under the model's tolerances at the end);
* numerical warnings raised while fitting and rolling out.

Printed, and written to ``out/bench/eval_cds.json`` (ours / paper rows, DESIGN.md format) and
``out/bench/eval_cds_details.json``. Run:

    .venv/bin/python benchmarks/eval_cds.py [--clean data/clean] [--folds 10] [--quick]
        [--models ours,paper] [--set KEY=VALUE ...] [--name eval_cds]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
import pandas as pd
import yaml
from _common import OUT, row, write
from threadpoolctl import threadpool_limits

from analysis.lag import LagParams, arm_arrival_time, first_entry_time
from models.cds import CDS, HUMAN_TIMING, CDSConfig, convergence_lag

PARTS = {
    "xi_e": ("xi_e_u", "xi_e_v"),
    "xi_a": ("xi_a_x", "xi_a_y", "xi_a_z"),
    "xi_h": tuple(f"xi_h_{i}" for i in range(9)),
}
ROOT = Path(__file__).resolve().parents[1]


def load_demos(clean: Path, conditions=("free",)) -> list[dict]:
    """One demo per kept trial of the given conditions, as the train stage builds them."""
    samples = pd.read_parquet(clean / "samples.parquet")
    trials = pd.read_parquet(clean / "trials.parquet")
    kept = set(trials.loc[~trials["rejected"].astype(bool), "trial_id"].astype(str))
    demos = []
    for tid, g in samples.groupby("trial_id", sort=True):
        if str(tid) not in kept or len(g) < 4 or str(g["condition"].iloc[0]) not in conditions:
            continue
        g = g.sort_values("t")
        t = g["t"].to_numpy(float)
        d = {"trial_id": str(tid), "t": t - t[0], "dt": float(np.median(np.diff(t)))}
        for key, cols in PARTS.items():
            d[key] = g[list(cols)].to_numpy(float)
            d[key + "_dot"] = g[[c.replace(key, key + "_dot", 1) for c in cols]].to_numpy(float)
        if all(np.isfinite(v).all() for k, v in d.items() if k.startswith("xi")):
            demos.append(d)
    return demos


def fold_indices(n: int, n_folds: int, seed: int) -> list[np.ndarray]:
    """The train stage's seeded k-fold split of n trials."""
    k = max(2, min(n_folds, n))
    order = np.random.default_rng(seed).permutation(n)
    return [np.sort(f) for f in np.array_split(order, k)]


def aperture_direction() -> np.ndarray:
    """``open - rest`` of the synthetic rig's hand (params.yaml record.hand)."""
    hand = yaml.safe_load((ROOT / "params.yaml").read_text())["record"]["hand"]
    return np.asarray(hand["open"], float) - np.asarray(hand["rest"], float)


def lags(t, xi_e, xi_a, lag: LagParams) -> dict:
    """Both lag definitions (%), the arm arrival (s)."""
    conv = convergence_lag(xi_e, xi_a, float(t[1] - t[0]), 0.05)
    t_g = first_entry_time(t, np.linalg.norm(xi_e, axis=1), lag.fixation_threshold_px,
                           lag.min_dwell_s, lag.gaze_crossing)  # fmt: skip
    t_a = arm_arrival_time(t, xi_a, lag.arm_method, lag.arm_tail_fraction, lag.arm_speed_fraction)
    analysis = 100.0 * t_g / t_a if t_a > 0 and math.isfinite(t_g) else math.nan
    return {"lag_analysis": analysis, "lag_conv": conv, "t_arm": t_a}


def aperture_peak(t, xi_h, t_arm, u) -> float:
    """Time of the peak aperture in % of the reach."""
    return 100.0 * float(t[int(np.argmax(xi_h @ u))]) / t_arm if t_arm > 0 else math.nan


def _phase(model, d) -> np.ndarray | None:
    return model.eye_.phase(d["t"]) if getattr(model, "gated", False) else None


def velocities(model, d) -> dict:
    """Each DS's field (``ds``) and Algorithm 1 (``cds``) at the human states of a demo."""
    ph = _phase(model, d)
    if isinstance(model, CDS):
        v_e, v_a, v_h = model.predict_velocities(d["xi_e"], d["xi_a"], d["xi_h"], ph)
        return {
            "ds": {"xi_e": v_e, "xi_a": model.arm_.predict(d["xi_a"]),
                   "xi_h": model.hand_.predict(d["xi_h"])},
            "cds": {"xi_e": v_e, "xi_a": v_a, "xi_h": v_h},
        }  # fmt: skip
    pe = np.linalg.norm(d["xi_e"], axis=1, keepdims=True)
    pa = np.linalg.norm(d["xi_a"], axis=1, keepdims=True)
    xa_des = model.coupling_ea_.predict(pe) - model.offset_a_
    xh_des = model.coupling_ah_.predict(pa) - model.offset_h_
    cfg = model._cfg
    ds = {k: getattr(model, p).predict(d[k]) for k, p in (("xi_e", "eye_"), ("xi_a", "arm_"),
                                                            ("xi_h", "hand_"))}  # fmt: skip
    cds = {
        "xi_e": ds["xi_e"],
        "xi_a": cfg.alpha_a * model.arm_.predict(cfg.beta_a * (d["xi_a"] - xa_des)),
        "xi_h": cfg.alpha_h * model.hand_.predict(cfg.beta_h * (d["xi_h"] - xh_des)),
    }
    return {"ds": ds, "cds": cds}


def direction_error(v_hat, v, mask=None) -> float:
    nv, nh = np.linalg.norm(v, axis=1), np.linalg.norm(v_hat, axis=1)
    ok = (nv > 1e-9) & (nh > 0)
    if mask is not None:
        ok &= mask
    cos = np.sum(v_hat[ok] * v[ok], axis=1) / (nv[ok] * nh[ok])
    return float(np.mean(np.abs(1.0 - cos))) if ok.any() else math.nan


def rmse(v_hat, v, mask=None) -> float:
    e = np.sqrt(np.mean((v_hat - v) ** 2, axis=1))
    return float(np.mean(e if mask is None else e[mask]))


def rollout_row(model, d, factor, lag, u) -> dict:
    n = math.ceil(factor * (len(d["xi_e"]) - 1))
    r = model.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], n)
    out = lags(r.t, r.xi_e, r.xi_a, lag)
    out["aperture_peak"] = aperture_peak(r.t, r.xi_h, out["t_arm"], u)
    ends = [float(np.linalg.norm(x[-1])) for x in (r.xi_e, r.xi_a, r.xi_h)]
    tols = (model.eye_tol_, model.arm_tol_, model.hand_tol_)
    out["end_norms"] = ends
    out["reached"] = all(e <= tol for e, tol in zip(ends, tols, strict=True))
    return out


def run_model(make, demos, folds, factor, lag, u, moving_fraction) -> dict:
    """CV rollouts and velocity figures of one model; the final fit's training rollouts."""
    caught: list[str] = []
    out: dict = {"held_out": {"rows": [], "vel": []}, "train": {"rows": [], "vel": []}}
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as w:
        warnings.simplefilter("always")
        splits = [(sorted(set(range(len(demos))) - set(f.tolist())), f.tolist()) for f in folds]
        splits.append((list(range(len(demos))), None))
        for train_idx, test_idx in splits:
            model = make().fit([demos[i] for i in train_idx])
            key = "train" if test_idx is None else "held_out"
            for i in train_idx if test_idx is None else test_idx:
                d = demos[i]
                out[key]["rows"].append(rollout_row(model, d, factor, lag, u))
                out[key]["vel"].append((velocities(model, d), d))
        caught = sorted({f"{x.category.__name__}: {str(x.message)[:80]}" for x in w})
    out["time_s"] = time.perf_counter() - t0
    res: dict = {"warnings": caught, "time_s": out["time_s"]}
    for key in ("held_out", "train"):
        rows = out[key]["rows"]
        ap = np.array([r["aperture_peak"] for r in rows])
        s = {
            "n": len(rows),
            "reached_all": int(sum(r["reached"] for r in rows)),
            "lag_analysis_pct": float(np.nanmean([r["lag_analysis"] for r in rows])),
            "lag_conv_pct": float(np.nanmean([r["lag_conv"] for r in rows])),
            "t_arm_s": float(np.nanmean([r["t_arm"] for r in rows])),
            "aperture_peak_pct": float(np.nanmean(ap)),
            "aperture_peak_in_60_80": float(np.mean((ap >= 60) & (ap <= 80))),
            "max_end_norm": [float(max(r["end_norms"][j] for r in rows)) for j in range(3)],
        }
        for kind in ("ds", "cds"):
            for part in PARTS:
                vh = np.vstack([v[kind][part] for v, _ in out[key]["vel"]])
                vv = np.vstack([d[part + "_dot"] for _, d in out[key]["vel"]])
                mov = np.concatenate([
                    np.linalg.norm(d[part + "_dot"], axis=1)
                    > moving_fraction * np.linalg.norm(d[part + "_dot"], axis=1).max()
                    for _, d in out[key]["vel"]
                ])  # fmt: skip
                s[f"{kind}_{part}"] = {
                    "direction_error_all": direction_error(vh, vv),
                    "direction_error_moving": direction_error(vh, vv, mov),
                    "velocity_rmse_all": rmse(vh, vv),
                    "velocity_rmse_moving": rmse(vh, vv, mov),
                }
        res[key] = s
    return res


def human(demos, lag, u) -> dict:
    L = [lags(d["t"], d["xi_e"], d["xi_a"], lag) for d in demos]
    ap = [aperture_peak(d["t"], d["xi_h"], x["t_arm"], u) for d, x in zip(demos, L, strict=True)]
    return {
        "lag_analysis_pct": float(np.nanmean([x["lag_analysis"] for x in L])),
        "lag_conv_pct": float(np.nanmean([x["lag_conv"] for x in L])),
        "t_arm_s": float(np.nanmean([x["t_arm"] for x in L])),
        "aperture_peak_pct": float(np.nanmean(ap)),
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--clean", type=Path, default=ROOT / "data" / "clean")
    p.add_argument("--folds", type=int, default=10)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--factor", type=float, default=30.0)
    p.add_argument("--moving-fraction", type=float, default=0.2)
    p.add_argument("--models", default="ours,paper")
    p.add_argument("--name", default="eval_cds")
    p.add_argument("--quick", action="store_true", help="4 folds")
    p.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE",
        help="CDSConfig field of ours (YAML value), e.g. --set arm_lyapunov=euclidean",
    )  # fmt: skip
    a = p.parse_args()
    overrides = {k: yaml.safe_load(v) for k, v in (s.split("=", 1) for s in a.set)}
    overrides = {k: tuple(v) if isinstance(v, list) else v for k, v in overrides.items()}
    demos = load_demos(a.clean)
    folds = fold_indices(len(demos), 4 if a.quick else a.folds, a.seed)
    lag = LagParams(**yaml.safe_load((ROOT / "params.yaml").read_text())["analysis"]["lag"])
    u = aperture_direction()
    ours = {**HUMAN_TIMING, **overrides}
    makers = {
        "ours": lambda: CDS(CDSConfig(**ours)),
        "paper": lambda: CDS(CDSConfig(**overrides)),
    }
    results = {"human": human(demos, lag, u), "n_trials": len(demos), "n_folds": len(folds),
               "ours_config": {**CDSConfig().__dict__, **ours}}  # fmt: skip
    with threadpool_limits(limits=1):
        for name in a.models.split(","):
            results[name] = run_model(makers[name], demos, folds, a.factor, lag, u,
                                      a.moving_fraction)  # fmt: skip
            show(name, results[name], results["human"])
    rows = []
    peer = results.get("paper")
    h = results["human"]
    for split in ("held_out", "train") if "ours" in results else ():  # rows: ours vs paper
        o = results["ours"][split]
        q = peer[split] if peer else None

        def r(metric, unit, f, hib=False, o=o, q=q, split=split):
            rows.append(row(f"cds_{split}_{metric}", unit, f(o), f(q) if q else None,
                            "cds paper defaults" if q else None, higher_is_better=hib))  # fmt: skip

        r(
            "lag_analysis_gap_to_human",
            "pp",
            lambda s: abs(s["lag_analysis_pct"] - h["lag_analysis_pct"]),
        )
        r("lag_conv_gap_to_human", "pp", lambda s: abs(s["lag_conv_pct"] - h["lag_conv_pct"]))
        r("aperture_peak_in_60_80", "fraction", lambda s: s["aperture_peak_in_60_80"], True)
        r("reached_all_three", "fraction", lambda s: s["reached_all"] / s["n"], True)
        for part in PARTS:
            r(
                f"{part}_direction_error_moving",
                "1-cos",
                lambda s, part=part: s[f"ds_{part}"]["direction_error_moving"],
            )
            r(
                f"{part}_direction_error_all",
                "1-cos",
                lambda s, part=part: s[f"ds_{part}"]["direction_error_all"],
            )
            r(f"{part}_velocity_rmse_moving", "units/s",
              lambda s, part=part: s[f"ds_{part}"]["velocity_rmse_moving"])  # fmt: skip
    write(a.name, rows)
    OUT.mkdir(parents=True, exist_ok=True)
    (OUT / f"{a.name}_details.json").write_text(json.dumps(results, indent=1, default=str))


def show(name: str, res: dict, h: dict) -> None:
    print(f"== {name} ({res['time_s']:.0f} s)  human: lag {h['lag_analysis_pct']:.1f} % "
          f"(conv {h['lag_conv_pct']:.1f} %), arm {h['t_arm_s']:.2f} s, aperture peak "
          f"{h['aperture_peak_pct']:.0f} %;  warnings {res['warnings']}")  # fmt: skip
    for split in ("held_out", "train"):
        s = res[split]
        print(f"  {split:8s} lag {s['lag_analysis_pct']:.1f} % (conv {s['lag_conv_pct']:.1f} %) "
              f"arm {s['t_arm_s']:.2f} s aperture {s['aperture_peak_pct']:.0f} % "
              f"(in 60-80: {s['aperture_peak_in_60_80']:.2f}) "
              f"reached {s['reached_all']}/{s['n']}")  # fmt: skip
        for kind in ("ds", "cds"):
            for part in PARTS:
                v = s[f"{kind}_{part}"]
                print(f"     {kind:3s} {part} dir all {v['direction_error_all']:.3f} moving "
                      f"{v['direction_error_moving']:.3f} | rmse all {v['velocity_rmse_all']:.4g} "
                      f"moving {v['velocity_rmse_moving']:.4g}")  # fmt: skip


if __name__ == "__main__":
    main()
