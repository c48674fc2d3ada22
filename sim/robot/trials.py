"""Validation trials of the CDS controller on the simulated iCub (issue 7, Lukic et al. section V).

Scenarios (the target at a seeded random position in a 15 cm cube of the workspace):

* ``free``: reach and grasp the target;
* ``obstacle``: an obstacle (champagne glass) stands beside the predicted free path of the palm,
  ``obstacle_lateral`` along the reach from the start and in front of the path (anterior) by
  ``obstacle_offset``, where the open fingers would sweep through it. The target is redrawn
  (seeded) until the obstacle fits: a lateral reach of at least ``obstacle_lateral +
  obstacle_to_target`` and a target no deeper than the start palm plus ``max_obstacle_depth``;
  with the defaults that is the part of the cube with x <~ 0.26 m and y >~ -0.05 m (about a
  sixth of its footprint, all heights);
* ``target_perturbed``: the target jumps by ``jump_distance`` (seeded direction) once the palm
  has covered a seeded fraction ``jump_progress`` of its way (so always while it moves);
* ``obstacle_perturbed``: the obstacle stands as in ``obstacle`` and, at a seeded time
  ``obstacle_jump_time`` after the start (the same rule for every method; a clock, not the
  distance covered, which a detour away from the target leaves near zero until the hand turns
  toward it, so that a jump at a fraction of it fell in the last part of the reach), jumps back
  onto the path: by the layout rule that consults no model (:func:`obstacle_on_segment`), on
  the straight horizontal segment from the palm's position at the jump to the grasp point, at
  a seeded fraction ``obstacle_jump_fraction`` of it, a seeded ``obstacle_jump_side_offset``
  beside it. The plan is made again for its new place, in the hand's way.

A jump that cannot land as drawn (outside the workspace, onto the hand, the target or the
robot in its grasp posture) is redrawn. The obstacle's is redrawn first by the rule itself,
then, when none of ``max_layout_draws`` draws is admissible (a palm-to-grasp segment too
short for the fraction rule to keep ``obstacle_jump_to_target`` from the target and
``obstacle_jump_clearance`` from the robot, or the old place where the rule would put it), by
``max_layout_draws`` seeded draws on the same segment with the side offset on either side and
the fraction clamped to where the place comes ``obstacle_jump_to_target`` near the target
axis, then as many with the offset up to ``obstacle_jump_redraw_offset``
(:func:`_obstacle_jump`; still between the hand and the target, the draws of a trial whose
rule finds a place unchanged). An obstacle jump that finds no admissible place in any is
tried again at the next control step (its place redrawn), as long as the hand still moves
(faster than ``controller.approach.still_speed``) in the reach, so that every perturbed trial
jumps while the hand moves or ends as an ``error`` (its cause: the palm-to-grasp distance and
the rejected draws by condition). The controller sees objects only through the eye camera
(:mod:`sim.robot.perception`), so a jump reaches it one frame period and one frame of
detection delay later.

Obstacle layouts read the home posture (palm, grasp point) of the trial's own freshly built
simulation (after a reset without a rebuild it depends on the trials run before in the
process by ~1e-8 m, and so did the first trial of a process); every plan and every trial runs
in a freshly built simulation (an obstacle trial in the one its layout was drawn in, which
nothing has stepped or moved since: a second rebuild would give the same bits).

Success: grasped and lifted by physics alone (:class:`sim.robot.grasp_check.GraspMonitor`:
thumb and another hand link on the target, lifted ``lift_height``, held ``hold_time``, no
constraint). Failures: ``obstacle_collision``, ``target_knocked``, ``missed_grasp``, ``dropped``,
``timeout``, ``error``, with the cause. Reported beside them: the time the robot touched the
table before the grasp (read at every physics step; an arm on the table sticks and slips), and
the gaze-arm lag in the humans' definition and in the convergence one (:func:`_gaze_lags`).
:func:`run_trial` returns one row (a dict) and the per-step log.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from typing import Any, Literal, get_args

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from models.cds import CDS, convergence_lag
from models.rest_posture import RestPostureModel
from sim.robot.controller import CDSController, ControllerConfig, hand_extents
from sim.robot.grasp_check import GraspCriteria, GraspMonitor
from sim.robot.world import World, WorldConfig

__all__ = [
    "ROW_COLUMNS",
    "SCENARIOS",
    "TrialConfig",
    "TrialModels",
    "TrialSpec",
    "layout",
    "run_trial",
]

Scenario = Literal["free", "obstacle", "target_perturbed", "obstacle_perturbed"]
SCENARIOS: tuple[str, ...] = get_args(Scenario)
Method = Literal["cds", "cds_no_avoidance"]
"""``cds`` with obstacle handling, or the ablation without it."""
ROW_COLUMNS: tuple[str, ...] = (
    "experiment",
    "method",
    "scenario",
    "seed",
    "success",
    "failure",
    "cause",
    "final_eye_error_px",
    "final_arm_error_m",
    "final_hand_error",
    "completion_time_s",
    "reach_time_s",
    "min_obstacle_clearance_m",
    "table_contact_s",
    "table_links",
    "gaze_arm_lag_pct",
    "gaze_arm_lag_conv_pct",
    "ctrl_ms_mean",
    "ctrl_ms_max",
    "replan_latency_steps",
    "replan_after_detection_steps",
    "plan_clearance_m",
    "plan_clear",
    "n_replans",
    "via_side",
    "collision_kind",
    "target_x",
    "target_y",
    "target_z",
    "obstacle_x",
    "obstacle_y",
    "sim_time_s",
    "wall_time_s",
    "max_penetration_m",
    "cpu_time_s",
    "jump_time_s",
    "plan_ms_max",
    "replan_ms_max",
)


@dataclass(frozen=True)
class TrialConfig:
    """Trial parameters (m, s). ``workspace_lo`` is the low corner of the target cube (target
    centres, world frame) and ``workspace_size`` its side."""

    workspace_lo: tuple[float, float, float]
    workspace_size: float
    timeout_s: float
    #: obstacle_layout "predicted_path" (issue 7): the obstacle this far (m) beside the start palm
    #: along the reach (y), in front of the model's predicted path (x) by ``obstacle_offset``;
    #: at least ``obstacle_to_target`` (m, y) short of the grasp point
    obstacle_lateral: tuple[float, float]
    obstacle_offset: tuple[float, float]
    obstacle_to_target: float
    #: ... and a target no deeper (x) than the start palm plus ``max_obstacle_depth`` (m)
    max_obstacle_depth: float
    #: target_perturbed: the target jumps by ``jump_distance`` (m, a seeded direction, redrawn
    #: until it lands inside the cube's footprint ahead of the palm) once the palm has covered
    #: a seeded fraction ``jump_progress`` of its start distance to the grasp point
    jump_progress: tuple[float, float]
    jump_distance: tuple[float, float]
    #: obstacle_perturbed: at a seeded time ``obstacle_jump_time`` (s after the start, while
    #: the hand moves), the obstacle jumps onto the horizontal segment from the palm (then) to
    #: the grasp point, at a seeded fraction ``obstacle_jump_fraction`` of it and
    #: ``obstacle_jump_side_offset`` (m) beside it (:func:`obstacle_on_segment`); redrawn until
    #: it lands on the table, at least ``obstacle_jump_clearance`` (m) from every robot link,
    #: ``obstacle_jump_to_target`` (m) from the target axis and ``obstacle_jump_min`` (m) from
    #: where it stood; none in ``max_layout_draws``: as many seeded redraws with the offset on
    #: either side and the fraction clamped to keep ``obstacle_jump_to_target``, then as many
    #: with the offset up to ``obstacle_jump_redraw_offset`` (m) on either side (none in them
    #: either: tried again at the next control step); every draw also keeps
    #: ``obstacle_jump_grasp_clearance`` (m) from the robot in its grasp posture
    obstacle_jump_time: tuple[float, float]
    obstacle_jump_fraction: tuple[float, float]
    obstacle_jump_side_offset: tuple[float, float]
    obstacle_jump_clearance: float
    obstacle_jump_to_target: float
    obstacle_jump_min: float
    obstacle_jump_redraw_offset: float
    obstacle_jump_grasp_clearance: float
    max_layout_draws: int
    #: obstacle layouts (a rule that consults no model): the obstacle's axis stands on the
    #: horizontal segment from the start palm to the grasp point, at this fraction of its
    #: length from the start, displaced perpendicular to it by ``obstacle_side_offset`` (m;
    #: positive = to the segment's right looking along it, i.e. away from the body for a reach
    #: to the left)
    obstacle_fraction: tuple[float, float]
    obstacle_side_offset: tuple[float, float]
    #: "segment" (the rule above) or "predicted_path" (issue 7: beside the model's own predicted
    #: path, the target redrawn until it fits)
    obstacle_layout: Literal["segment", "predicted_path"]
    world: WorldConfig
    controller: ControllerConfig
    criteria: GraspCriteria
    #: set by the validate stage from ``analysis.convergence.fraction`` (not a params leaf)
    lag_rel_threshold: float = field(default=math.nan, metadata={"param": False})
    #: the humans' lag definition, set by the validate stage (``analysis.lag``; ``sim`` does not
    #: import ``analysis``): ``fn(t, xi_e, xi_a, t_arm)`` -> lag (%) of one reach, with ``t``
    #: (n,) s since its start, ``xi_e`` (n, 2) model px, ``xi_a`` (n, 3) m and the arm's
    #: arrival ``t_arm`` (s); None: no such lag (NaN)
    target_lag: Callable[..., float] | None = field(default=None, metadata={"param": False})


@dataclass(frozen=True)
class TrialSpec:
    """One trial: ``method`` is ``cds`` (with obstacle handling) or ``cds_no_avoidance``."""

    experiment: str
    method: str
    scenario: str
    seed: int
    record_links: bool = False


@dataclass(frozen=True)
class TrialModels:
    """The learned models: the CDS and the rest-posture model (None: no null-space target)."""

    cds: CDS
    rest: RestPostureModel | None = None


@dataclass(frozen=True)
class Layout:
    """Where things are in one trial (world m, s)."""

    target: NDArray[np.float64]
    obstacle: NDArray[np.float64] | None = None
    #: the fraction of the way (to the grasp point) at which the target jumps
    jump_progress: float | None = None
    #: the time (s after the start) at which the obstacle jumps
    jump_time: float | None = None
    #: the world was rebuilt and reset with this target for the layout's own plan and nothing
    #: has stepped or moved since: the trial starts in it (a rebuild would give the same bits)
    fresh: bool = False


_WORLDS: dict[WorldConfig, World] = {}


def _world(cfg: WorldConfig) -> World:
    """One world per process and config, rebuilt from scratch at every trial (deterministic)."""
    w = _WORLDS.get(cfg)
    if w is None or w.client < 0:
        w = _WORLDS[cfg] = World(cfg)
    return w


def obstacle_on_segment(
    start: NDArray[np.float64], goal: NDArray[np.float64], fraction: float, side_offset: float
) -> NDArray[np.float64]:
    """Obstacle axis (x, y) on the horizontal segment ``start`` -> ``goal`` (world m) at
    ``fraction`` of its length, displaced ``side_offset`` (m) to its right (perpendicular)."""
    seg = np.asarray(goal, dtype=float)[:2] - np.asarray(start, dtype=float)[:2]
    length = math.hypot(*seg)
    if length < 1e-9:
        raise ValueError("start and goal coincide: no segment to place the obstacle on")
    u = seg / length
    right = np.array([u[1], -u[0]])
    return np.asarray(start, dtype=float)[:2] + fraction * seg + side_offset * right


def layout(
    world: World,
    scenario: str,
    rng: np.random.Generator,
    cfg: TrialConfig,
    models: TrialModels | None = None,
) -> Layout:
    """Draw the trial's layout (seeded); the world is reset with the target in place when an
    obstacle is placed (its draws read the home posture).

    The target is uniform in the workspace cube. Obstacles (``cfg.obstacle_layout``):
    ``"segment"`` places the obstacle by a rule that consults no learned model, on the straight
    start-to-grasp segment (:func:`obstacle_on_segment`, seeded fraction and side offset), and
    never redraws the target; ``"predicted_path"`` (issue 7) redraws the target until the
    obstacle fits beside the model's own predicted palm path and places it there (needs
    ``models``).
    """
    if scenario not in SCENARIOS:
        raise ValueError(f"unknown scenario {scenario!r}; known: {SCENARIOS}")
    if cfg.obstacle_layout == "predicted_path":
        if models is None:
            raise ValueError("obstacle_layout 'predicted_path' needs the models")
        return _layout_on_predicted_path(world, models, scenario, rng, cfg)
    if cfg.obstacle_layout != "segment":
        raise ValueError(f"obstacle_layout {cfg.obstacle_layout!r}: 'segment' or 'predicted_path'")
    lo = np.asarray(cfg.workspace_lo, dtype=float)
    target = rng.uniform(lo, lo + cfg.workspace_size)
    if scenario == "free":
        return Layout(target)
    if scenario == "target_perturbed":
        return Layout(target, jump_progress=float(rng.uniform(*cfg.jump_progress)))
    # the trial's own world: rebuilt, so that the home posture read here does not depend on the
    # trials run before in the process (after a reset without a rebuild it differs by ~1e-8 m)
    world.reset(target, rebuild=True)
    start, goal = world.palm_position(), world.grasp_point()
    fraction = float(rng.uniform(*cfg.obstacle_fraction))
    side = float(rng.uniform(*cfg.obstacle_side_offset))
    obstacle = obstacle_on_segment(start, goal, fraction, side)
    if scenario == "obstacle":
        return Layout(target, obstacle=obstacle, fresh=True)
    jump_time = float(rng.uniform(*cfg.obstacle_jump_time))
    return Layout(target, obstacle=obstacle, jump_time=jump_time, fresh=True)


def _layout_on_predicted_path(
    world: World,
    models: TrialModels,
    scenario: str,
    rng: np.random.Generator,
    cfg: TrialConfig,
) -> Layout:
    """The layouts of issue 7: the target redrawn until the obstacle fits ``obstacle_lateral``
    along the reach beside the model's predicted palm path, ``obstacle_offset`` in front of it."""
    lo = np.asarray(cfg.workspace_lo, dtype=float)
    need_obstacle = scenario in ("obstacle", "obstacle_perturbed")
    lateral = float(rng.uniform(*cfg.obstacle_lateral)) if need_obstacle else 0.0
    for _ in range(cfg.max_layout_draws):
        target = rng.uniform(lo, lo + cfg.workspace_size)
        if not need_obstacle:  # one draw, nothing to check in the world
            break
        world.reset(target, rebuild=False)  # the home posture only is read (module docstring)
        palm = world.palm_position()
        goal = world.grasp_point()
        if (
            goal[1] - palm[1] >= lateral + cfg.obstacle_to_target
            and goal[0] - palm[0] <= cfg.max_obstacle_depth
        ):
            break
    else:
        raise RuntimeError(f"no feasible {scenario} layout in {cfg.max_layout_draws} draws")
    if scenario == "free":
        return Layout(target)
    if scenario == "target_perturbed":
        return Layout(target, jump_progress=float(rng.uniform(*cfg.jump_progress)))
    # the obstacle: beside the predicted free path, in front of it (anterior); the plan is
    # made in a fresh simulation, as the trial's own
    world.reset(target, rebuild=True)
    ctl = CDSController(world, models.cds, models.rest, cfg.controller)
    ctl.start()
    path = ctl.plan.path
    c_y = path[0, 1] + lateral
    k = int(np.searchsorted(path[:, 1], c_y)) if np.all(np.diff(path[:, 1]) >= 0) else None
    if k is None:  # not monotonic in y: the nearest path point in y
        k = int(np.argmin(np.abs(path[:, 1] - c_y)))
    k = min(max(k, 0), len(path) - 1)
    obstacle = np.array([path[k, 0] + float(rng.uniform(*cfg.obstacle_offset)), c_y])
    if scenario == "obstacle":
        return Layout(target, obstacle=obstacle, fresh=True)
    jump_time = float(rng.uniform(*cfg.obstacle_jump_time))
    return Layout(target, obstacle=obstacle, jump_time=jump_time, fresh=True)


