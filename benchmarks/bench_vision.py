"""Simulated stereo vision: render and extraction cost, and ECVD error against the oracle.

For scenes of the grasping-in-clutter experiment (seed 0; every 5th scene, ``--all`` for the
45) built in the iCub World with the gaze on the target: the cost of one stereo pair with
PyBullet's CPU renderer (320 x 240), with the robot's meshes and with the scene's bodies alone,
and of the ECVD extraction; then the median position (mm) and direction (deg) errors of the
descriptors against the geometric oracle, without and with the vision noise, per body kind,
per edge type and per number of obstacles. No peer library: ``peer`` is null. Writes
``out/bench/vision.json`` (timings and overall errors) and ``out/bench/vision_errors.json``
(every breakdown).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

import numpy as np
from _common import OUT, best_of, row, write

from pipeline.config import load_params
from sim.robot.clutter_scene import ClutterConfig, draw_scenes
from sim.robot.clutter_world import build_clutter_world, reset_clutter_world
from sim.robot.world import WorldConfig
from sim.vision.ecvd import extract_ecvds
from sim.vision.evaluation import error_table, summarise
from sim.vision.observe import VisionConfig, render_scene_only
from sim.vision.render import eye_poses, fixate, render_world_stereo


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--all", action="store_true", help="all 45 scenes (default: every 5th)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--params", type=Path, default=Path("params.yaml"))
    args = ap.parse_args(argv)
    params = load_params(args.params)
    wc = params.section("validate.trial.world", WorldConfig, stage="bench")
    vision = params.section("validate_dmp.vision", VisionConfig, stage="bench")
    clutter = params.section("validate_dmp.scenes", ClutterConfig, stage="bench")
    scenes = draw_scenes(args.seed, clutter, wc)
    scenes = scenes if args.all else scenes[::5]
    render = vision.render.with_camera(wc.camera)
    noisy = vision.ecvd
    world, _ = build_clutter_world(scenes[0], wc)
    tables: dict[str, list] = {"clean": [], "noisy": []}
    n_obstacles: list[int] = []
    t_robot, t_alone, t_extract = [], [], []
    rng = np.random.default_rng(args.seed)
    try:
        for k, scene in enumerate(scenes):
            reset_clutter_world(world, scene)
            fixate(world, scene.target.position)
            if k < 3:
                t_robot.append(best_of(lambda: render_world_stereo(world, render), repeat=2))
            poses = eye_poses(world)
            t0 = time.perf_counter()
            pair, labels = render_scene_only(scene, poses, render)
            t_alone.append(time.perf_counter() - t0)
            for name, cfg in (("clean", noisy.noiseless()), ("noisy", noisy)):
                t0 = time.perf_counter()
                d = extract_ecvds(pair, labels, cfg, rng)
                t_extract.append(time.perf_counter() - t0)
                tables[name].append(error_table(d, scene.bodies, pair.centre))
            n_obstacles.append(len(scene.obstacles))
            print(f"scene {scene.index:2d}: {len(d)} noisy descriptors", flush=True)
    finally:
        world.close()
    breakdown = {}
    for name, ts in tables.items():
        for t, n in zip(ts, n_obstacles, strict=True):
            t["n_obstacles"] = np.full(len(t["kind"]), f"{n} obstacles")
        breakdown[name] = {by: summarise(ts, by) for by in ("kind", "edge_type", "n_obstacles")}
    rows = [
        row("stereo pair render, robot + scene", "ms", 1e3 * float(np.median(t_robot))),
        row("stereo pair render, scene alone", "ms", 1e3 * float(np.median(t_alone))),
        row("ECVD extraction per stereo pair", "ms", 1e3 * float(np.median(t_extract))),
    ]
    for name in ("clean", "noisy"):
        a = breakdown[name]["kind"]["all"]
        rows.append(row(f"median position error, {name}", "mm", a["median_position_mm"]))
        rows.append(row(f"median direction error, {name}", "deg", a["median_direction_deg"]))
    write("vision", rows)
    path = OUT / "vision_errors.json"
    path.write_text(json.dumps({"scenes": [s.index for s in scenes], **breakdown}, indent=2))
    print(f"-> {path}")


if __name__ == "__main__":
    main()
