"""CDS (Algorithm 1): convergence to the three attractors, coupling semantics, gaze-arm lag."""

import copy
import dataclasses

import numpy as np
import pytest

from models.cds import CDS, HUMAN_TIMING, CDSConfig, convergence_lag, convergence_time
from tests._shapes import make_cds_demos

HUMAN_LAG_PCT = 45.0  # Lukic et al. section III.B: 44.45 % (obstacle), 46.69 % (free)


@pytest.fixture(scope="module")
def demos():
    return make_cds_demos(n_demos=10, dt=0.01, gaze_fraction=0.45, seed=0)


@pytest.fixture(scope="module")
def model(demos):
    return CDS(CDSConfig(max_iter=300), random_state=0).fit(demos)


@pytest.fixture(scope="module")
def saccade_demos():
    return make_cds_demos(n_demos=8, dt=0.01, gaze_fraction=0.45, seed=1, saccade_s=0.06)


@pytest.fixture(scope="module")
def gated(saccade_demos):
    """The CDS with HUMAN_TIMING (gated eye, phase-aware coupling) on fixate-then-saccade demos."""
    return CDS(CDSConfig(max_iter=300, **HUMAN_TIMING), random_state=0).fit(saccade_demos)


def _roll(model, demo, factor=10):
    n = factor * len(demo["xi_e"])
    return model.rollout(demo["xi_e"][0], demo["xi_a"][0], demo["xi_h"][0], demo["dt"], n)


def _assert_at_attractors(model, r):
    """The rollout ``r`` ends within each sub-model's tolerance of its attractor."""
    assert np.linalg.norm(r.xi_e[-1]) <= model.eye_tol_
    assert np.linalg.norm(r.xi_a[-1]) <= model.arm_tol_
    assert np.linalg.norm(r.xi_h[-1]) <= model.hand_tol_


def _rollouts_and_lags(model, demos):
    """Rollouts from the demos' starts (each checked to end at the three attractors), their
    gaze-arm lags (%) and those of the demos."""
    rollouts = [_roll(model, demo) for demo in demos]
    for r in rollouts:
        _assert_at_attractors(model, r)
    lags = [model.lag(r) for r in rollouts]
    demo_lags = [convergence_lag(d["xi_e"], d["xi_a"], d["dt"]) for d in demos]
    return rollouts, lags, demo_lags


def test_sub_models_are_stable(model):
    for ds in (model.eye_field_, model.arm_, model.hand_):
        assert ds.is_stable()  # every P A_k + A_k^T P negative definite
        PA = ds.lyapunov_matrix_ @ ds.A_
        assert np.all(np.linalg.eigvalsh(PA + PA.transpose(0, 2, 1)) < 0)


def test_rollouts_reach_all_three_attractors(model, demos):
    _, lags, demo_lags = _rollouts_and_lags(model, demos)
    print(
        f"\n[cds] gaze-arm lag (5 % thresholds): rollouts {np.mean(lags):.1f} +- "
        f"{np.std(lags):.1f} %, demos {np.mean(demo_lags):.1f} %, human ~{HUMAN_LAG_PCT:.0f} %"
    )
    # the gaze leads the arm in every reproduction
    assert all(0.0 < lag < 100.0 for lag in lags)


def test_perturbed_starts_converge(model, demos):
    rng = np.random.default_rng(5)
    for _ in range(8):
        d = demos[int(rng.integers(len(demos)))]
        xe0 = d["xi_e"][0] * rng.uniform(0.3, 2.0) + rng.normal(0, 30.0, 2)
        xa0 = d["xi_a"][0] * rng.uniform(0.5, 1.5) + rng.normal(0, 0.05, 3)
        xh0 = d["xi_h"][0] + rng.normal(0, 0.2, 9)
        _assert_at_attractors(model, model.rollout(xe0, xa0, xh0, 0.01, 3000))


