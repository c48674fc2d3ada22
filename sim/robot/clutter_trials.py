"""Trials of the grasping-in-clutter experiment (Kroemer et al., section 3): one scene, all methods.

A work item is one scene (:class:`SceneItem`). In a worker process it

1. builds the scene in the iCub World (:func:`sim.robot.clutter_world.reset_clutter_world`),
   turns the gaze to the target and renders and extracts the scene's ECVDs once
   (:func:`sim.vision.observe.observe_scene`, vision noise seeded by scene), which every method
   of the item shares; the oracle's descriptors of the same scene (the geometric edges,
   :func:`sim.vision.oracle.scene_edges`) are made for the ablation that uses them;
2. runs every method of the item (:func:`run_trial`), each in a world rebuilt from scratch, so
   a trial never depends on the ones before it and the same scene gives the same outcome.

A trial: the method's approach plan (:mod:`sim.robot.clutter_controllers`) from the palm's start
to the grasp point, then the same grasp for every method (settle at the grasp point, close the
fingers and curl the thumb's tip, then close the thumb, lift ``lift.height_m``, hold). The World is
stepped one physics step at a time (``control_substeps = 1``); the controller (palm IK step
and hand command) runs every ``control_substeps`` physics steps of the configured world, the
controller period of the CDS trials, and after *every* physics step the contacts are logged
(:class:`sim.robot.clutter_check.ContactLog`) and the grasp monitor updated; an obstacle contact
ends the trial. The outcome comes from :func:`sim.robot.clutter_check.classify`.

Rows have the columns of :data:`sim.robot.trials.ROW_COLUMNS` (``experiment`` "dmp",
``scenario`` ``scene_<index>``, ``seed`` the scenes' seed).
"""

from __future__ import annotations

import functools
import math
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from models.ecvd import ECVDs
from sim.robot.clutter_check import (
    CLOSED,
    PHASES,
    ContactLog,
    Outcome,
    classify,
    tilt_and_shift,
)
from sim.robot.clutter_controllers import (
    PARTS,
    ApproachConfig,
    ApproachPlan,
    dmp_plan,
    ecvd_dmp_plan,
    min_jerk,
    orientation_schedule,
    via_point_plan,
)
from sim.robot.clutter_scene import ClutterScene
from sim.robot.clutter_world import reset_clutter_world
from sim.robot.grasp_check import GraspCriteria, GraspMonitor, GraspResult
from sim.robot.grasp_sequence import FingerClosing, Lift
from sim.robot.hand_kinematics import HandKinematics, hand_kinematics
from sim.robot.trials import ROW_COLUMNS
from sim.robot.world import World, WorldConfig
from sim.vision.observe import VisionConfig, observe_scene
from sim.vision.oracle import scene_edges
from sim.vision.render import StereoPair, fixate

EXPERIMENT = "dmp"
#: the robot-obstacle clearance is sampled every few control ticks, up to this range (m): a
#: distance query over all links costs more than a physics step
CLEARANCE_EVERY = 3
CLEARANCE_RANGE_M = 0.03


@dataclass(frozen=True)
class GraspPhaseConfig:
    """The grasp after the approach, the same for every method (m, s, closures in [0, 1]).

    ``settle_tol``: the palm within this of the grasp point ends the settle, at most
    ``settle_s``; then the ``closing`` (the fingers' closures include the thumb's distal
    phalanges, so a thumb that the approach left on the target's side, when the palm is low on
    it, presses the target toward the fingertips instead of pinning its side far above them); a
    motor's command never leads its measured closure by more than ``squeeze``, so a finger that
    the target stops presses on it with the force of that lead instead of the motor's full force
    (and keeps it through the lift); the ``lift`` follows minimum jerk, then the hand holds for
    ``hold_s``.
    ``rest_q``: the IK's null-space posture of (torso pitch, torso yaw, shoulder roll, shoulder
    pitch), rad.
    """

    settle_tol: float
    settle_s: float
    squeeze: float
    closing: FingerClosing
    lift: Lift
    hold_s: float
    rest_q: tuple[float, float, float, float]


