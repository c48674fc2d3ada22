"""Where a movement leaves or comes to rest: a piecewise model fitted to sampled positions.

A movement that ends at time ``t_k`` and rests afterwards is, near its end,
``x(t) = x_r + sum_{j=0}^{m-1} c_j tau^(p + j)`` with ``tau = max(t_k - t, 0)`` (and mirrored,
``tau = max(t - t_k, 0)``, for a movement that starts at ``t_k`` from rest). The leading power
``p`` says how the movement meets rest:

* ``p = 3``: with zero velocity and acceleration (a minimum-jerk end, Flash & Hogan 1985: the
  quintic ``10 u^3 - 15 u^4 + 6 u^5`` is this model with m = 3; a beta-bell speed
  ``u^(a-1) (1-u)^(b-1)`` with b = 3 ends this way too);
* ``p = 2``: with zero velocity but a finite deceleration;
* ``p = 1``: with a finite speed (the hand stopped by touching the object, a sigma-lognormal
  approach cut by the contact).

For a given ``t_k`` the model is linear in ``x_r`` and the ``c_j`` (solved exactly, all
coordinates at once, sharing ``t_k``); ``t_k`` is searched on a grid within its bounds and
refined by a bounded scalar search. Each candidate order gives a fit; the first order given
is the prior (3 for a human reach), and another one is taken only when its residual sum of
squares is below the prior's by the factor ``1 + order_margin`` (a wrong order trades its
``t_k`` for the noise: a flatter one ends later, a steeper one earlier, so it must earn its
place). A best ``t_k`` on its search bound means the data do not contain the transition;
the result says so (``on_bound``) and the caller falls back and names the reason.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize_scalar


@dataclass(frozen=True)
class Transition:
    """A fitted transition: time ``t`` (s), leading power ``order``, rms residual per coordinate
    ``rms`` (units of x), ``on_bound`` when ``t`` lies on the search ``bounds`` (s)."""

    t: float
    order: int
    rms: float
    on_bound: bool
    bounds: tuple[float, float]


def _design(t: np.ndarray, t_k: float, order: int, n_terms: int, side: str) -> np.ndarray:
    tau = np.clip(t_k - t, 0.0, None) if side == "end" else np.clip(t - t_k, 0.0, None)
    return np.column_stack([np.ones_like(tau)] + [tau ** (order + j) for j in range(n_terms)])


def transition_sse(
    t: np.ndarray, x: np.ndarray, t_k: float, order: int, n_terms: int, side: str
) -> float:
    """Residual sum of squares of the transition model at ``t_k`` (all coordinates); infinite
    when the fitted movement is not monotone along its direction (:func:`_monotone`)."""
    design = _design(t, t_k, order, n_terms, side)
    scale = np.max(np.abs(design), axis=0)
    scale[scale == 0] = 1.0
    coef, *_ = np.linalg.lstsq(design / scale, x, rcond=None)
    if not _monotone(coef[1:] / scale[1:, None], order, float(scale[1] ** (1.0 / order))):
        return float("inf")
    r = x - (design / scale) @ coef
    return float(np.einsum("nd,nd->", r, r))


def _monotone(c: np.ndarray, order: int, tau_max: float, n: int = 64) -> bool:
    """Whether the displacement ``sum_j c_j tau^(order + j)`` (c: (n_terms, d)) grows
    monotonically along its direction at ``tau_max`` over [0, tau_max]: a reach moves away from
    its rest (or towards it) without turning back. Without this the polynomial can place a
    double root inside the window and mimic a later transition with an earlier one."""
    tau = np.linspace(0.0, tau_max, n)[1:]
    powers = order + np.arange(c.shape[0])
    disp = (tau[:, None] ** powers[None, :]) @ c  # (n - 1, d)
    u = disp[-1] / max(float(np.linalg.norm(disp[-1])), 1e-300)
    along = disp @ u
    return bool(np.all(np.diff(np.r_[0.0, along]) >= -1e-9 * max(abs(along[-1]), 1e-300)))


def _fit_order(t, x, order, n_terms, side, lo, hi, n_grid):
    grid = np.linspace(lo, hi, n_grid)
    costs = np.array([transition_sse(t, x, g, order, n_terms, side) for g in grid])
    if not np.isfinite(costs).any():
        return float("nan"), float("inf"), False
    k = int(np.argmin(costs))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, n_grid - 1)]
    t_k, sse = float(grid[k]), float(costs[k])
    if np.isfinite(costs[max(k - 1, 0)]) and np.isfinite(costs[min(k + 1, n_grid - 1)]):
        with np.errstate(invalid="ignore", over="ignore"):  # inf: a non-monotone fit
            res = minimize_scalar(
                lambda g: transition_sse(t, x, g, order, n_terms, side),
                bounds=(a, b),
                method="bounded",
                options={"xatol": 1e-5},
            )
        if np.isfinite(res.fun) and res.fun < sse:
            t_k, sse = float(res.x), float(res.fun)
    step = (hi - lo) / (n_grid - 1)
    on_bound = bool(min(t_k - lo, hi - t_k) < 0.02 * step)
    return t_k, sse, on_bound


def fit_transition(
    t: np.ndarray,
    x: np.ndarray,
    side: str,
    bounds: tuple[float, float],
    orders: tuple[int, ...] = (3,),
    n_terms: int = 3,
    order_margin: float = 0.0,
    n_grid: int = 60,
) -> Transition:
    """Fit the transition model (module docstring) to samples ``x`` (n, d) at times ``t`` (n,).

    ``side``: ``"end"`` (motion, then rest) or ``"start"`` (rest, then motion); ``bounds``: the
    search interval of the transition time (s); ``orders``: candidate leading powers, the first
    the prior; the fit of least residual wins when the prior's residual sum of squares exceeds
    it by more than the factor ``1 + order_margin``.
    """
    if side not in ("end", "start"):
        raise ValueError(f"side must be 'end' or 'start', got {side!r}")
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float).reshape(len(t), -1)
    ok = np.isfinite(t) & np.isfinite(x).all(axis=1)
    t, x = t[ok], x[ok]
    lo, hi = float(bounds[0]), float(bounds[1])
    if len(t) < n_terms + 3 or not hi > lo:
        return Transition(float("nan"), 0, float("nan"), False, (lo, hi))
    fits = {p: _fit_order(t, x, p, n_terms, side, lo, hi, n_grid) for p in orders}
    best = min(fits, key=lambda p: fits[p][1])
    if not np.isfinite(fits[best][1]):
        return Transition(float("nan"), 0, float("nan"), False, (lo, hi))
    prior = orders[0]
    if fits[prior][1] <= fits[best][1] * (1.0 + order_margin):
        best = prior
    t_k, sse, on_bound = fits[best]
    return Transition(t_k, best, float(np.sqrt(sse / x.size)), on_bound, (lo, hi))
