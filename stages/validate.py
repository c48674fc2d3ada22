"""Stage ``validate`` (experiment ``cds``): PyBullet trials of the learned CDS on a simulated iCub.

Loads the trained models (``<models>/cds.npz``, ``rest_posture.npz``), runs ``n_trials`` seeded
trials per scenario (``free``, ``obstacle``, ``target_perturbed``, ``obstacle_perturbed``;
:mod:`sim.robot.trials`) through ``map_fn`` (in parallel; every trial is deterministic in its
seed and rebuilds its world, so the table is the same for any number of workers) and writes

* ``<out>/<experiment>.parquet``: one row per trial (:data:`sim.robot.trials.ROW_COLUMNS`);
* the metrics JSON: per scenario n, success rate, failure counts, clearance, gaze-arm lag,
  controller time per step, re-plan latency, and the issue's done criteria;
* a Rerun recording of ``rerun_trials`` representative trials per scenario: the robot (a box per
  link, per-step link transforms), the objects (cylinders), the gaze ray, the palm path, the
  ``||xi_e||``, ``||xi_a||``, ``||xi_h||`` time series and the perturbation markers, with a
  blueprint that puts the 3D view beside the state plots.

``d_safety`` for the via-points is the analysis stage's human ``d_safety.mean`` (from
``analysis.json`` when given) times ``d_safety_scale`` (1/2, section V), else ``d_safety``.
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import sys
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from sim.robot.grasp_check import FAILURE_CLASSES
from sim.robot.planning import d_safety_from_analysis
from sim.robot.trials import (
    ROW_COLUMNS,
    SCENARIOS,
    TrialConfig,
    TrialModels,
    TrialSpec,
    run_trial,
)
from stages.atomic import atomic_path, write_json, write_parquet

__all__ = ["ValidateConfig", "ValidateConfigError", "load_models", "main", "run", "summarise"]

MapFn = Callable[[Callable, Sequence], list]
PERTURBED: tuple[str, ...] = ("target_perturbed", "obstacle_perturbed")
HUMAN_LAG_PCT = 45.0  # Lukic et al. section III.B: 44.45 % (obstacle), 46.69 % (free)


class ValidateConfigError(ValueError):
    """A ``validate`` params section that cannot be used; the message names the key."""


@dataclass(frozen=True)
class ValidateConfig:
    """The ``validate`` params section (typed). Sub-sections ``planning``, ``controller``,
    ``trials`` map onto :class:`PlanningConfig`, :class:`ControllerConfig`,
    :class:`TrialConfig` fields; ``target`` / ``obstacle`` onto the cylinders'
    :class:`~sim.robot.world.ObjectConfig`."""

    experiment: str = "cds"
    methods: tuple[str, ...] = ("cds",)
    scenarios: tuple[str, ...] = SCENARIOS
    n_trials: int = 20
    seed: int = 0
    rerun_trials: int = 1
    rerun_every: int = 2
    d_safety: float = 0.071
    d_safety_scale: float = 0.5
    trial: TrialConfig = field(default_factory=TrialConfig)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any] | None) -> ValidateConfig:
        raw = dict(raw or {})
        base = cls()
        sub = {k: dict(raw.pop(k) or {}) for k in ("planning", "controller", "trials") if k in raw}
        objs = {k: dict(raw.pop(k) or {}) for k in ("target", "obstacle") if k in raw}
        known = {f.name for f in fields(cls)} - {"trial"}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValidateConfigError(f"validate.{unknown[0]}: unknown key; known: {sorted(known)}")
        top = {}
        for k, v in raw.items():
            top[k] = tuple(v) if isinstance(getattr(base, k), tuple) else type(getattr(base, k))(v)
        trial = base.trial
        planning = _replace(trial.controller.planning, sub.get("planning", {}), "planning")
        controller = _replace(trial.controller, sub.get("controller", {}), "controller")
        controller = replace(controller, planning=planning)
        world = trial.world
        for name, values in objs.items():
            world = replace(world, **{name: _replace(getattr(world, name), values, name)})
        trial = _replace(trial, sub.get("trials", {}), "trials")
        trial = replace(trial, controller=controller, world=world)
        cfg = replace(base, **top, trial=trial)
        bad = [s for s in cfg.scenarios if s not in SCENARIOS]
        if bad:
            raise ValidateConfigError(f"validate.scenarios: unknown {bad}; known: {SCENARIOS}")
        bad = [m for m in cfg.methods if m not in ("cds", "cds_no_avoidance")]
        if bad:
            raise ValidateConfigError(f"validate.methods: unknown {bad}; cds, cds_no_avoidance")
        if cfg.n_trials < 1:
            raise ValidateConfigError("validate.n_trials: must be >= 1")
        return cfg

    def with_d_safety(self, analysis: Mapping | None) -> ValidateConfig:
        """The config with the via-point distance from the human analysis (or the default)."""
        d = d_safety_from_analysis(analysis, self.d_safety_scale, self.d_safety)
        ctl = self.trial.controller
        ctl = replace(ctl, planning=replace(ctl.planning, d_safety=d))
        return replace(self, trial=replace(self.trial, controller=ctl))


_SIMPLE = (int, float, str, bool)


def _replace(obj: Any, values: Mapping[str, Any], where: str) -> Any:
    names = {f.name: f for f in fields(obj)}
    out = {}
    for k, v in values.items():
        if k not in names or not isinstance(getattr(obj, k), (*_SIMPLE, tuple)):
            simple = sorted(n for n in names if isinstance(getattr(obj, n), (*_SIMPLE, tuple)))
            raise ValidateConfigError(f"validate.{where}.{k}: unknown key; known: {simple}")
        cur = getattr(obj, k)
        try:
            if isinstance(cur, tuple):
                kind = str if cur and isinstance(cur[0], str) else float
                out[k] = tuple(kind(x) for x in v)
            else:
                out[k] = type(cur)(v)
        except (TypeError, ValueError) as exc:
            raise ValidateConfigError(f"validate.{where}.{k}: {exc}") from None
    return replace(obj, **out)


# ------------------------------------------------------------------------------ models
def load_models(models_dir: Path | str) -> TrialModels:
    """The CDS (``cds.npz``, required) and the rest posture (``rest_posture.npz``, optional)."""
    from models.model_io import load_model

    d = Path(models_dir)
    path = d / "cds.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no trained CDS; run the `train` stage first")
    rest_path = d / "rest_posture.npz"
    rest = load_model(rest_path) if rest_path.is_file() else None
    return TrialModels(load_model(path), rest)


@functools.lru_cache(maxsize=4)
def _cached_models(models_dir: str) -> TrialModels:
    return load_models(models_dir)


def _run_item(spec: TrialSpec, models_dir: str, cfg: TrialConfig):
    row, log = run_trial(spec, _cached_models(models_dir), cfg)
    return row, (log if spec.record_links else None)


def trial_specs(cfg: ValidateConfig) -> list[TrialSpec]:
    """Every trial of the run, in a fixed order (method, scenario, seed)."""
    specs = []
    for method in cfg.methods:
        for scenario in cfg.scenarios:
            for i in range(cfg.n_trials):
                specs.append(
                    TrialSpec(
                        cfg.experiment,
                        method,
                        scenario,
                        cfg.seed + i,
                        record_links=i < cfg.rerun_trials and method == cfg.methods[0],
                    )
                )
    return specs


# ------------------------------------------------------------------------------ summary
def _f(x: Any) -> float | None:
    try:
        v = float(x)
    except (TypeError, ValueError):
        return None
    return v if math.isfinite(v) else None


def _ratio(a: pd.Series, b: pd.Series) -> pd.Series:
    a, b = pd.to_numeric(a, errors="coerce"), pd.to_numeric(b, errors="coerce")
    return (a / b.where(b > 0)).replace([np.inf, -np.inf], np.nan)


def _quantiles(s: pd.Series) -> dict[str, float] | None:
    """min, 10 %, 50 %, 90 % and max of a column (None when it has no finite value)."""
    v = pd.to_numeric(s, errors="coerce").dropna()
    if not len(v):
        return None
    qs = {"min": 0.0, "p10": 0.1, "p50": 0.5, "p90": 0.9, "max": 1.0}
    return {k: float(v.quantile(q)) for k, q in qs.items()}


def _stat(s: pd.Series, fn: str) -> float | None:
    v = pd.to_numeric(s, errors="coerce").dropna()
    return _f(getattr(v, fn)()) if len(v) else None


def summarise(
    table: pd.DataFrame,
    human_lag: float | None = None,
    control_period_s: float = 4.0 / 240.0,
    human_lags: Mapping[str, Mapping[str, float | None]] | None = None,
) -> dict[str, Any]:
    """Per method and scenario: n, success rate, failure counts, clearance, lag, timing,
    re-plan latency; and the issue's done criteria."""
    out: dict[str, Any] = {"scenarios": {}}
    for (method, scenario), g in table.groupby(["method", "scenario"], sort=False):
        fails = g["failure"].dropna()
        key = scenario if method == "cds" else f"{method}/{scenario}"
        out["scenarios"][key] = {
            "method": method,
            "n": len(g),
            "success_rate": float(g["success"].mean()),
            "failures": {c: int((fails == c).sum()) for c in FAILURE_CLASSES},
            "min_clearance_m_mean": _stat(g["min_obstacle_clearance_m"], "mean"),
            "min_clearance_m_min": _stat(g["min_obstacle_clearance_m"], "min"),
            "gaze_arm_lag_pct_mean": _stat(g["gaze_arm_lag_pct"], "mean"),
            "gaze_arm_lag_pct_sd": _stat(g["gaze_arm_lag_pct"], "std"),
            "ctrl_ms_mean": _stat(g["ctrl_ms_mean"], "mean"),
            "ctrl_ms_max": _stat(g["ctrl_ms_max"], "max"),
            "replan_latency_steps_mean": _stat(g["replan_latency_steps"], "mean"),
            "replan_latency_steps_max": _stat(g["replan_latency_steps"], "max"),
            "completion_time_s_mean": _stat(g["completion_time_s"], "mean"),
            "final_arm_error_m_mean": _stat(g["final_arm_error_m"], "mean"),
            "final_eye_error_px_mean": _stat(g["final_eye_error_px"], "mean"),
            "final_hand_error_mean": _stat(g["final_hand_error"], "mean"),
            "wall_time_s_mean": _stat(g["wall_time_s"], "mean"),
            "max_penetration_m_mean": _stat(g["max_penetration_m"], "mean"),
            "max_penetration_m_max": _stat(g["max_penetration_m"], "max"),
            "min_clearance_m_quantiles": _quantiles(g["min_obstacle_clearance_m"]),
            "realtime_factor_median": _stat(_ratio(g["sim_time_s"], g["wall_time_s"]), "median"),
            "realtime_factor_min": _stat(_ratio(g["sim_time_s"], g["wall_time_s"]), "min"),
            "realtime_factor_cpu_median": _stat(_ratio(g["sim_time_s"], g["cpu_time_s"]), "median"),
            "n_perturbed": int(pd.to_numeric(g["jump_time_s"], errors="coerce").notna().sum()),
            "plan_ms_max": _stat(g["plan_ms_max"], "max"),
            "plan_ms_median": _stat(g["plan_ms_max"], "median"),
            "replan_ms_max": _stat(g["replan_ms_max"], "max"),
        }
    ours = table[table["method"] == "cds"]
    per = [v for v in out["scenarios"].values() if v["method"] == "cds"]
    perturbed = ours[ours["scenario"].isin(PERTURBED)]
    latency = pd.to_numeric(perturbed["replan_latency_steps"], errors="coerce")
    jumped = pd.to_numeric(perturbed["jump_time_s"], errors="coerce").notna()
    rt = _ratio(table["sim_time_s"], table["wall_time_s"])
    rt_cpu = _ratio(table["sim_time_s"], table["cpu_time_s"])
    plans = pd.concat([table["plan_ms_max"], table["replan_ms_max"]])
    out["plan_compute_ms"] = {
        "worst": _stat(plans, "max"),
        "median": _stat(plans, "median"),
        "control_period_ms": 1e3 * control_period_s,
    }
    out["realtime_factor"] = {
        "median": _stat(rt, "median"),
        "min": _stat(rt, "min"),
        "cpu_median": _stat(rt_cpu, "median"),
        "cpu_min": _stat(rt_cpu, "min"),
    }
    free = ours[ours["scenario"] == "free"]
    out["gaze_arm_lag_pct"] = {
        "robot_free_mean": _stat(free["gaze_arm_lag_pct"], "mean"),
        "robot_free_sd": _stat(free["gaze_arm_lag_pct"], "std"),
        "robot_all_mean": _stat(ours["gaze_arm_lag_pct"], "mean"),
        "human_mean": human_lag if human_lag is not None else HUMAN_LAG_PCT,
        "human_source": "analysis.json" if human_lag is not None else "paper (~45 %)",
    }
    # per scenario beside the human lag of the same condition (perturbed scenarios beside the
    # condition they start from); issue 11: within 10 pp of the human mean, sd under 20 pp
    per_scenario = {}
    for scenario, g in ours.groupby("scenario", sort=False):
        cond = "obstacle" if scenario.startswith("obstacle") else "free"
        human = (human_lags or {}).get(cond) or {}
        robot_mean = _stat(g["gaze_arm_lag_pct"], "mean")
        robot_sd = _stat(g["gaze_arm_lag_pct"], "std")
        h_mean = _f(human.get("mean"))
        per_scenario[scenario] = {
            "condition": cond,
            "robot_mean": robot_mean,
            "robot_sd": robot_sd,
            "human_mean": h_mean,
            "human_sd": _f(human.get("sd")),
            "within_10pp_sd_under_20": None
            if robot_mean is None or h_mean is None or robot_sd is None
            else bool(abs(robot_mean - h_mean) <= 10.0 and robot_sd < 20.0),
        }
    out["gaze_arm_lag_pct"]["per_scenario"] = per_scenario
    out["done"] = {
        "success_ge_90pct_every_scenario": bool(per) and all(v["success_rate"] >= 0.9 for v in per),
        "zero_obstacle_collisions": int((ours["failure"] == "obstacle_collision").sum()) == 0,
        # every perturbed trial must have jumped and re-planned within one control step: a
        # perturbed trial with no latency fails the check (it was not perturbed, or never
        # re-planned), and so does a run with no perturbed trial at all
        "every_perturbed_trial_perturbed": bool(len(perturbed)) and bool(jumped.all()),
        "replan_within_one_step": bool(len(perturbed))
        and bool(latency.notna().all())
        and bool((latency <= 1.0).all()),
        "realtime_factor_median_ge_3": (out["realtime_factor"]["median"] or 0.0) >= 3.0,
        "plan_compute_within_control_period": (out["plan_compute_ms"]["worst"] or math.inf)
        <= 1e3 * control_period_s,
        "lag_like_humans_free_and_obstacle": all(
            per_scenario.get(k, {}).get("within_10pp_sd_under_20") is True
            for k in ("free", "obstacle")
        ),
    }
    out["n_trials"] = len(table)
    return out


