"""Compute time of one re-plan (forward model + collision check + via-point) against the
control period: worst case and median over seeded start states, for the two forward models.

The CDS is the trained one (``out/models/cds.npz``; else a model fitted on the tests' synthetic
demos). Start states: the gaze error the eye camera sees and the arm state of the first plan
(the model's typical start, as the controller's reach frame makes it) for 20 seeded targets of
the 15 cm workspace, and the same targets 40 % of the way (re-plans during the reach). Peer:
Algorithm 1's Euler sub-steps at the stiffest DS's step (``forward_model="euler"``); ours: each
DS at its own stable step (``"multirate"``). Times are the process's CPU time (one core; wall
time on a shared machine is that times the load). Ratios peer/ours (higher: ours faster). Rows
to ``out/bench/planning.json``.
"""

from __future__ import annotations

import statistics
import sys
import time
from dataclasses import replace
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np
from _common import config, row, write

from sim.robot.controller import model_references
from sim.robot.planning import (
    Cylinder,
    PlanningConfig,
    StateMap,
    make_plan,
    reach_rotation,
    table_axes,
)
from sim.robot.world import World, WorldConfig

CONTROL_PERIOD_MS = 1e3 * 4 / 240


def _cds():
    path = Path("out/models/cds.npz")
    if path.is_file():
        from models.model_io import load_model

        return load_model(path), "trained"
    from models.cds import CDS, CDSConfig
    from tests._shapes import make_cds_demos

    return CDS(CDSConfig(max_iter=150), random_state=0).fit(make_cds_demos(6, dt=0.02)), "synthetic"


def _states(world: World, n: int = 20):
    rng = np.random.default_rng(0)
    lo = np.array([0.20, -0.13, 0.62])
    out = []
    for _ in range(n):
        target = rng.uniform(lo, lo + 0.15)
        world.reset(target, rebuild=False)
        palm, goal = world.palm_position(), world.grasp_point()
        xi_e = world.eye_retinal_error(target)
        for frac in (0.0, 0.4):  # the first plan, and a re-plan 40 % of the way
            out.append((xi_e * (1 - frac), palm + frac * (goal - palm), goal))
    return out


def time_plans(cds, states, cfg: PlanningConfig) -> list[float]:
    arm_ref, _ = model_references(cds)
    times: list[float] = []
    for xi_e, palm, goal in states:
        # the controller's reach frame: the start offset maps onto the model's typical start
        scale = float(np.linalg.norm(palm - goal) / np.linalg.norm(arm_ref))
        rot = reach_rotation(table_axes() @ arm_ref, palm - goal) @ table_axes()
        smap = StateMap(tuple(map(tuple, rot)), -2.0, scale)
        obstacle = Cylinder((*(0.5 * (palm + goal))[:2], goal[2] - 0.045), 0.02, 0.2)
        t0 = time.process_time()  # this process's CPU: a busy machine does not inflate it
        make_plan(cds, smap, xi_e, palm, goal, [obstacle], {"obstacle": obstacle.c}, cfg)
        times.append(1e3 * (time.process_time() - t0))
    return times


def main() -> None:
    cds, source = _cds()
    world = World(config("validate.trial.world", WorldConfig))
    states = _states(world)
    world.close()
    base = replace(config("validate.trial.controller.planning", PlanningConfig), d_safety=0.071)
    res = {
        fm: time_plans(cds, states, replace(base, forward_model=fm))
        for fm in ("euler", "multirate")
    }
    ours, peer = res["multirate"], res["euler"]
    print(f"CDS: {source}; {len(states)} plans; control period {CONTROL_PERIOD_MS:.1f} ms")
    for fm, t in res.items():
        print(f"{fm:10s} worst {max(t):7.1f} ms  median {statistics.median(t):7.1f} ms")
    rows = [
        row("replan_worst_ms", "ms", max(ours), max(peer), "euler", higher_is_better=False),
        row(
            "replan_median_ms",
            "ms",
            statistics.median(ours),
            statistics.median(peer),
            "euler",
            higher_is_better=False,
        ),
        row("control_period_ms", "ms", CONTROL_PERIOD_MS),
    ]
    write("planning", rows)


if __name__ == "__main__":
    main()
