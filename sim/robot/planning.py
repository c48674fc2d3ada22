"""Obstacle handling of the CDS controller (Lukic et al., section IV.B.3).

1. Forward model: the eye-arm part of the CDS is integrated from the current state until the arm
   reaches its attractor (the hand DS is ignored), giving the predicted palm path (a point).
2. Collision check of that path against every object, modelled as an upright cylinder inflated
   by a margin: *certain* collision when the path enters the inflated cylinder; *very likely*
   collision (the forearm) when the cylinder lies in the slice of the workspace enclosed by the
   path and the coronal plane of the body (for a path point ``p``, the horizontal segment from
   ``p`` back to the coronal plane ``x = coronal_x``, perpendicular to it).
3. An object tagged as an obstacle becomes an intermediary target: a via-point at ``d_safety``
   from its axis, displaced on the side where the collision is predicted (anterior = +x, away
   from the body; posterior = -x, toward the body; lateral = +-y), at the height of the predicted
   closest point. The reach is two segments: start -> via-point, via-point -> target.
4. Hand adaptation: during segment 1 the hand attractor is the configuration for the obstacle
   (fingers flexed away from it), held until the palm has cleared the obstacle.
5. Re-planning: whenever an object has moved by more than ``replan_tol`` since the plan was made,
   the plan is recomputed from the current state (at that very control step).

Frames: world frame of :mod:`sim.robot.world` (m; x forward, y left, z up). The CDS works in its
own training units (:class:`StateMap` maps robot states to model states and back).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.cds import CDS
from models.gated import phase_at

__all__ = [
    "Collision",
    "Cylinder",
    "PlanningConfig",
    "StateMap",
    "classify_collision",
    "closest_approach",
    "cylinder_hits",
    "forearm_slice_hits",
    "objects_moved",
    "predict_arm_path",
    "robot_d_safety",
    "via_point",
]

#: horizontal unit vectors of the named via-point directions (world frame)
DIRECTIONS: dict[str, NDArray[np.float64]] = {
    "anterior": np.array([1.0, 0.0]),
    "posterior": np.array([-1.0, 0.0]),
    "lateral_left": np.array([0.0, 1.0]),
    "lateral_right": np.array([0.0, -1.0]),
}


@dataclass(frozen=True)
class Cylinder:
    """An upright cylinder: centre (3,) world m, radius and height (m)."""

    centre: tuple[float, float, float]
    radius: float
    height: float
    name: str = "obstacle"

    @property
    def c(self) -> NDArray[np.float64]:
        return np.asarray(self.centre, dtype=float)


@dataclass(frozen=True)
class PlanningConfig:
    """Obstacle-handling parameters (m, s).

    ``d_safety``: the smallest palm-to-obstacle-axis distance of a via-point (the human value
    rescaled by 1/2 for the child-sized iCub; 0.142 / 2 by default); the planner moves it
    further out where the hand's extent needs it (:mod:`sim.robot.via_planning`).
    ``margin``: the forearm's half-width, added to the cylinder radius in the forearm-slice
    check (and the palm point's margin of :func:`classify_collision`); ``margin_z``: added
    above the cylinder top. ``coronal_x``: x of the body's coronal plane. ``directions``:
    allowed via-point directions (keys of :data:`DIRECTIONS`; ``lateral`` allows both lateral
    ones), tried after the side of the predicted collision.
    """

    margin: float
    margin_z: float
    coronal_x: float
    #: how far (m) the forearm hangs below the palm centre (its elbow end): a path point counts
    #: as above an obstacle, clear of the forearm check, only when this is above its top
    forearm_drop: float
    directions: tuple[str, ...]
    horizon_s: float
    dt: float
    replan_tol: float
    via_tol: float
    #: planned clearance (m) between the hand's collision shapes and the obstacle's surface
    hand_clearance: float
    #: ... and between the flexed or opening hand and the target (m): the fingers must be
    #: open before the palm arrives
    target_clearance: float
    #: ... which the hand in its reach pre-shape keeps in segment 2 too, until the palm is
    #: this close (m) to the grasp point: the last part of the approach, where the target comes
    #: between the thumb and the fingers, must not sweep them sideways into it
    target_approach: float
    #: via-point candidates per side: ``via_steps`` distances from the first that keeps the
    #: hand clear (at least ``d_safety``), ``via_step`` (m) apart, each also shifted by
    #: ``via_shifts`` (m) along the reach past the obstacle
    via_step: float
    via_steps: int
    via_shifts: tuple[float, ...]
    #: a re-plan in mid-reach (an object moved) tries the side of the predicted collision
    #: only, with the reach pre-shape, and every ``replan_stride``-th shift and distance of it
    #: (1: the whole search), so that it fits one control period
    replan_stride: int
    #: the fingers take up to this long (s) to change between two closures; meanwhile the
    #: planner counts the hand as the union of both
    transition_s: float
    enabled: bool
    #: forward model: "lookup" (:mod:`sim.robot.forward_model`: the eye and the segment starts
    #: tabulated over start eye states, the arm DS alone integrated for other starts), "euler"
    #: (Algorithm 1's sub-steps at the stiffest DS's step) or "multirate" (each DS at its own
    #: stable Euler step); the last two are the benchmark's peers
    forward_model: Literal["lookup", "euler", "multirate"]
    #: the lookup's grid of start eye states: half side (model px) and nodes per side
    eye_grid_px: float
    eye_grid_n: int
    #: set by the validate stage from the human analysis (not a params leaf)
    d_safety: float = field(default=math.nan, metadata={"param": False})


def robot_d_safety(human: Mapping[str, Any], scale: float) -> float:
    """``d_safety`` for the robot (m): the human ``mean_m`` of the analysis stage's
    ``d_safety.json`` times ``scale`` (1/2: iCub is child-sized, section V)."""
    try:
        value = float(human["mean_m"])
    except (KeyError, TypeError, ValueError):
        raise ValueError(f"the human d_safety has no finite 'mean_m': {dict(human)!r}") from None
    if not (math.isfinite(value) and value > 0):
        raise ValueError(f"the human d_safety mean is {value!r}, not a positive distance")
    return value * scale


@dataclass(frozen=True)
class StateMap:
    """Robot states <-> CDS model states.

    ``xi_e_model = eye_gain * xi_e_robot`` (px; the sign turns "target minus image centre" into
    "gaze minus target" and the gain rescales the robot's focal length to the human camera's);
    ``xi_a_model = rotation.T @ (palm - attractor) / arm_scale`` (``rotation``: model axes in
    world coordinates, columns).
    """

    rotation: tuple[tuple[float, ...], ...]
    eye_gain: float
    arm_scale: float

    @property
    def r(self) -> NDArray[np.float64]:
        return np.asarray(self.rotation, dtype=float)

    def arm_to_model(self, offset: ArrayLike) -> NDArray[np.float64]:
        return self.r.T @ np.asarray(offset, dtype=float) / self.arm_scale

    def arm_to_robot(self, xi_a: ArrayLike) -> NDArray[np.float64]:
        return self.r @ np.asarray(xi_a, dtype=float) * self.arm_scale

    def eye_to_model(self, xi_e: ArrayLike) -> NDArray[np.float64]:
        return self.eye_gain * np.asarray(xi_e, dtype=float)

    def eye_rate_to_robot(self, xi_e_dot: ArrayLike) -> NDArray[np.float64]:
        return np.asarray(xi_e_dot, dtype=float) / self.eye_gain


def table_axes() -> NDArray[np.float64]:
    """Human table-frame axes (x right, y away from the subject, z up) in the robot world frame
    (the robot faces +x, its right is -y): columns (0, -1, 0), (1, 0, 0), (0, 0, 1)."""
    return np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def reach_rotation(model_start: ArrayLike, robot_start: ArrayLike) -> NDArray[np.float64]:
    """The smallest rotation (3, 3) that maps the direction of ``model_start`` (the model's
    typical start arm state, world axes) onto that of ``robot_start`` (palm - attractor), by
    Rodrigues' formula about their common normal; identity for a zero vector."""
    a = np.asarray(model_start, dtype=float)
    b = np.asarray(robot_start, dtype=float)
    na, nb = np.linalg.norm(a), np.linalg.norm(b)
    if na < 1e-9 or nb < 1e-9:
        return np.eye(3)
    a, b = a / na, b / nb
    v = np.cross(a, b)
    c = float(a @ b)
    if c < -1.0 + 1e-9:  # opposite: half a turn about any axis normal to a
        axis = np.cross(a, [1.0, 0.0, 0.0] if abs(a[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


# ------------------------------------------------------------------------------ forward model
def stable_substeps(cds: CDS, dt: float, parts: tuple[str, ...] = ("eye", "arm", "hand")) -> int:
    """Euler sub-steps per ``dt`` (s) that keep the forward-Euler map of the named DS monotone
    (:meth:`models.cds.CDS.stable_dt`, as :meth:`models.cds.CDS.rollout` does)."""
    return max(1, math.ceil(dt / cds.stable_dt(parts)))


def _euler_sampler(cds: CDS, dt: float, e: NDArray, a: NDArray, phase: float | None = None):
    """One sample ``dt`` of Algorithm 1 without the hand: Euler sub-steps at the stiffest
    eye-arm DS's stable step (:func:`stable_substeps`); with a start ``phase``, the gated eye
    as :meth:`models.cds.CDS.step` runs it from there (4-tuples), else its gate open."""
    h = np.zeros(9)  # norm 0 <= hand tolerance: the hand DS is skipped
    n_sub = stable_substeps(cds, dt, ("eye", "arm"))
    h_dt = dt / n_sub
    clock = [phase]

    def sample(e, a):
        if clock[0] is None:
            for _ in range(n_sub):
                e, a, _ = cds.step((e, a, h), h_dt)
            return e, a
        ph = clock[0]
        for _ in range(n_sub):
            e, a, _, ph = cds.step((e, a, h, ph), h_dt)
        clock[0] = ph
        return e, a

    return sample


def _multirate_sampler(cds: CDS, dt: float, e: NDArray, a: NDArray, phase: float | None = None):
    """One sample ``dt`` with each DS at its own stable Euler step (multirate).

    Algorithm 1's sub-steps are set by the stiffest DS, the eye (about 3.5 ms against the
    arm's 21 ms). Here the eye DS, a master that no slave feeds back into, is integrated alone
    at its stable step until it is at its attractor (after which ``Psi_e = 0``), and the arm at
    its own stable step (at most ``dt``), reading the eye state at its step's end, as
    Algorithm 1 does. The eye needs a few hundred cheap 2-D evaluations once, the arm one or two
    per sample: about 5x less compute; the distance to the Euler path is bounded in the tests.
    With a start ``phase`` (and a gated eye) the eye moves at ``g(a) f_e`` and ``Psi_e`` takes
    the boost ``1 + lambda (1 - a)``, the phase ``a`` in closed form; else the gate is open.
    """
    cfg = cds.get_config()
    gain = float(cfg["alpha_a"]) * float(cds.speed_a_)
    beta = float(cfg["beta_a"])
    lam = float(cfg["coupling_phase_gain"])
    timed = phase is not None and cds.gated
    rate = float(cds.eye_.rate_) if timed else 0.0
    a0 = float(phase) if timed else 1.0
    f_e, f_a = cds.eye_field_.predict_one, cds.arm_.predict_one
    c_ea = cds.coupling_ea_.conditional_.predict_one
    deadzone = float(cds.eye_deadzone_)
    h_e = dt / stable_substeps(cds, dt, ("eye",))
    n_arm = stable_substeps(cds, dt, ("arm",))
    h_a = dt / n_arm
    # the eye state is integrated up to time t_eye; the arm up to t
    clock = {"t": 0.0, "t_eye": 0.0, "eye_done": math.sqrt(float(e @ e)) <= cds.eye_tol_}

    def phase_of(t: float) -> float:
        return float(phase_at(t, rate, a0))

    def sample(e, a):
        for _ in range(n_arm):
            clock["t"] += h_a
            while not clock["eye_done"] and clock["t_eye"] < clock["t"] - 1e-12:
                g = float(cds.eye_gate(phase_of(clock["t_eye"]))) if timed else 1.0
                e = e + (g * h_e) * f_e(e)
                clock["t_eye"] += h_e
                clock["eye_done"] = math.sqrt(float(e @ e)) <= cds.eye_tol_
            psi = 0.0 if clock["eye_done"] else max(0.0, math.sqrt(float(e @ e)) - deadzone)
            psi *= 1.0 + lam * (1.0 - phase_of(clock["t"]))
            if math.sqrt(float(a @ a)) > cds.arm_tol_:
                des = c_ea(np.array([psi])) - cds.offset_a_
                a = a + (gain * h_a) * f_a(beta * (a - des))
        return e, a

    return sample


#: the eye-arm forward integrators of :func:`predict_arm_path`
INTEGRATORS = {"euler": _euler_sampler, "multirate": _multirate_sampler}


def predict_arm_path(
    cds: CDS,
    xi_e: ArrayLike,
    xi_a: ArrayLike,
    dt: float,
    horizon_s: float,
    stop_fraction: float = 0.005,
    integrator: str = "euler",
    phase: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Integrate the eye-arm part of the CDS (Algorithm 1 without the hand) from model states
    ``xi_e`` (2,) and ``xi_a`` (3,) until the arm is within its tolerance (or ``stop_fraction``
    of its start distance) or ``horizon_s`` (samples every ``dt``, by the ``integrator`` of
    :data:`INTEGRATORS`: Euler sub-steps from :func:`stable_substeps`, or multirate).
    ``phase``: the gated eye's phase at the start (0: the motion onset; the controller's
    ``eye_phase``); None: the gate open, as if the phase were 1.

    Returns the predicted model arm states (n, 3) (first row = the start) and eye states (n, 2).
    """
    e = np.asarray(xi_e, dtype=float).copy()
    a = np.asarray(xi_a, dtype=float).copy()
    sample = INTEGRATORS[integrator](cds, dt, e, a, phase)
    n_max = max(1, math.ceil(horizon_s / dt))
    arm = [a]
    eye = [e]
    # the last 0.5 % of the way to the attractor cannot change a collision check
    tol = max(cds.arm_tol_, stop_fraction * math.sqrt(float(a @ a)))
    for _ in range(n_max):
        e, a = sample(e, a)
        arm.append(a)
        eye.append(e)
        if math.sqrt(float(a @ a)) <= tol:
            break
    return np.asarray(arm), np.asarray(eye)


def densify(path: ArrayLike, step: float = 0.005) -> NDArray[np.float64]:
    """Insert points so that consecutive points of ``path`` (n, 3) are at most ``step`` apart."""
    p = np.atleast_2d(np.asarray(path, dtype=float))
    if len(p) < 2:
        return p
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    k = np.maximum(1, np.ceil(seg / step).astype(int))
    parts = [
        p[i] + np.linspace(0.0, 1.0, k[i], endpoint=False)[:, None] * (p[i + 1] - p[i])
        for i in range(len(seg))
    ]
    return np.vstack([*parts, p[-1:]])


# ------------------------------------------------------------------------------ geometry
def cylinder_hits(
    path: ArrayLike, cyl: Cylinder, margin: float = 0.0, margin_z: float = 0.0
) -> NDArray[np.bool_]:
    """Certain collision, per path point (n,): the point is inside the cylinder inflated by
    ``margin`` (radius) and ``margin_z`` (height, both ends)."""
    p = np.atleast_2d(np.asarray(path, dtype=float))
    c = cyl.c
    horiz = np.hypot(p[:, 0] - c[0], p[:, 1] - c[1])
    vert = np.abs(p[:, 2] - c[2])
    return (horiz <= cyl.radius + margin) & (vert <= cyl.height / 2.0 + margin_z)


def forearm_slice_hits(
    path: ArrayLike,
    cyl: Cylinder,
    coronal_x: float,
    margin: float = 0.0,
    margin_z: float = 0.0,
    drop: float = 0.0,
) -> NDArray[np.bool_]:
    """Very likely (forearm) collision, per path point (n,): the inflated cylinder meets the
    horizontal segment from the path point back to the coronal plane ``x = coronal_x`` (the
    slice swept between the end-effector path and the body), and the path point is not above
    the cylinder top (the forearm hangs below the palm, so its height is the palm's or lower;
    ``drop``: by this much at its lowest, m, which must be above the top too)."""
    p = np.atleast_2d(np.asarray(path, dtype=float))
    c = cyl.c
    r = cyl.radius + margin
    lo = np.minimum(p[:, 0], coronal_x)
    hi = np.maximum(p[:, 0], coronal_x)
    # horizontal distance from the axis to the segment {(x, p_y): lo <= x <= hi}
    dx = np.clip(c[0], lo, hi) - c[0]
    dy = p[:, 1] - c[1]
    in_slice = np.hypot(dx, dy) <= r
    top = c[2] + cyl.height / 2.0 + margin_z
    return in_slice & (p[:, 2] - drop <= top)


def closest_approach(path: ArrayLike, cyl: Cylinder) -> tuple[int, float]:
    """Index of the path point (n, 3) closest to the cylinder axis, and that horizontal distance
    (m, axis to point; the surface is ``radius`` closer)."""
    p = np.atleast_2d(np.asarray(path, dtype=float))
    d = np.hypot(p[:, 0] - cyl.centre[0], p[:, 1] - cyl.centre[1])
    i = int(np.argmin(d))
    return i, float(d[i])


@dataclass(frozen=True)
class Collision:
    """A predicted collision of the path with one object.

    ``kind``: ``certain`` (end-effector) or ``likely`` (forearm slice); ``index``: closest path
    point to the axis; ``side``: via-point direction name; ``first_hit``: first colliding point.
    """

    name: str
    kind: str
    index: int
    side: str
    first_hit: int


def _allowed(directions: tuple[str, ...]) -> list[str]:
    out: list[str] = []
    for d in directions:
        out.extend(["lateral_left", "lateral_right"] if d == "lateral" else [d])
    unknown = [d for d in out if d not in DIRECTIONS and d != "superior"]
    if unknown:
        known = [*sorted(DIRECTIONS), "superior"]
        raise ValueError(f"unknown via-point directions {unknown}; known: {known}")
    return out


def collision_side(
    path: ArrayLike, cyl: Cylinder, kind: str, index: int, directions: tuple[str, ...]
) -> str:
    """Via-point direction for a predicted collision: the allowed direction nearest to the
    horizontal direction from the obstacle axis to the path's closest point (the side where the
    collision is predicted). A forearm-slice collision (the obstacle between the body and the
    path) is on the obstacle's anterior side by construction; an end-effector path through the
    axis (no side) goes posterior, toward the body, where the forearm is clear."""
    allowed = _allowed(directions)
    p = np.atleast_2d(np.asarray(path, dtype=float))
    if kind == "likely":
        v = np.array([1.0, 0.0])
    else:
        v = p[index, :2] - np.asarray(cyl.centre[:2])
        if np.hypot(*v) < 1e-3:
            v = np.array([-1.0, 0.0])
    v = v / np.hypot(*v)
    # the horizontal directions only ("superior", over the top, is tried after them)
    scores = {d: float(DIRECTIONS[d] @ v) for d in allowed if d in DIRECTIONS}
    return max(scores, key=lambda d: (scores[d], -allowed.index(d)))


def via_point(cyl: Cylinder, side: str, d_safety: float, height: float) -> NDArray[np.float64]:
    """Via-point (3,) at ``d_safety`` from the obstacle axis in direction ``side``, at ``height``
    (world z, m)."""
    u = DIRECTIONS[side]
    c = cyl.c
    return np.array([c[0] + d_safety * u[0], c[1] + d_safety * u[1], height])


def classify_collision(path: ArrayLike, cyl: Cylinder, cfg: PlanningConfig) -> Collision | None:
    """The predicted collision of ``path`` (n, 3) with ``cyl``, or None when it is clear."""
    p = densify(path)
    certain = cylinder_hits(p, cyl, cfg.margin, cfg.margin_z)
    likely = forearm_slice_hits(p, cyl, cfg.coronal_x, 0.5 * cfg.margin, cfg.margin_z)
    if not certain.any() and not likely.any():
        return None
    kind = "certain" if certain.any() else "likely"
    hits = certain if kind == "certain" else likely
    index, _ = closest_approach(p, cyl)
    side = collision_side(p, cyl, kind, index, cfg.directions)
    return Collision(cyl.name, kind, index, side, int(np.argmax(hits)))


def objects_moved(plan: Any, objects: dict[str, NDArray[np.float64]], tol: float) -> list[str]:
    """Names of objects whose centre moved more than ``tol`` (m) since ``plan`` was made
    (``plan.objects``: the centres it was made for)."""
    moved = []
    for name, pos in objects.items():
        old = plan.objects.get(name)
        if old is None or float(np.linalg.norm(np.asarray(pos) - old)) > tol:
            moved.append(name)
    return moved
