"""Hand transport: minimum-jerk reach, optionally through a via-point (Flash & Hogan 1985), and
its timing by a speed profile (minimum jerk, a skewed beta bell, or a cut sigma-lognormal).

Notation: normalised time s = (t - t_onset) / T in [0, 1]; positions in the table frame (m).

* Free reach: x(s) = x0 + (xf - x0) (10 s^3 - 15 s^4 + 6 s^5), zero velocity and acceleration at
  both ends (the minimum-jerk point-to-point solution).
* Via-point reach: the minimum of the jerk integral through x(s_v) = xv is a quintic on each side
  of s_v with continuous derivatives of orders 1..4 at s_v (the Euler-Lagrange equation
  x^(6) = 0 with the Weierstrass-Erdmann corner conditions); the 12 coefficients per axis follow
  from one linear solve. The via time s_v minimises the jerk integral.

:func:`plan_obstacle_reach` places the via-point beside the obstacle and adjusts its distance so
that the realised minimum hand-obstacle distance equals the requested safety distance.

Timing (:func:`path_parameter`): the path is built in minimum-jerk time s; a reach with another
speed profile p(u) visits it at s(u) = h^-1(p(u)), h the minimum-jerk progress, so that a
straight reach covers exactly the fraction p(u) of its way at u.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar
from scipy.special import betainc, betaincinv, ndtr, ndtri

from models.min_jerk import min_jerk, min_jerk_inverse

from .config import ReachConfig


def _lognormal_span(cfg: ReachConfig) -> tuple[float, float, float, float]:
    """(q0, q1, z0, c): the cut quantiles, the start's standard score and the lognormal's time
    origin before the onset (units of T): t - t0 = T (c + u), so that the distance quantiles q0
    and q1 fall at u = 0 and u = 1."""
    q0, q1 = cfg.lognormal_quantiles
    z0, z1 = float(ndtri(q0)), float(ndtri(q1))
    c = 1.0 / np.expm1(cfg.lognormal_sigma * (z1 - z0))
    return q0, q1, z0, float(c)


def _lognormal_progress(u: np.ndarray, cfg: ReachConfig) -> np.ndarray:
    q0, q1, z0, c = _lognormal_span(cfg)
    z = np.log1p(u / c) / cfg.lognormal_sigma + z0
    return np.clip((ndtr(z) - q0) / (q1 - q0), 0.0, 1.0)


def _lognormal_inverse(p: np.ndarray, cfg: ReachConfig) -> np.ndarray:
    q0, q1, z0, c = _lognormal_span(cfg)
    z = ndtri(q0 + p * (q1 - q0))
    return np.clip(c * np.expm1(cfg.lognormal_sigma * (z - z0)), 0.0, 1.0)


#: speed profile -> (progress p(u), its inverse u(p)), on u and p in [0, 1]
_PROFILES = {
    "minimum_jerk": (lambda u, cfg: min_jerk(u), lambda p, cfg: min_jerk_inverse(p)),
    "beta": (
        lambda u, cfg: betainc(*cfg.beta_shape, u),
        lambda p, cfg: betaincinv(*cfg.beta_shape, p),
    ),
    "lognormal": (_lognormal_progress, _lognormal_inverse),
}


def profile_progress(u: np.ndarray, cfg: ReachConfig) -> np.ndarray:
    """Fraction of the reach covered at normalised time u = (t - t_onset) / T (clipped to
    [0, 1]) for the speed profile of ``cfg`` (:class:`sim.human.config.ReachConfig`)."""
    progress, _ = _PROFILES[cfg.profile]
    return progress(np.clip(np.asarray(u, dtype=float), 0.0, 1.0), cfg)


def profile_inverse(p: np.ndarray, cfg: ReachConfig) -> np.ndarray:
    """Normalised time u at which the reach has covered the fraction ``p`` (inverse of
    :func:`profile_progress`)."""
    _, inverse = _PROFILES[cfg.profile]
    return inverse(np.clip(np.asarray(p, dtype=float), 0.0, 1.0), cfg)


def path_parameter(u: np.ndarray, cfg: ReachConfig) -> np.ndarray:
    """The path parameter s of a :class:`ReachPath` (built in minimum-jerk time) at normalised
    time u: ``min_jerk(s) = profile_progress(u)``, so a straight path follows the profile
    exactly and a via-point path keeps its shape with the profile's timing. Identity for the
    minimum-jerk profile."""
    if cfg.profile == "minimum_jerk":
        return np.asarray(u, dtype=float)
    return min_jerk_inverse(profile_progress(u, cfg))


def path_time(s: float, cfg: ReachConfig) -> float:
    """Normalised time u at which the path parameter is ``s`` (inverse of
    :func:`path_parameter`)."""
    if cfg.profile == "minimum_jerk":
        return float(s)
    return float(profile_inverse(min_jerk(np.array([s])), cfg)[0])


def _deriv_row(s: float, order: int) -> np.ndarray:
    """Row r with r @ c = d^order/ds^order sum_k c_k s^k at s (k = 0..5)."""
    row = np.zeros(6)
    for k in range(order, 6):
        coef = 1.0
        for j in range(order):
            coef *= k - j
        row[k] = coef * s ** (k - order)
    return row


def via_point_coefficients(
    x0: np.ndarray, xv: np.ndarray, xf: np.ndarray, s_v: float
) -> tuple[np.ndarray, np.ndarray]:
    """Quintic coefficients (6, n_dims) of both segments of the minimum-jerk via-point path.

    Segment 1 holds for s in [0, s_v], segment 2 for s in [s_v, 1]; both in powers of global s.
    """
    A = np.zeros((12, 12))
    B = np.zeros((12, len(x0)))
    r = 0
    for order, val in ((0, x0), (1, 0.0), (2, 0.0)):
        A[r, :6] = _deriv_row(0.0, order)
        B[r] = val
        r += 1
    for order, val in ((0, xf), (1, 0.0), (2, 0.0)):
        A[r, 6:] = _deriv_row(1.0, order)
        B[r] = val
        r += 1
    A[r, :6] = _deriv_row(s_v, 0)
    B[r] = xv
    r += 1
    A[r, 6:] = _deriv_row(s_v, 0)
    B[r] = xv
    r += 1
    for order in range(1, 5):
        A[r, :6] = _deriv_row(s_v, order)
        A[r, 6:] = -_deriv_row(s_v, order)
        r += 1
    c = np.linalg.solve(A, B)
    return c[:6], c[6:]


def _eval_poly(c: np.ndarray, s: np.ndarray, order: int = 0) -> np.ndarray:
    rows = np.stack([_deriv_row_vec(s, order, k) for k in range(6)], axis=-1)
    return rows @ c


def _deriv_row_vec(s: np.ndarray, order: int, k: int) -> np.ndarray:
    if k < order:
        return np.zeros_like(s)
    coef = 1.0
    for j in range(order):
        coef *= k - j
    return coef * s ** (k - order)


@dataclass(frozen=True)
class ReachPath:
    """A planned hand path in normalised time (table frame, m).

    ``c1``/``c2`` are quintic coefficients for s <= s_v and s > s_v (identical for a free reach).
    """

    x0: np.ndarray
    xf: np.ndarray
    c1: np.ndarray
    c2: np.ndarray
    s_v: float
    via_point: np.ndarray | None

    def position(self, s: np.ndarray, order: int = 0) -> np.ndarray:
        """Position (order 0) or its s-derivatives at normalised times s: (n, 3). Clamped."""
        s = np.atleast_1d(np.asarray(s, dtype=float))
        sc = np.clip(s, 0.0, 1.0)
        out = np.where(
            (sc <= self.s_v)[:, None],
            _eval_poly(self.c1, sc, order),
            _eval_poly(self.c2, sc, order),
        )
        if order > 0:
            out = np.where(((s < 0) | (s > 1))[:, None], 0.0, out)
        return out

    def progress(self, s: np.ndarray, n_grid: int = 2001) -> np.ndarray:
        """Arc-length fraction travelled at s, in [0, 1] (monotone)."""
        grid = np.linspace(0.0, 1.0, n_grid)
        p = self.position(grid)
        seg = np.linalg.norm(np.diff(p, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        return np.interp(np.clip(s, 0, 1), grid, arc / arc[-1])


def free_reach(x0: np.ndarray, xf: np.ndarray) -> ReachPath:
    """The minimum-jerk point-to-point path (Flash & Hogan 1985, eq. for the free reach)."""
    d = xf - x0
    c = np.zeros((6, 3))
    c[0] = x0
    c[3], c[4], c[5] = 10.0 * d, -15.0 * d, 6.0 * d
    return ReachPath(x0=x0, xf=xf, c1=c, c2=c, s_v=1.0, via_point=None)


def _jerk_cost(x0: np.ndarray, xv: np.ndarray, xf: np.ndarray, s_v: float) -> float:
    c1, c2 = via_point_coefficients(x0, xv, xf, s_v)
    g1 = np.linspace(0.0, s_v, 200)
    g2 = np.linspace(s_v, 1.0, 200)
    j1 = np.sum(_eval_poly(c1, g1, 3) ** 2, axis=1)
    j2 = np.sum(_eval_poly(c2, g2, 3) ** 2, axis=1)
    return float(np.trapezoid(j1, g1) + np.trapezoid(j2, g2))


def via_reach(x0: np.ndarray, xv: np.ndarray, xf: np.ndarray) -> ReachPath:
    """Minimum-jerk path through a via-point, the via time chosen to minimise the jerk."""
    res = minimize_scalar(
        lambda sv: _jerk_cost(x0, xv, xf, sv),
        bounds=(0.15, 0.85),
        method="bounded",
        options={"xatol": 1e-4},
    )
    s_v = float(res.x)
    c1, c2 = via_point_coefficients(x0, xv, xf, s_v)
    return ReachPath(x0=x0, xf=xf, c1=c1, c2=c2, s_v=s_v, via_point=np.asarray(xv, float))


def closest_approach(path: ReachPath, point: np.ndarray, n_grid: int = 4001) -> tuple[float, float]:
    """(s*, d_min): normalised time and distance of the path's closest approach to ``point``."""
    grid = np.linspace(0.0, 1.0, n_grid)
    d = np.linalg.norm(path.position(grid) - point, axis=1)
    i = int(np.argmin(d))
    lo, hi = grid[max(i - 1, 0)], grid[min(i + 1, n_grid - 1)]
    res = minimize_scalar(
        lambda s: float(np.linalg.norm(path.position(np.array([s]))[0] - point)),
        bounds=(lo, hi),
        method="bounded",
        options={"xatol": 1e-9},
    )
    return float(res.x), float(res.fun)


