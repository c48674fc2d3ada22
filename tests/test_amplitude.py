"""Supervisory amplitude a = |eta (g - y0) + (1 - eta)(g_T - y0_T)| (section 2.3, Fig. 4)."""

import numpy as np
import pytest

from models.dmp import DMP, kroemer_amplitude, standard_amplitude


@pytest.fixture
def fig4():
    """Training trajectory of Fig. 4: from 0 to 0.05 with an excursion to ~0.48."""
    T = np.linspace(0.0, 1.0, 201)
    s = 10 * T**3 - 15 * T**4 + 6 * T**5
    return T, (0.05 * s + 0.45 * np.sin(np.pi * s))[:, None]


def test_amplitude_formula_and_limits():
    g, y0, gT, y0T = np.array([0.1, -0.05]), np.zeros(2), np.array([0.05, 0.05]), np.zeros(2)
    np.testing.assert_allclose(kroemer_amplitude(g, y0, gT, y0T, 0.25), [0.0625, 0.025])
    np.testing.assert_allclose(kroemer_amplitude(g, y0, gT, y0T, 1.0), np.abs(g))
    np.testing.assert_allclose(kroemer_amplitude(g, y0, gT, y0T, 0.0), [0.05, 0.05])
    np.testing.assert_allclose(standard_amplitude(g, y0), g)
    with pytest.raises(ValueError):
        kroemer_amplitude(g, y0, gT, y0T, 1.5)


@pytest.mark.parametrize("eta", [0.0, 0.25, 0.5, 1.0])
def test_amplitude_in_convex_hull(eta):
    rng = np.random.default_rng(3)
    g, y0 = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    gT, y0T = rng.normal(size=3), rng.normal(size=3)
    a = kroemer_amplitude(g, y0, gT, y0T, eta)
    lo = np.minimum(np.abs(g - y0), np.abs(gT - y0T))
    hi = np.maximum(np.abs(g - y0), np.abs(gT - y0T))
    assert np.all(a >= 0) and np.all(a <= hi + 1e-12)
    # |convex combination| <= convex combination of magnitudes
    assert np.all(a <= eta * np.abs(g - y0) + (1 - eta) * np.abs(gT - y0T) + 1e-12)
    assert lo.shape == a.shape


def test_new_amplitude_keeps_trajectory_inside_workspace(fig4):
    """Goal moved to 0.1 with workspace |y| <= 0.75: standard leaves it, eta = 0.25 does not."""
    T, Y = fig4
    standard = DMP(n_weights_per_dim=20, regression="least_squares").fit(T, Y)
    new = DMP(n_weights_per_dim=20, regression="least_squares", eta=0.25).fit(T, Y)
    np.testing.assert_allclose(new.predict(T), standard.predict(T), atol=1e-12)  # same training
    _, P_std = standard.rollout([0.0], [0.1], dt=0.005, run_time=2.0)
    _, P_new = new.rollout([0.0], [0.1], dt=0.005, run_time=2.0)
    assert P_std.max() > 0.75
    assert P_new.max() < 0.75
    assert abs(P_new[-1, 0] - 0.1) < 1e-3 and abs(P_std[-1, 0] - 0.1) < 1e-3


def test_negative_goal_does_not_flip(fig4):
    """Goal -0.05, to be reached from above: the standard amplitude flips the excursion."""
    T, Y = fig4
    standard = DMP(n_weights_per_dim=20, regression="least_squares").fit(T, Y)
    new = DMP(n_weights_per_dim=20, regression="least_squares", eta=0.25).fit(T, Y)
    _, P_std = standard.rollout([0.0], [-0.05], dt=0.005, run_time=2.0)
    _, P_new = new.rollout([0.0], [-0.05], dt=0.005, run_time=2.0)
    assert P_std.min() < -0.4  # flipped excursion
    assert P_new.min() > -0.05 - 1e-3  # stays in the region above the goal
    assert P_new.max() > 0.1  # the excursion keeps its upward direction
    assert abs(P_new[-1, 0] + 0.05) < 1e-3
