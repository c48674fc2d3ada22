"""iCub hand: 9 motors, the coupling matrix, and the simulated fingers following commands."""

from __future__ import annotations

import numpy as np
import pytest
from _params import world_config

from sim.robot import hand
from sim.robot.icub_model import HAND_JOINTS
from sim.robot.world import World

_J = {n: i for i, n in enumerate(HAND_JOINTS)}


def test_distal_motors_drive_two_phalanges_equally():
    motor = np.zeros(hand.N_MOTORS)
    for finger in ("thumb", "index", "middle"):
        m = hand.HAND_MOTORS.index(f"{finger}_distal")
        motor[:] = 0.0
        motor[m] = 1.2
        q = hand.motor_to_joints(motor)
        assert q[_J[f"r_hand_{finger}_2_joint"]] == pytest.approx(0.6)
        assert q[_J[f"r_hand_{finger}_3_joint"]] == pytest.approx(0.6)
        assert np.count_nonzero(q) == 2


def test_ring_little_motor_drives_six_joints():
    motor = np.zeros(hand.N_MOTORS)
    motor[hand.HAND_MOTORS.index("ring_little")] = 2.4
    q = hand.motor_to_joints(motor)
    driven = [n for n in HAND_JOINTS if abs(q[_J[n]]) > 0]
    assert sorted(driven) == sorted(
        f"r_hand_{f}_{k}_joint" for f in ("ring", "little") for k in (1, 2, 3)
    )
    np.testing.assert_allclose(q[[_J[n] for n in driven]], 0.8)


def test_closure_motor_round_trip_and_ranges():
    rng = np.random.default_rng(0)
    c = rng.uniform(0, 1, size=(7, hand.N_MOTORS))
    m = hand.closure_to_motor(c)
    np.testing.assert_allclose(hand.motor_to_closure(m), c, atol=1e-12)
    np.testing.assert_allclose(hand.closure_to_motor(np.zeros(9)), hand.MOTOR_RANGES[:, 0])
    np.testing.assert_allclose(hand.closure_to_motor(np.ones(9)), hand.MOTOR_RANGES[:, 1])
    # the coupling has full column rank: joints -> motors recovers the motors exactly
    np.testing.assert_allclose(hand.joints_to_motor(hand.motor_to_joints(m)), m, atol=1e-12)


def test_abduction_spreads_index_against_ring_and_little():
    motor = np.zeros(hand.N_MOTORS)
    motor[hand.HAND_MOTORS.index("finger_abduction")] = 0.9
    q = hand.motor_to_joints(motor)
    assert q[_J["r_hand_index_0_joint"]] < 0 < q[_J["r_hand_ring_0_joint"]]
    assert q[_J["r_hand_middle_0_joint"]] == 0


def test_simulated_hand_follows_open_and_close():
    w = World(world_config())
    try:
        w.reset(None)
        w.set_hand(hand.POWER_GRASP)
        w.step(60)
        closed = w.hand_closure()
        # free closing reaches the command on the flexion motors (no object in the way)
        np.testing.assert_allclose(closed[:8], hand.POWER_GRASP[:8], atol=0.08)
        w.set_hand(np.zeros(9))
        w.step(60)
        np.testing.assert_allclose(w.hand_closure()[1:8], 0.0, atol=0.05)
        w.set_hand(hand.closure_to_motor(hand.PRESHAPE), closure=False)
        np.testing.assert_allclose(w.q9, hand.PRESHAPE, atol=1e-12)
    finally:
        w.close()
