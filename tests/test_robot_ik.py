"""Palm IK: Jacobian, rotation error, convergence and the rest-posture null space."""

from __future__ import annotations

import dataclasses

import numpy as np
import pybullet as pb
import pytest
from _params import world_config

from sim.robot.icub_model import REACH_JOINTS, REST_JOINTS
from sim.robot.ik import rotation_error
from sim.robot.world import World

#: an arm-down start posture (rad, REACH_JOINTS order): the IK must converge from afar
START_Q = (0.0, 0.0, 0.0, -0.1, 0.45, -0.6, 1.5, -0.5, 0.4, 0.0)


@pytest.fixture(scope="module")
def world():
    w = World(dataclasses.replace(world_config(), home_q=START_Q))
    yield w
    w.close()


def _rodrigues(axis_angle: np.ndarray) -> np.ndarray:
    angle = np.linalg.norm(axis_angle)
    k = axis_angle / angle
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(angle) * kx + (1 - np.cos(angle)) * kx @ kx


def test_rotation_error_recovers_axis_angle():
    rng = np.random.default_rng(0)
    for _ in range(5):
        r0, _ = np.linalg.qr(rng.normal(size=(3, 3)))
        r0 *= np.sign(np.linalg.det(r0))
        aa = rng.normal(size=3)
        aa *= rng.uniform(0.1, 2.5) / np.linalg.norm(aa)
        r1 = _rodrigues(aa) @ r0
        np.testing.assert_allclose(rotation_error(r0, r1), aa, atol=1e-7)
    np.testing.assert_allclose(rotation_error(r0, r0), np.zeros(3), atol=1e-12)


def test_jacobian_matches_finite_differences(world):
    world.reset(None)
    jl, _ = world.ik.jacobian()
    q = world.reach_positions()
    num = np.zeros_like(jl)
    eps = 1e-4  # link poses carry ~1e-8 m of noise: smaller steps are noise-dominated
    for k, name in enumerate(REACH_JOINTS):
        idx = world.joints[name].index
        pb.resetJointState(world.robot, idx, q[k] + eps, physicsClientId=world.client)
        p_plus = world.palm_position()
        pb.resetJointState(world.robot, idx, q[k] - eps, physicsClientId=world.client)
        num[:, k] = (p_plus - world.palm_position()) / (2 * eps)
        pb.resetJointState(world.robot, idx, q[k], physicsClientId=world.client)
    np.testing.assert_allclose(jl, num, atol=1e-3)


@pytest.mark.parametrize("target", [(0.30, -0.12, 0.72), (0.22, -0.05, 0.68), (0.34, -0.02, 0.76)])
def test_palm_reaches_target_with_grasp_orientation(world, target):
    world.reset(None)
    rot = world.grasp_rotation(np.pi / 2)
    for _ in range(60):
        world.set_palm_target(target, (0.0, 0.0, 0.5, -0.6), rot)
        world.step()
    assert np.linalg.norm(world.palm_position() - np.asarray(target)) < 3e-3
    r_err = np.linalg.norm(rotation_error(world.palm_rotation(), rot))
    assert r_err < np.deg2rad(3.0)


def test_null_space_pulls_rest_joints_without_moving_the_palm(world):
    target = np.array([0.28, -0.10, 0.72])
    rest = np.array([0.0, 0.0, 0.9, -0.4])
    sel = [REACH_JOINTS.index(n) for n in REST_JOINTS]
    dist = {}
    for label, rest_q in (("free", None), ("rest", rest)):
        world.reset(None)
        for _ in range(120):
            world.set_palm_target(target, rest_q)
            world.step()
        assert np.linalg.norm(world.palm_position() - target) < 3e-3
        dist[label] = np.linalg.norm(world.reach_positions()[sel] - rest)
    assert dist["rest"] < 0.7 * dist["free"]
