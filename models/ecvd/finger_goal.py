r"""Finger goal from the descriptors: a local contact-plane estimate (Kroemer et al., 2.1).

In the finger frame of Fig. 2 (origin at the finger base, ``y`` along the finger, ``z``
orthogonal to the palm and parallel to the contact plane), with descriptors ``v_i, e_i``:

.. math::

    w_i = \exp(-v_{ix}^2/\sigma_x^2 - v_{iy}^2/\sigma_y^2 - v_{iz}^2/\sigma_z^2), \quad
    \phi = \frac{\sum_i w_i \arctan(e_{iy}/e_{ix})}{\sum_i w_i}, \quad
    \tilde{p}_y = \frac{\sum_i (w_i v_{iy} - \tan(\phi) w_i v_{ix})}{\sum_i w_i}.

The plane is the line ``y = p_y + tan(phi) x`` in the X-Y plane; ``p_y`` is the desired
fingertip Y coordinate. ``arctan(e_y/e_x)`` is evaluated as ``arctan2`` folded into
``(-pi/2, pi/2]`` (same value, no division by ``e_x = 0``); like the paper we average angles
linearly, which is fine away from ``phi = +-pi/2``.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.special import logsumexp


def contact_plane(
    positions: ArrayLike, directions: ArrayLike, sigma: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """Contact-plane gradient ``phi`` (rad), fingertip goal ``p_y`` (m) and weights ``w``.

    ``positions, directions``: (..., N, 3) in the finger frame; ``sigma``: (3,) length scales
    (m). Returns ``phi`` (...), ``p_y`` (...), normalised ``w / sum w`` (..., N). The
    normalisation is done in log space, so far-away descriptors never give 0/0.
    """
    v = np.asarray(positions, dtype=float)
    e = np.asarray(directions, dtype=float)
    sigma = np.asarray(sigma, dtype=float)
    if np.any(sigma <= 0.0):
        raise ValueError("length scales sigma must be positive")
    log_w = -np.sum((v / sigma) ** 2, axis=-1)
    wn = np.exp(log_w - logsumexp(log_w, axis=-1, keepdims=True))
    ang = np.arctan2(e[..., 1], e[..., 0])
    ang = np.where(ang > np.pi / 2, ang - np.pi, np.where(ang <= -np.pi / 2, ang + np.pi, ang))
    phi = np.sum(wn * ang, axis=-1)
    p_y = np.sum(wn * (v[..., 1] - np.tan(phi)[..., None] * v[..., 0]), axis=-1)
    return phi, p_y, wn
