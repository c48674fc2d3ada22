"""DMP of Kroemer et al., appendix eq. 1: imitation, goal convergence, scaling, batching."""

import numpy as np
import pytest

from models.dmp import DMP, basis_activations, basis_centres, canonical_alpha, phase


def min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


@pytest.fixture
def demo():
    T = np.linspace(0.0, 1.0, 201)
    s = min_jerk(T)
    Y = np.stack(
        [0.5 * s + 0.2 * np.sin(np.pi * s) ** 2, 0.3 * s**2, -0.1 * np.sin(2 * np.pi * s), s],
        axis=1,
    )
    return T, Y


def test_phase_decays_to_target():
    a = canonical_alpha(0.01)
    assert phase(1.0, a, 1.0) == pytest.approx(0.01)
    assert phase(4.0, a, 4.0) == pytest.approx(0.01)
    assert phase(0.0, a, 2.0) == 1.0


def test_normalised_basis_sums_to_one_without_underflow():
    c, h = basis_centres(30, canonical_alpha(1e-3), 0.8)
    psi = basis_activations(np.array([1e-8, 0.3, 1.0, 5.0]), c, h)
    np.testing.assert_allclose(psi.sum(axis=-1), 1.0)
    assert np.all(np.isfinite(psi))


@pytest.mark.parametrize("regression, tol", [("least_squares", 1e-3), ("lwr", 8e-3)])
def test_imitation_reproduces_demonstration(demo, regression, tol):
    """Stated tolerance: RMS error < 1 mm (least squares, M=30) / 8 mm (LWR, M=50) on a
    demonstration with a 0.5 m range."""
    T, Y = demo
    M = 30 if regression == "least_squares" else 50
    dmp = DMP(n_weights_per_dim=M, regression=regression).fit(T, Y)
    assert dmp.weights_.shape == (4, M)
    P = dmp.predict(T)
    assert P.shape == Y.shape
    assert np.sqrt(np.mean((P - Y) ** 2)) < tol


def test_goal_always_reached_for_new_goals(demo):
    T, Y = demo
    dmp = DMP(n_weights_per_dim=20).fit(T, Y)
    rng = np.random.default_rng(1)
    y0 = rng.uniform(-1, 1, (50, 4))
    g = rng.uniform(-1, 1, (50, 4))
    _, P = dmp.rollout(y0, g, dt=0.01, run_time=3.0)
    assert P.shape == (50, 301, 4)
    np.testing.assert_allclose(P[:, 0], y0)
    np.testing.assert_allclose(P[:, -1], g, atol=1e-4)


def test_batch_rollout_equals_single_rollouts(demo):
    T, Y = demo
    dmp = DMP(n_weights_per_dim=15).fit(T, Y)
    rng = np.random.default_rng(2)
    y0, g = rng.normal(size=(5, 4)), rng.normal(size=(5, 4))
    _, batch = dmp.rollout(y0, g)
    for i in range(5):
        _, single = dmp.rollout(y0[i], g[i])
        np.testing.assert_allclose(batch[i], single, atol=1e-12)


def test_temporal_scaling(demo):
    """Duration 2 tau replays the tau rollout at half speed: x_dot = -alpha_x x / tau."""
    T, Y = demo
    dmp = DMP(n_weights_per_dim=20).fit(T, Y)
    _, fast = dmp.rollout(dt=0.005)
    _, slow = dmp.rollout(dt=0.01, tau=2.0)
    np.testing.assert_allclose(slow, fast, atol=1e-6)


def test_spatial_scaling_with_standard_amplitude(demo):
    """a = g - y0: doubling the goal offset doubles the whole trajectory."""
    T, Y = demo
    Y = Y[:, [0, 1, 3]]  # dimension 2 has g_T = y0_T (replayed unscaled, tested below)
    dmp = DMP(n_weights_per_dim=20).fit(T, Y)
    P1 = dmp.predict(T, Y[0], Y[-1])
    P2 = dmp.predict(T, Y[0], Y[0] + 2 * (Y[-1] - Y[0]))
    np.testing.assert_allclose(P2 - Y[0], 2 * (P1 - Y[0]), atol=1e-10)


def test_zero_amplitude_dimension_is_replayed_unscaled():
    """A dimension with g_T = y0_T is learned with a = 1 instead of dividing by 0."""
    T = np.linspace(0, 1, 101)
    Y = np.stack([min_jerk(T), 0.1 * np.sin(np.pi * min_jerk(T))], axis=1)
    dmp = DMP(n_weights_per_dim=30, regression="least_squares").fit(T, Y)
    assert dmp.unscaled_dims_.tolist() == [False, True]
    assert np.all(np.isfinite(dmp.weights_))
    assert np.abs(dmp.predict(T) - Y).max() < 2e-3


def test_constructor_stores_and_refit_is_independent(demo):
    T, Y = demo
    dmp = DMP(n_weights_per_dim=12, alpha_z=30.0)
    assert dmp.beta_z is None and dmp.n_weights_per_dim == 12
    w1 = dmp.fit(T, Y).weights_.copy()
    dmp.fit(T, 2 * Y)
    w2 = dmp.fit(T, Y).weights_
    np.testing.assert_array_equal(w1, w2)
    assert dmp.beta_z_ == 7.5


def test_invalid_input_errors(demo):
    T, Y = demo
    with pytest.raises(ValueError, match="strictly increasing"):
        DMP().fit(T[::-1], Y)
    with pytest.raises(ValueError, match="regression"):
        DMP(regression="gp").fit(T, Y)
    with pytest.raises(ValueError, match="dimensions"):
        DMP().fit(T, Y).predict(T, np.zeros(3), np.zeros(3))
