"""Side by side with movement_primitives (dfki-ric): same demonstration, same basis size."""

import numpy as np
import pytest

from models.dmp import DMP

mp_dmp = pytest.importorskip("movement_primitives.dmp")


def demonstration():
    T = np.linspace(0.0, 1.0, 101)
    s = 10 * T**3 - 15 * T**4 + 6 * T**5
    Y = np.stack(
        [0.5 * s + 0.2 * np.sin(np.pi * s) ** 2, 0.3 * s**2, 0.2 * s - 0.1 * np.sin(2 * np.pi * s)],
        1,
    )
    return T, Y


def rms_errors(M, regression):
    T, Y = demonstration()
    ours = DMP(n_weights_per_dim=M, regression=regression).fit(T, Y).predict(T)
    peer = mp_dmp.DMP(n_dims=3, execution_time=1.0, dt=0.01, n_weights_per_dim=M)
    peer.imitate(T, Y)
    peer.configure(start_y=Y[0], goal_y=Y[-1])
    _, theirs = peer.open_loop()
    rms = lambda P: float(np.sqrt(np.mean((P[: len(T)] - Y) ** 2)))  # noqa: E731
    return rms(ours), rms(theirs)


@pytest.mark.parametrize("M", [10, 20, 50])
def test_least_squares_reproduction_no_worse_than_peer(M):
    ours, theirs = rms_errors(M, "least_squares")
    assert ours <= theirs, (ours, theirs)


@pytest.mark.parametrize("M, factor", [(10, 8.0), (20, 5.0), (50, 1.0)])
def test_lwr_reproduction_within_factor_of_peer(M, factor):
    """The paper's locally weighted regression is a local estimator: with few wide basis
    functions (M = 10) its RMS error is several times the peer's global least squares; by
    M = 50 it is no worse."""
    ours, theirs = rms_errors(M, "lwr")
    assert ours <= factor * theirs, (ours, theirs)


def test_same_goal_convergence_as_peer():
    T, Y = demonstration()
    g = Y[-1] + np.array([0.2, -0.1, 0.3])
    ours = DMP(n_weights_per_dim=20, regression="least_squares").fit(T, Y)
    _, P = ours.rollout(Y[0], g, dt=0.01, run_time=2.0)
    peer = mp_dmp.DMP(n_dims=3, execution_time=1.0, dt=0.01, n_weights_per_dim=20)
    peer.imitate(T, Y)
    peer.configure(start_y=Y[0], goal_y=g)
    _, Q = peer.open_loop(run_t=2.0)
    assert np.abs(P[-1] - g).max() < 1e-3 and np.abs(Q[-1] - g).max() < 1e-3