@dataclass(frozen=True)
class ClutterTrialConfig:
    """One trial: approach, grasp, success criteria (15 cm lift, hold, contacts), what counts
    as pushing the target before the grasp (``push_m`` horizontal shift, ``push_tilt`` rad),
    the time limit (s), the fingertip table's resolution, and the spacing (m) of the oracle's
    descriptors.

    Penetration is judged over ``penetration_window_s``: the deepest hand-target penetration
    sustained that long must stay under ``criteria.max_penetration`` (m). One-step solver
    spikes do not count, unlike the per-step check of :class:`GraspMonitor`."""

    approach: ApproachConfig
    grasp: GraspPhaseConfig
    criteria: GraspCriteria
    push_m: float
    push_tilt: float
    penetration_window_s: float
    timeout_s: float
    hand_grid: int
    oracle_spacing: float


@dataclass(frozen=True)
class SceneItem:
    """One work item: a scene, the methods to run on it, where the DMP models are, the
    configs, and whether to keep the logs for the view."""

    scene: ClutterScene
    methods: tuple[str, ...]
    models_dir: str
    world: WorldConfig
    vision: VisionConfig
    trial: ClutterTrialConfig
    keep_logs: bool

    @property
    def key(self) -> str:
        return f"seed{self.scene.seed}/scene_{self.scene.index:02d}"


class PlanInputs(NamedTuple):
    """What the methods plan from: the hand's fingertip kinematics, the scene's descriptors
    (``"seen"``: rendered by the robot's cameras, ``"oracle"``: the scene's true edges) and the
    DMP models (:func:`load_models`)."""

    kin: HandKinematics
    descriptors: dict[str, ECVDs]
    models: dict[str, Any]


@dataclass
class SceneResult:
    """The rows of an item's trials, and (``keep_logs``) the observation and per-trial logs;
    ``vision``: how far the rendered descriptors lie from the oracle's edges
    (:func:`vision_errors`)."""

    rows: list[dict[str, Any]]
    observation: dict[str, Any] | None = None
    logs: dict[str, dict[str, Any]] | None = None
    vision: dict[str, float] | None = None


MODEL_FILES = {"standard": "dmp_standard.npz", "ecvd": "dmp_ecvd.npz"}


@functools.lru_cache(maxsize=2)
def load_models(models_dir: str) -> dict[str, Any]:
    """The DMP models of the train_dmp stage (``dmp_standard.npz``, ``dmp_ecvd.npz``)."""
    from models.model_io import load_model

    out = {}
    for key, name in MODEL_FILES.items():
        path = Path(models_dir) / name
        if not path.is_file():
            raise FileNotFoundError(f"{path}: no trained DMPs; run the `train_dmp` stage first")
        out[key] = load_model(path)
    return out


_WORLDS: dict[WorldConfig, World] = {}
_KINEMATICS: dict[WorldConfig, HandKinematics] = {}


def stepping_config(world: WorldConfig) -> WorldConfig:
    """The world stepped one physics step at a time (the trial checks contacts after each)."""
    return replace(world, control_substeps=1)


def trial_world(world: WorldConfig, hand_grid: int) -> tuple[World, HandKinematics]:
    """One World per process and config (rebuilt at every trial), and its fingertip table."""
    cfg = stepping_config(world)
    w = _WORLDS.get(cfg)
    if w is None or w.client < 0:
        w = _WORLDS[cfg] = World(cfg)
    key = replace(cfg, approach_yaw=0.0, grasp_height=0.0)
    if key not in _KINEMATICS:
        _KINEMATICS[key] = hand_kinematics(w, hand_grid)
    return w, _KINEMATICS[key]


