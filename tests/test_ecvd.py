"""ECVD descriptors, detractor fields (section 2.2) and the finger goal (section 2.1)."""

import numpy as np
import pytest

from models.dmp import DMP, SupervisedReach, TaskFrames
from models.ecvd import (
    ECVDs,
    FingerDetractor,
    HandDetractor,
    StrengthProfile,
    box_descriptors,
    contact_plane,
    edge_descriptors,
    edge_offsets,
    finger_forces,
    hand_forces,
    nadaraya_watson_weights,
)


def min_jerk(u):
    u = np.clip(u, 0.0, 1.0)
    return 10 * u**3 - 15 * u**4 + 6 * u**5


def test_descriptor_type_normalises_and_selects():
    d = ECVDs(np.zeros((3, 3)), [[2.0, 0, 0], [0, 3.0, 0], [0, 0, -1.0]], [0, 1, 1])
    np.testing.assert_allclose(np.linalg.norm(d.directions, axis=1), 1.0)
    assert len(d.select(1)) == 2 and len(d.select(1, keep=False)) == 1
    assert d.segments(0.01).shape == (3, 2, 3)
    with pytest.raises(ValueError):
        ECVDs(np.zeros((1, 3)), np.zeros((1, 3)), [0])
    box = box_descriptors([0, 0, 0], [0.1, 0.2, 0.3], spacing=0.05)
    assert np.all(np.abs(box.positions) <= np.array([0.05, 0.1, 0.15]) + 1e-12)


def test_edge_offset_is_orthogonal_to_edge_and_weights_normalised():
    rng = np.random.default_rng(7)
    d = edge_descriptors([0, 0, 0], [0.1, 0.05, 0.0], 20, rng=rng, direction_noise=0.1)
    q = rng.normal(size=(5, 3))
    off = edge_offsets(q, np.broadcast_to(d.positions, (5, 20, 3)), d.directions)
    np.testing.assert_allclose(np.sum(off * d.directions, axis=-1), 0.0, atol=1e-12)
    r = nadaraya_watson_weights(np.broadcast_to(d.positions, (5, 20, 3)), 1e3 * q, np.ones(3))
    np.testing.assert_allclose(r.sum(axis=-1), 1.0)  # no 0/0 far from every descriptor


def test_single_descriptor_forces_match_potential_gradients():
    """c_i are (minus) derivatives of the stated potentials, checked by finite differences."""
    v, e = np.array([[0.0, 0, 0]]), np.array([[0.0, 0, 1.0]])
    rho, sig = 2.0, 0.05
    q = np.array([0.03, 0.01, 0.2])
    eps = 1e-7
    pot = lambda p: rho * np.exp(-0.5 * np.sum(edge_offsets(p, v, e) ** 2) / sig**2)  # noqa: E731
    grad = np.array([(pot(q + eps * k) - pot(q - eps * k)) / (2 * eps) for k in np.eye(3)])
    np.testing.assert_allclose(hand_forces(q, v, e, rho, sig)[0], -grad, rtol=1e-6, atol=1e-9)
    d = np.linalg.norm(edge_offsets(q, v, e))
    sig_c = 0.1
    fpot = lambda dd: rho / (1 + np.exp(dd / sig_c**2))  # noqa: E731
    np.testing.assert_allclose(
        finger_forces(q, v, e, rho, sig_c)[0],
        -(fpot(d + eps) - fpot(d - eps)) / (2 * eps) * sig_c**2,  # paper: d/d(d_i sigma_c^-2)
        rtol=1e-6,
    )
    assert np.all(finger_forces(np.zeros(3), v, e, rho, 1e-3) >= 0)  # no overflow at d/sigma^2


def test_segment_offsets_match_the_line_within_and_are_radial_beyond():
    """With a half-length the offset is to the descriptor's segment, and the force stays the
    exact negative gradient of the potential."""
    v, e = np.array([[0.0, 0, 0]]), np.array([[1.0, 0, 0]])
    inside = np.array([0.004, 0.02, -0.01])
    np.testing.assert_allclose(edge_offsets(inside, v, e, 0.005), edge_offsets(inside, v, e))
    beyond = np.array([0.12, 0.03, 0.0])
    np.testing.assert_allclose(edge_offsets(beyond, v, e, 0.005)[0], beyond - [0.005, 0, 0])
    np.testing.assert_allclose(edge_offsets(beyond, v, e, 0.0)[0], beyond)
    rho, sig, eps = 2.0, 0.04, 1e-7

    def pot(p):
        return rho * np.exp(-0.5 * np.sum(edge_offsets(p, v, e, 0.005) ** 2) / sig**2)

    for q in (inside, beyond, np.array([-0.05, -0.01, 0.02])):
        grad = np.array([(pot(q + eps * k) - pot(q - eps * k)) / (2 * eps) for k in np.eye(3)])
        np.testing.assert_allclose(
            hand_forces(q, v, e, rho, sig, 0.005)[0], -grad, rtol=1e-5, atol=1e-9
        )
    with pytest.raises(ValueError):
        edge_offsets(inside, v, e, -0.001)


