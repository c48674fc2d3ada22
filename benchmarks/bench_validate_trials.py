"""CPU and real-time factor of the validate stage's robot trials, and where the CPU goes.

A few trials per scenario of the default run (``validate`` in ``params.yaml``, seeds from
``--seed``) in one process, with the trained models (``--models``, ``--d-safety``: run the train
and analyze stages first). Per scenario: CPU seconds per trial and the real-time factors
(simulated seconds over the trial's CPU and wall seconds, medians); over all trials the share of
the CPU spent inside ``pybullet.stepSimulation`` (the physics) against the rest (controller,
IK, gaze, contact checks, rebuilds). No peer library: ``peer`` is null. Writes
``out/bench/validate_trials.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import pybullet as pb
from _common import config, row, write

from analysis.lag import ConvergenceLag
from sim.robot.campaign import load_models
from sim.robot.trials import SCENARIOS, TrialSpec, run_trial
from stages.validate import ValidateConfig, trial_config


def _timed_physics(acc: list[float]):
    step = pb.stepSimulation

    def timed(*args, **kwargs):
        c0 = time.process_time()
        out = step(*args, **kwargs)
        acc[0] += time.process_time() - c0
        return out

    return step, timed


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=3, help="trials per scenario")
    ap.add_argument("--seed", type=int, default=0, help="first trial seed")
    ap.add_argument("--models", type=Path, default=Path("out/models"))
    ap.add_argument("--d-safety", type=Path, default=Path("out/report/d_safety.json"))
    args = ap.parse_args(argv)
    cfg = config("validate", ValidateConfig)
    human = json.loads(args.d_safety.read_text())
    tcfg = trial_config(cfg, config("analysis.convergence", ConvergenceLag), human)
    models = load_models(args.models)
    run_trial(TrialSpec("cds", "cds", "free", args.seed), models, tcfg)  # warm up
    physics = [0.0]
    step, timed = _timed_physics(physics)
    rows, cpu_all = [], 0.0
    pb.stepSimulation = timed
    try:
        for scenario in SCENARIOS:
            trials = [
                run_trial(TrialSpec("cds", "cds", scenario, s), models, tcfg)[0]
                for s in range(args.seed, args.seed + args.trials)
            ]
            cpu = [r["cpu_time_s"] for r in trials]
            cpu_all += sum(cpu)
            rt_cpu = statistics.median(r["sim_time_s"] / r["cpu_time_s"] for r in trials)
            rt_wall = statistics.median(r["sim_time_s"] / r["wall_time_s"] for r in trials)
            rows += [
                row(f"cpu_per_trial_{scenario}", "s", statistics.median(cpu)),
                row(f"realtime_factor_cpu_{scenario}", "x", rt_cpu),
                row(f"realtime_factor_wall_{scenario}", "x", rt_wall),
            ]
            ok = sum(bool(r["success"]) for r in trials)
            print(f"{scenario}: {ok} of {len(trials)} succeeded")
    finally:
        pb.stepSimulation = step
    rows.append(row("physics_share_of_cpu", "1", physics[0] / cpu_all))
    write("validate_trials", rows)


if __name__ == "__main__":
    main()
