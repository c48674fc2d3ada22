"""Stage ``validate_dmp``: grasping in clutter with via points, standard DMPs and ECVD-DMPs.

The experiment of Kroemer et al., section 3 and Fig. 6, on the simulated iCub: the 45 scenes of
``seed`` (:mod:`sim.robot.clutter_scene`), and the 45 of ``check_seed`` (scenes the tests never
use), each seen once by the robot's stereo vision (:mod:`sim.vision`) and grasped by every
method of ``methods`` (and, on ``seed``, of ``ablations``) with the DMPs of the ``train_dmp``
stage (``--models``: ``dmp_standard.npz``, ``dmp_ecvd.npz``). One work item per scene runs
through ``map_fn`` (:func:`sim.robot.clutter_trials.run_scene`); an item that fails as a whole
becomes ``other`` rows. Writes

* ``<out>/dmp.parquet``: one row per trial (:data:`sim.robot.trials.ROW_COLUMNS`, but the
  wall-clock timings, which go to ``<timing>/dmp.parquet``);
* ``<out>/dmp_summary.json`` (:func:`analysis.clutter_trials.summarise`, beside the paper's
  Fig. 6; its wall-clock figures in ``<timing>/dmp_summary.json``) and its headline figures as
  the metrics JSON (:func:`headline_keys`);
* a Rerun recording of the ``rerun_scenes`` of ``seed`` (:mod:`views.validate_dmp`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from analysis.clutter_trials import summarise
from artifacts import headline, write_json, write_parquet
from artifacts.checks import check, check_in
from artifacts.timing import split_timing, split_timing_columns
from sim.robot.clutter_check import FAILURES
from sim.robot.clutter_controllers import Method
from sim.robot.clutter_scene import ClutterConfig, draw_scenes
from sim.robot.clutter_trials import (
    MODEL_FILES,
    ClutterTrialConfig,
    SceneItem,
    SceneResult,
    failed_rows,
)
from sim.robot.trials import ROW_COLUMNS
from sim.robot.world import WorldConfig
from sim.vision.observe import VisionConfig
from stages import SideOutputs, StageError, add_paths, add_trial_outputs

MapFn = Callable[..., list]


@dataclass(frozen=True)
class ValidateDmpConfig:
    """The ``validate_dmp:`` section: which scenes (``seed``, and ``check_seed`` for the
    methods of ``check_methods``), the methods and, on ``seed``, the ablations of
    ``ablation_scenes`` scenes spread evenly over the experiment's (:func:`ablation_indices`:
    every approach direction is among them); the scenes of ``seed`` in the .rrd; the scenes,
    the vision and the trial setup. The robot is the validate stage's (``validate.trial.world``)."""

    seed: int
    check_seed: int
    methods: tuple[Method, ...]
    check_methods: tuple[Method, ...]
    ablations: tuple[Method, ...]
    ablation_scenes: int
    rerun_scenes: tuple[int, ...]
    scenes: ClutterConfig
    vision: VisionConfig
    trial: ClutterTrialConfig

    def __post_init__(self) -> None:
        check(self.check_seed != self.seed, "check_seed", "must differ from seed", self.check_seed)
        n = self.scenes.n_scenes
        check_in(self, "ablation_scenes", 0, n)
        bad = [i for i in self.rerun_scenes if not 0 <= i < n]
        check(not bad, "rerun_scenes", "must be scene indices in [0, n_scenes)", bad)


HELP = "grasping in clutter: via points, standard DMPs and ECVD-DMPs (Kroemer Fig. 6)"
PARAMS = {
    "cfg": ("validate_dmp", ValidateDmpConfig),
    "world": ("validate.trial.world", WorldConfig),
}
OVERRIDES = {"cfg": {"seed": "seed"}}
USES_EXECUTOR = True
#: the files read: they salt the checkpoint of finished scenes, so an interrupted run resumes
INPUTS = ("models",)


def ablation_indices(n_ablated: int, n_scenes: int) -> frozenset[int]:
    """``n_ablated`` scene indices evenly spread over ``0 .. n_scenes - 1`` (ends included)."""
    if n_ablated == 0:
        return frozenset()
    return frozenset(np.linspace(0, n_scenes - 1, n_ablated).round().astype(int).tolist())


def scene_items(
    cfg: ValidateDmpConfig, world: WorldConfig, models_dir: Path | str
) -> list[SceneItem]:
    """Every work item in a fixed order: the scenes of ``seed`` (methods, then the ablations
    on :func:`ablation_indices`), then those of ``check_seed``."""
    items = []
    ablated = ablation_indices(cfg.ablation_scenes, cfg.scenes.n_scenes)
    d = str(Path(models_dir).resolve())
    for seed, methods in ((cfg.seed, cfg.methods), (cfg.check_seed, cfg.check_methods)):
        if not methods:
            continue
        for scene in draw_scenes(seed, cfg.scenes, world):
            ms = tuple(methods)
            if seed == cfg.seed and scene.index in ablated:
                ms = ms + tuple(m for m in cfg.ablations if m not in ms)
            keep = seed == cfg.seed and scene.index in cfg.rerun_scenes
            items.append(SceneItem(scene, ms, d, world, cfg.vision, cfg.trial, keep))
    return items


