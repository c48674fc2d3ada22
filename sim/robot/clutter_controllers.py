r"""The approach of each method of the grasping-in-clutter experiment (Kroemer et al., 3.1).

Every method turns a scene's grasp (palm-centre goal ``g``, approach direction ``n``; the palm
orientation is the side grasp of :meth:`sim.robot.world.World.grasp_rotation` throughout), the
palm's start and, where it uses them, the scene's descriptors into an :class:`ApproachPlan`: palm
references and the 9 hand motor closures on the control grid, from the start to the grasp
point. The trial runner (:mod:`sim.robot.clutter_trials`) executes it on the same robot, with the
same controller period, then closes, lifts and holds in the same way for every method.

* ``via_points``: straight lines from the start through a pre-grasp ``pregrasp_m`` behind the
  grasp point (along ``-n``) to it, timed by one minimum-jerk profile over the path length;
  fingers fully extended, no preshaping.
* ``dmp``: standard DMPs learned from the same human demonstrations
  (:class:`~models.dmp.GraspPrimitives` without task frame, amplitude ``a = g - y0``): the
  transport from the start to ``g`` in the robot's fixed axes, the homogeneous finger DMPs from
  the open hand to the demonstrated final opening, open loop.
* ``ecvd_dmp``: the proposed method. Transport DMPs in the supervisor's task frame of start,
  goal and approach direction with the supervisory amplitude (section 2.3), shaped by the hand
  detractor of the scene's descriptors (section 2.2, strength ``s(x)`` highest over the first
  70 %); finger DMPs from the open hand to the contact-plane goal of each finger (section 2.1,
  :func:`finger_goals`), shaped by the finger detractor of the target's descriptors (strength
  highest over the last 30 %) evaluated at the planned hand pose of the same phase.

The ablations switch parts of ``ecvd_dmp`` off (:class:`EcvdParts`): the fields without the
supervisor (the standard DMPs' frame and amplitude with both detractors and the finger goal), the
supervisor without the fields, and either with other descriptors (the oracle's).

Frames and units: world frame of :mod:`sim.robot.world` (m, s, rad); finger openings are
``1 - closure`` of the finger motors (:mod:`sim.robot.hand_kinematics`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from artifacts.checks import check
from models.dmp import GraspPrimitives, TaskFrames
from models.ecvd import ECVDs, FingerDetractor, HandDetractor, StrengthProfile, contact_plane
from sim.robot.clutter_scene import TABLE_LABEL, TARGET_LABEL, GraspSpec
from sim.robot.hand_kinematics import HandKinematics
from sim.robot.world import World

Method = Literal[
    "via_points",
    "dmp",
    "ecvd_dmp",
    "ecvd_dmp_no_supervisor",
    "ecvd_dmp_no_fields",
    "ecvd_dmp_oracle",
]
METHODS: tuple[str, ...] = ("via_points", "dmp", "ecvd_dmp")
ABLATIONS: tuple[str, ...] = ("ecvd_dmp_no_supervisor", "ecvd_dmp_no_fields", "ecvd_dmp_oracle")


@dataclass(frozen=True)
class EcvdParts:
    """Which parts of the proposed method are on (the ablations switch them off)."""

    supervisor: bool
    fields: bool
    oracle: bool


PARTS: dict[str, EcvdParts] = {
    "ecvd_dmp": EcvdParts(supervisor=True, fields=True, oracle=False),
    "ecvd_dmp_no_supervisor": EcvdParts(supervisor=False, fields=True, oracle=False),
    "ecvd_dmp_no_fields": EcvdParts(supervisor=True, fields=False, oracle=False),
    "ecvd_dmp_oracle": EcvdParts(supervisor=True, fields=True, oracle=True),
}


@dataclass(frozen=True)
class StrengthWindow:
    """Strength ``s(x)`` of a detractor (section 3.1): ``peak`` while ``t / tau`` lies in
    ``[start, end]`` and ~0 elsewhere, on ``n_basis`` basis functions crossing at ``overlap``."""

    start: float
    end: float
    peak: float
    n_basis: int
    overlap: float

    def __post_init__(self) -> None:
        ok = 0.0 <= self.start < self.end <= 1.0
        check(ok, "start, end", "need 0 <= start < end <= 1", (self.start, self.end))
        check(self.peak >= 0.0, "peak", "must be >= 0", self.peak)

    def profile(self, alpha_x: float) -> StrengthProfile:
        return StrengthProfile.window(
            self.start,
            self.end,
            self.peak,
            n_basis=self.n_basis,
            alpha_x=alpha_x,
            overlap=self.overlap,
        )


@dataclass(frozen=True)
class HandFieldConfig:
    """Hand detractor (section 2.2): scale ``rho`` (m^2), length ``sigma_d`` (m), the
    Nadaraya-Watson length scale ``length`` (m; ``h = 1 / length^2`` on every axis), which force
    component acts (``Y``: the in-plane ``Y_p`` of the task frame as in the paper, ``all``: the
    full radial force), the strength window, whether the target's and the stand's
    descriptors repel the hand too (the table's never do), and ``segment_half_length`` (m):
    half the length of the edge one descriptor stands for, so that its push is from that
    segment and not from its edge line extended through the scene (``None``: the line, as
    printed in the paper; :func:`models.ecvd.edge_offsets`)."""

    rho: float
    sigma_d: float
    length: float
    component: Literal["Y", "all"]
    strength: StrengthWindow
    include_target: bool
    segment_half_length: float | None

    def __post_init__(self) -> None:
        half = self.segment_half_length
        check(half is None or half >= 0.0, "segment_half_length", "must be >= 0", half)


@dataclass(frozen=True)
class FingerFieldConfig:
    """Finger detractor (section 2.2): scale ``rho``, sigmoid length ``sigma_c`` (m; the force
    falls off with the fingertip's distance to an edge over ``sigma_c^2``), Nadaraya-Watson
    length scales ``h_lengths`` (m, per finger-frame axis; the paper's ``h = 2 [w l]``), and
    the strength window (the last 30 %)."""

    rho: float
    sigma_c: float
    h_lengths: tuple[float, float, float]
    strength: StrengthWindow


@dataclass(frozen=True)
class FingerGoalConfig:
    """Contact-plane finger goal (section 2.1): length scales ``sigma`` (m) of the descriptor
    weights in each finger's frame, the smallest in-plane share ``min_in_plane`` of an edge
    direction for it to inform the plane's gradient (edges along the flexion axis have none), a
    ``margin`` (closure) the goal stays short of the contact, and the bounds of the goal's
    closure."""

    sigma: tuple[float, float, float]
    min_in_plane: float
    margin: float
    min_closure: float
    max_closure: float


@dataclass(frozen=True)
class ApproachConfig:
    """The approach of every method (m, s, closures in [0, 1]).

    ``duration_s``: the movement time ``tau`` of the DMPs and the via-point path; ``run_s``:
    how long the DMPs are integrated (they converge after ``tau``); ``orient_s``: the palm
    turns from its start orientation to the grasp's over this time (minimum jerk, the same for
    every method); ``n_substeps``: RK4 steps per control step; ``pregrasp_m``: the via-point
    method's pre-grasp distance; ``hand_open``: the closures of the approach (thumb
    unopposed), whose finger motors the finger DMPs replace.
    """

    duration_s: float
    run_s: float
    orient_s: float
    n_substeps: int
    pregrasp_m: float
    hand_open: tuple[float, ...]
    hand_field: HandFieldConfig
    finger_field: FingerFieldConfig
    finger_goal: FingerGoalConfig

    def __post_init__(self) -> None:
        check(self.run_s >= self.duration_s, "run_s", "must be >= duration_s", self.run_s)
        check(len(self.hand_open) == 9, "hand_open", "must be 9 closures", self.hand_open)


@dataclass(frozen=True)
class ApproachPlan:
    """Control-grid references: ``t`` (n,) s, ``palm`` (n, 3) m, ``rotation`` (n, 3, 3) the
    palm's ``r_hand`` axes, ``q9`` (n, 9) closures; the finger ``opening`` (n, n_fingers) and
    ``goal_opening`` (n_fingers,) where fingers are planned; ``info`` holds method-specific
    figures (e.g. the finger goals, the task frame)."""

    t: NDArray[np.float64]
    palm: NDArray[np.float64]
    rotation: NDArray[np.float64]
    q9: NDArray[np.float64]
    opening: NDArray[np.float64] | None
    goal_opening: NDArray[np.float64] | None
    info: dict


def orientation_schedule(
    t: NDArray, start: NDArray, grasp: GraspSpec, orient_s: float
) -> NDArray[np.float64]:
    """Palm axes (n, 3, 3) turning from ``start`` (3, 3) to the side grasp of ``grasp`` along
    the shortest rotation, by a minimum-jerk law over ``orient_s`` (then held)."""
    from scipy.spatial.transform import Rotation, Slerp

    goal = World.grasp_rotation(grasp.approach_yaw)
    key = Rotation.from_matrix(np.stack([start, goal]))
    u = min_jerk(np.asarray(t, dtype=float) / max(orient_s, 1e-9))
    return Slerp([0.0, 1.0], key)(u).as_matrix()


# ---------------------------------------------------------------------------- via points
def min_jerk(u: NDArray) -> NDArray[np.float64]:
    """Minimum-jerk time law ``10 u^3 - 15 u^4 + 6 u^5`` on [0, 1]."""
    u = np.clip(np.asarray(u, dtype=float), 0.0, 1.0)
    return u**3 * (10.0 - 15.0 * u + 6.0 * u**2)


def polyline(points: NDArray, s: NDArray) -> NDArray[np.float64]:
    """Points (len(s), 3) at arc-length fractions ``s`` in [0, 1] along a polyline (k, 3)."""
    p = np.asarray(points, dtype=float)
    seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    if arc[-1] <= 0.0:
        return np.repeat(p[:1], len(s), axis=0)
    d = np.clip(s, 0.0, 1.0) * arc[-1]
    return np.stack([np.interp(d, arc, p[:, k]) for k in range(3)], axis=1)


def via_point_plan(
    t: NDArray, start: NDArray, rotation: NDArray, grasp: GraspSpec, cfg: ApproachConfig
) -> ApproachPlan:
    """Straight lines start -> pre-grasp -> grasp point, one minimum-jerk law over the path,
    fingers fully extended (``hand_open``); ``rotation`` the palm axes on the grid."""
    g = np.asarray(grasp.point, dtype=float)
    pre = g - cfg.pregrasp_m * grasp.approach
    palm = polyline(np.stack([start, pre, g]), min_jerk(t / cfg.duration_s))
    q9 = np.tile(np.asarray(cfg.hand_open, dtype=float), (len(t), 1))
    info = {"via_points": np.stack([start, pre, g])}
    return ApproachPlan(t, palm, rotation, q9, None, None, info)


# ------------------------------------------------------------------------ finger goal
def finger_frames(kin: HandKinematics) -> NDArray[np.float64]:
    """Axes (n_fingers, 3, 3; rows x_f, y_f, z_f) of each finger's frame in the palm frame:
    ``x_f`` along the straight finger, ``y_f`` the palm normal (towards the object; the
    fingertip moves along it as the finger flexes), ``z_f = x_f x y_f``."""
    y = np.array([0.0, -1.0, 0.0])  # palm normal: -y of r_hand
    out = np.empty((kin.n_fingers, 3, 3))
    for f in range(kin.n_fingers):
        x = kin.tips[0, f] - kin.bases[f]
        x = x - y * (x @ y)
        x /= np.linalg.norm(x)
        out[f] = np.stack([x, y, np.cross(x, y)])
    return out


def finger_goals(
    target: ECVDs,
    palm: NDArray,
    rotation: NDArray,
    kin: HandKinematics,
    cfg: FingerGoalConfig,
) -> tuple[NDArray[np.float64], dict]:
    """Goal openings (n_fingers,) from the contact plane of the target's descriptors (2.1).

    At the grasp pose (palm centre ``palm``, ``r_hand`` axes ``rotation``), the descriptors in
    each finger's frame (:func:`finger_frames`, origin at the finger base) give the plane's
    gradient ``phi`` and the fingertip's ``p_y`` (:func:`models.ecvd.contact_plane`, weights of
    length scales ``sigma``; only edges with an in-plane share ``>= min_in_plane`` inform it);
    the goal is the closure at which the fingertip's path (:class:`HandKinematics`) first reaches
    the contact line ``y = p_y + tan(phi) x``, less ``margin``, within the configured bounds.
    Without usable descriptors a finger keeps ``min_closure``.
    """
    frames = finger_frames(kin)
    in_palm = target.transformed(np.asarray(rotation).T, palm)
    closures = kin.closures
    goals = np.full(kin.n_fingers, cfg.min_closure)
    lines = []
    for f in range(kin.n_fingers):
        R = frames[f]
        v = (in_palm.positions - kin.bases[f]) @ R.T
        e = in_palm.directions @ R.T
        use = np.linalg.norm(e[:, :2], axis=1) >= cfg.min_in_plane
        if not np.any(use):
            lines.append((np.nan, np.nan))
            continue
        phi, p_y, _ = contact_plane(v[use], e[use], cfg.sigma)
        tip = (kin.tips[:, f] - kin.bases[f]) @ R.T  # (n_grid, 3) in the finger frame
        gap = tip[:, 1] - (p_y + np.tan(phi) * tip[:, 0])  # > 0: the tip is past the line
        lines.append((float(phi), float(p_y)))
        if gap[0] > 0.0:
            c = closures[0]
        elif np.any(gap > 0.0):
            k = int(np.argmax(gap > 0.0))
            c = closures[k - 1] + (closures[k] - closures[k - 1]) * (-gap[k - 1]) / (
                gap[k] - gap[k - 1]
            )
        else:
            c = closures[-1]
        goals[f] = np.clip(c - cfg.margin, cfg.min_closure, cfg.max_closure)
    return 1.0 - goals, {"finger_lines": np.array(lines), "finger_goal_closures": goals}


# ------------------------------------------------------------------------------- DMPs
def _hand_field(descriptors: ECVDs, cfg: HandFieldConfig, alpha_x: float) -> HandDetractor | None:
    keep = descriptors.labels != TABLE_LABEL
    if not cfg.include_target:
        keep &= descriptors.labels != TARGET_LABEL
    d = ECVDs(descriptors.positions[keep], descriptors.directions[keep], descriptors.labels[keep])
    if len(d) == 0:
        return None
    return HandDetractor(
        d,
        strength=cfg.strength.profile(alpha_x),
        rho=cfg.rho,
        sigma_d=cfg.sigma_d,
        h=np.full(3, 1.0 / cfg.length**2),
        axis=1 if cfg.component == "Y" else None,
        half_length=cfg.segment_half_length,
    )


class MovingHandFingerField:
    """Finger detractor of a hand that moves along a planned palm path (section 2.2).

    At phase ``x`` the palm pose (centre ``palm`` (n, 3), axes ``rotation`` (n, 3, 3) on the
    grid ``t``) is the plan's at ``t = -tau ln(x) / alpha_x`` (the shared canonical system,
    nearest grid point for the axes); the target's descriptors are expressed in the palm frame
    there and the :class:`~models.ecvd.FingerDetractor` acts on the fingertips of the finger
    DMP state (:meth:`HandKinematics.fingertips`). A coupling of
    :func:`models.dmp.dmp_integrate`.
    """

    def __init__(
        self,
        target: ECVDs,
        t: NDArray,
        palm: NDArray,
        rotation: NDArray,
        kin: HandKinematics,
        cfg: FingerFieldConfig,
        alpha_x: float,
        tau: float,
    ) -> None:
        self.target = target
        self.t, self.palm, self.rotation = t, palm, np.asarray(rotation)
        self.kin, self.cfg = kin, cfg
        self.alpha_x, self.tau = alpha_x, tau
        self.strength = cfg.strength.profile(alpha_x)
        self.h = 1.0 / np.asarray(cfg.h_lengths, dtype=float) ** 2

    def _pose_at(self, x: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        t = -self.tau * np.log(max(x, 1e-12)) / self.alpha_x
        p = np.array([np.interp(t, self.t, self.palm[:, k]) for k in range(3)])
        k = int(np.clip(np.searchsorted(self.t, t), 0, len(self.t) - 1))
        return p, self.rotation[k]

    def __call__(self, x: float, y: NDArray, yd: NDArray) -> NDArray[np.float64]:
        palm, rotation = self._pose_at(x)
        local = self.target.transformed(rotation.T, palm)
        field = FingerDetractor(
            local,
            self.kin.fingertips,
            strength=self.strength,
            rho=self.cfg.rho,
            sigma_c=self.cfg.sigma_c,
            h=self.h,
        )
        return field(x, y, yd)


def dmp_plan(
    t: NDArray,
    start: NDArray,
    rotation: NDArray,
    grasp: GraspSpec,
    model: GraspPrimitives,
    kin: HandKinematics,
    cfg: ApproachConfig,
) -> ApproachPlan:
    """Standard DMPs (no task frame, ``a = g - y0``, no fields): transport start -> grasp
    point, fingers from the open hand to the demonstration's final opening, open loop."""
    g = np.asarray(grasp.point, dtype=float)
    palm, _ = model.transport(t, start, g, tau=cfg.duration_s, n_substeps=cfg.n_substeps)
    start_open = 1.0 - _finger_closures(cfg.hand_open, kin)
    goal_open = np.asarray(model.fingers_.g_, dtype=float)
    opening = model.fingers(t, start_open, goal_open, tau=cfg.duration_s)[0]
    q9 = kin.motor_closures(opening, cfg.hand_open)
    return ApproachPlan(t, palm[0], rotation, q9, opening, goal_open, {})


