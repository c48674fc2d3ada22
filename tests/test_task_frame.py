"""Supervisory controller (section 2.3): task frame, world mapping, approach direction."""

import numpy as np
import pytest

from models.dmp import SupervisedReach, TaskFrames, task_frame_rotation


def min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def random_reaches(rng, n):
    a = rng.normal(size=(n, 3))
    a /= np.linalg.norm(a, axis=1, keepdims=True)
    g = rng.uniform(-0.3, 0.3, (n, 3))
    lat = rng.normal(size=(n, 3))
    lat -= a * np.sum(lat * a, 1, keepdims=True)
    lat /= np.linalg.norm(lat, axis=1, keepdims=True)
    s = g - rng.uniform(0.15, 0.4, (n, 1)) * a + rng.uniform(0.05, 0.3, (n, 1)) * lat
    return s, g, a


def test_frame_axes():
    rng = np.random.default_rng(4)
    s, g, a = random_reaches(rng, 100)
    R = task_frame_rotation(s, g, a)
    np.testing.assert_allclose(
        R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape), atol=1e-12
    )
    np.testing.assert_allclose(np.linalg.det(R), 1.0)
    np.testing.assert_allclose(R[:, 0], -a)  # x_p = -a
    d = g - s
    assert np.all(np.sum(R[:, 1] * d, axis=1) > 0)  # y_p points from start towards goal
    np.testing.assert_allclose(np.sum(R[:, 2] * d, axis=1), 0.0, atol=1e-12)  # plane contains g-s


def test_degenerate_frame_is_orthonormal():
    R = task_frame_rotation([0, 0, 0], [1.0, 0, 0], [1.0, 0, 0])
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    np.testing.assert_allclose(R[0], [-1.0, 0, 0])


def test_world_task_round_trip():
    rng = np.random.default_rng(5)
    s, g, a = random_reaches(rng, 7)
    fr = TaskFrames.from_motion(s, g, a)
    p = rng.normal(size=(7, 11, 3))
    np.testing.assert_allclose(fr.to_world(fr.to_task(p)), p, atol=1e-12)
    gt = fr.to_task(g[:, None])[:, 0]
    np.testing.assert_allclose(gt[:, 2], 0.0, atol=1e-12)


@pytest.fixture
def reach():
    """Task-frame demonstration: Y_p reaches its goal at 60 % of the motion, X_p at 100 %."""
    T = np.linspace(0.0, 1.0, 201)
    Y = np.stack([-0.3 * min_jerk(T), 0.2 * min_jerk(T / 0.6), 0 * T], axis=1)
    return T, Y


def test_approach_direction_at_goal_follows_x_p(reach):
    T, Y = reach
    sr = SupervisedReach(n_weights_per_dim=30, regression="least_squares").fit_task(T, Y)
    s, g, a = random_reaches(np.random.default_rng(6), 200)
    _, Yw, _ = sr.rollout(s, g, a, dt=0.01, run_time=2.0)
    np.testing.assert_allclose(Yw[:, 0], s, atol=1e-12)
    np.testing.assert_allclose(Yw[:, -1], g, atol=2e-4)
    last = Yw[:, 100] - Yw[:, 80]  # motion over the last 20 % of tau
    cos = np.sum(last * a, axis=1) / np.linalg.norm(last, axis=1)
    assert cos.min() > 0.999  # the hand moves along a = -x_p
    # a plain world-frame DMP of the same demonstration does not keep the approach direction
    from models.dmp import DMP

    Yw_demo = sr.frame_.to_world(Y[None])[0]
    plain = DMP(n_weights_per_dim=30, regression="least_squares").fit(T, Yw_demo)
    _, Yp = plain.rollout(s, g, dt=0.01, run_time=2.0)
    last_p = Yp[:, 100] - Yp[:, 80]
    cos_p = np.sum(last_p * a, axis=1) / np.linalg.norm(last_p, axis=1)
    assert np.median(cos_p) < 0.9


def test_fit_from_world_demonstration(reach):
    T, Y = reach
    R = task_frame_rotation([0, 0, 0], [-0.3, 0.2, 0.0], [1.0, 0, 0])
    Yw = Y @ R + np.array([0.1, 0.2, 0.3])  # world = R^T y + origin
    sr = SupervisedReach(n_weights_per_dim=30, regression="least_squares").fit(
        T, Yw, approach=-R[0]
    )
    np.testing.assert_allclose(sr.frame_.rotation[0], R, atol=1e-12)
    _, out, _ = sr.rollout(Yw[0], Yw[-1], -R[0], dt=T[1] - T[0], run_time=1.0)
    assert np.abs(out[0] - Yw).max() < 2e-3