def _human_lags(analysis: Mapping | None) -> dict[str, dict[str, float | None]]:
    """The human gaze-arm lag (%) per condition (``lag.<condition>.mean`` and ``.sd`` of the
    analysis stage's ``analysis.json``), for the conditions it reports."""
    lag = (analysis or {}).get("lag")
    if not isinstance(lag, Mapping):
        return {}
    return {
        cond: {"mean": _f(v.get("mean")), "sd": _f(v.get("sd"))}
        for cond, v in lag.items()
        if isinstance(v, Mapping)
    }


def _human_lag(analysis: Mapping | None) -> float | None:
    """The human gaze-arm lag (%) of the free reaches in the analysis stage's ``analysis.json``
    (``lag.free.mean``), if it reports one."""
    lag = (analysis or {}).get("lag")
    if not isinstance(lag, Mapping):
        return None
    free = lag.get("free")
    return _f(free.get("mean")) if isinstance(free, Mapping) else None


# ------------------------------------------------------------------------------ rerun
def write_rerun(logs: list[tuple[dict, dict]], path: Path | str, every: int = 2) -> Path:
    """The representative trials: robot boxes with per-link transforms, objects, gaze ray, palm
    path, the three state norms and the perturbation markers, 3D view beside the plots."""

    path = Path(path)
    with atomic_path(path) as tmp:
        _write_rerun(logs, tmp, every)
    return path


