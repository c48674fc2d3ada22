r"""Amplitude ``a`` that scales the forcing term (Kroemer et al., section 2.3).

Standard (Ijspeert et al. 2003): ``a = g - y0``. It is sensitive to changes of ``g`` and ``y0``
when ``g_T ~ y0_T`` in training and flips the trajectory when ``g - y0`` changes sign.
The supervisory amplitude of section 2.3,

.. math::  a = \| \eta (g - y_0) + (1 - \eta) (g_T - y_{0T}) \|,

lies between the training amplitude and the standard one (``eta in [0, 1]``), and its absolute
value keeps the direction of approach; ``eta = 0`` is the constant amplitude of Park et al.
Every DMP is one-dimensional, so the norm is taken per dimension (the absolute value).
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray


def standard_amplitude(g: ArrayLike, y0: ArrayLike) -> NDArray[np.float64]:
    """``a = g - y0`` per dimension (Ijspeert et al. 2003), broadcasting over a batch."""
    return np.asarray(g, dtype=float) - np.asarray(y0, dtype=float)


def kroemer_amplitude(
    g: ArrayLike, y0: ArrayLike, g_T: ArrayLike, y0_T: ArrayLike, eta: float
) -> NDArray[np.float64]:
    """``a = |eta (g - y0) + (1 - eta)(g_T - y0_T)|`` per dimension (section 2.3).

    ``g, y0``: new goal and start, shape (..., n_dims); ``g_T, y0_T``: those of the training
    demonstration, shape (n_dims,); ``eta`` in [0, 1].
    """
    if not 0.0 <= eta <= 1.0:
        raise ValueError(f"eta must lie in [0, 1], got {eta}")
    new = standard_amplitude(g, y0)
    train = standard_amplitude(g_T, y0_T)
    return np.abs(eta * new + (1.0 - eta) * train)