def scene_ids(world: World, scene: ClutterScene) -> dict[str, int]:
    """Body ids by name of a scene already built in ``world``."""
    return {
        "table": world.table,
        **{b.name: world.objects[b.name] for b in scene.bodies if b.name != "table"},
    }


def _roles(scene: ClutterScene, ids: dict[str, int]) -> dict[int, tuple[str, str]]:
    role = {"target": "target", "stand": "stand", "table": "table"}
    return {ids[b.name]: (b.name, role.get(b.name, "obstacle")) for b in scene.bodies}


def observe(
    world: World, scene: ClutterScene, vision: VisionConfig, spacing: float
) -> tuple[ECVDs, ECVDs, StereoPair]:
    """The scene's ECVDs as the robot sees them at the start (rendered and extracted, vision
    noise seeded by the scene), the oracle's of the same scene, and the stereo pair."""
    ids = reset_clutter_world(world, scene)
    rng = np.random.default_rng([scene.seed, scene.index, 1])
    seen, pair = observe_scene(world, scene, ids, vision, rng)
    oracle = scene_edges(scene.bodies, spacing, viewpoint=pair.centre)
    return seen, oracle, pair


def plan_approach(
    method: str,
    t: NDArray,
    start: NDArray,
    start_rotation: NDArray,
    scene: ClutterScene,
    inputs: PlanInputs,
    cfg: ApproachConfig,
) -> ApproachPlan:
    """The approach of ``method`` (:mod:`sim.robot.clutter_controllers`) from the palm's start
    position and axes; the palm turns to the grasp orientation in the same way for all."""
    kin, models = inputs.kin, inputs.models
    rot = orientation_schedule(t, start_rotation, scene.grasp, cfg.orient_s)
    if method == "via_points":
        return via_point_plan(t, start, rot, scene.grasp, cfg)
    if method == "dmp":
        return dmp_plan(t, start, rot, scene.grasp, models["standard"], kin, cfg)
    if method in PARTS:
        parts = PARTS[method]
        d = inputs.descriptors["oracle" if parts.oracle else "seen"]
        return ecvd_dmp_plan(t, start, rot, scene.grasp, d, models, kin, cfg, parts)
    raise ValueError(f"unknown method {method!r}; known: via_points, dmp, {sorted(PARTS)}")


def _schedule(cfg: GraspPhaseConfig, dt: float) -> dict[str, int]:
    return {
        "close_fingers": max(1, round(cfg.closing.fingers_s / dt)),
        "close_thumb": max(1, round(cfg.closing.thumb_s / dt)),
        "lift": max(1, round(cfg.lift.duration_s / dt)),
        "hold": max(1, round(cfg.hold_s / dt)),
    }


def _references(plan: ApproachPlan, cfg: GraspPhaseConfig, dt: float, settle_ticks: int):
    """(phase, palm reference, palm axes, q9 command) per control tick after the approach."""
    g, r = plan.palm[-1], plan.rotation[-1]
    q_end = plan.q9[-1]
    for _ in range(settle_ticks):
        yield "settle", g, r, q_end
    n = _schedule(cfg, dt)
    fingers = np.maximum(q_end, np.asarray(cfg.closing.fingers, dtype=float))
    for _ in range(n["close_fingers"]):
        yield "close_fingers", g, r, fingers
    grasp = np.maximum(fingers, np.asarray(cfg.closing.grasp, dtype=float))
    for _ in range(n["close_thumb"]):
        yield "close_thumb", g, r, grasp
    up = np.array([0.0, 0.0, cfg.lift.height_m])
    for k in range(1, n["lift"] + 1):  # minimum jerk: no jolt on the fresh grasp
        yield "lift", g + up * float(min_jerk(k / n["lift"])), r, grasp
    for _ in range(n["hold"]):
        yield "hold", g + up, r, grasp