def _target_jump(world: World, rng: np.random.Generator, cfg: TrialConfig) -> NDArray[np.float64]:
    """A new target centre (3,) for a perturbation: ``jump_distance`` away, inside the cube's
    horizontal extent, still ahead of the palm and clear of the hand (redrawn until it is;
    a RuntimeError after ``max_layout_draws``)."""
    lo = np.asarray(cfg.workspace_lo, dtype=float)
    hi = lo + cfg.workspace_size
    p = world.object_position("target")
    palm = world.palm_position()
    yaw = world.config.approach_yaw
    normal = np.array([math.cos(yaw), math.sin(yaw)])
    r = world.config.target.radius + world.config.grasp_gap
    for _ in range(cfg.max_layout_draws):
        ang = rng.uniform(0.0, 2.0 * math.pi)
        d = rng.uniform(*cfg.jump_distance)
        new = p[:2] + d * np.array([math.cos(ang), math.sin(ang)])
        if np.any(new < lo[:2]) or np.any(new > hi[:2]):
            continue
        ahead = float((new - r * normal - palm[:2]) @ normal)
        if ahead >= 0.06 and float(np.hypot(*(new - palm[:2]))) >= 0.08:
            return np.array([new[0], new[1], p[2]])
    raise RuntimeError(f"no admissible target jump in {cfg.max_layout_draws} draws")


