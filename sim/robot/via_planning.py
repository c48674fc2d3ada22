"""Obstacle handling with the hand's extent: collision check, via-points, both segments checked.

Lukic et al. (section IV.B.3) predict the palm path with the eye-arm CDS, tag an object as an
obstacle when the path (a point) enters its cylinder or the cylinder lies in the forearm's
slice, and reach in two segments, start -> via-point at ``d_safety`` from the obstacle on the
side of the predicted collision -> target, with the hand adapted to the obstacle at the
predicted closest point. Here the end-effector is the iCub's hand, some 17 cm long and 8 cm
wide at the palm (:mod:`sim.robot.hand_extent`), so the same scheme is carried out with its
footprint instead of a point:

1. The free reach is predicted (:mod:`sim.robot.forward_model`) and the hand's footprint (the
   reach pre-shape) swept along it; an obstacle is *certain* when the footprint comes closer
   than ``hand_clearance`` to its surface, *likely* when it lies in the forearm's slice
   (:func:`sim.robot.planning.forearm_slice_hits`).
2. Via-point candidates, on the side of the predicted collision first and then on the other
   allowed sides: at the first distance from the axis where the flexed hand (the obstacle
   configuration) clears the obstacle by ``hand_clearance``, never less than ``d_safety``, and
   ``via_steps - 1`` further steps out; each also shifted along the reach past the obstacle.
3. For each candidate both segments are predicted (each starts a new reach frame: the model's
   typical start arm state, :meth:`~sim.robot.forward_model.EyeArmLookup.segment_paths`; the
   gaze on the obstacle in segment 1, on the target in segment 2) and checked: segment 1 with
   the flexed hand (the union with the reach pre-shape while the fingers close, the first
   ``transition_s``), segment 2 with the flexed hand up to the *release point* and with the
   union of both hands after it, where the release point is the first point of segment 2 from
   which the opening hand stays clear to the end, at least ``transition_s`` before the end;
   both segments also with the forearm check (down to ``forearm_drop`` below the palm: over
   the top the forearm hangs lower than the hand). With the hand in its reach pre-shape (tried
   first: the flexed hand must open again between the obstacle and the target, which an
   obstacle half-way to the target seldom leaves room for), segment 1 and segment 2 up to
   ``target_approach`` from the grasp point must also keep ``target_clearance`` from the
   target (a detour behind the obstacle otherwise ends in a sideways sweep of the thumb or
   fingers into it). The first candidate that passes is the plan; when none does, the one of
   largest predicted clearance (``Plan.clear`` is then False), those that fail the forearm
   check last.
4. A re-plan in mid-reach (an object moved) must fit one control period: it tries the side of
   the predicted collision only, with the pre-shape, and every ``replan_stride``-th shift and
   distance (a quarter of the candidates of a first plan, at most 16 with the defaults). The
   rest are its other parts (``part``, :meth:`ReachPlanner.replan_parts`): the other offsets
   of that grid, the flexed hand, the other sides, one part per control period after it (the
   controller's refinement, :mod:`sim.robot.controller`).

The hand adaptation of the paper is the flexed obstacle configuration held from the start of
segment 1 to the release point (the configuration at the predicted closest point; the
controller holds it, :mod:`sim.robot.controller`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.cds import CDS
from models.gated import phase_at
from sim.robot.forward_model import lookup_for
from sim.robot.hand_extent import Footprint, cylinder_clearance, polygon_distance, prepare
from sim.robot.planning import (
    DIRECTIONS,
    Cylinder,
    PlanningConfig,
    StateMap,
    _allowed,
    forearm_slice_hits,
    predict_arm_path,
    reach_rotation,
    table_axes,
)

__all__ = ["HandExtents", "Plan", "ReachPlanner", "Scene", "segment_frame"]

#: score offset (m) of a via-point candidate that fails the forearm check: below every one
#: that passes it, and ranked by its hand clearance among those that fail it
FOREARM_PENALTY = 2.0


@dataclass(frozen=True)
class HandExtents:
    """Footprints of the hand during the free reach (``reach``: the pre-shape and the open
    hand), around an obstacle (``obstacle``: the flexed hand) and while it changes between the
    two (``transition``: the fingers sweep an arc well outside both ends, so closures on the
    way are included)."""

    reach: Footprint
    obstacle: Footprint
    transition: Footprint


@dataclass(frozen=True)
class Scene:
    """What the planner sees at one instant (world m; model px).

    ``palm``: the palm reference; ``goal``: the target's grasp point; ``objects``: object
    centres by name; ``obstacles``: their cylinders; ``xi_e``: model eye states, ``"target"``
    (the target's retinal error now), ``"<name>"`` (obstacle ``name``'s) and
    ``"target@<name>"`` (the target's with the gaze on obstacle ``name``).
    """

    palm: NDArray[np.float64]
    goal: NDArray[np.float64]
    objects: dict[str, NDArray[np.float64]]
    obstacles: list[Cylinder]
    xi_e: dict[str, NDArray[np.float64]]
    #: the target's cylinder: the flexed or opening hand must not touch it either
    target: Cylinder | None = None
    #: the gated eye's phase now (0 at the motion onset; None: the gate open)
    phase: float | None = None


@dataclass(frozen=True)
class Collision:
    """A predicted collision of the free reach with one object: ``kind`` ``certain`` (the
    hand) or ``likely`` (the forearm slice); ``side``: the via-point direction chosen;
    ``clearance``: the smallest predicted hand clearance of the free reach (m)."""

    name: str
    kind: str
    side: str
    clearance: float
    first_hit: int


@dataclass(frozen=True)
class Plan:
    """The reach: ``via`` (3,) or None (one segment); ``collision`` that made it; ``path`` the
    predicted palm path of the free reach (n, 3); ``segments`` the two predicted segments;
    ``release`` the point of segment 2 from which the hand may open; ``clearance`` the
    smallest predicted clearance of the chosen reach (m; inf: nothing near); ``clear`` whether
    it keeps ``hand_clearance``; ``objects``: object centres the plan was made for."""

    via: NDArray[np.float64] | None
    collision: Collision | None
    path: NDArray[np.float64]
    objects: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    obstacle: Cylinder | None = None
    segments: tuple[NDArray[np.float64], NDArray[np.float64]] | None = None
    release: NDArray[np.float64] | None = None
    clearance: float = math.inf
    clear: bool = True
    n_candidates: int = 0
    #: the hand takes the obstacle configuration in segment 1 (else it keeps the pre-shape)
    flexed: bool = True
    #: the obstacle, its predicted collision with the free reach and the palm's height at the
    #: closest point: what a refinement of this plan reuses (``ReachPlanner.plan(like=...)``)
    context: tuple[Cylinder, Collision, float] | None = None


def segment_frame(
    palm: ArrayLike, attractor: ArrayLike, arm_ref: NDArray[np.float64], scale: float | None
) -> StateMap:
    """The controller's reach frame of a segment from ``palm`` to ``attractor``: the rotation
    that maps the model's typical start ``arm_ref`` onto the start offset and, with ``scale``
    None, the scale that maps its length too (clipped to [0.05, 2])."""
    off = np.asarray(palm, dtype=float) - np.asarray(attractor, dtype=float)
    rot = reach_rotation(table_axes() @ arm_ref, off) @ table_axes()
    if scale is None:
        scale = float(np.clip(math.sqrt(float(off @ off)) / np.linalg.norm(arm_ref), 0.05, 2.0))
    return StateMap(tuple(map(tuple, rot)), 0.0, scale)


def segment_frames(
    starts: NDArray[np.float64], ends: NDArray[np.float64], arm_ref: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """:func:`segment_frame` of many segments at once: rotations (B, 3, 3) and scales (B,)."""
    a = table_axes() @ arm_ref
    a = a / np.linalg.norm(a)
    off = np.asarray(starts, dtype=float) - np.asarray(ends, dtype=float)
    n = np.sqrt((off * off).sum(axis=1))
    b = off / np.maximum(n, 1e-12)[:, None]
    v = np.cross(a[None], b)
    c = b @ a
    k = np.zeros((len(b), 3, 3))
    k[:, 0, 1], k[:, 0, 2], k[:, 1, 2] = -v[:, 2], v[:, 1], -v[:, 0]
    k[:, 1, 0], k[:, 2, 0], k[:, 2, 1] = v[:, 2], -v[:, 1], v[:, 0]
    rot = np.eye(3) + k + (k @ k) / np.maximum(1.0 + c, 1e-9)[:, None, None]
    odd = (c < -1.0 + 1e-9) | (n < 1e-9)  # opposite or zero: the one-at-a-time formula
    for i in np.flatnonzero(odd):
        rot[i] = reach_rotation(a, off[i]) if n[i] >= 1e-9 else np.eye(3)
    scale = np.clip(n / np.linalg.norm(arm_ref), 0.05, 2.0)
    return rot @ table_axes(), scale


def _densify_many(
    paths: list[NDArray[np.float64]], step: float
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.int64]]:
    """Points of all ``paths`` (each (n_i >= 1, 3)) at most ``step`` apart, their fractional
    sample index, and the start of each path's points (for ``np.minimum.reduceat``)."""
    lens = np.array([len(p) for p in paths])
    a = np.vstack(paths)
    last = np.cumsum(lens) - 1
    d = np.zeros_like(a)
    d[:-1] = a[1:] - a[:-1]
    d[last] = 0.0  # each path's last sample: one point of its own
    k = np.maximum(1, np.ceil(np.sqrt((d * d).sum(axis=1)) / step).astype(int))
    sample = np.arange(len(a)) - np.repeat(last - lens + 1, lens)
    rep = np.repeat(np.arange(len(a)), k)
    off = np.cumsum(k) - k
    f = (np.arange(int(k.sum())) - off[rep]) / k[rep]
    per_path = np.bincount(np.repeat(np.arange(len(paths)), lens), weights=k).astype(int)
    starts = np.cumsum(per_path) - per_path
    return a[rep] + f[:, None] * d[rep], sample[rep] + f, starts


class ReachPlanner:
    """The forward model, collision check and via-point choice of one CDS (module docstring).

    ``arm_ref``: the model's typical start arm state (every segment's start); ``hands``: the
    hand's footprints; ``cfg``: the planning parameters (``d_safety`` set).
    """

    def __init__(
        self, cds: CDS, arm_ref: ArrayLike, hands: HandExtents, cfg: PlanningConfig
    ) -> None:
        self.cds = cds
        self.arm_ref = np.asarray(arm_ref, dtype=float)
        self.hands = hands
        self.cfg = cfg
        if cfg.forward_model == "lookup":
            self.lookup = lookup_for(
                cds,
                self.arm_ref,
                dt=cfg.dt,
                horizon_s=cfg.horizon_s,
                eye_grid_px=cfg.eye_grid_px,
                eye_grid_n=cfg.eye_grid_n,
            )
        elif cfg.forward_model in ("euler", "multirate"):
            self.lookup = None
        else:
            raise ValueError(
                f"forward_model {cfg.forward_model!r}; known: lookup, euler, multirate"
            )
        self._both = hands.transition
        for fp in (hands.reach, hands.obstacle, hands.transition):
            prepare(fp)  # the footprints' distance tables, outside the plans' compute
        self._clear_cache: dict[tuple, float] = {}
        self._n_transition = max(1, round(cfg.transition_s / cfg.dt))

    # -- forward model --------------------------------------------------------------------------
    def model_paths(
        self, xi_e: ArrayLike, xi_a: ArrayLike | None, phase: ArrayLike | None = None
    ) -> list[NDArray[np.float64]]:
        """Predicted model arm paths from eye states (B, 2) and arm states (B, 3) (None: the
        segment start ``arm_ref``), the gated eye from start phases ``phase`` (B,) or one
        (None: the gate open)."""
        e = np.atleast_2d(np.asarray(xi_e, dtype=float))
        cfg = self.cfg
        if self.lookup is not None:
            if xi_a is None:
                return self.lookup.segment_paths(e, phase)
            return self.lookup.rollout(e, np.atleast_2d(np.asarray(xi_a, dtype=float)), phase)
        a = np.repeat(self.arm_ref[None], len(e), 0) if xi_a is None else np.atleast_2d(xi_a)
        how = cfg.forward_model  # "euler" or "multirate" (the lookup is above)
        ph = [None] * len(e) if phase is None else np.broadcast_to(phase, (len(e),)).tolist()
        return [
            predict_arm_path(self.cds, ei, ai, cfg.dt, cfg.horizon_s, integrator=how, phase=p)[0]
            for ei, ai, p in zip(e, a, ph, strict=True)
        ]

    def phase_after(self, phase: float | None, seconds: ArrayLike) -> NDArray | None:
        """The gated eye's phase (B,) ``seconds`` (B,) after it was ``phase`` (closed form;
        None stays None: the gate open)."""
        if phase is None or not self.cds.gated:
            return None
        return phase_at(np.asarray(seconds, dtype=float), float(self.cds.eye_.rate_), phase)

    def segment_paths(
        self,
        starts: NDArray[np.float64],
        ends: NDArray[np.float64],
        xi_e: NDArray[np.float64],
        phase: ArrayLike | None = None,
    ) -> list[NDArray[np.float64]]:
        """Predicted palm paths (world) of reach segments ``starts`` (B, 3) -> ``ends`` (B, 3)
        with start eye states ``xi_e`` (B, 2) and the gated eye's start phases ``phase`` (B,)
        or one (None: the gate open), each in its own reach frame."""
        model = self.model_paths(xi_e, None, phase)
        rots, scales = segment_frames(starts, ends, self.arm_ref)
        return [g + (m @ r.T) * sc for m, g, r, sc in zip(model, ends, rots, scales, strict=True)]

    # -- checks ---------------------------------------------------------------------------------
    def _clearance(
        self, points: NDArray[np.float64], fp: Footprint, cyl: Cylinder
    ) -> NDArray[np.float64]:
        return cylinder_clearance(
            points, fp, cyl.c, cyl.radius, cyl.height / 2.0, self.cfg.margin_z
        )

    def _forearm(self, points: NDArray[np.float64], cyl: Cylinder) -> NDArray[np.bool_]:
        cfg = self.cfg
        return forearm_slice_hits(
            points, cyl, cfg.coronal_x, cfg.margin, cfg.margin_z, cfg.forearm_drop
        )

    def check_free(self, path: NDArray[np.float64], cyl: Cylinder) -> Collision | None:
        """The predicted collision of the free reach ``path`` (n, 3) with ``cyl``, or None."""
        cfg = self.cfg
        pts, _, _ = _densify_many([path], 0.004)
        clr = self._clearance(pts, self.hands.reach, cyl)
        certain = clr < cfg.hand_clearance
        likely = self._forearm(pts, cyl)
        if not certain.any() and not likely.any():
            return None
        kind = "certain" if certain.any() else "likely"
        hits = certain if kind == "certain" else likely
        d = np.hypot(pts[:, 0] - cyl.c[0], pts[:, 1] - cyl.c[1])
        i = int(np.argmin(d))
        v = np.array([1.0, 0.0]) if kind == "likely" else pts[i, :2] - cyl.c[:2]
        if np.hypot(*v) < 1e-3:
            v = np.array([-1.0, 0.0])
        v = v / np.hypot(*v)
        allowed = _allowed(cfg.directions)
        horizontal = [s for s in allowed if s in DIRECTIONS]
        side = max(horizontal, key=lambda s: (float(DIRECTIONS[s] @ v), -allowed.index(s)))
        return Collision(cyl.name, kind, side, float(clr.min()), int(np.argmax(hits)))

    def candidates(
        self, cyl: Cylinder, side: str, w: NDArray[np.float64], height: float, fp: Footprint
    ) -> NDArray[np.float64]:
        """Via-point candidates (C, 3) on ``side`` of ``cyl`` for the hand ``fp`` passing it
        (module docstring, step 2); ``w``: horizontal unit vector along the reach past the
        obstacle."""
        cfg = self.cfg
        out = []
        if side == "superior":  # over the top: the hand's lowest point clear of it
            z0 = cyl.c[2] + cyl.height / 2.0 + cfg.margin_z - fp.z_lo + cfg.hand_clearance
            for s in cfg.via_shifts:
                xy = cyl.c[:2] + s * w
                out += [[xy[0], xy[1], z0 + k * cfg.via_step] for k in range(cfg.via_steps)]
            return np.asarray(out)
        u = DIRECTIONS[side]
        for s in cfg.via_shifts:
            d0 = self._first_clear(fp, u, s * w, cyl.radius)
            for k in range(cfg.via_steps):
                d = d0 + k * cfg.via_step
                xy = cyl.c[:2] + d * u + s * w
                out.append([xy[0], xy[1], height])
        return np.asarray(out)

    def _first_clear(
        self, fp: Footprint, u: NDArray[np.float64], shift: NDArray[np.float64], radius: float
    ) -> float:
        """The first distance (m, 2 mm steps, at least ``d_safety``) along ``u`` from an axis
        at which the hand ``fp``, palm there plus ``shift``, clears a cylinder of ``radius`` by
        ``hand_clearance`` (cached: it depends on the geometry alone)."""
        key = (id(fp), tuple(np.round(u, 9)), tuple(np.round(shift, 9)), radius)
        hit = self._clear_cache.get(key)
        if hit is not None:
            return hit
        cfg = self.cfg
        ds = np.arange(cfg.d_safety, cfg.d_safety + 0.4, 0.002)
        offs = ds[:, None] * u + shift  # palm - axis
        clear = polygon_distance(-offs, fp.vertices) >= radius + cfg.hand_clearance
        ok = np.flatnonzero(clear)
        d0 = float(ds[ok[0]]) if len(ok) else float(ds[-1])
        self._clear_cache[key] = d0
        return d0

    def evaluate(
        self, scene: Scene, cyl: Cylinder, vias: NDArray[np.float64], flexed: bool
    ) -> tuple[NDArray[np.float64], list, list, list]:
        """Predicted clearance (C,) of each via-point candidate's two segments (the smaller
        of both; less than ``hand_clearance`` by :data:`FOREARM_PENALTY` where the forearm
        check fails, by 1 m where the hand cannot open in time: when no candidate passes, the
        plan is the one of largest clearance among those that fail least), the segments and
        the release points. ``flexed``: the hand takes the obstacle configuration in segment 1
        (else it keeps the reach pre-shape throughout, and needs no release)."""
        cfg = self.cfg
        n = len(vias)
        e1 = np.repeat(scene.xi_e[cyl.name][None], n, 0)
        e2 = np.repeat(scene.xi_e[f"target@{cyl.name}"][None], n, 0)
        seg1 = self.segment_paths(np.repeat(scene.palm[None], n, 0), vias, e1, scene.phase)
        # segment 2 starts when the palm is within via_tol of the via-point: the eye's phase
        # then is the one at the first such sample of the predicted segment 1
        phase2 = None
        if scene.phase is not None:
            near = [
                np.linalg.norm(s - v, axis=1) <= cfg.via_tol
                for s, v in zip(seg1, vias, strict=True)
            ]
            t1 = [cfg.dt * (int(np.argmax(k)) if k.any() else len(k) - 1) for k in near]
            phase2 = self.phase_after(scene.phase, t1)
        seg2 = self.segment_paths(vias, np.repeat(scene.goal[None], n, 0), e2, phase2)
        p1, i1, s1 = _densify_many(seg1, 0.004)
        p2, i2, s2 = _densify_many(seg2, 0.004)
        bounds1, bounds2 = np.append(s1, len(p1)), np.append(s2, len(p2))
        f1 = np.logical_or.reduceat(self._forearm(p1, cyl), s1)
        f2 = np.logical_or.reduceat(self._forearm(p2, cyl), s2)
        tgt = scene.target
        if not flexed:
            fp = self.hands.reach
            c1 = np.minimum.reduceat(self._clearance(p1, fp, cyl), s1)
            c2 = np.minimum.reduceat(self._clearance(p2, fp, cyl), s2)
            score = np.minimum(c1, c2)
            if tgt is not None:  # nor sweep the hand into the target before the approach
                t1 = np.minimum.reduceat(self._clearance(p1, fp, tgt), s1)
                far = np.hypot(*(p2[:, :2] - scene.goal[None, :2]).T) > cfg.target_approach
                t2 = np.where(far, self._clearance(p2, fp, tgt), math.inf)
                t12 = np.minimum(t1, np.minimum.reduceat(t2, s2))
                shifted = t12 - cfg.target_clearance + cfg.hand_clearance - 1e-6
                score = np.where(t12 < cfg.target_clearance, np.minimum(score, shifted), score)
            score = np.where(
                f1 | f2, np.minimum(score, cfg.hand_clearance) - FOREARM_PENALTY, score
            )
            return score, seg1, seg2, [None] * n
        # segment 1: the sweep of the flexing fingers first, then the flexed hand
        c1 = np.where(
            i1 < self._n_transition,
            self._clearance(p1, self._both, cyl),
            self._clearance(p1, self.hands.obstacle, cyl),
        )
        c1 = np.minimum.reduceat(c1, s1)
        c2_obst = self._clearance(p2, self.hands.obstacle, cyl)
        c2_both = self._clearance(p2, self._both, cyl)
        if tgt is not None:  # the flexed and the opening hand against the target
            t1 = np.minimum.reduceat(
                np.where(
                    i1 < self._n_transition,
                    self._clearance(p1, self._both, tgt),
                    self._clearance(p1, self.hands.obstacle, tgt),
                ),
                s1,
            )
            t2_obst = self._clearance(p2, self.hands.obstacle, tgt)
            t2_both = self._clearance(p2, self._both, tgt)
        score = np.empty(n)
        releases = []
        for k in range(n):
            a2, b2 = bounds2[k], bounds2[k + 1]
            # the release: the first point from which the opening hand stays clear to the end,
            # at least transition_s before the end of the segment
            suffix = np.minimum.accumulate(c2_both[a2:b2][::-1])[::-1]
            late = i2[a2:b2] <= len(seg2[k]) - 1 - self._n_transition
            ok = np.flatnonzero((suffix >= cfg.hand_clearance) & late)
            r = int(ok[0]) if len(ok) else int(np.argmax(suffix))
            clr2 = min(float(c2_obst[a2 : a2 + r + 1].min()), float(suffix[r]))
            if not len(ok):
                clr2 = min(clr2, cfg.hand_clearance - 1.0)  # cannot open in time
            if tgt is not None:
                # the fingers open within transition_s of the release: until then the hand is
                # flexed or opening, and keeps target_clearance from the target
                idx = i2[a2:b2]
                opening = (idx >= idx[r]) & (idx < idx[r] + self._n_transition)
                t_flex = min(
                    float(t2_obst[a2 : a2 + r + 1].min()),
                    float(t2_both[a2:b2][opening].min()) if opening.any() else math.inf,
                    float(t1[k]),
                )
                if t_flex < cfg.target_clearance:  # shifted so that it fails like the obstacle
                    clr2 = min(clr2, t_flex - cfg.target_clearance + cfg.hand_clearance - 1e-6)
            score[k] = min(float(c1[k]), clr2)
            releases.append(p2[a2 + r].copy())
        score = np.where(f1 | f2, np.minimum(score, cfg.hand_clearance) - FOREARM_PENALTY, score)
        del bounds1
        return score, seg1, seg2, releases

    # -- plan -----------------------------------------------------------------------------------
    def _parts(self, sides: list[str]) -> list[tuple[str, bool, tuple[int, int]]]:
        """The parts of a re-plan in mid-reach, in the order they are tried: (side, flexed,
        grid offset) for each side, each hand shape, each of the ``replan_stride``**2 offsets
        of the strided grid (the first, then the middle one, then the rest)."""
        st = max(1, self.cfg.replan_stride)
        grid = [(0, 0), (st // 2, st // 2)] + [(i, j) for i in range(st) for j in range(st)]
        offsets = list(dict.fromkeys(grid))
        return [(s, f, o) for s in sides for f in (False, True) for o in offsets]

    def replan_parts(self) -> int:
        """How many parts a re-plan in mid-reach is cut into (``plan(..., part=k)``)."""
        return len(self._parts(_allowed(self.cfg.directions)))

    def plan(
        self,
        scene: Scene,
        reach: tuple[StateMap, NDArray[np.float64]] | None,
        part: int = 0,
        like: Plan | None = None,
    ) -> Plan:
        """Plan the reach from ``scene``. ``reach``: the current reach frame and model arm
        state when the free reach continues (a re-plan in mid-reach); None when it starts a new
        segment from the palm. ``part`` (a re-plan in mid-reach only, ``0 <= part <
        replan_parts()``): which part of the candidates it tries; 0, the side of the predicted
        collision with the pre-shape on the grid's first offset, then the other offsets, the
        flexed hand, the other sides. ``like``: the plan of the re-plan a part refines (its free
        reach and collision are reused, not predicted again)."""
        cfg = self.cfg
        goal = np.asarray(scene.goal, dtype=float)
        objects = {k: np.asarray(v, dtype=float).copy() for k, v in scene.objects.items()}
        if like is not None and like.context is not None:
            # a refinement: the free reach and the collision of the re-plan it refines (the
            # objects have not moved since), only the candidates are evaluated anew
            path = like.path
            cyl, col, height = like.context
        else:
            if reach is None:
                path = self.segment_paths(
                    scene.palm[None], goal[None], scene.xi_e["target"][None], scene.phase
                )[0]
            else:
                smap, xi_a = reach
                model = self.model_paths(scene.xi_e["target"][None], xi_a[None], scene.phase)[0]
                path = goal + (model @ smap.r.T) * smap.arm_scale
            if not cfg.enabled:
                return Plan(None, None, path, objects)
            found = [(c, self.check_free(path, c)) for c in scene.obstacles]
            found = [(c, col) for c, col in found if col is not None]
            if not found:
                return Plan(None, None, path, objects)
            cyl, col = min(found, key=lambda f: f[1].first_hit)
            d = np.hypot(path[:, 0] - cyl.c[0], path[:, 1] - cyl.c[1])
            height = float(path[int(np.argmin(d)), 2])
        w = goal[:2] - scene.palm[:2]
        w = w / max(float(np.hypot(*w)), 1e-9)
        allowed = _allowed(cfg.directions)
        sides = [col.side] + [s for s in allowed if s != col.side]
        # a re-plan in mid-reach must fit one control period: the side of the predicted
        # collision only, the hand in its pre-shape, every replan_stride-th shift and distance
        replan = reach is not None and cfg.replan_stride > 1
        st = cfg.replan_stride
        parts = self._parts(sides)
        if replan:
            if not 0 <= part < len(parts):
                raise ValueError(f"part {part}: a re-plan has {len(parts)} parts")
            sides = [parts[part][0]]
        best = None
        n_cand = 0
        for side in sides:
            u = DIRECTIONS.get(side, np.zeros(2))
            ws = w - (w @ u) * u  # along the reach, across the side direction
            ws = ws / max(float(np.hypot(*ws)), 1e-9)
            # the pre-shape first: the flexed hand must open again between the obstacle and
            # the target, which few layouts leave room for
            for flexed in (parts[part][1],) if replan else (False, True):
                fp = self.hands.obstacle if flexed else self.hands.reach
                vias = self.candidates(cyl, side, ws, height, fp)
                if replan:
                    i0, j0 = parts[part][2]
                    vias = vias.reshape(-1, cfg.via_steps, 3)[i0::st, j0::st].reshape(-1, 3)
                score, seg1, seg2, rel = self.evaluate(scene, cyl, vias, flexed)
                n_cand += len(vias)
                ok = np.flatnonzero(score >= cfg.hand_clearance)
                k = int(ok[0]) if len(ok) else int(np.argmax(score))
                cand = (float(score[k]), side, vias[k], seg1[k], seg2[k], rel[k], flexed)
                if best is None or cand[0] > best[0]:
                    best = cand
                if len(ok):
                    break
            if best[0] >= cfg.hand_clearance:
                break
        clr, side, via, s1, s2, release, flexed = best
        found_col = col
        col = Collision(col.name, col.kind, side, col.clearance, col.first_hit)
        return Plan(
            via, col, path, objects, cyl, (s1, s2), release, clr, clr >= cfg.hand_clearance,
            n_cand, flexed, (cyl, found_col, height),
        )  # fmt: skip
