"""The CDS eye-arm-hand controller on the simulated iCub (Lukic et al., Algorithm 1, section V).

One :meth:`CDSController.step` per control step (``World.dt``, 60 Hz by default; physics 240 Hz):

* General: object positions from the eye camera (:mod:`sim.robot.perception`), the eye state
  ``xi_e`` from it too (retinal error of the current visual target), the palm from forward
  kinematics;
  ``xi_a = palm_ref - attractor`` (target grasp point or via-point), ``xi_h`` the hand state.
  Any object that moved since the plan was made triggers an instant re-plan at this step
  (:func:`sim.robot.planning.make_plan`), so the states are recomputed from the new positions.
* Gaze: the eye DS gives ``xi_e_dot``; the world's gaze controller realises it with the eye and
  neck joints. The eye DS is the learned gated one: its phase (0 at the motion onset) is carried
  from step to step, so the gaze first holds, then saccades, as the humans' does.
* Arm: ``xi_a`` follows the eye-arm coupling and the arm DS (``alpha_a``, ``beta_a`` of the
  model); the new Cartesian palm reference ``attractor + xi_a`` goes to the world's IK with the
  rest posture ``E[q | x]`` of the learned :class:`~models.rest_posture.RestPostureModel` as the
  null-space target (posture adaptation, section IV.B.3), and the obstacle as the camera
  estimates it (:meth:`~sim.robot.world.World.set_obstacle_estimate`): the IK's guard keeps
  the hand off it, and in the phases of ``arm_clearance`` its null space keeps the arm off it
  (:mod:`sim.robot.ik`; neither without obstacle handling).
* Hand: ``xi_h`` follows the arm-hand coupling and the hand DS; its norm relative to the model's
  start hand state is the hand opening ``o`` and the 9 motor closures are
  ``q9 = q9_attractor + o (q9_open - q9_attractor)`` (the attractor is the contact pre-grasp
  for the target, a flexed hand for the obstacle: hand adaptation).

Robot states and model states (:class:`~sim.robot.planning.StateMap`): the arm state is expressed
in a frame that maps the model's typical start arm state (from the eye-arm coupling) onto the
robot's start offset (smallest rotation, ``arm_frame = "reach"``; ``"table"``: the human table
axes) and scaled by start distance / model start distance, per reach segment (the robot's reach
is shorter than the adult's: the paper's amplitude tuning). The eye state is the camera's
retinal error times ``eye_gain``; it is integrated by the eye DS from the camera's value at each
(re)plan, and the gaze command is the DS rate plus ``gaze_feedback`` times the camera's residual
(the coupling then sees the DS's converging gaze, not the servo's few-pixel residual; the
feedback also holds the gaze while the torso moves the head). Every
control step is split into Euler sub-steps that keep the stiffest DS stable
(:func:`~sim.robot.planning.stable_substeps`).

Obstacle (section IV.B.3): segment 1 drives the arm to the via-point with the eye DS on the
obstacle (an intermediary target; the gaze itself glances at it and goes on to the target
once it has fixated it, :class:`ObstacleGlance`, while the arm stays coupled to the eye state
on the obstacle) and the hand at the obstacle configuration (fingers flexed,
so that the hand is short: the open iCub fingers reach 8 cm in front of the palm centre, more
than d_safety minus the obstacle radius); segment 2 drives it to the target; the hand keeps
the obstacle configuration until the palm is ``hand_release_distance`` past the obstacle.

After Algorithm 1 ends at the target ("until object grasped"), a fixed grasp phase moves the
palm the last few millimetres slowly, closes the fingers then the thumb, lifts by ``lift`` and
holds: the object is held by contacts only.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from models.cds import CDS
from models.rest_posture import RestPostureModel
from sim.robot.grasp_sequence import FingerClosing, Lift
from sim.robot.hand_extent import footprint_of
from sim.robot.perception import PerceptionConfig, Tracker
from sim.robot.planning import (
    Cylinder,
    PlanningConfig,
    StateMap,
    objects_moved,
    reach_rotation,
    stable_substeps,
    table_axes,
)
from sim.robot.via_planning import HandExtents, Plan, ReachPlanner, Scene
from sim.robot.world import World

__all__ = ["CDSController", "ControllerConfig", "model_references"]


@dataclass(frozen=True)
class HandPostures:
    """The hand attractors of the reach (closures in [0, 1] of the 9 motors): ``open`` the
    pre-shape the hand opens toward, ``contact`` the attractor near the target, ``obstacle``
    the flexed configuration while an obstacle is near; the opening is capped at
    ``max_opening`` (units of the model's hand state at its typical start), and at
    ``obstacle_max_opening`` while the obstacle configuration is the attractor (segment 1 until
    the palm has cleared the obstacle): 0 holds the fingers flexed away from it."""

    open: tuple[float, ...]
    contact: tuple[float, ...]
    obstacle: tuple[float, ...]
    max_opening: float
    obstacle_max_opening: float


@dataclass(frozen=True)
class FinalApproach:
    """The grasp phase's last millimetres: the palm goes them at ``speed`` (m/s); the fingers
    close once it is within ``tol`` (m) and slower than ``still_speed`` (m/s), or after ``s``
    (s)."""

    tol: float
    s: float
    speed: float
    still_speed: float


@dataclass(frozen=True)
class RestMapping:
    """The rest-posture model's human joints (trunk pitch, trunk yaw, shoulder abduction,
    shoulder flexion) -> iCub (torso_pitch, torso_yaw, r_shoulder_roll, r_shoulder_pitch):
    ``q_robot = offset + sign * q_human`` (rad), the IK's null-space posture when ``use``."""

    use: bool
    sign: tuple[float, float, float, float]
    offset: tuple[float, float, float, float]