def _fraction_before(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    side_offset: float,
    centre: NDArray[np.float64],
    radius: float,
) -> float | None:
    """The largest fraction ``f`` in [0, 1] of the horizontal segment ``start`` -> ``goal`` such
    that every place :func:`obstacle_on_segment` gives (``side_offset`` beside it) from the
    start up to ``f`` is at least ``radius`` (m) from ``centre`` (x, y); None when the start's
    place itself is nearer."""
    seg = np.asarray(goal, dtype=float)[:2] - np.asarray(start, dtype=float)[:2]
    length2 = float(seg @ seg)
    a = obstacle_on_segment(start, goal, 0.0, side_offset) - np.asarray(centre, dtype=float)[:2]
    c = float(a @ a) - radius * radius
    if c < 0.0:
        return None
    # |a + f seg| = radius: f^2 |seg|^2 + 2 f (a . seg) + c = 0, both roots of one sign (c >= 0)
    b = float(a @ seg)
    disc = b * b - length2 * c
    if b >= 0.0 or disc < 0.0:  # moving away from the centre, or passing farther than radius
        return 1.0
    return min((-b - math.sqrt(disc)) / length2, 1.0)


def _obstacle_jump(
    world: World,
    rng: np.random.Generator,
    cfg: TrialConfig,
    rejected: dict[str, int] | None = None,
    grasp_q: NDArray[np.float64] | None = None,
) -> NDArray[np.float64] | None:
    """A new obstacle centre (x, y) for a perturbation, by the model-free layout rule
    (:func:`obstacle_on_segment`) on the horizontal segment from the palm (now) to the grasp
    point, admissible when it stands on the table, at least ``obstacle_jump_clearance`` from
    every robot link (the obstacle is tried there) and ``obstacle_jump_grasp_clearance`` from
    every link of the robot in its grasp posture ``grasp_q`` when given
    (:meth:`World.grasp_posture`, the robot's own kinematics: a place the grasp itself reaches
    cannot be avoided), ``obstacle_jump_to_target`` from the target axis and
    ``obstacle_jump_min`` from its old place.

    First ``max_layout_draws`` draws of the rule: a seeded fraction ``obstacle_jump_fraction``
    of the segment, ``obstacle_jump_side_offset`` to its right. When none is admissible (a
    segment too short for the fraction rule to keep ``obstacle_jump_to_target``, or the old
    place where the rule would put it), ``max_layout_draws`` seeded redraws on the same
    segment, still between the hand and the target: the offset on either side (a seeded sign
    times a seeded ``obstacle_jump_side_offset``), the fraction a seeded
    ``obstacle_jump_fraction`` clamped to at most the one where the place comes
    ``obstacle_jump_to_target`` near the target axis (:func:`_fraction_before`); when none of
    those either, ``max_layout_draws`` more with the offset uniform in
    +-``obstacle_jump_redraw_offset`` (the body's side can be too cramped, the rule's side
    blocked by the old place). A trial whose rule draws find a place draws the same numbers as
    without the redraws, and one whose first redraws find one as without the wider ones.

    None when none finds one (the obstacle back where it stood: the caller tries again
    later). ``rejected``: counts of the rejected draws by condition (``table``, ``to_target``,
    ``moved``, ``clearance``, ``grasp_posture``) are added to it."""
    wc = world.config
    old = world.object_position("obstacle")[:2]
    palm = world.palm_position()
    goal = world.grasp_point()
    tgt = world.object_position("target")[:2]
    half = np.asarray(wc.table_size[:2]) / 2.0 - wc.obstacle.radius
    centre = np.asarray(wc.table_center_xy)
    counts = rejected if rejected is not None else {}

    def reject(new: NDArray[np.float64]) -> str | None:
        if np.any(np.abs(new - centre) > half):
            return "table"
        if float(np.hypot(*(new - tgt))) < cfg.obstacle_jump_to_target:
            return "to_target"
        if float(np.hypot(*(new - old))) < cfg.obstacle_jump_min:
            return "moved"
        world.place_object("obstacle", new)
        if world.min_distance("robot", "obstacle", 0.5) < cfg.obstacle_jump_clearance:
            return "clearance"
        if grasp_q is not None:
            with world.posed(grasp_q):
                d = world.min_distance("robot", "obstacle", 0.5)
                if d < cfg.obstacle_jump_grasp_clearance:
                    return "grasp_posture"
        return None

    def admissible(new: NDArray[np.float64]) -> bool:
        why = reject(new)
        if why is not None:
            counts[why] = counts.get(why, 0) + 1
        return why is None

    for _ in range(cfg.max_layout_draws):  # the rule
        fraction = float(rng.uniform(*cfg.obstacle_jump_fraction))
        side = float(rng.uniform(*cfg.obstacle_jump_side_offset))
        new = obstacle_on_segment(palm, goal, fraction, side)
        if admissible(new):
            return new
    # the redraws: either side, the fraction no nearer the target than obstacle_jump_to_target
    # (a micrometre inside, against rounding); then a wider offset
    wide = cfg.obstacle_jump_redraw_offset
    for k in range(2 * cfg.max_layout_draws):
        if k < cfg.max_layout_draws:
            sign = 1.0 if rng.random() < 0.5 else -1.0
            side = sign * float(rng.uniform(*cfg.obstacle_jump_side_offset))
        else:
            side = float(rng.uniform(-wide, wide))
        fraction = float(rng.uniform(*cfg.obstacle_jump_fraction))
        cap = _fraction_before(palm, goal, side, tgt, cfg.obstacle_jump_to_target + 1e-6)
        if cap is None:
            counts["to_target"] = counts.get("to_target", 0) + 1
            continue
        new = obstacle_on_segment(palm, goal, min(fraction, cap), side)
        if admissible(new):
            return new
    world.place_object("obstacle", old)
    return None


