"""Grasp DMPs (Kroemer 2, 3.1): pooled imitation, one canonical system, the task frame."""

import numpy as np
import pytest

from models.dmp import DMP, GraspPrimitives, demo_in_task_frame, final_direction


def _min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def _demos(n=5, seed=0):
    """Reaches of different lengths and durations with a sideways bow, and finger openings
    that open then close (the human preshape)."""
    rng = np.random.default_rng(seed)
    T, H, F, A = [], [], [], []
    for _ in range(n):
        dur = rng.uniform(1.0, 1.5)
        t = np.linspace(0.0, dur, int(25 * dur) + 1)
        s = _min_jerk(t / dur)
        length = rng.uniform(0.25, 0.35)
        h = np.stack([length * s, 0.04 * np.sin(np.pi * s), 0.05 * s], axis=1)
        T.append(t)
        H.append(h)
        F.append(0.8 + 0.15 * np.sin(np.pi * s) ** 2 - 0.1 * s)
        A.append(final_direction(h, 0.25))
    return T, H, F, A


def test_one_demonstration_in_a_list_is_the_single_fit():
    T, H, _, _ = _demos(1)
    a = DMP(n_weights_per_dim=12).fit(T[0], H[0])
    b = DMP(n_weights_per_dim=12).fit(T, H)
    np.testing.assert_allclose(a.weights_, b.weights_, rtol=1e-12)
    assert b.n_demos_ == 1


@pytest.mark.parametrize("regression", ["lwr", "least_squares"])
def test_pooled_fit_learns_a_shape_shared_by_demonstrations_of_different_amplitudes(regression):
    """One shape at three amplitudes (30 cm to 1 cm) and durations: pooled, each is reproduced
    from its own start and goal with the same relative error as a fit to it alone (the 1 cm
    demonstration is not blown up by dividing by its amplitude)."""
    T, Y = [], []
    for amp, dur in ((0.3, 1.0), (0.1, 1.4), (0.01, 1.2)):
        t = np.linspace(0.0, dur, 60)
        s = _min_jerk(t / dur)
        Y.append(amp * np.stack([s, s + 0.5 * np.sin(np.pi * s) ** 2, s**2], axis=1))
        T.append(t)
    pooled = DMP(n_weights_per_dim=20, regression=regression).fit(T, Y)
    alone = DMP(n_weights_per_dim=20, regression=regression).fit(T[0], Y[0])
    ref = np.sqrt(np.mean((alone.predict(T[0]) - Y[0]) ** 2)) / 0.3
    for t, y in zip(T, Y, strict=True):
        p = pooled.predict(t, y[0], y[-1], tau=t[-1])
        rel = np.sqrt(np.mean((p - y) ** 2)) / np.abs(y[-1]).max()
        assert rel == pytest.approx(ref, rel=1e-6)
    assert ref < (0.06 if regression == "lwr" else 1e-3)


def test_grasp_primitives_share_one_canonical_system_and_reach_their_goals():
    T, H, F, A = _demos()
    m = GraspPrimitives(n_weights_per_dim=12, eta=0.25, task_frame=True).fit(T, H, F, A)
    assert m.transport_.alpha_x_ == m.fingers_.alpha_x_ == m.alpha_x_
    assert m.transport_.tau_ == pytest.approx(m.fingers_.tau_)
    t = np.linspace(0.0, 3.0, 181)
    start, goal = np.array([0.2, -0.3, 0.7]), np.array([0.35, -0.05, 0.72])
    Y, _frames = m.transport(t, start, goal, [0.6, 0.8, 0.0], tau=1.5)
    np.testing.assert_allclose(Y[0, 0], start, atol=1e-12)
    np.testing.assert_allclose(Y[0, -1], goal, atol=2e-3)
    f = m.fingers(t, [1.0, 1.0, 1.0], [0.6, 0.5, 0.7], tau=1.5)
    assert f.shape == (1, 181, 3)
    np.testing.assert_allclose(f[0, -1], [0.6, 0.5, 0.7], atol=2e-3)


def test_task_frame_transport_comes_in_along_the_approach_direction():
    """Whatever the start, the last centimetres run along the grasp's approach direction (the
    supervisor of section 2.3); the standard DMP's do not."""
    T, H, F, A = _demos()
    sup = GraspPrimitives(n_weights_per_dim=12, eta=0.25, task_frame=True).fit(T, H, F, A)
    std = GraspPrimitives(n_weights_per_dim=12).fit(T, H, F)
    t = np.linspace(0.0, 3.0, 301)
    goal = np.array([0.35, -0.05, 0.72])
    approach = np.array([0.0, 1.0, 0.0])
    starts = np.array([[0.2, -0.3, 0.7], [0.1, -0.2, 0.75], [0.3, -0.35, 0.68]])
    Y, _ = sup.transport(t, starts, goal, approach, tau=1.5)
    Z, _ = std.transport(t, starts, goal, tau=1.5)
    for ys, zs in zip(Y, Z, strict=True):
        d_sup = final_direction(ys[ys[:, 1] < goal[1] + 0.0], 0.15)
        d_std = final_direction(zs, 0.15)
        assert d_sup @ approach > 0.97
        assert d_std @ approach < d_sup @ approach


def test_demo_in_its_task_frame_ends_on_minus_x_p():
    _T, H, _F, A = _demos(1)
    y = demo_in_task_frame(H[0], A[0])
    np.testing.assert_allclose(y[0], 0.0, atol=1e-12)
    assert y[-1, 0] < 0.0 and y[-1, 1] >= -1e-12
    assert abs(y[-1, 2]) < 1e-12


def test_fit_errors_name_the_problem():
    T, H, F, _A = _demos(2)
    with pytest.raises(ValueError, match="approach"):
        GraspPrimitives(task_frame=True).fit(T, H, F)
    with pytest.raises(ValueError, match="as many"):
        GraspPrimitives().fit(T, H[:1], F)
    with pytest.raises(ValueError, match="fraction"):
        final_direction(H[0], 0.0)
