"""SEDS: analytic gradients, stability by construction, accuracy on curved 2D/3D shapes."""

import numpy as np
import pytest
from scipy.optimize import check_grad

from models.gmr import condition
from models.seds import SEDS, SedsShapes, likelihood_objective, mse_objective, unpack
from models.selection import velocity_metrics
from tests._shapes import SHAPES_EUCLIDEAN as SHAPES
from tests._shapes import make_demos, split, stack

# Thresholds (measured with K=6, max_iter=500 and set with margin): velocity RMSE relative to
# the mean demonstrated speed of the shape, and mean |1 - cos|.
MSE_LIMITS = {"train_rel_rmse": 0.15, "test_rel_rmse": 0.40, "train_dir": 0.03, "test_dir": 0.10}
LIK_LIMITS = {"train_rel_rmse": 0.25, "test_rel_rmse": 0.50, "train_dir": 0.20, "test_dir": 0.25}
LIKELIHOOD_SHAPES = ("c_shape", "spiral")


def _fit(name, objective):
    train, test = split(make_demos(name))
    X, V = stack(train)
    model = SEDS(n_components=6, objective=objective, max_iter=500, random_state=0).fit(X, V)
    return model, train, test


@pytest.fixture(scope="module")
def fits():
    out = {(s, "mse"): _fit(s, "mse") for s in SHAPES}
    out.update({(s, "likelihood"): _fit(s, "likelihood") for s in LIKELIHOOD_SHAPES})
    return out


@pytest.mark.parametrize("objective", [mse_objective, likelihood_objective])
@pytest.mark.parametrize("d", [2, 3])
def test_analytic_gradient(objective, d):
    rng = np.random.default_rng(d)
    shapes = SedsShapes(3, d, objective is likelihood_objective)
    theta = 0.5 * rng.normal(size=sum(shapes.sizes))
    Z, U = rng.normal(size=(60, d)), rng.normal(size=(60, d))
    err = check_grad(
        lambda t: objective(t, Z, U, shapes, 0.01)[0],
        lambda t: objective(t, Z, U, shapes, 0.01)[1],
        theta,
        epsilon=1e-6,
    )
    scale = np.linalg.norm(objective(theta, Z, U, shapes, 0.01)[1])
    assert err < 1e-4 * max(scale, 1.0)


def test_every_parameter_vector_is_stable():
    rng = np.random.default_rng(0)
    shapes = SedsShapes(5, 4, False)
    for _ in range(50):
        A = unpack(3.0 * rng.normal(size=sum(shapes.sizes)), shapes, 1e-3)["A"]
        assert np.all(np.linalg.eigvalsh(A + A.transpose(0, 2, 1)) <= -2e-3 + 1e-12)


def _report(name, objective, model, train, test):
    X, V = stack(train)
    Xt, Vt = stack(test)
    speed = np.mean(np.linalg.norm(V, axis=1))
    tr, te = velocity_metrics(model.predict(X), V), velocity_metrics(model.predict(Xt), Vt)
    row = {
        "train_rel_rmse": tr["velocity_rmse"] / speed,
        "test_rel_rmse": te["velocity_rmse"] / speed,
        "train_dir": tr["direction_error"],
        "test_dir": te["direction_error"],
    }
    print(
        f"\n[seds {objective:10s} {name:8s}] train rmse {tr['velocity_rmse']:.4g} "
        f"({row['train_rel_rmse']:.3f} rel) dir {row['train_dir']:.4f} | test rmse "
        f"{te['velocity_rmse']:.4g} ({row['test_rel_rmse']:.3f} rel) dir {row['test_dir']:.4f} "
        f"| fit {model.fit_time_:.2f} s, {model.n_iter_} it"
    )
    return row


@pytest.mark.parametrize(
    ("name", "objective"),
    [(s, "mse") for s in SHAPES] + [(s, "likelihood") for s in LIKELIHOOD_SHAPES],
)
def test_accuracy_per_shape(fits, name, objective):
    row = _report(name, objective, *fits[(name, objective)])
    limits = MSE_LIMITS if objective == "mse" else LIK_LIMITS
    for key, limit in limits.items():
        assert row[key] < limit, (name, objective, key, row[key])


