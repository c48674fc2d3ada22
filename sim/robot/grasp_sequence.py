"""The close-and-lift end of a grasp, declared once for both robot experiments.

The CDS controller (:mod:`sim.robot.controller`) and the clutter trials
(:mod:`sim.robot.clutter_trials`) end a reach the same way: the fingers close first, then the
thumb, then the palm lifts. Each runs the sequence in its own control loop; this module holds
the parameters they share, so ``params.yaml`` spells them the same way in ``validate`` and
``validate_dmp``.
"""

from __future__ import annotations

from dataclasses import dataclass

from artifacts.checks import check, check_each
from sim.robot.hand import N_MOTORS

__all__ = ["FingerClosing", "Lift"]


@dataclass(frozen=True)
class FingerClosing:
    """How the hand closes on the target (closures in [0, 1] of the 9 hand motors, s): the
    fingers to ``fingers`` over ``fingers_s``, then the thumb with them to ``grasp`` over
    ``thumb_s``."""

    fingers: tuple[float, ...]
    fingers_s: float
    grasp: tuple[float, ...]
    thumb_s: float

    def __post_init__(self) -> None:
        for key in ("fingers", "grasp"):
            q = getattr(self, key)
            ok = len(q) == N_MOTORS and all(0.0 <= v <= 1.0 for v in q)
            check(ok, key, f"must be {N_MOTORS} closures in [0, 1]", q)
        check_each(self, ("fingers_s", "thumb_s"), lambda v: v > 0, "must be > 0")

    @property
    def duration_s(self) -> float:
        """Fingers, then thumb (s)."""
        return self.fingers_s + self.thumb_s


@dataclass(frozen=True)
class Lift:
    """Once the hand is closed the palm rises ``height_m`` (m) at ``speed`` (m/s, the mean
    speed where the profile is not constant)."""

    height_m: float
    speed: float

    def __post_init__(self) -> None:
        check_each(self, ("height_m", "speed"), lambda v: v > 0, "must be > 0")

    @property
    def duration_s(self) -> float:
        """The rise's time (s)."""
        return self.height_m / self.speed
