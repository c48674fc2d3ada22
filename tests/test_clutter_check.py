"""Outcome classes of a grasp in clutter from the contacts (first collision wins)."""

import pytest

from sim.robot.clutter_check import FAILURES, Contact, ContactLog, classify
from sim.robot.grasp_check import GraspResult


class _World:
    def __init__(self) -> None:
        self.links = {"r_hand": 10, "r_forearm": 8, "r_hand_index_3": 22}
        self.time = 0.0


def _log(*collisions, first=None, penetration=0.0):
    log = ContactLog(_World(), {})
    log.collisions.extend(collisions)
    log.first.update(first or {})
    log.max_penetration = penetration
    return log


OK = GraspResult(True, None, "held", 0.2, 0.3, 4.0)
KNOCKED = GraspResult(False, "target_knocked", "target moved 0.1 m", 0.0, 0.0, 2.0)
DROPPED = GraspResult(False, "dropped", "lost hand contact", 0.05, 0.0, 3.0)
MISSED = GraspResult(False, "missed_grasp", "hand closed", 0.0, 0.0, 8.0)
OBST = Contact(1.0, "approach", "r_forearm", "obstacle_1", "obstacle")
PUSH = Contact(1.2, "approach", "r_hand_index_3", "target", "target")
STAND = Contact(0.9, "settle", "r_hand", "stand", "stand")


def test_a_clean_lift_is_a_success_and_a_deep_one_is_not():
    assert classify(OK, _log(), None, "hold", 0.005).success
    deep = classify(OK, _log(penetration=0.008), None, "hold", 0.005)
    assert not deep.success and deep.failure == "other" and "8.0 mm" in deep.cause


def test_the_first_collision_decides():
    out = classify(KNOCKED, _log(OBST, PUSH), "approach", "approach", 0.005)
    assert out.failure == "obstacle_collision" and out.collision == OBST
    out = classify(KNOCKED, _log(PUSH, OBST), "approach", "approach", 0.005)
    assert out.failure == "object_collision" and "index_3 pushed the target" in out.cause
    out = classify(MISSED, _log(STAND), None, "hold", 0.005)
    assert out.failure == "object_collision" and "hit the stand" in out.cause


def test_an_obstacle_touch_spoils_even_a_lift():
    assert classify(OK, _log(OBST), None, "hold", 0.005).failure == "obstacle_collision"


def test_without_a_collision_the_phase_of_the_fall_decides():
    assert classify(KNOCKED, _log(), "close_thumb", "close_thumb", 0.005).failure == (
        "fell_while_closing"
    )
    assert classify(DROPPED, _log(), None, "close_fingers", 0.005).failure == "fell_while_closing"
    assert classify(DROPPED, _log(), None, "lift", 0.005).failure == "other"
    table = {"table": Contact(0.5, "approach", "chest", "table", "table")}
    out = classify(MISSED, _log(first=table), None, "hold", 0.005)
    assert out.failure == "other" and "chest touched the table" in out.cause
    assert set(FAILURES) == {
        "obstacle_collision",
        "object_collision",
        "fell_while_closing",
        "other",
    }


def test_penetration_window_must_be_positive():
    with pytest.raises(ValueError, match="penetration_window"):
        ContactLog(_World(), {}, 0)


def test_penetration_is_judged_only_over_a_whole_window_of_held_steps():
    log = ContactLog(_World(), {}, 3)
    assert not log.penetration_checked
    log._recent.extend([0.001, 0.002])
    assert not log.penetration_checked
    log._recent.append(0.0)
    assert log.penetration_checked