def _write_rerun(logs: list[tuple[dict, dict]], tmp: Path, every: int) -> None:
    import rerun as rr
    import rerun.blueprint as rrb

    stream = rr.RecordingStream("reach_grasp_validate", recording_id="validate")
    stream.save(tmp)
    names = []
    for row, log in logs:
        name = f"{row['scenario']}_seed{row['seed']}"
        names.append(name)
        _log_trial(stream, f"/{name}", row, log, every)
    first = names[0] if names else "trial"
    plots = [
        rrb.TimeSeriesView(name=label, origin=f"/states/{first}/{key}")
        for key, label in (
            ("xi_e", "||xi_e|| (px)"),
            ("xi_a", "||xi_a|| (m)"),
            ("xi_h", "||xi_h||"),
        )
    ]
    blueprint = rrb.Blueprint(
        rrb.Horizontal(
            rrb.Spatial3DView(name="robot", origin=f"/{first}"),
            rrb.Vertical(*plots),
            column_shares=[3, 2],
        ),
        collapse_panels=True,
    )
    stream.send_blueprint(blueprint)
    stream.flush()
    stream.disconnect()


def _log_trial(stream, root: str, row: dict, log: dict, every: int) -> None:
    import rerun as rr

    t = np.asarray(log["t"])[::every]
    times = [rr.TimeColumn("sim_time", duration=t)]
    stream.log(
        root,
        rr.TextDocument(
            f"{row['scenario']} seed {row['seed']}: success={row['success']} "
            f"failure={row['failure']} ({row['cause']})"
        ),
        static=True,
    )
    if "links" in log:
        poses = np.asarray(log["links"])[::every]
        for k, (lname, box) in enumerate(zip(log["link_names"], log["link_boxes"], strict=True)):
            ent = f"{root}/robot/{lname}"
            stream.send_columns(
                ent,
                indexes=times,
                columns=rr.Transform3D.columns(
                    translation=poses[:, k, :3], quaternion=poses[:, k, 3:]
                ),
            )
            if np.any(box[3:] > 0):
                stream.log(
                    ent,
                    rr.Boxes3D(centers=[box[:3]], half_sizes=[box[3:]], colors=[[180, 180, 190]]),
                    static=True,
                )
    for obj, color, size in (
        ("target", [220, 40, 40], row.get("_target_size")),
        ("obstacle", [230, 200, 50], row.get("_obstacle_size")),
    ):
        pos = np.asarray(log[obj])[::every]
        ok = np.all(np.isfinite(pos), axis=1)
        if not ok.any():
            continue
        radius, height = size if size else (0.02, 0.2)
        ent = f"{root}/{obj}"
        stream.send_columns(
            ent,
            indexes=[rr.TimeColumn("sim_time", duration=t[ok])],
            columns=rr.Transform3D.columns(translation=pos[ok]),
        )
        stream.log(
            ent, rr.Cylinders3D(lengths=[height], radii=[radius], colors=[color]), static=True
        )
    palm = np.asarray(log["palm"])
    stream.log(f"{root}/palm_path", rr.LineStrips3D([palm], colors=[[60, 120, 230]]), static=True)
    if "eye" in log:
        eye = np.asarray(log["eye"])[::every]
        gaze = np.asarray(log["gaze_point"])[::every]
        strips = np.stack([eye, gaze], axis=1)
        stream.send_columns(
            f"{root}/gaze_ray",
            indexes=times,
            columns=rr.LineStrips3D.columns(strips=strips).partition([1] * len(strips)),
        )
    name = root.strip("/")
    for key in ("xi_e", "xi_a", "xi_h"):
        norms = np.linalg.norm(np.asarray(log[key]), axis=1)[::every]
        stream.send_columns(
            f"/states/{name}/{key}",
            indexes=times,
            columns=rr.Scalars.columns(scalars=norms),
        )
    for ev in log.get("events", []):
        stream.set_time("sim_time", duration=float(ev["t"]))
        stream.log(f"{root}/events", rr.TextLog(f"{ev['kind']} -> {np.round(ev['to'], 3)}"))
        stream.log(
            f"{root}/perturbation",
            rr.Points3D([np.asarray(ev["to"], float)[:3]], radii=[0.01], colors=[[255, 0, 255]]),
        )
        for key in ("xi_e", "xi_a", "xi_h"):
            stream.log(f"/states/{name}/perturbation_{key}", rr.TextLog(ev["kind"]))