def _serial(fn: Callable, items: Sequence, **_: Any) -> list:
    return [fn(x) for x in items]


def run(
    models_dir: Path | str,
    out_dir: Path | str,
    cfg: ValidateDmpConfig,
    world: WorldConfig,
    side: SideOutputs,
    map_fn: MapFn | None = None,
) -> dict[str, Any]:
    """The whole stage; returns the metrics (rows in item order, whatever ``map_fn``).
    Wall-clock timings go to ``side.timing_dir(out_dir)``."""
    missing = [f for f in MODEL_FILES.values() if not (Path(models_dir) / f).is_file()]
    if missing:
        raise StageError(f"{models_dir}: no {', '.join(missing)}; run the train_dmp stage first")
    from sim.robot.clutter_trials import run_scene

    items = scene_items(cfg, world, models_dir)
    results: list[SceneResult] = (map_fn or _serial)(
        run_scene,
        items,
        keys=[it.key for it in items],
        on_failure=lambda it, f: SceneResult(failed_rows(it, f"{f.kind}: {f.message}")),
    )
    rows = [r for res in results for r in res.rows]
    table = pd.DataFrame(rows, columns=list(ROW_COLUMNS))
    table["success"] = table["success"].astype(bool)
    table["seed"] = table["seed"].astype("int64")
    timing_dir = side.timing_dir(out_dir)
    trials, timing = split_timing_columns(table, ["experiment", "method", "scenario", "seed"])
    write_parquet(trials, Path(out_dir) / "dmp.parquet")
    write_parquet(timing, timing_dir / "dmp.parquet")
    metrics = summarise(table, FAILURES, cfg.methods, cfg.ablations)
    metrics["vision"] = _vision(results)
    metrics["seed"], metrics["check_seed"] = cfg.seed, cfg.check_seed
    kept, timed = split_timing(metrics)
    write_json(Path(out_dir) / "dmp_summary.json", kept)
    write_json(timing_dir / "dmp_summary.json", timed)
    write_json(side.metrics, headline(kept, headline_keys(kept)), sort_keys=False)
    if side.rerun is not None:
        from views.validate_dmp import write_validate_dmp_view

        shown = [(res.observation, res.logs, res.rows) for res in results if res.observation]
        write_validate_dmp_view(shown, side.rerun)
    return metrics


def headline_keys(metrics: dict[str, Any]) -> list[str]:
    """The DVC metrics: success and obstacle collisions per seed and method, the ablations'
    success, the done criteria and the vision errors: results only (the real-time factor is in
    ``<timing>/dmp_summary.json``), so that ``dvc.lock`` is the same on every machine."""
    keys = [
        f"seeds.{seed}.{m}.{k}"
        for seed, methods in metrics["seeds"].items()
        for m in methods
        for k in ("success_rate", "failures.obstacle_collision")
    ]
    keys += [
        f"ablations.{s}.{m}.success_rate" for s, ms in metrics["ablations"].items() for m in ms
    ]
    return [
        *keys, "done.target_success_rate", "done.all_seeds_ok", "vision.p90_error_m_max",
        "vision.median_error_m_mean",
    ]  # fmt: skip


def _vision(results: Sequence[SceneResult]) -> dict[str, Any]:
    errs = [r.vision for r in results if r.vision]
    if not errs:
        return {}
    med = np.array([e["median_m"] for e in errs])
    p90 = np.array([e["p90_m"] for e in errs])
    return {
        "n_scenes": len(errs),
        "descriptors_per_scene_mean": float(np.mean([e["n"] for e in errs])),
        "median_error_m_mean": float(med.mean()),
        "p90_error_m_mean": float(p90.mean()),
        "p90_error_m_max": float(p90.max()),
    }


def summary_lines(m: dict[str, Any]) -> list[str]:
    """One line per seed and method for the terminal."""
    lines = []
    for block in ("seeds", "ablations"):
        for seed, methods in m[block].items():
            for name, s in methods.items():
                fails = {k: v for k, v in s["failures"].items() if v}
                lines.append(
                    f"seed {seed} {name}: {100 * s['success_rate']:.0f} % of {s['n']} "
                    f"succeed; failures {fails or 'none'}"
                )
    t = m["timing"]
    lines.append(
        f"{t['n_trials']} trials, {t['trial_wall_s_mean']:.1f} s wall each, real-time factor "
        f"{t['real_time_factor']:.2f}; done: {m['done']['all_seeds_ok']}"
    )
    return lines


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_paths(p, "models")
    add_trial_outputs(p, "out/metrics/validate_dmp.json")
    p.add_argument("--seed", type=int, default=None, help="the scenes' seed")
    add_paths(p, "timing")


def main(
    args: argparse.Namespace, map_fn: MapFn, cfg: ValidateDmpConfig, world: WorldConfig
) -> int:
    m = run(args.models, args.out, cfg, world, SideOutputs.of(args), map_fn)
    for line in summary_lines(m):
        print(f"validate_dmp: {line}")
    print(f"validate_dmp: wrote {Path(args.out) / 'dmp.parquet'} and {args.metrics}")
    return 0