def plan_obstacle_reach(
    x0: np.ndarray,
    xf: np.ndarray,
    obstacle: np.ndarray,
    d_safety: float,
    elevation_rad: float = 0.0,
    n_iter: int = 20,
) -> tuple[ReachPath, float, float]:
    """Via-point reach passing the obstacle at exactly ``d_safety`` (m) from its centre.

    The via-point lies at distance r from the obstacle centre, perpendicular to the start-target
    line on the side away from the obstacle, raised by ``elevation_rad`` above the horizontal
    (the hand lifts while passing the obstacle); r is adjusted until
    the path's minimum distance to the obstacle equals ``d_safety`` (within 1e-6 m).

    Returns the path, the normalised time and the distance of the closest approach.
    """
    line = xf - x0
    line_h = np.array([line[0], line[1], 0.0])
    n = np.array([-line_h[1], line_h[0], 0.0]) / np.linalg.norm(line_h)  # left of the line
    rel = obstacle - x0
    if float(rel @ n) > 0:  # obstacle on the left: pass on the right
        n = -n
    n = np.cos(elevation_rad) * n + np.sin(elevation_rad) * np.array([0.0, 0.0, 1.0])
    r = d_safety
    path = via_reach(x0, obstacle + r * n, xf)
    s_c, d_min = closest_approach(path, obstacle)
    for _ in range(n_iter):
        if abs(d_min - d_safety) < 1e-6:
            break
        r += d_safety - d_min
        path = via_reach(x0, obstacle + r * n, xf)
        s_c, d_min = closest_approach(path, obstacle)
    return path, s_c, d_min
