"""The minimum-jerk progress law of a point-to-point reach (Flash & Hogan 1985) and its inverse.

Notation: normalised time u in [0, 1]; progress h(u) = 10 u^3 - 15 u^4 + 6 u^5, the fraction of
the way covered, with zero velocity and acceleration at both ends.
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from numpy.typing import ArrayLike, NDArray


def min_jerk(u: ArrayLike) -> NDArray[np.float64]:
    """Minimum-jerk progress h(u) = 10 u^3 - 15 u^4 + 6 u^5 on u clipped to [0, 1]."""
    u = np.clip(u, 0.0, 1.0)
    return u**3 * (10.0 + u * (-15.0 + 6.0 * u))


def min_jerk_inverse(
    h: ArrayLike, *, n_table: int = 4001, n_newton: int = 4, min_slope: float = 1e-12
) -> NDArray[np.float64]:
    """The u in [0, 1] with ``min_jerk(u) = h`` (h clipped to [0, 1]): linear interpolation in a
    table of ``n_table`` points, then ``n_newton`` Newton steps (none where the slope
    h'(u) = 30 u^2 (1 - u)^2 is below ``min_slope``). The defaults reach machine precision."""
    h = np.clip(np.asarray(h, dtype=float), 0.0, 1.0)
    h_grid, grid = _table(n_table)
    u = np.interp(h, h_grid, grid)
    for _ in range(n_newton):
        d = 30.0 * u**2 * (1.0 - u) ** 2
        step = np.divide(min_jerk(u) - h, d, out=np.zeros_like(u), where=d > min_slope)
        u = np.clip(u - step, 0.0, 1.0)
    return u


@lru_cache(maxsize=8)
def _table(n_table: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(h(u), u) on ``n_table`` points (read-only: shared between calls)."""
    grid = np.linspace(0.0, 1.0, n_table)
    h = min_jerk(grid)
    grid.flags.writeable = h.flags.writeable = False
    return h, grid