@dataclass(frozen=True)
class ObstacleGlance:
    """The gaze's visit to the obstacle in segment 1 (the paper's intermediary target): once the
    camera has held the obstacle within ``fixation_px`` (model px) for ``dwell_s`` (s), the
    gaze goes on to the target while the arm finishes segment 1, as the humans' gaze does
    (it enters the target before the hand passes the obstacle). ``dwell_s`` None: the gaze
    holds the obstacle until segment 2."""

    dwell_s: float | None
    fixation_px: float

    def __post_init__(self) -> None:
        if self.dwell_s is not None and not self.dwell_s >= 0.0:
            raise ValueError(f"obstacle_glance.dwell_s: must be >= 0 or None, got {self.dwell_s}")
        if not self.fixation_px > 0.0:
            raise ValueError(f"obstacle_glance.fixation_px: must be > 0, got {self.fixation_px}")


@dataclass(frozen=True)
class ControllerConfig:
    """Controller parameters (m, s, px, closures in [0, 1], rad).

    ``eye_gain``: robot px -> model px (sign: target-minus-centre -> gaze-minus-target).
    Algorithm 1 ends with the palm within ``grasp_tol`` of the grasp point, or ``settle_s``
    after the arm DS converged; then the final approach, the closing and the lift.
    """

    arm_frame: str
    eye_gain: float
    #: robot m per model m; None: per trial, start distance / the model's typical start distance
    arm_scale: float | None
    hand: HandPostures
    grasp_tol: float
    settle_s: float
    approach: FinalApproach
    closing: FingerClosing
    lift: Lift
    rest_posture: RestMapping
    gaze_at_obstacle: bool
    obstacle_glance: ObstacleGlance
    #: feedback gain (1/s) of the gaze on the camera's error to the eye DS state
    gaze_feedback: float
    planning: PlanningConfig
    #: the eye camera's frame rate and detection delay (object positions come from it)
    perception: PerceptionConfig
    #: when the IK keeps the arm off the perceived obstacle (``ik.avoid_clearance``, in the
    #: palm's null space): "off", "grasp" (approach, close, lift, hold) or "always"; the hand
    #: is kept ``ik.guard_clearance`` from it always (both only with obstacle handling on,
    #: ``planning.enabled``)
    arm_clearance: str = "off"

    def __post_init__(self) -> None:
        if self.arm_clearance not in ("off", "grasp", "always"):
            raise ValueError(
                f"arm_clearance must be 'off', 'grasp' or 'always', not {self.arm_clearance!r}"
            )


#: m: a refinement's plan replaces an unclear re-plan's when its predicted clearance is this
#: much larger (or it keeps hand_clearance): less would switch via-points for noise
REFINE_GAIN_M = 0.002


def model_references(cds: CDS) -> tuple[NDArray[np.float64], float]:
    """The model's typical start arm state (3,) (the eye-arm coupling at the largest gaze error
    of its components, anchored) and the norm of the hand state there (the opening unit)."""
    means = cds.coupling_ea_.means_
    psi = float(np.max(means[:, 0]))
    arm = cds.desired_arm(np.array([psi, 0.0]))
    hand = cds.desired_hand(arm)
    return arm, max(float(np.linalg.norm(hand)), 1e-9)


