"""Grasp success and failure classes from contacts, and a scripted (non-learned) reach-and-grasp.

Success (issue 7): the target is held by the hand through contacts only (a thumb link and at
least one other finger or palm link touch it, within ``contact_memory`` s; it does not touch
the table; the world has no constraint), it has risen at least ``lift_height`` (m) above its
resting height, and both have held for ``hold_time`` (s) without interruption.

Failure classes, first one wins (terminal), with a cause string:

* ``obstacle_collision``: any robot link touches the obstacle at any physics step (the world
  reads the contacts after every physics step, :attr:`sim.robot.world.World.step_contacts`);
* ``target_knocked``: the target moved more than ``knock_distance`` (m, horizontally) or tilted
  more than ``knock_tilt`` (rad) while not held and before it was ever lifted;
* ``dropped``: the target was lifted (more than ``lift_detect`` m) and then lost (not held, or
  fell back below ``lift_detect``);
* ``dropped`` also at finish when the lift stayed below ``lift_height`` (slipped);
* ``penetration``: while the target is held and lifted, a hand link sinks deeper than
  ``max_penetration`` (m) into it at some physics step: such a grasp is held by the contact
  solver pushing interpenetrating shapes apart, not by friction;
* ``missed_grasp`` (at :meth:`GraspMonitor.finish`): the hand closed (mean closure of
  the finger motors above ``closed_closure``) but the target was never lifted;
* ``timeout`` (at finish): none of the above happened, but no success either;
* ``error``: an exception from IK or physics (set by the caller through :meth:`GraspMonitor.error`).

A perturbation (the target jumps) calls :meth:`GraspMonitor.rebase` so the jump is not taken for
a knock.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from sim.robot import hand as hand_map
from sim.robot.icub_model import HAND_LINKS
from sim.robot.world import World

FAILURE_CLASSES: tuple[str, ...] = (
    "obstacle_collision",
    "target_knocked",
    "missed_grasp",
    "dropped",
    "timeout",
    "error",
    "penetration",
)
_THUMB = {n for n in HAND_LINKS if "thumb" in n}
_OTHER = set(HAND_LINKS) - _THUMB


@dataclass(frozen=True)
class GraspCriteria:
    """Thresholds of the success test (m, s, rad)."""

    lift_height: float
    hold_time: float
    lift_detect: float
    knock_distance: float
    knock_tilt: float
    closed_closure: float
    #: contacts flicker from one physics step to the next: a link touched within this window
    #: (s) still counts as touching
    contact_memory: float
    #: deepest hand-target interpenetration (m) a held, lifted target may show at any physics
    #: step; deeper is the ``penetration`` failure
    max_penetration: float


@dataclass
class GraspResult:
    """Outcome of one trial: ``failure`` is None on success; ``cause`` says why."""

    success: bool
    failure: str | None
    cause: str
    max_rise: float
    held_time: float
    time: float
    #: deepest hand-target interpenetration seen while held and lifted (m, >= 0, every physics
    #: step); above ``GraspCriteria.max_penetration`` the trial is a ``penetration`` failure
    max_penetration: float = 0.0


class GraspMonitor:
    """Per-control-step success / failure classifier for one trial of a :class:`World`.

    ``rest_position``: the target's resting centre (default: where it is now).
    """

    def __init__(
        self,
        world: World,
        criteria: GraspCriteria,
        rest_position: ArrayLike | None = None,
    ) -> None:
        self.world = world
        self.criteria = criteria
        self.rebase()
        if rest_position is not None:
            self.p0 = np.asarray(rest_position, dtype=float)
        self.max_rise = 0.0
        self.held_time = 0.0
        self.done: GraspResult | None = None
        self.max_penetration = 0.0
        self._thumb_seen = -np.inf
        self._other_seen = -np.inf

    def rebase(self) -> None:
        """Take the target's current pose as its resting pose (after a perturbation)."""
        self.p0 = self.world.object_position("target")

    def held(self) -> bool:
        """Thumb and another hand link touch the target (within ``contact_memory``), and the
        target does not touch the table."""
        links = self.world.hand_contacts("target")
        now = self.world.time
        if links & _THUMB:
            self._thumb_seen = now
        if links & _OTHER:
            self._other_seen = now
        window = self.criteria.contact_memory + 1e-9
        return (
            now - self._thumb_seen <= window
            and now - self._other_seen <= window
            and not self.world.touching("target", "table")
        )

    def _finish(self, failure: str | None, cause: str) -> GraspResult:
        self.done = GraspResult(
            failure is None,
            failure,
            cause,
            self.max_rise,
            self.held_time,
            self.world.time,
            self.max_penetration,
        )
        return self.done

    def update(self) -> GraspResult | None:
        """Check the world after a control step; returns the result once terminal."""
        if self.done is not None:
            return self.done
        with self.world.still():  # reads only: the target's pose is read once
            return self._update()

    def _update(self) -> GraspResult | None:
        w, cr = self.world, self.criteria
        if w.n_constraints() > 0:
            return self._finish("error", "a constraint exists in the world (welds are forbidden)")
        touched = w.step_contacts.obstacle_links
        if w.object_present("obstacle"):
            touched = touched | w.contact_links("obstacle")
        if touched:
            return self._finish(
                "obstacle_collision", f"robot links {sorted(touched)} touched the obstacle"
            )
        p = w.object_position("target")
        if not np.all(np.isfinite(p)):
            return self._finish("error", "target pose is not finite (physics blew up)")
        rise = float(p[2] - self.p0[2])
        self.max_rise = max(self.max_rise, rise)
        held = self.held()
        lifted = self.max_rise > cr.lift_detect
        if not held and not lifted:
            shift = float(np.linalg.norm(p[:2] - self.p0[:2]))
            tilt = w.object_tilt("target")
            if shift > cr.knock_distance or tilt > cr.knock_tilt:
                return self._finish(
                    "target_knocked", f"target moved {shift:.3f} m, tilted {tilt:.2f} rad"
                )
        if lifted and (not held or rise < cr.lift_detect):
            why = "lost hand contact" if not held else f"fell back to rise {rise:.3f} m"
            return self._finish("dropped", f"target {why} after a lift of {self.max_rise:.3f} m")
        if held and lifted:
            self.max_penetration = max(self.max_penetration, w.step_contacts.target_depth)
            if self.max_penetration > cr.max_penetration:
                return self._finish(
                    "penetration",
                    f"a hand link {1e3 * self.max_penetration:.1f} mm deep in the held target "
                    f"(limit {1e3 * cr.max_penetration:.1f} mm)",
                )
        if held and rise >= cr.lift_height:
            self.held_time += w.dt
            if self.held_time >= cr.hold_time - 1e-9:
                return self._finish(
                    None, f"held {self.held_time:.2f} s at rise {rise:.3f} m by contacts only"
                )
        else:
            self.held_time = 0.0
        return None

    def error(self, exc: BaseException) -> GraspResult:
        """Record an exception from IK or physics as an ``error`` failure."""
        return self._finish("error", f"{type(exc).__name__}: {exc}")

    def finish(self) -> GraspResult:
        """Close the trial (time is up): missed_grasp or timeout unless already terminal."""
        if self.done is not None:
            return self.done
        if self.max_rise > self.criteria.lift_detect:
            return self._finish("dropped", f"slipped: lifted only {self.max_rise:.3f} m")
        if np.mean(self.world.q9[:8]) > self.criteria.closed_closure:
            return self._finish("missed_grasp", f"hand closed, max rise {self.max_rise:.3f} m")
        return self._finish("timeout", "time up before the hand closed")