def _fire_obstacle_jump(
    world: World,
    rng: np.random.Generator,
    cfg: TrialConfig,
    jump_time: float,
    moving: bool,
    state: dict[str, Any],
) -> NDArray[np.float64] | None:
    """The obstacle_perturbed jump at this control step: the obstacle placed by
    :func:`_obstacle_jump` and its new centre (3,) returned, or None when no place was
    admissible (the caller tries again at the next step). Raises when the hand no longer moves
    (``moving`` False): the trial cannot be perturbed. ``state`` carries the rejected draws by
    condition and the robot's grasp posture (computed once) from step to step."""
    if not moving:
        seg = float(np.hypot(*(world.grasp_point() - world.palm_position())[:2]))
        raise RuntimeError(
            f"no admissible obstacle jump from {jump_time:.2f} s while the hand moved (until "
            f"{world.time:.2f} s; palm-to-grasp {seg:.3f} m, draws rejected: "
            f"{state['rejected']})"
        )
    if state["grasp_q"] is None:
        state["grasp_q"] = world.grasp_posture()
    new = _obstacle_jump(world, rng, cfg, state["rejected"], state["grasp_q"])
    if new is None:
        return None
    world.place_object("obstacle", new)
    return world.object_position("obstacle")


def _link_poses(world: World) -> NDArray[np.float64]:
    """World poses of every robot link (n_links + 1, 7): base first; xyz then quaternion xyzw."""
    c, body = world.client, world.robot
    n = pb.getNumJoints(body, physicsClientId=c)
    pos, quat = pb.getBasePositionAndOrientation(body, physicsClientId=c)
    out = [list(pos) + list(quat)]
    states = pb.getLinkStates(body, list(range(n)), physicsClientId=c)
    out.extend(list(s[4]) + list(s[5]) for s in states)
    return np.asarray(out)