@pytest.mark.parametrize(
    ("name", "objective"),
    [(s, "mse") for s in SHAPES] + [(s, "likelihood") for s in LIKELIHOOD_SHAPES],
)
def test_stability_conditions_and_random_starts(fits, name, objective):
    model, train, _ = fits[(name, objective)]
    P = model.lyapunov_matrix_  # learned quadratic Lyapunov function (identity if Euclidean)
    assert np.all(np.linalg.eigvalsh(P) > 0)
    PA = P @ model.A_
    assert np.all(np.linalg.eigvalsh(PA + PA.transpose(0, 2, 1)) < 0)
    assert model.is_stable()
    np.testing.assert_allclose(model.b_, -np.einsum("kij,j->ki", model.A_, model.attractor_))
    X, _ = stack(train)
    lo, hi = X.min(axis=0), X.max(axis=0)
    extent = hi - lo
    rng = np.random.default_rng(1)
    x0 = (lo + hi) / 2 + rng.uniform(-1.5, 1.5, size=(100, X.shape[1])) * extent
    traj = model.rollout(x0, train[0].dt, 15000)
    final = np.linalg.norm(traj[-1] - model.attractor_, axis=1)
    assert np.all(np.isfinite(traj))
    assert final.max() < 1e-3 * np.linalg.norm(extent)
    # continuous-time Lyapunov derivative dV/dt = 2 (x - x*)^T P f(x) < 0 over the whole box
    pts = (lo + hi) / 2 + rng.uniform(-1.5, 1.5, size=(5000, X.shape[1])) * extent
    assert np.all(np.sum(((pts - model.attractor_) @ P) * model.predict(pts), axis=1) < 0)


def test_joint_gmm_is_consistent_with_regression(fits):
    model, train, _ = fits[("spiral", "mse")]
    d = model.n_dims_
    cov = model.covariances_
    assert model.means_.shape == (6, 2 * d) and cov.shape == (6, 2 * d, 2 * d)
    assert np.all(np.linalg.eigvalsh(cov) > 0)
    np.testing.assert_allclose(cov[:, d:, :d], model.A_ @ cov[:, :d, :d], atol=1e-12)
    # GMR of the joint GMM (eq. 5) reproduces predict()
    cond = condition(model.priors_, model.means_, cov, list(range(d)), list(range(d, 2 * d)))
    X, _ = stack(train)
    np.testing.assert_allclose(cond.predict(X[::50]), model.predict(X[::50]), atol=1e-8)


def test_attractor_and_rollout_shapes():
    train, _ = split(make_demos("c_shape", n_samples=300))
    X, V = stack(train)
    goal = np.array([5.0, -3.0])
    m = SEDS(n_components=3, max_iter=100).fit(X + goal, V, attractor=goal)
    np.testing.assert_allclose(m.predict(goal[None]), 0.0, atol=1e-12)
    assert m.rollout(X[0] + goal, 0.01, 10).shape == (11, 2)
    assert m.rollout(X[:4] + goal, 0.01, 10).shape == (11, 4, 2)
    one = m.rollout(X[0] + goal, 0.01, 10)
    np.testing.assert_allclose(m.rollout(X[:1] + goal, 0.01, 10)[:, 0], one, atol=1e-12)


def test_auto_components_uses_bic():
    train, _ = split(make_demos("angle", n_samples=300))
    X, V = stack(train)
    m = SEDS(n_components="auto", max_iter=50, max_auto_components=5).fit(X, V)
    assert 1 <= m.n_components_ <= 5 and m.A_.shape == (m.n_components_, 2, 2)
    assert m.is_stable()


def test_subsampling_is_seeded():
    train, _ = split(make_demos("bent", n_samples=600))
    X, V = stack(train)
    a = SEDS(n_components=2, max_iter=30, max_samples=500, random_state=3).fit(X, V)
    b = SEDS(n_components=2, max_iter=30, max_samples=500, random_state=3).fit(X, V)
    np.testing.assert_array_equal(a.A_, b.A_)


def test_input_errors():
    X = np.zeros((10, 2))
    with pytest.raises(ValueError, match="objective"):
        SEDS(objective="nope").fit(X, X)
    with pytest.raises(ValueError, match="n_samples, n_dims"):
        SEDS().fit(X, X[:, :1])
    with pytest.raises(ValueError, match="attractor"):
        SEDS().fit(X, X, attractor=np.zeros(3))
    with pytest.raises(RuntimeError, match="not fitted"):
        SEDS().predict(X)