def test_step_is_algorithm_1(model, demos):
    d = demos[3]
    state = (d["xi_e"][0], d["xi_a"][0], d["xi_h"][0])
    dt = 0.02
    xe, xa, xh = model.step(state, dt)  # no phase: the eye's gate is open
    xe_ref = state[0] + dt * model.eye_field_.predict(state[0][None])[0]
    psi_e = np.array([[max(np.linalg.norm(xe_ref) - model.eye_deadzone_, 0.0)]])
    xa_des = model.coupling_ea_.predict(psi_e)[0] - model.offset_a_
    v_a = model.arm_.predict((state[1] - xa_des)[None])[0]
    xa_ref = state[1] + dt * model.speed_a_ * v_a
    psi_a = np.array([[np.linalg.norm(xa_ref)]])
    xh_des = model.coupling_ah_.predict(psi_a)[0] - model.offset_h_
    xh_ref = state[2] + dt * model.hand_.predict((state[2] - xh_des)[None])[0]
    np.testing.assert_allclose(xe, xe_ref, atol=1e-12)
    np.testing.assert_allclose(xa, xa_ref, atol=1e-12)
    np.testing.assert_allclose(xh, xh_ref, atol=1e-12)


def test_step_with_phase_gates_the_eye(gated, saccade_demos):
    d = saccade_demos[3]
    dt = 0.02
    assert gated.gated
    xe, _, _, a = gated.step((d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], 0.0), dt)
    g = gated.eye_gate(0.0)
    xe_ref = d["xi_e"][0] + dt * g * gated.eye_field_.predict(d["xi_e"][0][None])[0]
    np.testing.assert_allclose(xe, xe_ref, rtol=1e-10, atol=1e-12)
    assert g < 0.05  # the gaze holds at motion onset
    assert a == pytest.approx(1.0 - np.exp(-gated.eye_.rate_ * dt))


def test_gated_rollouts_hold_the_gaze_and_reach_all_three(gated, saccade_demos):
    rollouts, lags, demo_lags = _rollouts_and_lags(gated, saccade_demos)
    for r in rollouts:
        assert np.all(np.diff(r.phase) >= 0) and r.phase[0] == 0.0
    print(f"\n[cds gated] lag: rollouts {np.mean(lags):.1f} %, demos {np.mean(demo_lags):.1f} %")
    assert abs(np.mean(lags) - np.mean(demo_lags)) < 15.0


def test_step_does_not_modify_inputs(model, demos):
    state = tuple(demos[0][k][0].copy() for k in ("xi_e", "xi_a", "xi_h"))
    before = tuple(s.copy() for s in state)
    model.step(state, 0.01)
    for s, b in zip(state, before, strict=True):
        np.testing.assert_array_equal(s, b)


def test_anchored_couplings_vanish_at_the_master_attractor(model):
    np.testing.assert_allclose(model.desired_arm(np.zeros(2)), 0.0, atol=1e-12)
    np.testing.assert_allclose(model.desired_hand(np.zeros(3)), 0.0, atol=1e-12)


def _with(model, **changes):
    m = copy.copy(model)
    m.config = dataclasses.replace(model.config, **changes)
    m._finalize()
    return m


def test_alpha_modulates_arm_speed(model, demos):
    d = demos[1]
    t_slow = convergence_time(_roll(model, d).xi_a, d["dt"])
    t_fast = convergence_time(_roll(_with(model, alpha_a=2.0), d).xi_a, d["dt"])
    assert t_fast < 0.95 * t_slow  # the arm is also paced by the gaze through the coupling


def test_gaze_at_target_does_not_move(model):
    tiny = np.array([0.5 * model.eye_tol_, 0.0])
    xe, _, _ = model.step((tiny, np.full(3, 0.1), np.full(9, 0.1)), 0.01)
    np.testing.assert_array_equal(xe, tiny)


def test_without_anchoring_the_arm_stops_short(model, demos):
    """The paper's plain coupling converges to E[xi_a | 0], not to the target (see module doc)."""
    plain = _with(model, anchor_couplings=False)
    r = _roll(plain, demos[0])
    assert np.linalg.norm(r.xi_a[-1]) > 10 * model.arm_tol_


def test_convergence_lag_on_demos_matches_generator(demos):
    lags = [convergence_lag(d["xi_e"], d["xi_a"], d["dt"]) for d in demos]
    assert abs(np.mean(lags) - 45.0) < 3.0
    assert convergence_time(np.ones((5, 2)), 0.1) == np.inf


