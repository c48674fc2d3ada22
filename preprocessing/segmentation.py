"""Segmentation of a trial: motion onset, grasp and the normalised phase s.

Onset: the hand speed |v(t)| (m/s, from the stereo spline's derivative) first exceeds a
threshold for a minimum time after the start cue; since a reach starts with zero velocity and
acceleration, the speed grows as (t - t_onset)^2 there (minimum jerk, Flash & Hogan 1985:
v(s) = 30 D/T s^2 (1 - s)^2), so sqrt(|v|) is a quadratic in t that vanishes at the onset. The
quadratic is fitted between two fractions of the peak speed on the rising flank and its root is
the onset (exact for a minimum-jerk start, and free of the threshold's delay).

Grasp: the ``grasped`` event (master clock); without it, the first time after the peak speed at
which the hand is within ``at_target_m`` of the target and the hand DoF have covered
``closed_fraction`` of their way from the widest opening to the final (grasp) posture.

Phase: s = (t - t_onset) / (t_grasp - t_onset) in [0, 1] (eq. 1 of the CDS paper's time
normalisation).
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np

from models.min_jerk import min_jerk, min_jerk_inverse


class SegmentationError(ValueError):
    """No motion onset or grasp could be found."""


def first_sustained(mask: np.ndarray, n_min: int) -> int:
    """Index of the first sample that starts a run of at least ``n_min`` True values, or -1."""
    if n_min <= 1:
        idx = np.flatnonzero(mask)
        return int(idx[0]) if idx.size else -1
    m = np.concatenate([[False], mask, [False]]).astype(np.int8)
    starts = np.flatnonzero(np.diff(m) == 1)
    ends = np.flatnonzero(np.diff(m) == -1)
    long = np.flatnonzero(ends - starts >= n_min)
    return int(starts[long[0]]) if long.size else -1


def detect_onset(
    t: np.ndarray,
    speed: np.ndarray,
    t_cue: float,
    threshold: float,
    min_motion_s: float,
    fit_fractions: tuple[float, float],
    velocity: np.ndarray | None = None,
) -> float:
    """Motion onset (s, master clock) from hand speed ``speed`` (m/s) on a uniform grid ``t``.

    With ``velocity`` (n, 3) m/s, the quadratic is fitted to the velocity's component along the
    early movement direction (the direction at the upper fit fraction) instead of the speed:
    the norm of a noisy velocity is biased upwards near rest, the component is not.
    """
    after = t >= t_cue
    if not after.any():
        raise SegmentationError("no hand data after the start cue")
    dt = float(t[1] - t[0])
    i0 = int(np.flatnonzero(after)[0])
    n_min = max(round(min_motion_s / dt), 1)
    j = first_sustained(speed[i0:] > threshold, n_min)
    if j < 0:
        raise SegmentationError(
            f"no motion: hand speed never exceeds {threshold:g} m/s for {min_motion_s:g} s "
            f"after the start cue (max {float(np.max(speed[i0:])):.3f} m/s)"
        )
    i_cross = i0 + j
    # peak of this movement: the maximum before the speed falls back below the threshold
    below = np.flatnonzero(speed[i_cross:] < threshold)
    i_stop = i_cross + (int(below[0]) if below.size else speed.size - i_cross)
    i_peak = i_cross + int(np.argmax(speed[i_cross:i_stop]))
    v_peak = float(speed[i_peak])
    lo, hi = fit_fractions
    rising = speed[i0 : i_peak + 1]
    above_hi = np.flatnonzero(rising >= hi * v_peak)
    i_hi = i0 + int(above_hi[0])
    below_lo = np.flatnonzero(speed[i0:i_hi] <= lo * v_peak)
    i_lo = i0 + (int(below_lo[-1]) if below_lo.size else 0)
    if velocity is not None:
        u = velocity[i_hi] / max(float(np.linalg.norm(velocity[i_hi])), 1e-12)
        along = velocity @ u
        below_lo = np.flatnonzero(along[i0:i_hi] <= lo * v_peak)
        i_lo = i0 + (int(below_lo[-1]) if below_lo.size else 0)
    else:
        along = speed
    sel = slice(i_lo, i_hi + 1)
    tt, yy = t[sel], np.sqrt(np.maximum(along[sel], 0.0))
    onset = np.nan
    if tt.size >= 4:
        tc = tt[0]
        c2, c1, c0 = np.polyfit(tt - tc, yy, 2)
        roots = np.roots([c2, c1, c0])
        real = roots[np.isreal(roots)].real + tc
        cand = real[(real <= tt[0] + 1e-9) & (real >= t_cue - 0.5)]
        if cand.size:
            onset = float(cand.max())
    if not np.isfinite(onset) and tt.size >= 2:
        c1, c0 = np.polyfit(tt, yy, 1)
        if c1 > 0:
            onset = float(-c0 / c1)
    if not np.isfinite(onset):
        onset = float(t[i_lo])
    return float(np.clip(onset, t_cue, t[i_cross]))


def detect_grasp_fallback(
    t: np.ndarray,
    dist_to_target: np.ndarray,
    hand_dof: np.ndarray,
    t_after: float,
    at_target_m: float,
    closed_fraction: float,
) -> float:
    """Grasp time (s) without a ``grasped`` event: hand at the target and the glove closed.

    ``t`` uniform grid (s), ``dist_to_target`` (n,) m, ``hand_dof`` (n, 9) rad; only times after
    ``t_after`` (the peak speed) count.
    """
    q_end = hand_dof[-1]
    d = np.linalg.norm(hand_dof - q_end, axis=1)
    after = t >= t_after
    if not after.any():
        raise SegmentationError("no data after the peak hand speed")
    i_open = int(np.flatnonzero(after)[0]) + int(np.argmax(d[after]))
    d_open = d[i_open]
    closing = np.zeros(t.size, dtype=bool)
    if d_open > 0:
        closing[i_open:] = (1.0 - d[i_open:] / d_open) >= closed_fraction
    ok = after & closing & (dist_to_target <= at_target_m)
    idx = np.flatnonzero(ok)
    if not idx.size:
        raise SegmentationError(
            f"no grasp: no 'grasped' event and the hand never is within {at_target_m:g} m of "
            f"the target with the glove closed"
        )
    return float(t[idx[0]])


def phase(t: np.ndarray, t_onset: float, t_grasp: float) -> np.ndarray:
    """Normalised phase s = (t - t_onset) / (t_grasp - t_onset), clipped to [0, 1]."""
    return np.clip((np.asarray(t, dtype=float) - t_onset) / (t_grasp - t_onset), 0.0, 1.0)


def via_shape(u: np.ndarray, u_v: float) -> np.ndarray:
    """The via-point correction g(u) of a minimum-jerk path through a via-point at ``u_v``.

    Flash & Hogan (1985): a minimum-jerk path through one via-point is a quintic on each side of
    the via time with derivatives 1..4 continuous there, i.e. ``c3 u^3 + c4 u^4 + c5 u^5 +
    (u - u_v)_+^5``; rest at u = 0 holds by construction and (c3, c4, c5) make g, g', g''
    vanish at u = 1. Every such path is ``p0 + D h(u) + P g(u)`` with vectors D and P.
    """
    a = np.array([[1.0, 1.0, 1.0], [3.0, 4.0, 5.0], [6.0, 12.0, 20.0]])
    w = 1.0 - u_v
    rhs = -np.array([w**5, 5 * w**4, 20 * w**3])
    c3, c4, c5 = np.linalg.solve(a, rhs)
    u = np.clip(u, 0.0, 1.0)
    return c3 * u**3 + c4 * u**4 + c5 * u**5 + np.maximum(u - u_v, 0.0) ** 5


def _min_jerk_time(h: np.ndarray) -> np.ndarray:
    """:func:`models.min_jerk.min_jerk_inverse` with the fits' table (2001 points, 3 Newton
    steps: about 1e-12 from the exact inverse)."""
    return min_jerk_inverse(h, n_table=2001, n_newton=3, min_slope=1e-9)


SHAPE_BOUNDS = (1.0, 8.0)
"""Bounds of the beta-bell end shape b (1: an end at a finite speed)."""

LOGNORMAL = float("inf")
"""The start shape that stands for the sigma-lognormal speed profile (Plamondon 1995): its speed
rises from rest flatter than any power (t - t_onset)^(a-1)."""

SIGMA_BOUNDS = (0.1, 1.0)
"""Bounds of the sigma-lognormal's log-time sd (0.1: a nearly symmetric bell; 1: a peak early
in a long deceleration)."""

SIGMA_GRID = tuple(float(v) for v in np.geomspace(*SIGMA_BOUNDS, 7))
"""The sds at which a trial's lognormal residual is profiled, to pool the sd over a subject's
trials (:func:`pooled_sd`)."""

SIGMA_START = 0.15
"""The log-time sd of the lognormal nearest to minimum jerk (least squares over the reach), the
warm start of a lognormal fit from a minimum-jerk one."""


def _lognormal_progress(u: np.ndarray, sigma: float, quantile: float) -> np.ndarray:
    """Progress of a sigma-lognormal reach of log-time sd ``sigma`` at u = (t - t_onset) / T:
    the onset is its ``quantile`` of distance and t_onset + T / 2 its median, i.e.
    (t - t0) / T = u + k e^(sigma z_q), k = 1 / (2 (1 - e^(sigma z_q))), z_q = ndtri(quantile);
    0 before the onset, the fraction of the way beyond it after."""
    from scipy.special import ndtr, ndtri

    e = float(np.exp(sigma * ndtri(quantile)))
    k = 0.5 / (1.0 - e)
    z = np.log(np.maximum(u, 0.0) / k + e) / sigma
    return np.maximum(ndtr(z) - quantile, 0.0) / (1.0 - quantile)


def reach_progress(
    u: np.ndarray, shape: tuple[float, float] | None, onset_quantile: float = 1e-4
) -> np.ndarray:
    """Progress of a reach at normalised time u: minimum jerk (``shape`` None), the
    beta-bell speed profile ``u^(a-1) (1-u)^(b-1)`` of ``shape`` = (a, b), whose cumulative is
    the regularised incomplete beta function (minimum jerk is (3, 3)), or for a = ``LOGNORMAL``
    the sigma-lognormal of sd b whose onset is its ``onset_quantile`` of distance
    (:func:`_lognormal_progress`)."""
    from scipy.special import betainc

    if shape is not None and shape[0] == LOGNORMAL:
        return _lognormal_progress(u, shape[1], onset_quantile)
    u = np.clip(u, 0.0, 1.0)
    return min_jerk(u) if shape is None else betainc(shape[0], shape[1], u)


def _reach_residual(
    theta, t: np.ndarray, xyz: np.ndarray, via: bool, a_start: float | None, onset_quantile: float
) -> np.ndarray:
    """Residuals (n, 3) m of the reach model at ``theta`` = (t_onset, T[, u_v][, log shape]),
    its linear parameters solved exactly."""
    t0, T = theta[0], theta[1]
    u_v = theta[2] if via else None
    shape = None if a_start is None else (a_start, float(np.exp(theta[-1])))
    u = (t - t0) / T
    h = reach_progress(u, shape, onset_quantile)
    cols = [np.ones_like(t), h]
    if via:  # the via-point path in minimum-jerk time, visited with the profile's timing
        cols.append(via_shape(u if shape is None else _min_jerk_time(h), u_v))
    design = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(design, xyz, rcond=None)
    return xyz - design @ coef


def _reach_sse(theta, t, xyz, via: bool, a_start: float | None, onset_quantile: float = 1e-4):
    T = theta[1]
    if T <= 0.05 or (via and not 0.15 < theta[2] < 0.85):
        return np.inf
    lo, hi = SIGMA_BOUNDS if a_start == LOGNORMAL else SHAPE_BOUNDS
    if a_start is not None and not lo <= np.exp(theta[-1]) <= hi:
        return np.inf
    r = _reach_residual(theta, t, xyz, via, a_start, onset_quantile)
    return float(np.einsum("nd,nd->", r, r))


def _lognormal_search(
    x0: np.ndarray,
    t: np.ndarray,
    xyz: np.ndarray,
    via: bool,
    fixed: list[float],
    onset_quantile: float,
) -> tuple[float, np.ndarray]:
    """(sse, theta) of the sigma-lognormal fit from ``x0`` by bounded least squares
    (trust-region reflective; its onset, duration and sd trade against each other along a
    narrow valley, which Nelder-Mead leaves unconverged)."""
    from scipy.optimize import least_squares

    lo = [-np.inf, 0.05] + ([0.15] if via else []) + [np.log(SIGMA_BOUNDS[0])] * (not fixed)
    hi = [np.inf, np.inf] + ([0.85] if via else []) + [np.log(SIGMA_BOUNDS[1])] * (not fixed)
    lo, hi = np.array(lo[: len(x0)]), np.array(hi[: len(x0)])
    x0 = np.clip(x0, lo + 1e-6, hi - 1e-6)
    res = least_squares(
        lambda th: _reach_residual([*th, *fixed], t, xyz, via, LOGNORMAL, onset_quantile).ravel(),
        x0,
        bounds=(lo, hi),
        x_scale=np.array([0.01, 0.05] + [0.05] * via + [0.1] * (not fixed))[: len(x0)],
        xtol=1e-10,
        ftol=1e-12,
    )
    return 2.0 * float(res.cost), np.concatenate([res.x, fixed])


class ReachFit(NamedTuple):
    """One reach fit: onset (s, master clock), duration T (s), rms residual per axis (m), the
    (a, b) speed-profile shape ((``LOGNORMAL``, sigma) for a sigma-lognormal, whose T is twice
    its onset-to-median time), and the winner's model (via-point or not) and parameters (for a
    warm start)."""

    t_onset: float
    T: float
    rms: float
    shape: tuple[float, float]
    via: bool
    theta: tuple[float, ...]


def fit_reach(
    t: np.ndarray,
    xyz: np.ndarray,
    t0_guess: float,
    T_guess: float,
    start_shapes: tuple[float, ...] = (),
    onset_quantile: float = 1e-4,
    end_shape: float | None = None,
) -> tuple[float, float, float, tuple[float, float]]:
    """Fit a smooth reach, straight or through one via-point, to hand samples.

    Returns (t_onset, T, rms residual per axis (m), (a, b) speed-profile shape). ``t`` (n,)
    master-clock s, ``xyz`` (n, 3) m cleaned hand samples from before the onset on. The models
    are ``p0 + D h(u)`` and ``p0 + D h(u) + P g(s(u); u_v)`` with ``u = (t - t_onset) / T``, h
    the progress of :func:`reach_progress` and s(u) = h_mj^-1(h(u)) the minimum-jerk time at
    which the via-point path (``via_shape``) is visited. Without ``start_shapes`` h is minimum
    jerk; with them, h is a beta bell whose start shape a is each of ``start_shapes`` in turn
    (a = 3: the speed grows as (t - t_onset)^2, as in minimum jerk; a = 2: linearly) and whose
    end shape b is fitted, so a skewed reach with a long deceleration is not forced into the
    symmetric minimum-jerk bell; start shape ``LOGNORMAL`` is the sigma-lognormal of fitted
    sd, whose speed never is zero after its time origin: its onset is the time it has covered
    ``onset_quantile`` of its way (:func:`_lognormal_progress`). The start shape is chosen, not
    fitted: a free one trades with the onset (a flatter start that begins earlier fits noisy
    data as well). The linear parameters are solved exactly for each (t_onset, T[, u_v][, b]),
    which Nelder-Mead searches (bounded least squares for the lognormal); the via-point model
    is kept only when BIC prefers it (its extra freedom would otherwise trade the onset for
    noise), and the start shape of least residual wins. A large
    residual tells the caller that the reach is not of this family.
    """
    fits = fit_reach_shapes(
        t, xyz, t0_guess, T_guess, start_shapes, onset_quantile=onset_quantile, end_shape=end_shape
    )
    return min(fits.values(), key=lambda f: f.rms)[:4]


def fit_reach_shapes(
    t: np.ndarray,
    xyz: np.ndarray,
    t0_guess: float,
    T_guess: float,
    start_shapes: tuple[float, ...] = (),
    init: tuple[bool, tuple[float, ...]] | None = None,
    onset_quantile: float = 1e-4,
    end_shape: float | None = None,
) -> dict[float | None, ReachFit]:
    """:func:`fit_reach` for each start shape of ``start_shapes`` (key None: minimum jerk,
    without them). Each shape searches the straight and the three via-point starts, unless
    ``init`` = (via, theta) gives a warm start (the minimum-jerk winner's): then one search from
    there, with the shape parameter's start (log b = log 3: minimum jerk; log sigma =
    log ``SIGMA_START``) appended, instead of four. With ``end_shape`` the shape parameter (b, or
    the lognormal's sigma) is that value, not fitted."""
    from scipy.optimize import minimize

    ok = np.isfinite(xyz).all(axis=1)
    t, xyz = t[ok], xyz[ok]
    n = 3 * t.size
    n_shape = 1 if start_shapes and end_shape is None else 0
    fixed = [] if end_shape is None else [float(np.log(end_shape))]

    def run(x0, via, a_start):
        if a_start == LOGNORMAL:
            return _lognormal_search(np.asarray(x0, float), t, xyz, via, fixed, onset_quantile)
        steps = ([0.05, 0.1] + ([0.1] if via else []) + [0.2] * n_shape)[: len(x0)]
        simplex = [list(x0)] + [
            [v + (steps[i] if j == i else 0.0) for j, v in enumerate(x0)] for i in range(len(x0))
        ]
        res = minimize(
            lambda th: _reach_sse([*th, *fixed], t, xyz, via, a_start, onset_quantile),
            x0=x0,
            method="Nelder-Mead",
            options={
                "xatol": 1e-5,
                "fatol": 1e-12,
                "maxiter": 800 * (1 + n_shape),
                "initial_simplex": simplex,
            },
        )
        return float(res.fun), np.concatenate([res.x, fixed])

    def bic(sse: float, via: bool) -> float:
        return n * np.log(sse / n) + ((13 if via else 9) + n_shape) * np.log(n)

    out: dict[float | None, ReachFit] = {}
    for a_start in start_shapes or (None,):
        b0 = [np.log(SIGMA_START if a_start == LOGNORMAL else 3.0)][:n_shape]
        if init is not None:
            via, th = init
            sse, th = run([*th, *b0], via, a_start)
            pick = (sse, th, via)
        else:
            cand = []
            for via, x0 in [(False, [t0_guess, T_guess, *b0])] + [
                (True, [t0_guess, T_guess, u_v, *b0]) for u_v in (0.3, 0.5, 0.7)
            ]:
                sse, th = run(x0, via, a_start)
                cand.append((bic(sse, via), sse, th, via))
            pick = min(cand, key=lambda c: c[0])[1:]
        sse, th, via = pick
        shape = (3.0, 3.0) if a_start is None else (float(a_start), float(np.exp(th[-1])))
        out[a_start] = ReachFit(
            float(th[0]), float(th[1]), float(np.sqrt(sse / n)), shape, via, tuple(map(float, th))
        )
    return out


def pooled_sd(profiles: list[dict[float, float]]) -> float:
    """The log-time sd that minimises the summed residual of a set of lognormal fits (one
    condition's trials of the lognormal subjects, :func:`preprocessing.cohort.pooled_onset_sds`):
    ``profiles`` holds each trial's residual at the sds of ``SIGMA_GRID``; the minimum of the
    parabola in log sd through the least sum and its two neighbours (a grid end when the least
    sum lies there). One trial's 3 mm noise leaves the sd loose (its minima 0.16-1.0 for the
    rig's 0.4), and with it the onset, the extrapolation to the onset quantile; the pooled
    trials share one."""
    grid = np.array(SIGMA_GRID)
    total = np.sum([[p[g] for g in SIGMA_GRID] for p in profiles], axis=0)
    i = int(np.argmin(total))
    if i in (0, grid.size - 1):
        return float(grid[i])
    x, y = np.log(grid[i - 1 : i + 2]), total[i - 1 : i + 2]
    c2, c1, _ = np.polyfit(x - x[1], y, 2)
    return float(np.exp(x[1] + np.clip(-c1 / (2 * c2), x[0] - x[1], x[2] - x[1])))
