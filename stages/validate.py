"""Stage ``validate`` (experiment ``cds``): PyBullet trials of the learned CDS on a simulated iCub.

Loads the trained models (``--models``: ``cds.npz``, ``rest_posture.npz``), runs ``n_trials``
seeded trials per method and scenario (``free``, ``obstacle``, ``target_perturbed``,
``obstacle_perturbed``; :mod:`sim.robot.trials`) through ``map_fn`` and writes

* ``<out>/<experiment>.parquet``: one row per trial (:data:`sim.robot.trials.ROW_COLUMNS`
  but the wall-clock timings, which go to ``<timing>/<experiment>.parquet``);
* ``<out>/<experiment>_summary.json`` (:func:`analysis.robot_trials.summarise`; its wall-clock
  figures in ``<timing>/<experiment>_summary.json``, :mod:`artifacts.timing`) and the headline
  metrics JSON;
* a Rerun recording of ``rerun_trials`` representative trials per scenario.

The via-point distance ``d_safety`` is the human one of the analyze stage's ``d_safety.json``
times ``d_safety_scale`` (1/2, section V), unless ``d_safety`` gives it in metres. The robot's
gaze-arm lag is measured in both definitions the train stage uses: ``analysis.lag`` (the
humans'), compared per scenario with the humans' of the same condition (the analyze stage's
``human_lag.json``), and ``analysis.convergence``.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import pandas as pd

from analysis.lag import ConvergenceLag, LagParams, ReachLag
from analysis.robot_trials import summarise
from artifacts import headline, write_csv, write_json, write_parquet
from artifacts.checks import check, check_each
from artifacts.timing import split_timing, split_timing_columns
from sim.robot.campaign import SWEEP_FAILURES, run_campaign, trial_specs
from sim.robot.grasp_check import FAILURE_CLASSES
from sim.robot.planning import robot_d_safety
from sim.robot.trials import ROW_COLUMNS, Method, Scenario, TrialConfig
from stages import SideOutputs, StageError, add_paths, add_trial_outputs

MapFn = Callable[[Callable, Sequence], list]


@dataclass(frozen=True)
class ValidateConfig:
    """The ``validate:`` section: which trials run (``methods`` x ``scenarios`` x ``n_trials``
    seeds from ``seed``), what the .rrd shows, the via-point distance, and the trial setup."""

    methods: tuple[Method, ...]
    scenarios: tuple[Scenario, ...]
    n_trials: int
    seed: int
    rerun_trials: int
    rerun_every: int
    d_safety: float | None
    d_safety_scale: float
    trial: TrialConfig

    def __post_init__(self) -> None:
        check_each(self, ("n_trials", "rerun_every"), lambda v: v >= 1, "must be >= 1")
        d = self.d_safety
        check(d is None or d > 0, "d_safety", "must be > 0 m or null", d)


HELP = "PyBullet trials of the CDS on the simulated iCub"
PARAMS = {
    "cfg": ("validate", ValidateConfig),
    "lag": ("analysis.convergence", ConvergenceLag),
    "target_lag": ("analysis.lag", LagParams),
}
OVERRIDES = {"cfg": {"n_trials": "trials"}}
USES_EXECUTOR = True
INPUTS = ("models", "d_safety", "human_lag")


def trial_config(
    cfg: ValidateConfig,
    lag: ConvergenceLag,
    human_d_safety: dict | None,
    target_lag: LagParams | None = None,
) -> TrialConfig:
    """The trial setup with the run-time values: the robot's d_safety and both lag
    definitions (``target_lag`` None: the humans' one is not measured)."""
    if cfg.d_safety is not None:
        d = cfg.d_safety
    elif human_d_safety is None:
        raise StageError("validate: no d_safety: give --d-safety (the analyze stage's output)")
    else:
        d = robot_d_safety(human_d_safety, cfg.d_safety_scale)
    ctl = cfg.trial.controller
    return replace(
        cfg.trial,
        controller=replace(ctl, planning=replace(ctl.planning, d_safety=d)),
        lag_rel_threshold=lag.fraction,
        target_lag=None if target_lag is None else ReachLag(target_lag),
    )


def run(
    models_dir: Path | str,
    out_dir: Path | str,
    cfg: ValidateConfig,
    lag: ConvergenceLag,
    side: SideOutputs,
    experiment: str = "cds",
    d_safety_path: Path | str | None = None,
    map_fn: MapFn | None = None,
    target_lag: LagParams | None = None,
    human_lag_path: Path | str | None = None,
) -> dict[str, Any]:
    """The whole stage; returns the full summary (``<out>/<experiment>_summary.json``), of
    which the headline figures go to ``side.metrics`` and the success per scenario to
    ``side.plots`` (trials in spec order, whatever ``map_fn``). Wall-clock timings go to
    ``side.timing_dir(out_dir)``. ``human_lag_path``: the analyze stage's ``human_lag.json``,
    the humans' lags the robot's are compared with."""
    human = _read_json(d_safety_path)
    human_lag = _read_json(human_lag_path)
    tcfg = trial_config(cfg, lag, human, target_lag)
    specs = trial_specs(
        experiment, cfg.methods, cfg.scenarios, cfg.n_trials, cfg.seed, cfg.rerun_trials
    )
    results = run_campaign(specs, models_dir, tcfg, map_fn)
    table = pd.DataFrame([r for r, _ in results], columns=list(ROW_COLUMNS))
    table["success"] = table["success"].astype(bool)
    table["seed"] = table["seed"].astype("int64")
    timing_dir = side.timing_dir(out_dir)
    trials, timing = split_timing_columns(table, ["experiment", "method", "scenario", "seed"])
    write_parquet(trials, Path(out_dir) / f"{experiment}.parquet")
    write_parquet(timing, timing_dir / f"{experiment}.parquet")
    wc = tcfg.world
    metrics = summarise(
        table, FAILURE_CLASSES + SWEEP_FAILURES, wc.control_substeps / wc.physics_hz, human_lag
    )
    metrics["d_safety_m"] = tcfg.controller.planning.d_safety
    metrics["d_safety_source"] = "params validate.d_safety" if human is None else str(d_safety_path)
    kept, timed = split_timing(metrics)
    write_json(Path(out_dir) / f"{experiment}_summary.json", kept)
    write_json(timing_dir / f"{experiment}_summary.json", timed)
    write_json(side.metrics, headline(kept, headline_keys(kept)), sort_keys=False)
    if side.plots is not None:
        write_csv(success_table(metrics), Path(side.plots) / f"validate_{experiment}.csv")
    if side.rerun is not None:
        from sim.robot.visual_model import robot_visuals
        from views.validate import write_validate_view

        world = tcfg.world
        sizes = {
            "_target_size": (world.target.radius, world.target.height),
            "_obstacle_size": (world.obstacle.radius, world.obstacle.height),
        }
        logs = [({**row, **sizes}, log) for row, log in results if log is not None]
        write_validate_view(logs, side.rerun, cfg.rerun_every, robot_visuals(world))
    return metrics


def _read_json(path: Path | str | None) -> dict | None:
    if path is None:
        return None
    if not Path(path).is_file():
        raise StageError(f"{path}: missing (run the analyze stage)")
    return json.loads(Path(path).read_text())


def headline_keys(metrics: dict[str, Any]) -> list[str]:
    """Per method and scenario: n, success rate, obstacle collisions, lag; and the criteria."""
    per = ("n", "success_rate", "failures.obstacle_collision", "gaze_arm_lag_pct_mean")
    keys = [f"scenarios.{name}.{k}" for name in metrics["scenarios"] for k in per]
    return [*keys, *(f"done.{k}" for k in metrics.get("done", {})), "n_trials", "d_safety_m"]


def success_table(metrics: dict[str, Any]) -> pd.DataFrame:
    """method, scenario, success rate and n of every scenario (the DVC plot)."""
    rows = [
        {"method": s["method"], "scenario": name.split("/")[-1], "success_rate": s["success_rate"],
         "n": s["n"]}
        for name, s in metrics["scenarios"].items()
    ]  # fmt: skip
    return pd.DataFrame(rows)


def summary_lines(metrics: dict[str, Any]) -> list[str]:
    """One line per scenario for the terminal."""
    lines = []
    nan = float("nan")
    human = metrics.get("gaze_arm_lag_pct", {}).get("per_scenario", {})
    for name, s in metrics["scenarios"].items():
        fails = {k: v for k, v in s["failures"].items() if v}
        lat = s["replan_latency_steps_max"]
        lines.append(
            f"{name}: {100 * s['success_rate']:.0f} % of {s['n']}, failures {fails or 'none'}, "
            f"lag {s['gaze_arm_lag_pct_mean'] or nan:.0f} ± {s['gaze_arm_lag_pct_sd'] or nan:.0f}"
            f" % (human {human.get(name, {}).get('human_mean') or nan:.0f} %), "
            f"ctrl {s['ctrl_ms_mean'] or nan:.2f} ms/step, "
            f"re-plan {'-' if lat is None else f'{lat:.0f} step(s)'}, "
            f"penetration max {1e3 * (s['max_penetration_m_max'] or 0.0):.1f} mm, "
            f"arm on the table before the grasp in {s['n_table_contact']} (max "
            f"{s['table_contact_s_max'] or 0.0:.2f} s), "
            f"real-time x{s['realtime_factor_median'] or nan:.2f} (median)"
        )
    rt, plan = metrics["realtime_factor"], metrics["plan_compute_ms"]
    lines.append(
        f"real-time factor (sim s / wall s per trial): median {rt['median'] or nan:.2f}, min "
        f"{rt['min'] or nan:.2f}; per CPU s: median {rt['cpu_median'] or nan:.2f}; plan compute "
        f"worst {plan['worst'] or nan:.1f} ms, median {plan['median'] or nan:.1f} ms"
    )
    lines.append(f"done criteria: {metrics['done']}")
    return lines


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_paths(p, "models")
    add_trial_outputs(p, "out/metrics/validate_cds.json")
    p.add_argument("--experiment", default="cds", help="name of the trials table")
    p.add_argument("--d-safety", type=Path, default=None, help="the analyze stage's d_safety.json")
    p.add_argument(
        "--human-lag", type=Path, default=None,
        help="the analyze stage's human_lag.json (the lags the robot's are compared with)",
    )  # fmt: skip
    p.add_argument("--trials", type=int, default=None, help="trials per scenario")
    add_paths(p, "plots", "timing")


def main(
    args: argparse.Namespace,
    map_fn: MapFn,
    cfg: ValidateConfig,
    lag: ConvergenceLag,
    target_lag: LagParams,
) -> int:
    m = run(
        args.models, args.out, cfg, lag, SideOutputs.of(args), args.experiment, args.d_safety,
        map_fn, target_lag, args.human_lag,
    )  # fmt: skip
    for line in summary_lines(m):
        print(f"validate: {line}")
    print(f"validate: wrote {Path(args.out) / (args.experiment + '.parquet')} and {args.metrics}")
    return 0