def _finger_closures(q9: tuple[float, ...], kin: HandKinematics) -> NDArray[np.float64]:
    from sim.robot.hand_kinematics import FINGERS

    return np.array([np.mean([q9[m] for m in motors]) for motors, _ in FINGERS.values()])


def ecvd_dmp_plan(
    t: NDArray,
    start: NDArray,
    rotation: NDArray,
    grasp: GraspSpec,
    descriptors: ECVDs,
    models: dict[str, GraspPrimitives],
    kin: HandKinematics,
    cfg: ApproachConfig,
    parts: EcvdParts,
) -> ApproachPlan:
    """The proposed method, or an ablation of it (module docstring). ``models`` holds the
    ``ecvd`` (task frame, supervisory amplitude) and ``standard`` primitives; ``descriptors``
    are world-frame ECVDs with the target labelled :data:`TARGET_LABEL`."""
    g = np.asarray(grasp.point, dtype=float)
    grasp_rotation = World.grasp_rotation(grasp.approach_yaw)
    model = models["ecvd"] if parts.supervisor else models["standard"]
    alpha_x = model.alpha_x_
    field = _hand_field(descriptors, cfg.hand_field, alpha_x) if parts.fields else None
    if field is not None and not parts.supervisor and cfg.hand_field.component == "Y":
        # without the supervisor there is no task frame whose Y_p the paper's force keeps
        field = field.replace(axis=None)
    palm, frames = model.transport(
        t,
        start,
        g,
        grasp.approach,
        tau=cfg.duration_s,
        coupling=field,
        n_substeps=cfg.n_substeps,
    )
    palm = palm[0]
    target = descriptors.select(TARGET_LABEL)
    start_open = 1.0 - _finger_closures(cfg.hand_open, kin)
    if len(target):
        goal_open, info = finger_goals(target, g, grasp_rotation, kin, cfg.finger_goal)
    else:
        goal_open = 1.0 - np.full(kin.n_fingers, cfg.finger_goal.min_closure)
        info = {"finger_lines": np.full((kin.n_fingers, 2), np.nan)}
    coupling = None
    if parts.fields and len(target):
        coupling = MovingHandFingerField(
            target, t, palm, rotation, kin, cfg.finger_field, alpha_x, cfg.duration_s
        )
    # the finger DMPs of this method: the supervisory amplitude with the task frame, else
    # the standard one
    fingers_model = model
    opening = fingers_model.fingers(
        t, start_open, goal_open, tau=cfg.duration_s, coupling=coupling
    )[0]
    q9 = kin.motor_closures(opening, cfg.hand_open)
    info.update(
        {
            "frame": None if frames is None else frames.rotation[0],
            "hand_field": field,
            "n_descriptors": len(descriptors),
        }
    )
    return ApproachPlan(t, palm, rotation, q9, opening, goal_open, info)


def field_grid(
    field: HandDetractor,
    frame_rotation: NDArray | None,
    origin: NDArray,
    phase: float,
    extent: tuple[float, float, float, float],
    n: int,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Grid points (n*n, 3, world) of the task plane through ``origin`` (the horizontal plane
    without a frame) and the hand detractor's push ``-u`` there (world vectors) at ``phase``;
    ``extent`` = (x_lo, x_hi, y_lo, y_hi) in the plane's coordinates (m)."""
    R = np.eye(3) if frame_rotation is None else np.asarray(frame_rotation)
    o = np.asarray(origin, dtype=float)
    gx, gy = np.meshgrid(np.linspace(extent[0], extent[1], n), np.linspace(extent[2], extent[3], n))
    local = np.stack([gx.ravel(), gy.ravel(), np.zeros(gx.size)], axis=1)
    world = local @ R + o
    if frame_rotation is None:
        return world, field.force(world, phase)
    bound = field.bind(TaskFrames(R[None], o[None]))
    return world, bound.force(local, phase) @ R