def run_trial(
    world: World,
    scene: ClutterScene,
    method: str,
    inputs: PlanInputs,
    world_cfg: WorldConfig,
    cfg: ClutterTrialConfig,
    keep_log: bool = False,
    fresh: bool = False,
) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """One trial of ``method`` on ``scene`` (module docstring): (row, log or None).

    ``fresh``: the world has just been reset for this scene and fixated (by :func:`observe`,
    whose rendering happens in a client of its own), so it is not rebuilt again: the state is
    the same as after a reset."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    row: dict[str, Any] = {k: None for k in ROW_COLUMNS}
    row.update(experiment=EXPERIMENT, method=method, scenario=f"scene_{scene.index:02d}")
    row["seed"] = int(scene.seed)
    target0 = scene.target.position
    row["target_x"], row["target_y"], row["target_z"] = (float(v) for v in target0)
    keys = ("t", "palm", "palm_ref", "q9", "target", "arm", "phase")
    rec: dict[str, list] = {k: [] for k in keys}
    plan = None
    try:
        ids = scene_ids(world, scene) if fresh else reset_clutter_world(world, scene)
        fixate(world, scene.target.position)
        roles = _roles(scene, ids)
        obstacles = [ids[b.name] for b in scene.obstacles]
        n_sub = int(world_cfg.control_substeps)
        dt = n_sub / world_cfg.physics_hz
        a = cfg.approach
        t = np.arange(round(a.run_s / dt) + 1) * dt
        start, start_rotation = world.palm_position(), world.palm_rotation()
        t0 = time.perf_counter()
        plan = plan_approach(method, t, start, start_rotation, scene, inputs, a)
        plan_ms = 1e3 * (time.perf_counter() - t0)
        # the windowed check of ContactLog decides penetration, not the monitor's per-step one
        monitor = GraspMonitor(world, replace(cfg.criteria, max_penetration=np.inf))
        window = max(1, round(cfg.penetration_window_s * world_cfg.physics_hz))
        log = ContactLog(world, roles, window)
        outcome, timing = _execute(
            world, plan, monitor, log, obstacles, n_sub, dt, cfg, rec, keep_log
        )
        row.update(success=outcome.success, failure=outcome.failure, cause=outcome.cause)
        _fill(row, outcome, timing, scene, plan, plan_ms)
    except Exception as exc:  # IK, physics, planning: an `other` row with its cause
        row.update(success=False, failure="other", cause=f"error: {type(exc).__name__}: {exc}")
    row["sim_time_s"] = float(world.time)
    row["wall_time_s"] = float(time.perf_counter() - wall0)
    row["cpu_time_s"] = float(time.process_time() - cpu0)  # this process's core only
    if not keep_log:
        return row, None
    log_out = {k: np.asarray(v) for k, v in rec.items() if k != "phase"}
    log_out["phase"] = list(rec["phase"])
    if plan is not None:
        log_out["plan_palm"] = plan.palm
        log_out["plan_t"] = plan.t
        log_out["plan_info"] = {k: v for k, v in plan.info.items() if k != "hand_field"}
        log_out["hand_field"] = plan.info.get("hand_field")
    return row, log_out


#: links drawn as the arm's polyline in the view (shoulder, elbow, wrist, palm)
ARM_LINKS: tuple[str, ...] = ("r_shoulder_3", "r_elbow_1", "r_forearm", "r_wrist_1", "r_hand")


def _arm_points(world: World) -> NDArray[np.float64]:
    states = pb.getLinkStates(
        world.robot, [world.links[n] for n in ARM_LINKS], physicsClientId=world.client
    )
    return np.array([s[4] for s in states])


def _execute(world, plan, monitor, log, obstacles, n_sub, dt, cfg, rec, keep_arm):
    """Run the plan and the grasp; returns the outcome and timing figures."""
    gcfg = cfg.grasp
    rest = np.asarray(gcfg.rest_q, dtype=float)
    settle_ticks = max(1, round(gcfg.settle_s / dt))
    approach = (
        ("approach", p, r, q) for p, r, q in zip(plan.palm, plan.rotation, plan.q9, strict=True)
    )
    ticks = [*approach, *_references(plan, gcfg, dt, settle_ticks)]
    result: GraspResult | None = None
    knocked_phase = None
    fail_phase = "approach"
    clearance = math.inf
    ctrl_ms: list[float] = []
    close_start = None
    close_palm_error = math.nan
    close_hand_error = math.nan
    g = plan.palm[-1]
    grip = None
    rest0 = world.object_position("target")
    pushed = False
    k = 0
    stop = False
    while k < len(ticks) and not stop and world.time < cfg.timeout_s:
        phase, ref, rot, q9 = ticks[k]
        if phase == "settle" and np.linalg.norm(world.palm_position() - g) < gcfg.settle_tol:
            k = next(i for i in range(k, len(ticks)) if ticks[i][0] != "settle")
            continue
        if phase == "close_fingers" and close_start is None:
            close_start = world.time
            close_palm_error = float(np.linalg.norm(world.palm_position() - g))
            close_hand_error = float(np.linalg.norm(world.hand_closure() - world.q9))
        if phase in CLOSED:
            lead = np.minimum(q9, world.hand_closure() + gcfg.squeeze)
            grip = np.maximum(grip, lead) if grip is not None else np.maximum(world.q9, lead)
            q9 = grip
        c0 = time.perf_counter()
        world.set_palm_target(ref, rest, rot)
        world.set_hand(q9)
        ctrl_ms.append(1e3 * (time.perf_counter() - c0))
        for _ in range(n_sub):
            world.step()
            hit = log.update(phase)
            res = monitor.update()
            if hit is not None:
                stop = True
                break
            if res is not None:
                result, fail_phase = res, phase
                if res.failure == "target_knocked":
                    knocked_phase = phase
                stop = True
                break
        if not pushed and phase in ("approach", "settle"):
            tilt, shift = tilt_and_shift(world, "target", rest0)
            if shift > cfg.push_m or tilt > cfg.push_tilt:
                log.pushed(phase)
                pushed = True
        if k % CLEARANCE_EVERY == 0:
            for uid in obstacles:
                pts = pb.getClosestPoints(
                    world.robot, uid, CLEARANCE_RANGE_M, physicsClientId=world.client
                )
                if pts:
                    clearance = min(clearance, min(p[8] for p in pts))
        rec["t"].append(world.time)
        rec["palm"].append(world.palm_position())
        rec["palm_ref"].append(np.asarray(ref))
        rec["q9"].append(np.asarray(q9))
        rec["target"].append(world.object_position("target"))
        if keep_arm:
            rec["arm"].append(_arm_points(world))
        rec["phase"].append(phase)
        k += 1
    if result is None:
        result = monitor.finish()
        fail_phase = rec["phase"][-1] if rec["phase"] else "approach"
    outcome = classify(result, log, knocked_phase, fail_phase, cfg.criteria.max_penetration)
    timing = {
        "clearance": clearance,
        "ctrl_ms": ctrl_ms,
        "close_start": close_start,
        "close_palm_error": close_palm_error,
        "close_hand_error": close_hand_error,
        "result": result,
        "max_penetration": log.max_penetration if log.penetration_checked else math.nan,
    }
    return outcome, timing


def _fill(row, outcome: Outcome, timing, scene: ClutterScene, plan: ApproachPlan, plan_ms):
    ms = np.asarray(timing["ctrl_ms"]) if timing["ctrl_ms"] else np.array([np.nan])
    row["final_arm_error_m"] = timing["close_palm_error"]
    row["final_hand_error"] = timing["close_hand_error"]
    row["final_eye_error_px"] = math.nan
    cs = timing["close_start"]
    row["reach_time_s"] = float(cs) if cs is not None else math.nan
    row["completion_time_s"] = float(timing["result"].time) if outcome.success else math.nan
    c = timing["clearance"]
    row["min_obstacle_clearance_m"] = float(c) if math.isfinite(c) else math.nan
    row["gaze_arm_lag_pct"] = math.nan
    row["max_penetration_m"] = float(timing["max_penetration"])  # NaN: never held
    row["ctrl_ms_mean"] = float(np.nanmean(ms)) + plan_ms / max(1, len(ms))
    row["ctrl_ms_max"] = float(max(np.nanmax(ms), plan_ms))
    row["replan_latency_steps"] = math.nan
    row["n_replans"] = 0
    hit = outcome.collision
    row["collision_kind"] = None if hit is None else f"{hit.role}:{hit.body}:{hit.link}"
    g = np.asarray(scene.grasp.point)
    obst = scene.obstacles
    if obst:
        named = [o for o in obst if hit is not None and o.name == hit.body]
        o = named[0] if named else min(obst, key=lambda b: np.linalg.norm(b.position[:2] - g[:2]))
        row["obstacle_x"], row["obstacle_y"] = (float(v) for v in o.position[:2])


def failed_rows(item: SceneItem, cause: str) -> list[dict[str, Any]]:
    """Rows for the methods of an item whose work failed as a whole (worker lost, time limit)."""
    rows = []
    for m in item.methods:
        row: dict[str, Any] = {k: None for k in ROW_COLUMNS}
        row.update(
            experiment=EXPERIMENT,
            method=m,
            scenario=f"scene_{item.scene.index:02d}",
            seed=int(item.scene.seed),
            success=False,
            failure="other",
            cause=f"error: {cause}",
            n_replans=0,
        )
        rows.append(row)
    return rows


def run_scene(item: SceneItem) -> SceneResult:
    """Observe the item's scene once, then run each of its methods (module docstring)."""
    models = load_models(item.models_dir)
    world, kin = trial_world(item.world, item.trial.hand_grid)
    seen, oracle, pair = observe(world, item.scene, item.vision, item.trial.oracle_spacing)
    inputs = PlanInputs(kin, {"seen": seen, "oracle": oracle}, models)
    vision = vision_errors(seen, item.scene, pair.centre)
    rows, logs = [], {}
    for k, m in enumerate(item.methods):
        row, log = run_trial(
            world, item.scene, m, inputs, item.world, item.trial, item.keep_logs, fresh=k == 0
        )
        rows.append(row)
        if log is not None:
            logs[m] = log
    if not item.keep_logs:
        return SceneResult(rows, vision=vision)
    observation = {
        "scene": item.scene,
        "seen": seen,
        "oracle": oracle,
        "left_rgb": pair.left.rgb,
        "right_rgb": pair.right.rgb,
        "left_pose": (pair.left.position, pair.left.rotation, pair.left.focal_px),
        "right_pose": (pair.right.position, pair.right.rotation, pair.right.focal_px),
    }
    return SceneResult(rows, observation, logs, vision)


def vision_errors(seen: ECVDs, scene: ClutterScene, viewpoint: NDArray) -> dict[str, float]:
    """Distances (m) of rendered descriptors to the oracle's edges of the same body (sampled
    every millimetre, silhouettes as seen from ``viewpoint``): median, 90th percentile, count."""
    from sim.vision.oracle import nearest_errors

    fine = scene_edges(scene.bodies, 0.001, viewpoint=viewpoint)
    d, _ = nearest_errors(seen, fine)
    d = d[np.isfinite(d)]
    if len(d) == 0:
        return {"median_m": math.nan, "p90_m": math.nan, "n": 0}
    return {"median_m": float(np.median(d)), "p90_m": float(np.percentile(d, 90)), "n": len(d)}


__all__ = [
    "EXPERIMENT",
    "PHASES",
    "ClutterTrialConfig",
    "GraspPhaseConfig",
    "PlanInputs",
    "SceneItem",
    "SceneResult",
    "failed_rows",
    "load_models",
    "observe",
    "run_scene",
    "run_trial",
    "trial_world",
    "vision_errors",
]
