"""Compute time of one plan (forward model + collision check + via-point choice) against the
control period: worst case and median, for the three forward models of the planner.

The planner is the controller's own (:class:`sim.robot.via_planning.ReachPlanner`, with the
hand footprints of the validate world) and the CDS the trained one (``out/models/cds.npz``).
Scenes: 20 seeded targets of the 15 cm workspace, each with an obstacle placed by the
model-free layout rule (on the straight start-to-grasp segment, at a seeded fraction, with a
seeded lateral offset) as the eye camera sees them. Two plans per scene: the first one, from the
start posture (before the motion; it starts a new segment), and a re-plan in mid-reach, 40 % of
the way, as the controller makes it after an object moved (the reach goes on in its frame, the
obstacle check and the via-point search run again), timed twice: with the eye's phase at the
onset (the table) and half-way to the gate's opening (the eye still held: segment 1 is
integrated). Ours: the tabulated eye-arm forward model
(``forward_model="lookup"``, the default); peers: Algorithm 1's Euler sub-steps at the stiffest
DS's step (``"euler"``) and each DS at its own stable step (``"multirate"``). Times are the
process's CPU time (one core). Ratios peer/ours (higher: ours faster). Rows to
``out/bench/planning.json``.
"""

from __future__ import annotations

import math
import statistics
import sys
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from _common import config, row, write

from models.model_io import load_model
from sim.robot.controller import CDSController, ControllerConfig
from sim.robot.trials import TrialConfig, obstacle_on_segment
from sim.robot.world import World

CONTROL_PERIOD_MS = 1e3 * 4 / 240
N_PEER = 2  # scenes timed with the peer forward models
D_SAFETY = 0.071  # m, the robot's d_safety of the default run (human mean x scale)


def _scenes(world: World, trial: TrialConfig, n: int = 20):
    rng = np.random.default_rng(0)
    lo = np.asarray(trial.workspace_lo, dtype=float)
    out = []
    for _ in range(n):
        target = rng.uniform(lo, lo + trial.workspace_size)
        world.reset(target, rebuild=False)
        start, goal = world.palm_position(), world.grasp_point()
        frac = float(rng.uniform(*trial.obstacle_fraction))
        side = float(rng.uniform(*trial.obstacle_side_offset))
        out.append((target, obstacle_on_segment(start, goal, frac, side)))
    return out


def time_plans(world: World, cds, ctl_cfg: ControllerConfig, scenes) -> tuple[list, list]:
    """CPU ms of the first plans and of the mid-reach re-plans over ``scenes`` (each at the
    onset's phase and at a held eye's)."""
    ctl = CDSController(world, cds, None, ctl_cfg)
    lookup = ctl.planner.lookup
    held = 0.0
    if lookup is not None and lookup.clock.gated:  # half-way to the gate's opening
        held = 1.0 - math.exp(-0.5 * lookup.clock.rate * lookup.clock.t_gate)
    first, again = [], []
    for target, obstacle in scenes:
        world.reset(target, obstacle, rebuild=False)
        ctl.start()  # the first plan, timed by the controller (process CPU time)
        first.append(ctl.plan_ms[0])
        objects = ctl._objects()
        ctl.p_ref = ctl.p_ref + 0.4 * (ctl.grasp_goal - ctl.p_ref)  # 40 % of the way
        ctl._replan(objects)
        again.append(ctl.plan_ms[-1])
        ctl.eye_phase = held
        ctl._replan(objects)
        again.append(ctl.plan_ms[-1])
    return first, again


def main() -> None:
    cds = load_model(Path("out/models/cds.npz"))
    trial = config("validate.trial", TrialConfig)
    world = World(trial.world)
    scenes = _scenes(world, trial)
    base = trial.controller
    res = {}
    for fm in ("lookup", "euler", "multirate"):
        plan_cfg = replace(base.planning, d_safety=D_SAFETY, forward_model=fm)
        # the peers take seconds per via-point search: the first N_PEER scenes
        some = scenes if fm == "lookup" else scenes[:N_PEER]
        res[fm] = time_plans(world, cds, replace(base, planning=plan_cfg), some)
    world.close()
    print(
        f"{len(scenes)} scenes ({N_PEER} for the peers), a first plan and a mid-reach re-plan"
        f" each; control period {CONTROL_PERIOD_MS:.1f} ms; CPU time"
    )
    for fm, (first, again) in res.items():
        both = first + again
        print(
            f"{fm:10s} re-plan worst {max(again):7.1f} ms  median {statistics.median(again):7.1f}"
            f" ms | first plan worst {max(first):7.1f}  median {statistics.median(first):7.1f}"
            f" | all worst {max(both):7.1f}  median {statistics.median(both):7.1f}"
        )
    ours = res["lookup"][0][:N_PEER] + res["lookup"][1][:N_PEER]  # the same scenes as the peers
    rows = [
        row("replan_worst_ms", "ms", max(res["lookup"][1])),
        row("replan_median_ms", "ms", statistics.median(res["lookup"][1])),
        row("first_plan_worst_ms", "ms", max(res["lookup"][0])),
    ]
    for peer in ("euler", "multirate"):
        theirs = res[peer][0] + res[peer][1]
        rows.append(row("plan_worst_ms", "ms", max(ours), max(theirs), peer, False))
        rows.append(
            row("plan_median_ms", "ms", statistics.median(ours), statistics.median(theirs),
                peer, False)
        )  # fmt: skip
    rows.append(row("control_period_ms", "ms", CONTROL_PERIOD_MS))
    write("planning", rows)


if __name__ == "__main__":
    main()