def test_bad_demos():
    good = make_cds_demos(n_demos=1)[0]
    with pytest.raises(ValueError, match="missing 'xi_h'"):
        CDS().fit([{k: v for k, v in good.items() if k != "xi_h"}])
    with pytest.raises(ValueError, match=r"'xi_a' must be"):
        CDS().fit([{**good, "xi_a": good["xi_a"][:, :2]}])
    with pytest.raises(ValueError, match="dt"):
        CDS().fit([{**good, "dt": -1.0}])
    with pytest.raises(RuntimeError, match="not fitted"):
        CDS().step((np.zeros(2), np.zeros(3), np.zeros(9)), 0.01)


def test_default_seds_options_per_part(model):
    """Every DS is guaranteed a rate of min_rate over the mean demo duration (the default 1); the
    eye keeps a small reg_covar, the arm and hand the shared one (see the module docstring)."""
    cfg = CDSConfig()
    assert cfg.min_rate == 1.0
    for part in ("eye", "arm", "hand"):
        ds = model.seds_for(part)
        assert ds.min_convergence_rate == pytest.approx(1.0 / model._duration)
        expected = cfg.eye_seds_reg_covar if part == "eye" else cfg.seds_reg_covar
        assert ds.reg_covar == expected, part
    for ds in (model.eye_field_, model.arm_, model.hand_):  # the eps in use holds the rate
        assert ds.stability_margin_ / ds.time_scale_ >= 1.0 / model._duration - 1e-12


def test_a_gated_cds_with_a_speed_profile_pickles_bit_for_bit(gated, saccade_demos):
    """The train stage's executors send the fitted CDS across processes: its arm's speed
    profile makes the SEDS fast path a closure, which the CDS's pickled state leaves out and
    rebuilds from the same arrays."""
    import pickle

    assert gated.arm_.speed_knots_ is not None and gated.gated
    back = pickle.loads(pickle.dumps(gated))
    assert hasattr(gated.arm_, "_predict_one")  # the original keeps its own
    d = saccade_demos[0]
    r1, r2 = (
        m.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], 150) for m in (gated, back)
    )
    for key in ("xi_e", "xi_a", "xi_h", "phase"):
        np.testing.assert_array_equal(getattr(r1, key), getattr(r2, key))


@pytest.mark.parametrize("which", ["model", "gated"])
def test_rollout_stops_stepping_at_rest_bit_for_bit(which, request):
    """Once every state is under its tolerance Algorithm 1 leaves it there: the rollout copies it
    to the end (the phase alone goes on) and equals stepping all the way, bit for bit."""
    m = request.getfixturevalue(which)
    d = request.getfixturevalue("saccade_demos" if which == "gated" else "demos")[0]
    n, sub = 30 * (len(d["xi_e"]) - 1), 2
    r = m.rollout(d["xi_e"][0], d["xi_a"][0], d["xi_h"][0], d["dt"], n, substeps=sub)
    state = (d["xi_e"][0].copy(), d["xi_a"][0].copy(), d["xi_h"][0].copy())
    state = (*state, 0.0) if m.gated else state
    ref = [np.empty((n + 1, k)) for k in (2, 3, 9)]
    ph = np.ones(n + 1)
    for o, s in zip(ref, state[:3], strict=True):
        o[0] = s
    ph[0] = 0.0 if m.gated else 1.0
    for t in range(n):
        for _ in range(sub):
            state = m.step(state, d["dt"] / sub)
        for o, s in zip(ref, state[:3], strict=True):
            o[t + 1] = s
        if m.gated:
            ph[t + 1] = state[3]
    assert np.linalg.norm(ref[1][-1]) <= m.arm_tol_  # it did come to rest
    for got, want in zip((r.xi_e, r.xi_a, r.xi_h, r.phase), (*ref, ph), strict=True):
        np.testing.assert_array_equal(got, want)