@dataclass(frozen=True)
class ScriptedGraspConfig:
    """Timing (s), speeds (m/s) and offsets (m) of the scripted reach-and-grasp."""

    #: rest posture (torso pitch, torso yaw, shoulder roll, shoulder pitch), rad: elbow up
    rest_q: tuple[float, float, float, float] = (0.0, 0.0, 0.5, -0.6)
    pregrasp_back: float = 0.07
    reach_speed: float = 0.25
    approach_speed: float = 0.10
    settle_time: float = 0.4
    close_fingers_time: float = 0.6
    close_thumb_time: float = 0.8
    lift: float = 0.12
    lift_speed: float = 0.10
    hold_time: float = 1.4
    gaze_gain: float = 3.0
    timeout: float = 12.0


#: Hand closures of the scripted grasp: fingers first, then the opposing thumb.
FINGERS_CLOSED = np.array([0.0, 0.0, 0.0, 0.9, 0.9, 0.9, 0.9, 0.9, 0.0])
FULL_GRASP = hand_map.POWER_GRASP


def scripted_grasp(
    world: World,
    criteria: GraspCriteria,
    config: ScriptedGraspConfig | None = None,
    rest_q: ArrayLike | None = None,
    grasp_at: ArrayLike | None = None,
) -> GraspResult:
    """Reach, grasp, lift and hold the world's target with the palm IK (no learning).

    Phases: straight palm line to a pre-grasp ``pregrasp_back`` behind the grasp point (along
    the palm normal), approach to the grasp point, close fingers, close the thumb, lift by
    ``lift`` and hold. The gaze servoes the target throughout (``xi_e_dot = -gain xi_e``).
    The world must have been reset with the target placed; returns the monitor's result.
    ``grasp_at`` (world, m) overrides the cylinder centre the hand goes to (default: the
    target's), e.g. to test a missed grasp.
    """
    cfg = config or ScriptedGraspConfig()
    w = world
    monitor = GraspMonitor(w, criteria)
    yaw = w.config.approach_yaw
    rot = w.grasp_rotation(yaw)
    normal = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    grasp = w.grasp_point(centre=grasp_at)
    rest = np.asarray(cfg.rest_q if rest_q is None else rest_q, dtype=float)
    pre = grasp - cfg.pregrasp_back * normal
    up = grasp + np.array([0.0, 0.0, cfg.lift])
    hold_steps = round(cfg.hold_time / w.dt)

    def segment(start: np.ndarray, end: np.ndarray, speed: float, extra_s: float):
        n = max(1, int(np.linalg.norm(end - start) / speed / w.dt))
        for k in range(1, n + round(extra_s / w.dt) + 1):
            yield start + (end - start) * min(1.0, k / n)

    def plan():
        w.set_hand(hand_map.OPEN)
        yield from segment(w.palm_position(), pre, cfg.reach_speed, cfg.settle_time)
        yield from segment(pre, grasp, cfg.approach_speed, cfg.settle_time)
        w.set_hand(FINGERS_CLOSED)
        yield from segment(grasp, grasp, 1.0, cfg.close_fingers_time)
        w.set_hand(FULL_GRASP)
        yield from segment(grasp, grasp, 1.0, cfg.close_thumb_time)
        yield from segment(grasp, up, cfg.lift_speed, 0.0)
        for _ in range(hold_steps):
            yield up

    try:
        for target in plan():
            w.set_palm_target(target, rest, rot)
            w.gaze_step(-cfg.gaze_gain * w.eye_retinal_error())
            w.step()
            result = monitor.update()
            if result is not None or w.time > cfg.timeout:
                break
    except Exception as exc:
        return monitor.error(exc)
    return monitor.finish()