def link_boxes(world: World) -> tuple[list[str], NDArray[np.float64]]:
    """Link names (base first) and a box per link in its own frame (n, 6: centre, half size;
    m): the link's collision AABB corners expressed in the link frame (an over-approximation,
    for drawing). Links without geometry get a zero box."""
    c, body = world.client, world.robot
    n = pb.getNumJoints(body, physicsClientId=c)
    poses = _link_poses(world)
    names = ["base"] + [pb.getJointInfo(body, j, physicsClientId=c)[12].decode() for j in range(n)]
    boxes = np.zeros((n + 1, 6))
    corners = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], float)
    for li in range(-1, n):
        lo, hi = (np.asarray(v) for v in pb.getAABB(body, li, physicsClientId=c))
        if np.any(hi - lo > 10.0) or np.all(hi - lo < 1e-6):
            continue
        pts = lo + corners * (hi - lo)
        pos, quat = poses[li + 1, :3], poses[li + 1, 3:]
        rot = np.array(pb.getMatrixFromQuaternion(quat.tolist())).reshape(3, 3)
        local = (pts - pos) @ rot
        lo_l, hi_l = local.min(axis=0), local.max(axis=0)
        boxes[li + 1] = np.concatenate([(lo_l + hi_l) / 2.0, (hi_l - lo_l) / 2.0])
    return names, boxes