# ------------------------------------------------------------------------------ stage
def run(
    models_dir: Path | str,
    out_dir: Path | str,
    metrics_path: Path | str,
    rerun_path: Path | str | None,
    cfg: ValidateConfig,
    map_fn: MapFn | None = None,
    analysis_path: Path | str | None = None,
) -> dict[str, Any]:
    """The whole stage; returns the metrics. ``map_fn(fn, items) -> list`` runs the trials
    (default: serial); results come back in item order."""
    analysis = None
    if analysis_path is not None and Path(analysis_path).is_file():
        analysis = json.loads(Path(analysis_path).read_text())
    cfg = cfg.with_d_safety(analysis)
    load_models(models_dir)  # fail early with a clear message
    specs = trial_specs(cfg)
    fn = functools.partial(_run_item, models_dir=str(Path(models_dir).resolve()), cfg=cfg.trial)
    results = (map_fn or (lambda f, xs: [f(x) for x in xs]))(fn, specs)
    rows = [r for r, _ in results]
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    table["success"] = table["success"].astype(bool)
    table["seed"] = table["seed"].astype("int64")
    write_parquet(table, Path(out_dir) / f"{cfg.experiment}.parquet")
    wc = cfg.trial.world
    metrics = summarise(
        table,
        _human_lag(analysis),
        wc.control_substeps / wc.physics_hz,
        _human_lags(analysis),
    )
    metrics["d_safety_m"] = cfg.trial.controller.planning.d_safety
    metrics["d_safety_source"] = "analysis.json" if analysis else "params default"
    write_json(metrics_path, metrics)
    if rerun_path is not None:
        wc = cfg.trial.world
        logs = []
        for row, log in results:
            if log is not None:
                row = {
                    **row,
                    "_target_size": (wc.target.radius, wc.target.height),
                    "_obstacle_size": (wc.obstacle.radius, wc.obstacle.height),
                }
                logs.append((row, log))
        write_rerun(logs, rerun_path, cfg.rerun_every)
    return metrics