def test_lone_descriptor_whose_line_runs_past_the_hand_pushes_it_away():
    """The failure of scene 26 of seed 0 in miniature (world frame, m): an obstacle seen by
    one rim descriptor (the rest out of the view) whose edge line runs from the obstacle to
    beside the hand's approach, 12 cm away. The line's offset pushes the hand sideways
    towards the obstacle's side of the approach; the segment's pushes it away from the
    obstacle."""
    n = np.array([0.2945, 0.9556, 0.0])  # approach direction
    lateral = np.array([0.9556, -0.2945, 0.0])  # the obstacle's side of the approach
    v = np.array([[0.387, -0.191, 0.722]])
    e = np.array([[-1.0, -0.04, 0.02]])
    q = np.array([0.281, -0.253, 0.730])  # the palm, 12 cm back and to the side
    assert (v[0] - q) @ lateral > 0.08 and (v[0] - q) @ n > 0.03
    line = HandDetractor(
        ECVDs(v, e, [5]),
        strength=StrengthProfile.window(0.0, 1.0, 1.0),
        rho=3.0,
        sigma_d=0.04,
        axis=None,
    )
    seg = line.replace(half_length=0.005)
    f_line, f_seg = line.force(q[None], 0.5)[0], seg.force(q[None], 0.5)[0]
    assert f_line @ lateral > 0.0  # towards the obstacle's side
    assert f_seg @ lateral < 0.0  # away from it
    away = (q - v[0]) / np.linalg.norm(q - v[0])
    assert f_seg @ away > 0.99 * np.linalg.norm(f_seg) > 0.0  # radial from the descriptor


def test_strength_vanishes_with_phase_and_follows_window():
    st = StrengthProfile.window(0.0, 0.7, 1.0)
    a = -np.log(0.01)
    t = np.linspace(0, 1, 101)
    s = st(np.exp(-a * t))
    assert np.all(s >= 0)
    assert s[:60].min() > 0.5 and s[90:].max() < 0.2
    assert st(0.0) == 0.0
    with pytest.raises(ValueError):
        StrengthProfile(-np.ones(3), np.ones(3), np.ones(3))


@pytest.fixture
def reach():
    T = np.linspace(0.0, 1.0, 201)
    Y = np.stack([-0.4 * min_jerk(T), 0.05 * min_jerk(T / 0.7), 0 * T], axis=1)
    return SupervisedReach(n_weights_per_dim=30, regression="least_squares").fit_task(T, Y)


def _edge_across_path(frames, x_task, y_task):
    p = np.array([[x_task, y_task, -0.05], [x_task, y_task, 0.05]])
    pw = frames.to_world(p[None])[0]
    return edge_descriptors(pw[0], pw[1], 11, label=1)


@pytest.mark.parametrize("offset", [0.01, -0.01, 0.003, -0.003])
def test_hand_field_pushes_away_and_never_through_edge(reach, offset):
    s = np.array([0.1, 0.2, 0.3])
    a = np.array([1.0, 0.2, -0.1]) / np.linalg.norm([1.0, 0.2, -0.1])
    g = s + 0.4 * a + 0.05 * np.array([0, 0, 1.0])
    fr = TaskFrames.from_motion(s, g, a)
    _, Y0, _ = reach.rollout(s, g, a, dt=0.01, run_time=2.0)
    y0 = fr.to_task(Y0)[0]
    k = np.argmin(np.abs(y0[:, 0] + 0.2))
    edge_y = y0[k, 1] + offset
    hd = HandDetractor(
        _edge_across_path(fr, -0.2, edge_y),
        strength=StrengthProfile.window(0.0, 0.7, 1.0),
        rho=5.0,
        sigma_d=0.03,
    )
    _, Y1, _ = reach.rollout(s, g, a, dt=0.01, run_time=2.0, coupling=hd)
    y1 = fr.to_task(Y1)[0]
    dist = lambda yt: np.hypot(yt[:, 0] + 0.2, yt[:, 1] - edge_y)  # noqa: E731
    assert dist(y1).min() > dist(y0).min() + 0.01  # pushed away
    assert dist(y1).min() > 0.015  # never through the edge
    near = np.abs(y1[:, 0] + 0.2) < 0.03  # while passing the edge
    side = np.sign(y1[near, 1] - edge_y)
    assert near.sum() > 3 and np.all(side == side[0])  # passes on one side, never crosses
    np.testing.assert_allclose(Y1[0, -1], g, atol=5e-4)  # goal reached: s(x) -> 0
    np.testing.assert_allclose(y1[:, 2], 0.0, atol=1e-12)  # force only along Y_p