def hand_extents(world: World, cfg: ControllerConfig, n_between: int = 6) -> HandExtents:
    """The planner's footprints of the hand (:class:`~sim.robot.via_planning.HandExtents`):
    the reach pre-shape with the open hand, the obstacle configuration, and every closure on
    the way between the open hand and the obstacle configuration (``n_between`` steps)."""
    op, contact = np.asarray(cfg.hand.open, float), np.asarray(cfg.hand.contact, float)
    obst = np.asarray(cfg.hand.obstacle, float)
    reach = np.vstack([world.hand_points(op), world.hand_points(contact)])
    way = [world.hand_points(op + t * (obst - op)) for t in np.linspace(0.0, 1.0, n_between)]
    way += [world.hand_points(contact + t * (obst - contact)) for t in (0.25, 0.5, 0.75)]
    return HandExtents(
        footprint_of(reach), footprint_of(world.hand_points(obst)), footprint_of(np.vstack(way))
    )


def _norm(v: NDArray[np.float64]) -> float:
    return math.sqrt(float(v @ v))


class CDSController:
    """Algorithm 1 with obstacle handling on one :class:`World` (see module docstring).

    Call :meth:`start` after the world is reset and the objects placed, then :meth:`step` once
    per control step, followed by ``world.step()``; :attr:`phase` goes ``reach`` -> ``approach``
    (the last few mm to the grasp point) -> ``close`` -> ``lift`` -> ``hold``.
    """

    def __init__(
        self,
        world: World,
        cds: CDS,
        rest_model: RestPostureModel | None,
        config: ControllerConfig,
    ) -> None:
        self.world = world
        self.cds = cds
        self.rest_model = rest_model
        self.config = config
        self.arm_ref_, self.hand_unit_ = model_references(cds)
        self._open = np.asarray(self.config.hand.open, dtype=float)
        self._n_sub = stable_substeps(cds, world.dt)
        self._n_sub_eye = stable_substeps(cds, world.dt, ("eye",))
        c = self.config
        self.hands = hand_extents(world, c)
        self.planner = ReachPlanner(cds, self.arm_ref_, self.hands, c.planning)
        self.tracker = Tracker(world, c.perception)

    def _cds_step(self, state, dt: float, n_sub: int):
        """Algorithm 1 over one control step as ``n_sub`` Euler sub-steps."""
        for _ in range(n_sub):
            state = self.cds.step(state, dt / n_sub)
        return state

    # -- helpers --------------------------------------------------------------------------------
    def _objects(self) -> dict[str, NDArray[np.float64]]:
        """Object centres as the eye camera estimates them (:mod:`sim.robot.perception`)."""
        return self.tracker.objects()

    def _retinal(self, point: NDArray[np.float64]) -> NDArray[np.float64]:
        """Retinal error (px) of a world point through the camera's current pose."""
        return self.world.camera.retinal_error(point)

    def _obstacles(self, objects: dict[str, NDArray[np.float64]]) -> list[Cylinder]:
        oc = self.world.config.obstacle
        if "obstacle" not in objects:
            return []
        return [Cylinder(tuple(objects["obstacle"]), oc.radius, oc.height, "obstacle")]

    def _smap(self, palm: NDArray[np.float64], attractor: NDArray[np.float64]) -> StateMap:
        cfg = self.config
        if cfg.arm_frame == "table":
            rot = table_axes()
        elif cfg.arm_frame == "reach":
            rot = reach_rotation(table_axes() @ self.arm_ref_, palm - attractor) @ table_axes()
        else:
            raise ValueError(f"arm_frame must be 'reach' or 'table', got {cfg.arm_frame!r}")
        return StateMap(tuple(map(tuple, rot)), cfg.eye_gain, self.arm_scale_)

    def _rest(self, palm_ref: NDArray[np.float64], target: NDArray[np.float64]):
        rp = self.config.rest_posture
        if self.rest_model is None or not rp.use:
            return None
        x = table_axes().T @ (palm_ref - target)
        q = self.rest_model.predict(x)
        return np.asarray(rp.offset) + np.asarray(rp.sign) * q

    def _opening_of(self, q9: NDArray[np.float64], attr: NDArray[np.float64]) -> float:
        d = self._open - attr
        den = float(d @ d)
        return max(0.0, float((q9 - attr) @ d) / den) if den > 0 else 0.0

    # -- planning -------------------------------------------------------------------------------
    def _scene(self, objects: dict[str, NDArray[np.float64]]) -> Scene:
        """The planner's view: palm reference, grasp point, objects and model eye states."""
        w, smap_gain = self.world, self.config.eye_gain
        obstacles = self._obstacles(objects)
        xi_e = {"target": smap_gain * self._retinal(objects["target"])}
        glance = self.config.obstacle_glance.dwell_s is not None
        for cyl in obstacles:
            xi_e[cyl.name] = smap_gain * self._retinal(cyl.c)
            # segment 2 starts with the eye on the obstacle, or on the target after a glance
            xi_e[f"target@{cyl.name}"] = (
                np.zeros(2)
                if glance
                else smap_gain * w.camera.retinal_error_fixating(objects["target"], cyl.c)
            )
        tc = w.config.target
        target = Cylinder(tuple(objects["target"]), tc.radius, tc.height, "target")
        return Scene(
            self.p_ref.copy(), self.grasp_goal.copy(), objects, obstacles, xi_e, target,
            phase=self.eye_phase,
        )  # fmt: skip

    def _replan(self, objects: dict[str, NDArray[np.float64]], part: int | None = None) -> bool:
        """Plan from the current state (the first plan, or a re-plan in mid-reach). ``part``: a
        refinement, the ``part``-th part of a mid-reach re-plan's candidates
        (:meth:`~sim.robot.via_planning.ReachPlanner.plan`), adopted only when it keeps
        ``hand_clearance`` or :data:`REFINE_GAIN_M` more than the plan. Returns whether the
        plan was adopted."""
        w = self.world
        if "target" not in objects:
            raise RuntimeError("the eye camera has not detected the target (outside its field)")
        self.grasp_goal = w.grasp_point(centre=objects["target"])
        first = self.n_plans == 0
        t0 = time.process_time()
        scene = self._scene(objects)
        reach = None
        if not first:  # the reach goes on in a frame toward the new goal, at the same scale
            smap = self._smap(self.p_ref, self.grasp_goal)
            reach = (smap, smap.arm_to_model(self.p_ref - self.grasp_goal))
        if part is None:
            plan = self.planner.plan(scene, reach)
        else:  # the objects have not moved since the plan: its collision holds
            plan = self.planner.plan(scene, reach, part, like=self.plan)
        self.plan_ms.append(1e3 * (time.process_time() - t0))
        if part is not None:
            if plan.via is None:
                return False
            if plan.clearance < self.plan.clearance + REFINE_GAIN_M and not plan.clear:
                return False
        self.plan: Plan = plan
        self.n_plans += 1
        self.collisions.append(self.plan.collision)
        if self.plan.via is not None:
            self.plan_clearances.append(self.plan.clearance)
            self.plan_clears.append(self.plan.clear)
        # a new via-point starts a new two-segment reach (rescaled); a moved target keeps the
        # reach going with the same scale (the states are just recomputed)
        if self.plan.via is not None:
            self._enter_segment(1, self.plan.via, rescale=True)
        else:
            self._enter_segment(2, self.grasp_goal, rescale=first)
            self.hand_attr = np.asarray(self.config.hand.contact, dtype=float)
        return True

    def _enter_segment(
        self, segment: int, attractor: NDArray[np.float64], rescale: bool = False
    ) -> None:
        self.segment = segment
        self.attractor = np.asarray(attractor, dtype=float)
        if rescale and self.config.arm_scale is None:
            start = _norm(self.p_ref - self.attractor)
            self.arm_scale_ = float(np.clip(start / _norm(self.arm_ref_), 0.05, 2.0))
        self.smap = self._smap(self.p_ref, self.attractor)
        self.converged_since: float | None = None
        self.xi_e = None  # re-read from the camera at the next step (new visual target)
        #: the glance (segment 1): since when the camera holds the obstacle, and the gaze's own
        #: eye state toward the target once it has left it (None: still on the obstacle)
        self._fixated_since: float | None = None
        self.xi_g: NDArray[np.float64] | None = None
        if segment == 1:
            self.hand_attr = np.asarray(
                self.config.hand.obstacle if self.plan.flexed else self.config.hand.contact,
                dtype=float,
            )
        # xi_h from the current hand command relative to the new attractor (hand "encoders")
        o = self._opening_of(self.q9_cmd, self.hand_attr)
        xi_h = self.cds.desired_hand(self.smap.arm_to_model(self.p_ref - self.attractor))
        n = _norm(xi_h)
        self.xi_h = xi_h * (o * self.hand_unit_ / n) if n > 1e-12 else np.zeros(9)

    # -- control --------------------------------------------------------------------------------
    def start(self) -> None:
        """Initialise the states and make the first plan from the current world."""
        w = self.world
        self.phase = "reach"
        self.p_ref = w.palm_position()
        self.q9_cmd = w.q9.copy()
        self.arm_scale_ = 1.0 if self.config.arm_scale is None else float(self.config.arm_scale)
        self.n_plans = 0
        #: compute time (ms) of every plan (forward model + collision check + via-point)
        self.plan_ms: list[float] = []
        self.collisions: list = []
        #: predicted clearance (m) and whether it kept hand_clearance, of each via-point plan
        self.plan_clearances: list[float] = []
        self.plan_clears: list[bool] = []
        self.replan_ticks: list[int] = []
        #: ticks at which a refinement's plan replaced a re-plan's (:meth:`_refine_step`)
        self.refine_ticks: list[int] = []
        #: the next part of a mid-reach re-plan's candidates to try, None: nothing to refine
        self._refine: int | None = None
        self.segment_ticks: list[int] = []
        self.tick = 0
        self.hand_attr = np.asarray(self.config.hand.contact, dtype=float)
        self.hand_released = True
        self._phase_t0 = 0.0
        #: the gated eye's phase accumulator, 0 at the motion onset
        self.eye_phase = 0.0
        self.tracker.reset()
        self.tracker.prime()
        #: ticks at which a delivered camera frame changed an object's estimate
        self.detect_ticks: list[int] = []
        self._replan(self._objects())
        self.hand_released = self.plan.via is None

    def step(self) -> dict[str, Any]:
        """One control step; returns this step's log record (states, commands, timing)."""
        with self.world.still():  # nothing moves before world.step(): each state read once
            return self._step()

    def _step(self) -> dict[str, Any]:
        t0 = time.perf_counter()
        w, cfg = self.world, self.config
        dt = w.dt
        seen = dict(self.tracker.estimates)
        if self.tracker.update() and any(
            k not in seen or float(np.linalg.norm(v - seen[k])) > 1e-3
            for k, v in self.tracker.estimates.items()
        ):
            self.detect_ticks.append(self.tick)
        objects = self._objects()
        replanned = False
        if self.phase == "reach" and objects_moved(self.plan, objects, cfg.planning.replan_tol):
            self._replan(objects)
            self.hand_released = self.plan.via is None
            self.replan_ticks.append(self.tick)
            replanned = True
            unclear = self.plan.via is not None and not self.plan.clear
            self._refine = 1 if unclear and cfg.planning.replan_stride > 1 else None
        elif self._refine is not None:
            self._refine_step(objects)
        target = objects["target"]
        self.grasp_goal = w.grasp_point(centre=target)
        if self.phase == "reach":
            self._reach_step(objects, dt)
        else:
            self._grasp_step(dt)
        gaze_point = self.gaze_point(objects)
        xi_e_meas = self._retinal(gaze_point)
        # gaze: the eye DS state plus a feedback on the camera's error (eyes and neck)
        xe_cam = self.smap.eye_to_model(xi_e_meas)
        rate = (self._xe_next - self._xe_prev) / dt + cfg.gaze_feedback * (self._xe_next - xe_cam)
        w.gaze_step(self.smap.eye_rate_to_robot(rate), point=gaze_point)
        w.set_obstacle_estimate(objects.get("obstacle"))
        w.set_palm_target(self.p_ref, self._rest(self.p_ref, target), keep_clear=self._keep_clear())
        w.set_hand(self.q9_cmd)
        ctrl_ms = 1e3 * (time.perf_counter() - t0)
        palm = w.palm_position()
        rec = {
            "tick": self.tick,
            "t": w.time,
            "phase": self.phase,
            "segment": self.segment,
            "replanned": replanned,
            "refined": bool(self.refine_ticks) and self.refine_ticks[-1] == self.tick,
            "ctrl_ms": ctrl_ms,
            "palm": palm,
            "palm_ref": self.p_ref.copy(),
            "attractor": self.attractor.copy(),
            "gaze_point": np.asarray(gaze_point, dtype=float),
            "xi_e": xi_e_meas,
            "xi_e_model": self.xi_e.copy(),
            "xi_e_target": w.eye_retinal_error(),
            "xi_a": palm - self.attractor,
            "xi_a_target": palm - w.grasp_point(),
            "xi_h": w.hand_closure() - self.hand_attr,
            "q9_cmd": self.q9_cmd.copy(),
            "target": w.object_position("target"),
            "obstacle": w.object_position("obstacle") if w.object_present("obstacle") else None,
            "target_est": target,
        }
        self.tick += 1
        return rec

    def _refine_step(self, objects: dict[str, NDArray[np.float64]]) -> None:
        """A re-plan in mid-reach tried one part of its candidates (one control period's
        compute) and kept none clear: the next part, from the current state, one per control
        period while the reach is in segment 1; a plan that keeps ``hand_clearance``, or
        :data:`REFINE_GAIN_M` more than the current one, replaces it (until one is clear or
        every part was tried)."""
        if self.phase != "reach" or self.segment != 1:
            self._refine = None
            return
        if self._replan(objects, self._refine):
            self.hand_released = self.plan.via is None
            self.refine_ticks.append(self.tick)
            if self.plan.clear:
                self._refine = None
                return
        self._refine += 1
        if self._refine >= self.planner.replan_parts():
            self._refine = None

    def _keep_clear(self) -> str:
        """The IK's clearance tasks now (:meth:`World.set_palm_target`): none without obstacle
        handling; the hand's guard; and the arm's in the phases of ``arm_clearance``."""
        cfg = self.config
        if not cfg.planning.enabled:
            return "off"
        arm = cfg.arm_clearance == "always" or (
            cfg.arm_clearance == "grasp" and self.phase != "reach"
        )
        return "arm" if arm else "hand"

    def eye_point(self, objects: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
        """The eye DS's visual target, the one the arm is coupled to: the obstacle during
        segment 1 (an intermediary target), else the object to grasp."""
        if self.segment == 1 and self.config.gaze_at_obstacle and "obstacle" in objects:
            return objects["obstacle"]
        return objects["target"]

    def gaze_point(self, objects: dict[str, NDArray[np.float64]]) -> NDArray[np.float64]:
        """Where the eyes look: the eye DS's target, or the object to grasp once the gaze has
        left the obstacle (:class:`ObstacleGlance`)."""
        return objects["target"] if self.xi_g is not None else self.eye_point(objects)

    def _glance_step(self, objects: dict[str, NDArray[np.float64]], dt: float, phase) -> None:
        """Segment 1: after the dwell on the obstacle, the gaze's own eye state goes to the
        target (the eye DS alone, at the phase the coupled step started from), while the
        coupled eye state stays on the obstacle (converged: the arm ends segment 1 as
        planned). Sets the gaze command's DS states ``_xe_prev`` / ``_xe_next``."""
        cfg = self.config
        gl = cfg.obstacle_glance
        if gl.dwell_s is None or self.segment != 1 or not cfg.gaze_at_obstacle:
            return
        if "obstacle" not in objects:  # not (yet) detected: no intermediary target to glance at
            return
        w = self.world
        if self.xi_g is None:
            on = _norm(self.smap.eye_to_model(self._retinal(objects["obstacle"])))
            if on > gl.fixation_px:
                self._fixated_since = None
                return
            if self._fixated_since is None:
                self._fixated_since = w.time
            if w.time - self._fixated_since < gl.dwell_s:
                return
            self.xi_g = self.smap.eye_to_model(self._retinal(objects["target"]))
        self._xe_prev = self.xi_g
        state = (self.xi_g, np.zeros(3), np.zeros(9), phase)
        self.xi_g = self._cds_step(state, dt, self._n_sub_eye)[0]
        self._xe_next = self.xi_g

    def _reach_step(self, objects: dict[str, NDArray[np.float64]], dt: float) -> None:
        w, cfg, cds = self.world, self.config, self.cds
        pcfg = cfg.planning
        at_via = self.segment == 1 and (
            _norm(w.palm_position() - self.attractor) <= pcfg.via_tol
            or _norm(self.p_ref - self.attractor) <= 0.25 * pcfg.via_tol
        )
        if at_via:
            self.segment_ticks.append(self.tick)
            self.hand_released = False
            self._enter_segment(2, self.grasp_goal, rescale=True)
            if self.plan.flexed:
                self.hand_attr = np.asarray(cfg.hand.obstacle, dtype=float)
            else:
                self.hand_released = True
        if self.segment == 2:
            self.attractor = self.grasp_goal
            if not self.hand_released:
                # released once the palm is as close to the goal as the plan's release point
                rel = self.plan.release
                far = rel is None or _norm(w.palm_position() - self.grasp_goal) <= _norm(
                    rel - self.grasp_goal
                )
                if far:
                    self.hand_released = True
                    self.hand_attr = np.asarray(cfg.hand.contact, dtype=float)
        if self.xi_e is None:
            self.xi_e = self.smap.eye_to_model(self._retinal(self.eye_point(objects)))
        xi_a = self.smap.arm_to_model(self.p_ref - self.attractor)
        self._xe_prev = self.xi_e
        phase = self.eye_phase
        state = (self.xi_e, xi_a, self.xi_h, phase)
        self.xi_e, xi_a, self.xi_h, self.eye_phase = self._cds_step(state, dt, self._n_sub)
        self._xe_next = self.xi_e
        self._glance_step(objects, dt, phase)
        self.p_ref = self.attractor + self.smap.arm_to_robot(xi_a)
        o = min(cfg.hand.max_opening, _norm(self.xi_h) / self.hand_unit_)
        if not self.hand_released:
            o = min(o, cfg.hand.obstacle_max_opening)
        q9 = self.hand_attr + o * (self._open - self.hand_attr)
        self.q9_cmd = np.minimum(np.maximum(q9, 0.0), 1.0)
        if self.segment == 2:
            err = _norm(w.palm_position() - self.grasp_goal)
            at_goal = _norm(xi_a) <= cds.arm_tol_ or err <= cfg.grasp_tol
            if at_goal and self.converged_since is None:
                self.converged_since = w.time
            settled = self.converged_since is not None and (
                w.time - self.converged_since >= cfg.settle_s
            )
            if self.hand_released and (err <= cfg.grasp_tol or settled):
                self.phase = "approach"
                self._phase_t0 = w.time
                self.grasp_at = self.grasp_goal.copy()
                self.p_ref = w.palm_position()
                self._last_palm = self.p_ref.copy()

    def _grasp_step(self, dt: float) -> None:
        cfg = self.config
        self._xe_prev = self.xi_e
        state = (self.xi_e, np.zeros(3), np.zeros(9), self.eye_phase)
        self.xi_e, _, _, self.eye_phase = self._cds_step(state, dt, self._n_sub_eye)
        self._xe_next = self.xi_e
        t = self.world.time - self._phase_t0
        if self.phase == "approach":
            d = self.grasp_at - self.p_ref
            n = _norm(d)
            step = cfg.approach.speed * dt
            self.p_ref = self.grasp_at.copy() if n <= step else self.p_ref + d * (step / n)
            palm = self.world.palm_position()
            speed = _norm(palm - self._last_palm) / dt
            self._last_palm = palm
            err = _norm(palm - self.grasp_at)
            still = err <= cfg.approach.tol and speed <= cfg.approach.still_speed
            if still or t >= cfg.approach.s:
                self.phase = "close"
                self._phase_t0 = self.world.time
        elif self.phase == "close":
            if t < cfg.closing.fingers_s:
                self.q9_cmd = np.asarray(cfg.closing.fingers, dtype=float)
            else:
                self.q9_cmd = np.asarray(cfg.closing.grasp, dtype=float)
            if t >= cfg.closing.duration_s:
                self.phase = "lift"
                self._phase_t0 = self.world.time
        elif self.phase in ("lift", "hold"):
            rise = min(cfg.lift.height_m, cfg.lift.speed * t)
            self.p_ref = self.grasp_at + np.array([0.0, 0.0, rise])
            if rise >= cfg.lift.height_m:
                self.phase = "hold"

    # -- results ----------------------------------------------------------------------------
    @property
    def via(self) -> NDArray[np.float64] | None:
        return None if self.plan.via is None else self.plan.via.copy()

    def predicted_path(self) -> NDArray[np.float64]:
        return self.plan.path.copy()


def as_array(records: list[dict[str, Any]], key: str) -> NDArray[np.float64]:
    """Stack one key of the step records into an array (n, ...)."""
    return np.asarray([r[key] for r in records], dtype=float)
