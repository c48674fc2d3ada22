"""Gated DS (fixation, then a saccade): closed forms, learned timing, stability, direction."""

import numpy as np
import pytest

from models.gated import GatedDS, gate, phase_at, saccade_onsets
from models.model_io import load_model, save_model
from tests._shapes import make_cds_demos

SACCADE_S = 0.06


@pytest.fixture(scope="module")
def demos():
    return make_cds_demos(n_demos=8, dt=0.01, gaze_fraction=0.45, seed=3, saccade_s=SACCADE_S)


def _stack(demos):
    X = np.vstack([d["xi_e"] for d in demos])
    V = np.vstack([np.gradient(d["xi_e"], d["dt"], axis=0) for d in demos])
    t = np.concatenate([np.arange(len(d["xi_e"])) * d["dt"] for d in demos])
    return X, V, t


@pytest.fixture(scope="module")
def model(demos):
    X, V, t = _stack(demos)
    return GatedDS(n_components=2, lyapunov="euclidean", direction_weight=0.0).fit(X, V, t)


def test_phase_closed_form_and_gate_limits():
    t = np.linspace(0.0, 3.0, 301)
    a = phase_at(t, 2.0, 0.25)
    # a_dot = k (1 - a) by finite differences
    np.testing.assert_allclose(np.gradient(a, t)[1:-1], 2.0 * (1.0 - a)[1:-1], rtol=2e-3)
    assert a[0] == pytest.approx(0.25)
    g = gate(np.linspace(0.0, 1.0, 101), 0.6, 0.02)
    assert np.all(g > 0) and g[-1] == pytest.approx(1.0)
    assert np.all(np.diff(g) > 0) and g[0] < 1e-10
    assert gate(0.6, 0.6, 0.02) == pytest.approx(0.5 * (1 + np.exp(-0.4 / 0.02)))


def test_onsets_are_the_first_fast_samples():
    t = np.tile(np.arange(10) * 0.1, 2)
    speed = np.r_[np.zeros(3), 1.0, 5.0, np.zeros(5), np.zeros(6), 2.0, 10.0, 1.0, 0.0]
    np.testing.assert_allclose(saccade_onsets(t, speed, np.array([0, 10]), 0.2), [0.4, 0.7])


def test_gate_opens_at_the_mean_saccade_onset(model, demos):
    onsets = [(0.45 * (len(d["xi_e"]) - 1) * d["dt"] - SACCADE_S) for d in demos]
    t_on = model.onset_times_
    assert abs(np.mean(t_on) - np.mean(onsets)) < 0.02  # the first fast sample of each saccade
    a_half = model.threshold_
    assert model.gate(a_half) == pytest.approx(0.5, abs=1e-6)
    assert model.phase(np.mean(t_on)) == pytest.approx(a_half)


def test_rollout_holds_then_saccades(model, demos):
    d = demos[0]
    xs, a = model.rollout(d["xi_e"][0], 0.001, 3000)
    dist = np.linalg.norm(xs, axis=1) / np.linalg.norm(xs[0])
    t = np.arange(len(xs)) * 0.001
    t_on = float(np.mean(model.onset_times_))
    # held to within 1 % until shortly before the learned onset, landed (under 10 %) soon after
    assert np.all(dist[t < t_on - 0.05] > 0.99)
    t_land = t[np.argmax(dist < 0.1)]
    assert t_on < t_land < t_on + 0.15
    assert dist[-1] < 1e-3
    assert np.all(np.diff(a) > 0)


def test_direction_is_the_fields_and_stability_holds(model):
    rng = np.random.default_rng(0)
    X = rng.uniform(-300, 300, size=(500, 2))
    a = rng.uniform(0, 1, size=500)
    v = model.predict(X, a)
    f = model.ds_.predict(X)
    cos = np.sum(v * f, axis=1) / (np.linalg.norm(v, axis=1) * np.linalg.norm(f, axis=1))
    np.testing.assert_allclose(cos, 1.0, atol=1e-9)
    # V of the field never increases, whatever the phase
    assert np.all(np.sum(X * v, axis=1) < 0)
    # from random starts and phases every rollout reaches the attractor
    for x0, a0 in zip(X[:10], a[:10], strict=True):
        xs, _ = model.rollout(x0, 0.002, 4000, a0=a0)
        assert np.linalg.norm(xs[-1]) < 1e-3 * np.linalg.norm(x0)


def test_without_a_phase_the_gate_is_open(model):
    """No phase: the field alone (g(1) = 1), as CDS.step without a phase steps the eye and as
    the robot's planners and the report's field plots read it (``conditional_``, ``predict``)."""
    X = np.random.default_rng(2).normal(0, 100, size=(20, 2))
    np.testing.assert_array_equal(model.predict(X), model.ds_.predict(X))
    np.testing.assert_allclose(model.predict(X, np.ones(20)), model.predict(X), rtol=1e-12)
    assert model.conditional_ is model.ds_.conditional_


def test_round_trip(tmp_path, model):
    back = load_model(save_model(tmp_path / "gated.npz", model))
    rng = np.random.default_rng(1)
    X, a = rng.normal(0, 100, size=(50, 2)), rng.uniform(size=50)
    np.testing.assert_array_equal(back.predict(X, a), model.predict(X, a))
    assert back.get_params() == model.get_params()


def test_input_errors(demos):
    X, V, t = _stack(demos)
    with pytest.raises(ValueError, match="t must be"):
        GatedDS().fit(X, V, t[:-1])
    with pytest.raises(ValueError, match="min_gate"):
        GatedDS(min_gate=1.5).fit(X, V, t)
    with pytest.raises(RuntimeError, match="not fitted"):
        GatedDS().predict(X, t)
