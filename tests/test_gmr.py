"""GMM/GMR: agreement with the gmr package and the direct formula, numerics far from data."""

import numpy as np
import pytest
from scipy.stats import multivariate_normal

from models.gmr import GMR, condition, log_responsibilities


def _data(n=1500, seed=0):
    rng = np.random.default_rng(seed)
    X = rng.normal(size=(n, 5))
    X[:, 3] += X[:, 0] * X[:, 1]
    X[:, 4] = np.sin(X[:, 2]) + 0.1 * rng.normal(size=n)
    return X


@pytest.fixture(scope="module")
def fitted():
    return GMR(n_components=5, random_state=0).fit(_data())


def _direct(priors, means, covs, i_in, i_out, x):
    """Textbook GMR for one query: responsibilities from scipy densities, per-component solves."""
    w = np.array(
        [
            p * multivariate_normal(m[i_in], c[np.ix_(i_in, i_in)]).pdf(x)
            for p, m, c in zip(priors, means, covs, strict=True)
        ]
    )
    w /= w.sum()
    mus, covs_k = [], []
    for m, c in zip(means, covs, strict=True):
        s_ii, s_oi = c[np.ix_(i_in, i_in)], c[np.ix_(i_out, i_in)]
        mus.append(m[i_out] + s_oi @ np.linalg.solve(s_ii, x - m[i_in]))
        covs_k.append(c[np.ix_(i_out, i_out)] - s_oi @ np.linalg.solve(s_ii, s_oi.T))
    mean = w @ np.array(mus)
    cov = sum(
        wk * (ck + np.outer(mk - mean, mk - mean))
        for wk, ck, mk in zip(w, covs_k, mus, strict=True)
    )
    return mean, cov


@pytest.mark.parametrize(
    ("i_in", "i_out"), [([0, 1, 2], [3, 4]), ([0, 3], [1, 2, 4]), ([4], [0, 1, 2, 3])]
)
def test_agrees_with_gmr_package(fitted, i_in, i_out):
    gmr_pkg = pytest.importorskip("gmr")
    ref = gmr_pkg.GMM(
        n_components=5, priors=fitted.priors_, means=fitted.means_, covariances=fitted.covariances_
    )
    Q = np.random.default_rng(1).normal(size=(40, len(i_in))) * 1.5
    ours = fitted.precompute(i_in, i_out).predict(Q)
    theirs = ref.predict(np.array(i_in), Q)
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-9)


def test_agrees_with_direct_formula_means_and_covariances(fitted):
    i_in, i_out = [1, 2, 4], [0, 3]
    cond = fitted.condition(i_in, i_out)
    Q = np.random.default_rng(2).normal(size=(15, 3))
    mean, cov = cond.predict(Q, return_cov=True)
    for q, m, c in zip(Q, mean, cov, strict=True):
        m_ref, c_ref = _direct(fitted.priors_, fitted.means_, fitted.covariances_, i_in, i_out, q)
        np.testing.assert_allclose(m, m_ref, atol=1e-9)
        np.testing.assert_allclose(c, c_ref, atol=1e-9)


def test_single_query_path_matches_batch(fitted):
    cond = fitted.condition([0, 1, 2], [3, 4])
    Q = np.random.default_rng(3).normal(size=(20, 3)) * 3
    batch = cond.predict(Q)
    for q, b in zip(Q, batch, strict=True):
        np.testing.assert_allclose(cond.predict_one(q), b, atol=1e-12)


@pytest.mark.parametrize("far", [1e6, -1e6])
def test_no_nan_far_from_data(fitted, far):
    cond = fitted.condition([0, 1, 2], [3, 4])
    q = np.array([far, 0.5 * far, -far])
    h = cond.responsibilities(q[None])
    assert np.all(np.isfinite(h)) and np.isclose(h.sum(), 1.0)
    assert np.all(np.isfinite(cond.predict(q[None])))
    assert np.all(np.isfinite(cond.predict_one(q)))
    mean, cov = cond.predict(q[None], return_cov=True)
    assert np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))


def test_responsibilities_are_log_sum_exp_normalised(fitted):
    cond = fitted.condition([0, 1], [2, 3, 4])
    X = np.random.default_rng(4).normal(size=(30, 2)) * 50
    log_h = log_responsibilities(X, cond.log_norm, cond.means_in, cond.prec_chol)
    np.testing.assert_allclose(np.exp(log_h).sum(axis=1), 1.0, atol=1e-12)


def test_joint_density_matches_scipy_in_5d(fitted):
    X = _data(20, seed=5)
    ref = np.log(
        sum(
            p * multivariate_normal(m, c).pdf(X)
            for p, m, c in zip(fitted.priors_, fitted.means_, fitted.covariances_, strict=True)
        )
    )
    np.testing.assert_allclose(fitted.score_samples(X), ref, atol=1e-9)


def test_fit_is_seeded():
    a = GMR(n_components=3, random_state=7).fit(_data(500))
    b = GMR(n_components=3, random_state=7).fit(_data(500))
    np.testing.assert_array_equal(a.means_, b.means_)


def test_recovers_linear_regression():
    rng = np.random.default_rng(6)
    x = rng.uniform(-1, 1, size=(2000, 2))
    y = x @ np.array([[1.0, -2.0, 0.5], [0.3, 0.2, -1.0]]) + 0.01 * rng.normal(size=(2000, 3))
    m = GMR(n_components=1).fit(np.hstack([x, y])).precompute([0, 1])
    np.testing.assert_allclose(m.predict(x[:50]), y[:50], atol=0.05)


def test_errors():
    with pytest.raises(RuntimeError, match="not fitted"):
        GMR().condition([0])
    m = GMR(n_components=2).fit(_data(300))
    with pytest.raises(RuntimeError, match="precompute"):
        m.predict(np.zeros((1, 2)))
    with pytest.raises(ValueError, match="disjoint"):
        condition(m.priors_, m.means_, m.covariances_, [0, 1], [1, 2])
    with pytest.raises(ValueError, match="n_samples"):
        GMR(n_components=10).fit(np.zeros((3, 2)))
    with pytest.raises(ValueError, match="positive definite"):
        condition(m.priors_, m.means_, -m.covariances_, [0], [1])