def _profiled(model, on: bool, seed: int = 0):
    """A copy of ``model`` whose eye field, arm and hand all have a speed profile (synthetic
    knots spanning the states' ``log sqrt(V)``, some states beyond either end) or none."""
    rng = np.random.default_rng(seed)
    m = copy.copy(model)
    for attr in ("eye_field_", "arm_", "hand_"):
        ds = copy.copy(getattr(model, attr))
        knots = None
        if on:
            d = ds.n_dims_
            scale = {2: model.eye_tol_, 3: model.arm_tol_, 9: model.hand_tol_}[d] / 1e-3
            lv = 0.5 * np.log(ds.lyapunov_value(scale * rng.normal(size=(200, d)) / np.sqrt(d)))
            lr = np.sort(np.quantile(lv, np.linspace(0.1, 0.9, 7)))
            knots = np.vstack([lr, rng.uniform(-0.7, 0.7, size=lr.size)])
        ds.speed_knots_ = knots
        ds._predict_list = ds._make_predict_list()
        ds._predict_one = ds._make_predict_one()
        if attr == "eye_field_" and model.gated:
            m.eye_ = copy.copy(model.eye_)
            m.eye_.ds_ = ds
        else:
            setattr(m, "eye_" if attr == "eye_field_" else attr, ds)
    m._finalize()
    return m


@pytest.mark.parametrize("profile", [False, True])
@pytest.mark.parametrize("which", ["model", "gated"])
def test_fast_step_matches_the_batch_predictions(which, profile, request):
    """:meth:`CDS.step` (single-state paths on floats) against Algorithm 1 assembled from the
    batch ``predict_velocities`` (numpy over the arrays), at random states well above the
    tolerances, gated (with a phase) and not, with and without speed profiles on all three
    DS: the velocities agree to 1e-12 of their size (floating-point round-off)."""
    m = _profiled(request.getfixturevalue(which), profile)
    assert (m.arm_.speed_knots_ is not None) == profile
    rng = np.random.default_rng(1)
    scales = [tol / m._cfg.rel_tol for tol in (m.eye_tol_, m.arm_tol_, m.hand_tol_)]
    dt = 0.5  # large, so that x + dt v keeps the velocities' digits
    worst = 0.0
    for _ in range(40):
        xs = [
            s * rng.uniform(0.05, 1.5) * rng.normal(size=d) / np.sqrt(d)
            for s, d in zip(scales, (2, 3, 9), strict=True)
        ]
        # past the gate's threshold: a closed gate's tiny velocities vanish in x + dt v
        phase = rng.uniform(m._gate[1], 0.999) if m.gated else None
        state = (*xs, phase) if m.gated else tuple(xs)
        out = m.step(state, dt)
        # reference: the eye first, then the arm at the new gaze (and phase), then the hand
        pv = m.predict_velocities
        ph = None if phase is None else np.array([phase])
        v_e = pv(xs[0][None], xs[1][None], xs[2][None], ph)[0][0]
        xe = xs[0] + dt * v_e
        if phase is not None:
            ph = np.array([1.0 - (1.0 - phase) * np.exp(-m.eye_.rate_ * dt)])
            assert out[3] == pytest.approx(ph[0], rel=1e-15)
        v_a = pv(xe[None], xs[1][None], xs[2][None], ph)[1][0]
        xa = xs[1] + dt * v_a
        v_h = pv(xe[None], xa[None], xs[2][None], ph)[2][0]
        for x0, x1, v in zip(xs, out[:3], (v_e, v_a, v_h), strict=True):
            assert np.linalg.norm(v) > 0
            worst = max(worst, np.max(np.abs((x1 - x0) / dt - v)) / np.max(np.abs(v)))
    assert worst < 1e-12, worst


@pytest.mark.parametrize("profile", [False, True])
def test_fast_single_state_paths_match_batch(gated, profile):
    """Each DS's and coupling's single-state path against its batch ``predict``."""
    m = _profiled(gated, profile, seed=2)
    rng = np.random.default_rng(3)
    for ds in (m.eye_field_, m.arm_, m.hand_):
        X = rng.normal(size=(50, ds.n_dims_)) * np.abs(ds.means_[:, : ds.n_dims_]).max()
        fast = np.array([ds.predict_one(x) for x in X])
        np.testing.assert_allclose(fast, ds.predict(X), rtol=1e-12, atol=1e-12 * np.abs(fast).max())
    for coupling in (m.coupling_ea_, m.coupling_ah_):
        psi = rng.uniform(0.0, 2.0, size=(50, 1)) * coupling.means_[:, 0].max()
        fast = np.array([coupling.predict_one(p) for p in psi])
        ref = coupling.predict(psi)
        np.testing.assert_allclose(fast, ref, rtol=1e-12, atol=1e-12 * np.abs(ref).max())