def test_goal_reached_with_strong_detractor_in_batch():
    """Strong field over the whole motion, many goals: s(x) -> 0 lets the attractor win."""
    T = np.linspace(0, 1, 101)
    Y = np.stack([min_jerk(T), 0.5 * min_jerk(T), min_jerk(T) ** 2], axis=1)
    dmp = DMP(n_weights_per_dim=20).fit(T, Y)
    rng = np.random.default_rng(8)
    clutter = ECVDs(rng.uniform(0, 1, (60, 3)), rng.normal(size=(60, 3)), np.ones(60))
    hd = HandDetractor(
        clutter,
        strength=StrengthProfile.window(0.0, 1.0, 20.0),
        rho=50.0,
        sigma_d=0.05,
        axis=None,
    )
    g = rng.uniform(0, 1, (40, 3))
    _, P0 = dmp.rollout(np.zeros((40, 3)), g, run_time=1.0)
    _, P = dmp.rollout(np.zeros((40, 3)), g, run_time=4.0, coupling=hd)
    assert np.abs(P[:, :101] - P0).max() > 0.01  # the field acted
    np.testing.assert_allclose(P[:, -1], g, atol=1e-3)


def test_finger_field_never_closes_fingers():
    """Finger DMPs (opening angles, rad) with an object edge near the fingertips."""
    T = np.linspace(0, 1, 101)
    s = min_jerk(T)
    Y = np.stack([0.3 + 0.6 * np.sin(np.pi * s) - 0.1 * s, 0.3 + 0.4 * np.sin(np.pi * s)], 1)
    dmp = DMP(n_weights_per_dim=20).fit(T, Y)
    rng = np.random.default_rng(9)
    obj = edge_descriptors(
        [0.06, 0.02, -0.05],
        [0.06, 0.02, 0.05],
        15,
        rng=rng,
        position_noise=0.003,
        direction_noise=0.05,
    )
    length = 0.08

    def fingertip(y):  # planar one-link fingers about the base, in the finger frame
        return np.stack([length * np.sin(y), length * np.cos(y), 0.0 * y], axis=-1)

    fd = FingerDetractor(
        obj, fingertip, strength=StrengthProfile.window(0.7, 1.0, 50.0), rho=5.0, sigma_c=0.1
    )
    y0 = np.array([[0.3, 0.3], [0.2, 0.5], [0.4, 0.1]])
    g = np.array([[0.2, 0.3], [0.4, 0.2], [0.1, 0.6]])
    _, P0 = dmp.rollout(y0, g, run_time=3.0)
    _, P1 = dmp.rollout(y0, g, run_time=3.0, coupling=fd)
    assert (P1 - P0).min() >= -1e-9  # only ever opens further
    assert (P1 - P0).max() > 1e-3  # and it does open
    np.testing.assert_allclose(P1[:, -1], g, atol=1e-3)
    assert np.all(fd.force(P0[:, 50], 0.5) >= 0)


@pytest.mark.parametrize("phi0, y0", [(0.3, 0.05), (-0.5, 0.08), (0.0, 0.06)])
def test_contact_plane_recovers_known_plane(phi0, y0):
    rng = np.random.default_rng(10)
    xs = rng.uniform(-0.05, 0.05, 200)
    zs = rng.uniform(-0.03, 0.03, 200)
    v = np.stack([xs, y0 + np.tan(phi0) * xs, zs], 1) + rng.normal(0, 0.002, (200, 3))
    e = np.array([np.cos(phi0), np.sin(phi0), 0.0]) + rng.normal(0, 0.05, (200, 3))
    e *= rng.choice([-1.0, 1.0], (200, 1))  # edge directions have no sign
    # far-away clutter gets negligible weight
    clutter_v = rng.uniform(0.3, 0.5, (50, 3))
    clutter_e = rng.normal(size=(50, 3))
    phi, p_y, w = contact_plane(
        np.vstack([v, clutter_v]), np.vstack([e, clutter_e]), sigma=(0.05, 0.1, 0.05)
    )
    assert abs(phi - phi0) < 0.02
    assert abs(p_y - y0) < 2e-3
    assert w[200:].sum() < 1e-6
