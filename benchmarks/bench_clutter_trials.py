"""Grasping-in-clutter trials: wall time, CPU time and real-time factor per method, and the parts.

A few scenes of the default experiment (seed of ``validate_dmp``) in one process: per method the
wall and CPU seconds of a trial and its real-time factor (simulated / wall seconds), and the cost
of the pieces every trial pays (the world rebuild, one physics step, the scene's observation,
the approach plan). The DMPs come from ``out/models`` (run ``pipeline train_dmp`` first). No peer
library: ``peer`` is null. Writes ``out/bench/clutter_trials.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
import pybullet as pb
from _common import config, row, write

from sim.robot.clutter_controllers import METHODS
from sim.robot.clutter_scene import draw_scenes
from sim.robot.clutter_trials import (
    PlanInputs,
    observe,
    plan_approach,
    run_trial,
    trial_world,
)
from sim.robot.clutter_world import reset_clutter_world
from sim.robot.world import WorldConfig
from stages.validate_dmp import ValidateDmpConfig

N = 240  # physics steps timed per scene


def _steps(client: int, n: int) -> None:
    for _ in range(n):
        pb.stepSimulation(physicsClientId=client)


def _cpu(fn):
    c0, t0 = time.process_time(), time.perf_counter()
    out = fn()
    return out, time.process_time() - c0, time.perf_counter() - t0


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenes", type=int, default=3, help="scenes (every 15th of the 45)")
    ap.add_argument("--models", type=Path, default=Path("out/models"))
    args = ap.parse_args(argv)
    from sim.robot.clutter_trials import load_models

    wc = config("validate.trial.world", WorldConfig)
    cfg = config("validate_dmp", ValidateDmpConfig)
    trial, vision = cfg.trial, cfg.vision
    scenes = draw_scenes(cfg.seed, cfg.scenes, wc)
    scenes = scenes[:: max(1, len(scenes) // args.scenes)][: args.scenes]
    models = load_models(str(args.models.resolve()))
    world, kin = trial_world(wc, trial.hand_grid)
    rows = []
    per: dict[str, list] = {m: [] for m in METHODS}
    t_obs, t_rebuild, t_step, t_plan = [], [], [], []
    for scene in scenes:
        (seen, oracle, _), c, _ = _cpu(partial(observe, world, scene, vision, trial.oracle_spacing))
        t_obs.append(c)
        _, c, _ = _cpu(partial(reset_clutter_world, world, scene))
        t_rebuild.append(c)
        _, c, _ = _cpu(partial(_steps, world.client, N))
        t_step.append(c / N)
        dt = wc.control_substeps / wc.physics_hz
        t = np.arange(round(trial.approach.run_s / dt) + 1) * dt
        inputs = PlanInputs(kin, {"seen": seen, "oracle": oracle}, models)
        start, rot = world.palm_position(), world.palm_rotation()
        plan = partial(plan_approach, "ecvd_dmp", t, start, rot, scene, inputs)
        _, c, _ = _cpu(partial(plan, trial.approach))
        t_plan.append(c)
        for m in METHODS:
            trial_fn = partial(run_trial, world, scene, m, inputs, wc, trial)
            (r, _), c, w = _cpu(trial_fn)
            per[m].append((r["sim_time_s"], w, c))
    for m, vals in per.items():
        sim, wall, cpu = (np.array(v) for v in zip(*vals, strict=True))
        rows.append(row(f"{m}: trial wall time", "s", float(wall.mean()), higher_is_better=False))
        rows.append(row(f"{m}: trial CPU time", "s", float(cpu.mean()), higher_is_better=False))
        rows.append(row(f"{m}: real-time factor", "sim s / wall s", float(sim.sum() / wall.sum())))
    rows.append(row("world rebuild per trial (CPU)", "s", float(np.mean(t_rebuild)), None))
    rows.append(row("physics step (CPU)", "ms", 1e3 * float(np.mean(t_step)), None))
    rows.append(row("scene observation (CPU)", "s", float(np.mean(t_obs)), None))
    rows.append(row("ECVD-DMP approach plan (CPU)", "ms", 1e3 * float(np.mean(t_plan)), None))
    world.close()
    write("clutter_trials", rows)


if __name__ == "__main__":
    main()