def summary_lines(metrics: Mapping[str, Any]) -> list[str]:
    """One line per scenario for the terminal."""
    lines = []
    for name, s in metrics["scenarios"].items():
        fails = {k: v for k, v in s["failures"].items() if v}
        lat = s["replan_latency_steps_max"]
        lines.append(
            f"{name}: {100 * s['success_rate']:.0f} % of {s['n']}, failures {fails or 'none'}, "
            f"lag {s['gaze_arm_lag_pct_mean'] or float('nan'):.0f} %, "
            f"ctrl {s['ctrl_ms_mean'] or float('nan'):.2f} ms/step, "
            f"re-plan {'-' if lat is None else f'{lat:.0f} step(s)'}, "
            f"penetration max {1e3 * (s['max_penetration_m_max'] or 0.0):.1f} mm, "
            f"real-time x{s['realtime_factor_median'] or float('nan'):.2f} (median)"
        )
    lag = metrics["gaze_arm_lag_pct"]
    lines.append(
        f"gaze-arm lag: robot (free) {lag['robot_free_mean'] or float('nan'):.1f} %, "
        f"human {lag['human_mean']:.1f} % ({lag['human_source']})"
    )
    for name, v in lag.get("per_scenario", {}).items():
        lines.append(
            f"lag {name}: robot {v['robot_mean'] or float('nan'):.1f} % "
            f"(sd {v['robot_sd'] or float('nan'):.1f}), human {v['condition']} "
            f"{v['human_mean'] or float('nan'):.1f} % (sd {v['human_sd'] or float('nan'):.1f})"
        )
    rt = metrics["realtime_factor"]
    lines.append(
        f"real-time factor (sim s / wall s per trial): median {rt['median'] or float('nan'):.2f}"
        f", min {rt['min'] or float('nan'):.2f}; per CPU s: median "
        f"{rt['cpu_median'] or float('nan'):.2f}"
    )
    lines.append(f"done criteria: {metrics['done']}")
    return lines


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="pipeline validate", description=__doc__.splitlines()[0])
    p.add_argument("--models", type=Path, default=Path("out/models"))
    p.add_argument("--out", type=Path, default=Path("out/trials"))
    p.add_argument("--metrics", type=Path, default=Path("out/metrics/validate_cds.json"))
    p.add_argument("--rerun", type=Path, default=None)
    p.add_argument("--experiment", default="cds")
    p.add_argument("--params", type=Path, default=Path("params.yaml"))
    p.add_argument("--analysis", type=Path, default=None, help="analysis.json (d_safety)")
    p.add_argument("--trials", type=int, default=None, help="trials per scenario")
    return p


def main(argv: Sequence[str] | None = None, map_fn: MapFn | None = None) -> int:
    """``pipeline validate ...``; trials run through ``map_fn`` (default: serial)."""
    import yaml

    args = build_parser().parse_args(argv)
    try:
        raw = {}
        if args.params.is_file():
            raw = dict((yaml.safe_load(args.params.read_text()) or {}).get("validate") or {})
        raw["experiment"] = args.experiment
        if args.trials is not None:
            raw["n_trials"] = args.trials
        cfg = ValidateConfig.from_dict(raw)
        m = run(args.models, args.out, args.metrics, args.rerun, cfg, map_fn, args.analysis)
    except (ValidateConfigError, FileNotFoundError, ValueError) as exc:
        print(f"validate: {exc}", file=sys.stderr)
        return 2
    for line in summary_lines(m):
        print(f"validate: {line}")
    print(f"validate: wrote {Path(args.out) / (cfg.experiment + '.parquet')} and {args.metrics}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
