"""Rest-posture model P(q | x) with GMR."""

import numpy as np
import pytest

from models.rest_posture import JOINT_NAMES, RestPostureModel


def _posture(x):
    """A smooth, nonlinear ground-truth map from hand position (m) to 4 rest joints (rad)."""
    return np.stack(
        [
            0.3 * np.tanh(4 * (x[:, 0] - 0.3)),
            0.5 * x[:, 1] + 0.2 * x[:, 0] * x[:, 1],
            0.4 + 0.8 * x[:, 2] - 0.3 * x[:, 1] ** 2,
            0.6 * np.sin(2.0 * x[:, 0]) + 0.2 * x[:, 2],
        ],
        axis=1,
    )


@pytest.fixture(scope="module")
def data():
    rng = np.random.default_rng(0)
    x = rng.uniform([0.1, -0.3, -0.1], [0.5, 0.3, 0.3], size=(3000, 3))
    return x, _posture(x) + 0.005 * rng.normal(size=(3000, 4))


def test_predicts_held_out_postures(data):
    x, q = data
    model = RestPostureModel(n_components=8).fit(x[:2000], q[:2000])
    err = np.abs(model.predict(x[2000:]) - _posture(x[2000:]))
    assert len(JOINT_NAMES) == 4
    assert err.mean() < 0.02 and err.max() < 0.15  # rad


def test_single_and_batch_agree(data):
    x, q = data
    model = RestPostureModel(n_components=3).fit(x, q)
    batch = model.predict(x[:5])
    assert batch.shape == (5, 4)
    for xi, b in zip(x[:5], batch, strict=True):
        np.testing.assert_allclose(model.predict(xi), b, atol=1e-12)


def test_errors(data):
    x, q = data
    with pytest.raises(RuntimeError, match="not fitted"):
        RestPostureModel().predict(x[:1])
    with pytest.raises(ValueError, match="x must be"):
        RestPostureModel().fit(x[:, :2], q)
    with pytest.raises(ValueError, match="samples"):
        RestPostureModel().fit(x[:10], q[:9])