def _nan() -> float:
    return float("nan")


def run_trial(
    spec: TrialSpec, models: TrialModels, cfg: TrialConfig
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run one seeded trial; returns (row, log). ``row`` has :data:`ROW_COLUMNS`; ``log`` holds
    per-step arrays (``t``, states, palm, objects, ``ctrl_ms``, ...) and events."""
    wall0, cpu0 = time.perf_counter(), time.process_time()
    rng = np.random.default_rng([spec.seed, SCENARIOS.index(spec.scenario)])
    ccfg = cfg.controller
    if spec.method == "cds_no_avoidance":
        ccfg = replace(ccfg, planning=replace(ccfg.planning, enabled=False))
    elif spec.method != "cds":
        raise ValueError(f"unknown method {spec.method!r}: cds or cds_no_avoidance")
    world = _world(cfg.world)
    row: dict[str, Any] = {k: None for k in ROW_COLUMNS}
    row.update(experiment=spec.experiment, method=spec.method, scenario=spec.scenario)
    row["seed"] = int(spec.seed)
    records: list[dict[str, Any]] = []
    links: list[NDArray[np.float64]] = []
    events: list[dict[str, Any]] = []
    try:
        # the hand's footprints are cached per world, computed by moving the fingers and back:
        # done before the trial's reset, so that a process's first trial runs like the others
        hand_extents(world, ccfg)
        lay = layout(world, spec.scenario, rng, cfg, models)
        if not lay.fresh:
            world.reset(lay.target, rebuild=True)
        if lay.obstacle is not None:
            world.place_object("obstacle", lay.obstacle)
        monitor = GraspMonitor(world, cfg.criteria)
        ctl = CDSController(world, models.cds, models.rest, ccfg)
        ctl.start()
        row["target_x"], row["target_y"], row["target_z"] = (float(v) for v in lay.target)
        if lay.obstacle is not None:
            row["obstacle_x"], row["obstacle_y"] = (float(v) for v in lay.obstacle)
        jump_tick = None
        jump_state: dict[str, Any] = {"rejected": {}, "grasp_q": None}
        clearance = math.inf
        reach_end = None
        lift_start = None
        result = None
        # the perturbation fires once the palm has covered a seeded fraction of its start
        # distance to the grasp point (target_perturbed), the obstacle at a seeded time
        # (obstacle_perturbed): the same rules with or without obstacle handling
        jump_ref = world.grasp_point()
        jump_d0 = float(np.linalg.norm(world.palm_position() - jump_ref))
        palm_before = world.palm_position()
        while result is None and world.time < cfg.timeout_s:
            if lay.jump_progress is not None and jump_tick is None and ctl.phase == "reach":
                left = float(np.linalg.norm(world.palm_position() - jump_ref))
                if left <= (1.0 - lay.jump_progress) * jump_d0:
                    new = _target_jump(world, rng, cfg)
                    world.place_object("target", new)
                    monitor.rebase()
                    events.append({"t": world.time, "kind": "target_jump", "to": new})
                    jump_tick = ctl.tick
            if lay.jump_time is not None and jump_tick is None and world.time >= lay.jump_time:
                speed = float(np.linalg.norm(world.palm_position() - palm_before)) / world.dt
                moving = ctl.phase == "reach" and speed >= ccfg.approach.still_speed
                to = _fire_obstacle_jump(world, rng, cfg, lay.jump_time, moving, jump_state)
                if to is not None:  # else: tried again at the next control step
                    events.append({"t": world.time, "kind": "obstacle_jump", "to": to})
                    jump_tick = ctl.tick
            palm_before = world.palm_position()
            rec = ctl.step()
            world.step(clearance_below=clearance)  # distances only resolved below it
            result = monitor.update()
            if world.object_present("obstacle"):  # smallest over every physics step
                clearance = min(clearance, world.step_contacts.obstacle_clearance)
            touch = world.step_contacts
            rec["table"] = (touch.n_table_steps, touch.table_links) if touch.n_table_steps else None
            rec["phase_after"] = ctl.phase
            records.append(rec)
            if spec.record_links:
                if not links:
                    events.append({"t": 0.0, "kind": "link_boxes", "boxes": link_boxes(world)})
                links.append(_link_poses(world))
                rec["eye"] = world.camera.pose()[0]
            if reach_end is None and ctl.phase != "reach":
                reach_end = len(records) - 1
            if lift_start is None and ctl.phase in ("lift", "hold"):
                lift_start = len(records) - 1
        if result is None:
            result = monitor.finish()
        jumps = [e["t"] for e in events if e["kind"].endswith("_jump")]
        row["jump_time_s"] = float(jumps[0]) if jumps else _nan()
        row.update(success=bool(result.success), failure=result.failure, cause=result.cause)
        row["max_penetration_m"] = float(result.max_penetration)
        _summarise(row, records, ctl, reach_end, lift_start, jump_tick, clearance, cfg)
    except Exception as exc:  # IK, physics or layout: an `error` row with its cause
        row.update(success=False, failure="error", cause=f"{type(exc).__name__}: {exc}")
    row["sim_time_s"] = float(world.time)
    row["wall_time_s"] = float(time.perf_counter() - wall0)
    row["cpu_time_s"] = float(time.process_time() - cpu0)  # this process's core only
    log = _log(records, links, events)
    return row, log


def _summarise(
    row: dict[str, Any],
    records: list[dict[str, Any]],
    ctl: CDSController,
    reach_end: int | None,
    lift_start: int | None,
    jump_tick: int | None,
    clearance: float,
    cfg: TrialConfig,
) -> None:
    end = reach_end if reach_end is not None else len(records) - 1
    r_end = records[end]
    row["final_eye_error_px"] = float(np.linalg.norm(r_end["xi_e_target"]))
    row["final_arm_error_m"] = float(np.linalg.norm(r_end["xi_a_target"]))
    row["final_hand_error"] = float(np.linalg.norm(r_end["xi_h"]))
    row["reach_time_s"] = float(r_end["t"]) if reach_end is not None else _nan()
    row["completion_time_s"] = float(records[-1]["t"]) if row["success"] else _nan()
    row["min_obstacle_clearance_m"] = float(clearance) if math.isfinite(clearance) else _nan()
    # the robot on the table before the grasp (reach and final approach, every physics step):
    # an arm that drags on it sticks and slips
    before = [r["table"] for r in records if r["phase"] in ("reach", "approach") and r["table"]]
    row["table_contact_s"] = sum(n for n, _ in before) / cfg.world.physics_hz
    row["table_links"] = ",".join(sorted(set().union(*(links for _, links in before))))
    ms = np.array([r["ctrl_ms"] for r in records])
    row["ctrl_ms_mean"] = float(ms.mean())
    row["ctrl_ms_max"] = float(ms.max())
    row["n_replans"] = len(ctl.replan_ticks)
    # plan compute (ms): the first plan (before motion) and the re-plans during the reach
    row["plan_ms_max"] = float(max(ctl.plan_ms)) if ctl.plan_ms else _nan()
    row["replan_ms_max"] = float(max(ctl.plan_ms[1:])) if len(ctl.plan_ms) > 1 else _nan()
    # re-plan latency: from the jump to the first control command that accounts for it (the
    # camera's frame period and detection delay included), and from the delivery of the first
    # camera frame that shows the move to that command
    row["replan_latency_steps"] = _nan()
    row["replan_after_detection_steps"] = _nan()
    if jump_tick is not None:
        after = [k for k in ctl.replan_ticks if k >= jump_tick]
        seen = [k for k in ctl.detect_ticks if k >= jump_tick]
        if after:
            row["replan_latency_steps"] = float(after[0] - jump_tick + 1)
            if seen and seen[0] <= after[0]:
                row["replan_after_detection_steps"] = float(after[0] - seen[0] + 1)
    row["plan_clearance_m"] = float(ctl.plan_clearances[0]) if ctl.plan_clearances else _nan()
    row["plan_clear"] = bool(ctl.plan_clears[0]) if ctl.plan_clears else None
    col = next((c for c in ctl.collisions if c is not None), None)
    row["via_side"] = col.side if col is not None else None
    row["collision_kind"] = col.kind if col is not None else None
    # the lag toward the target runs from its jump; an obstacle's jump leaves the reach's onset
    target_jump = jump_tick if row["scenario"] == "target_perturbed" else None
    _gaze_lags(row, records, ctl, end, lift_start, target_jump, cfg)


def _gaze_lags(
    row: dict[str, Any],
    records: list[dict[str, Any]],
    ctl: CDSController,
    end: int,
    lift_start: int | None,
    jump_tick: int | None,
    cfg: TrialConfig,
) -> None:
    """The gaze-arm lag toward the target from the motion onset (or from ``jump_tick``, the
    target's jump), in the two definitions the humans and the models are measured by.

    ``gaze_arm_lag_pct``: the analysis stage's (``cfg.target_lag``): the gaze enters the target
    (the retinal error in model px, the humans' units) at this percentage of the arm's movement
    time, with the arm's arrival at the end of the final approach, when the fingers start to
    close (the palm at the grasp point, or the approach's time limit reached).
    ``gaze_arm_lag_conv_pct``: convergence times (each
    state within ``lag_rel_threshold`` of its start norm), until the lift: the arm arrives
    during the grasp phase, which holds the palm at the goal."""
    k0 = jump_tick if jump_tick is not None and jump_tick <= end else 0
    stop = lift_start if lift_start is not None else len(records) - 1
    span = records[k0 : stop + 1]
    xe = np.array([r["xi_e_target"] for r in span])
    xa = np.array([r["xi_a_target"] for r in span])
    dt = float(records[1]["t"] - records[0]["t"]) if len(records) > 1 else 1.0
    lag = float(convergence_lag(xe, xa, dt, cfg.lag_rel_threshold)) if len(xe) > 2 else _nan()
    row["gaze_arm_lag_conv_pct"] = lag if math.isfinite(lag) else _nan()
    row["gaze_arm_lag_pct"] = _nan()
    arrive = next((i for i, r in enumerate(span) if r["phase"] == "close"), None)
    if cfg.target_lag is None or arrive is None or arrive < 2:
        return
    t = np.array([r["t"] for r in span]) - span[0]["t"]
    k = arrive + 1
    xe_model = ctl.smap.eye_to_model(xe[:k])  # robot px -> model px, the humans' units
    lag = float(cfg.target_lag(t[:k], xe_model, xa[:k], float(t[arrive])))
    row["gaze_arm_lag_pct"] = lag if math.isfinite(lag) else _nan()


def _log(
    records: list[dict[str, Any]],
    links: list[NDArray[np.float64]],
    events: list[dict[str, Any]],
) -> dict[str, Any]:
    if not records:
        return {"t": np.zeros(0), "events": events}
    out: dict[str, Any] = {"events": events}
    for key in (
        "t",
        "ctrl_ms",
        "palm",
        "palm_ref",
        "attractor",
        "gaze_point",
        "xi_e",
        "xi_e_target",
        "xi_a",
        "xi_a_target",
        "xi_h",
        "q9_cmd",
        "target",
        "segment",
    ):
        out[key] = np.asarray([r[key] for r in records], dtype=float)
    out["obstacle"] = np.asarray(
        [r["obstacle"] if r["obstacle"] is not None else [np.nan] * 3 for r in records]
    )
    out["phase"] = [r["phase"] for r in records]
    out["replanned"] = np.asarray([r["replanned"] for r in records], dtype=bool)
    if links:
        out["links"] = np.asarray(links)
        out["eye"] = np.asarray([r["eye"] for r in records], dtype=float)
        boxes = [e for e in events if e["kind"] == "link_boxes"]
        out["link_names"], out["link_boxes"] = boxes[0]["boxes"]
        out["events"] = [e for e in events if e["kind"] != "link_boxes"]
    return out
