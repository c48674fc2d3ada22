"""Outcome of a grasp in clutter from contacts, checked at every physics step (Kroemer 3.1).

Success: the target is lifted ``criteria.lift_height`` (15 cm) above its rest on the stand, so
clear of it, and held in the hand by contacts alone for ``criteria.hold_time``
(:class:`sim.robot.grasp_check.GraspMonitor`: thumb and another hand link touch it, no
constraint in the world), without any hand-target interpenetration deeper than
``max_penetration_m`` sustained over ``penetration_window`` physics steps (the contact solver's
one-step spikes are no grasp that relies on interpenetration; a finger that stays inside the
target is) and without touching an obstacle.

Failure, classed by the first collision (Fig. 6: "trials that collided multiple times are
classified by their first collision"), from the robot's contacts at every physics step:

* ``obstacle_collision``: any robot link touched an obstacle (terminal at once);
* ``object_collision``: before the hand began to close, the robot pushed the target (moved it
  more than ``push_m`` horizontally or tilted it more than ``push_tilt``: the approach hit the
  object; a touch that leaves it in place is no collision) or touched its stand;
* ``fell_while_closing``: without an earlier collision, the target fell, was pushed off or
  slipped away while the hand closed on it (knocked, or dropped, during the closing phases);
* ``other``: anything else (the hand closed but never lifted it, it slipped during the lift or
  the hold, too deep a penetration, the table touched first, time up, an error).

:class:`ContactLog` records the first contact of the robot with every body of the scene (time,
phase, robot link, body) and the deepest hand-target penetration; :func:`classify` decides.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field

import numpy as np
import pybullet as pb

from sim.robot.grasp_check import GraspResult
from sim.robot.icub_model import HAND_LINKS

FAILURES: tuple[str, ...] = (
    "obstacle_collision",
    "object_collision",
    "fell_while_closing",
    "other",
)
#: trial phases in order; the hand closes in ``close_fingers`` and ``close_thumb``
PHASES: tuple[str, ...] = ("approach", "settle", "close_fingers", "close_thumb", "lift", "hold")
CLOSING: tuple[str, ...] = ("close_fingers", "close_thumb")
#: the phases in which the target should be held by friction (the penetration is checked)
HELD: tuple[str, ...] = ("lift", "hold")
#: the phases once the hand has begun to close
CLOSED: tuple[str, ...] = (*CLOSING, *HELD)
_HAND = set(HAND_LINKS)


@dataclass(frozen=True)
class Contact:
    """A first contact: time (s), phase, robot link, the body's name and role."""

    t: float
    phase: str
    link: str
    body: str
    role: str


@dataclass
class ContactLog:
    """First contacts of the robot with each scene body, from one contact query per physics
    step, and the collisions among them. ``roles`` maps PyBullet unique ids to (name, role)
    with role ``target``, ``stand``, ``table`` or ``obstacle``; other bodies (the ground,
    parked objects) are ignored."""

    world: object
    roles: dict[int, tuple[str, str]]
    penetration_window: int = 1
    first: dict[str, Contact] = field(default_factory=dict)
    collisions: list[Contact] = field(default_factory=list)
    max_penetration: float = 0.0
    _links: dict[int, str] = field(default_factory=dict)
    _recent: deque = field(default_factory=deque)

    def __post_init__(self) -> None:
        if self.penetration_window < 1:
            raise ValueError(f"penetration_window must be >= 1, got {self.penetration_window}")
        self._links = {v: k for k, v in self.world.links.items()}
        self._recent = deque(maxlen=self.penetration_window)

    def update(self, phase: str) -> Contact | None:
        """Record this physics step's contacts; returns the step's first obstacle contact."""
        w = self.world
        hit = None
        depth = 0.0
        for p in pb.getContactPoints(bodyA=w.robot, physicsClientId=w.client):
            body = p[2]
            if body not in self.roles:
                continue
            name, role = self.roles[body]
            link = self._links.get(p[3], str(p[3]))
            if role == "target" and link in _HAND:
                depth = max(depth, -float(p[8]))
            if name not in self.first:
                c = Contact(float(w.time), phase, link, name, role)
                self.first[name] = c
                if role == "obstacle" or (role == "stand" and phase not in CLOSED):
                    self.collisions.append(c)
            if role == "obstacle" and hit is None:
                hit = self.first[name]
        if phase in HELD:
            self._recent.append(depth)
            if len(self._recent) == self._recent.maxlen:
                self.max_penetration = max(self.max_penetration, min(self._recent))
        return hit

    @property
    def penetration_checked(self) -> bool:
        """Whether a whole ``penetration_window`` of held steps was seen (else
        ``max_penetration`` judged nothing)."""
        return len(self._recent) == self._recent.maxlen

    def pushed(self, phase: str) -> Contact:
        """Record that the target was pushed off its rest now (a collision with the object),
        by the link that touched it first."""
        touch = self.first.get("target")
        link = touch.link if touch is not None else "?"
        c = Contact(float(self.world.time), phase, link, "target", "target")
        self.collisions.append(c)
        return c

    def first_collision(self) -> Contact | None:
        """The first collision: an obstacle touched at any time; the target pushed or the stand
        touched before the hand closed."""
        return self.collisions[0] if self.collisions else None


@dataclass(frozen=True)
class Outcome:
    """``failure`` None on success; ``cause`` says why; ``collision`` the first collision."""

    success: bool
    failure: str | None
    cause: str
    collision: Contact | None


def classify(
    result: GraspResult,
    log: ContactLog,
    knocked_phase: str | None,
    fail_phase: str,
    max_penetration_m: float,
) -> Outcome:
    """The outcome (module docstring) from the grasp monitor's ``result``, the contact log,
    the phase in which the target was first knocked (None: never) and the phase the monitor's
    failure (if any) happened in."""
    first = log.first_collision()
    touched_obstacle = any(c.role == "obstacle" for c in log.collisions)
    if result.success and not touched_obstacle:
        if log.max_penetration > max_penetration_m + 1e-12:
            return Outcome(
                False,
                "other",
                f"held, but the hand went {1e3 * log.max_penetration:.1f} mm into the target",
                first,
            )
        return Outcome(True, None, result.cause, first)
    if first is not None and first.role == "obstacle":
        return Outcome(
            False,
            "obstacle_collision",
            f"{first.link} touched {first.body} at {first.t:.2f} s ({first.phase})",
            first,
        )
    if first is not None:
        what = "pushed the target" if first.role == "target" else "hit the stand"
        return Outcome(
            False,
            "object_collision",
            f"{first.link} {what} at {first.t:.2f} s ({first.phase}); then: {result.cause}",
            first,
        )
    if knocked_phase in ("approach", "settle"):
        return Outcome(False, "object_collision", f"target knocked: {result.cause}", first)
    table = log.first.get("table")
    note = "" if table is None else f" ({table.link} touched the table at {table.t:.2f} s)"
    if knocked_phase in CLOSING or (result.failure == "dropped" and fail_phase in CLOSING):
        return Outcome(False, "fell_while_closing", result.cause + note, first)
    return Outcome(False, "other", f"{result.failure}: {result.cause}{note}", first)


def tilt_and_shift(world, name: str, rest: np.ndarray) -> tuple[float, float]:
    """Tilt (rad) and horizontal shift (m) of body ``name`` from its rest centre ``rest``."""
    p = world.object_position(name)
    return world.object_tilt(name), float(np.linalg.norm(p[:2] - rest[:2]))
