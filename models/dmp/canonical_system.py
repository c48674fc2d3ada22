r"""Canonical system of the DMPs and the Gaussian basis functions placed on its phase.

Kroemer et al., appendix: ``x_dot = -alpha_x tau x`` with ``x in [0, 1]``, shared by all DMPs.
The transformation system of the same appendix (eq. 1) uses ``tau`` as a *duration*
(``tau^-2`` on the spring, ``tau^-1`` on the damper), and the two are only time-consistent when
the canonical system uses the same time scale, so we implement

.. math::  \dot{x} = -\alpha_x x / \tau, \qquad x(t) = \exp(-\alpha_x t / \tau),

i.e. the paper's ``tau`` in the canonical system read as a rate ``1 / tau``. With this choice a
rollout with duration ``k tau`` is exactly the rollout with ``tau`` slowed down by ``k``
(tested in ``tests/test_dmp.py::test_temporal_scaling``).
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray


def canonical_alpha(x_end: float = 0.01) -> float:
    """``alpha_x`` such that the phase decays to ``x_end`` at ``t = tau`` (``x_end`` in (0, 1))."""
    if not 0.0 < x_end < 1.0:
        raise ValueError(f"x_end must lie in (0, 1), got {x_end}")
    return float(-np.log(x_end))


def phase(t: ArrayLike, alpha_x: float, tau: float) -> NDArray[np.float64]:
    """Phase ``x(t) = exp(-alpha_x t / tau)`` of the canonical system (appendix), t in s."""
    if tau <= 0.0:
        raise ValueError(f"tau must be > 0, got {tau}")
    return np.exp(-alpha_x * np.asarray(t, dtype=float) / tau)


def basis_centres(
    n_basis: int, alpha_x: float, overlap: float = 0.8
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Centres ``c_j`` and widths ``h_j`` of ``psi_j(x) = exp(-h_j (x - c_j)^2)``.

    Centres are equally spaced in time over ``[0, tau]`` (so ``c_j = exp(-alpha_x j / (M-1))``);
    each width is chosen so that neighbouring Gaussians cross at height ``overlap``.
    """
    if n_basis < 2:
        raise ValueError(f"need at least 2 basis functions, got {n_basis}")
    if not 0.0 < overlap < 1.0:
        raise ValueError(f"overlap must lie in (0, 1), got {overlap}")
    centres = np.exp(-alpha_x * np.linspace(0.0, 1.0, n_basis))
    widths = np.empty(n_basis)
    widths[:-1] = -np.log(overlap) / np.diff(centres) ** 2
    widths[-1] = widths[-2]
    return centres, widths


def basis_activations(
    x: ArrayLike, centres: NDArray[np.float64], widths: NDArray[np.float64], normalise: bool = True
) -> NDArray[np.float64]:
    """Gaussian activations ``psi_j(x)``, shape ``x.shape + (n_basis,)``.

    With ``normalise`` the activations are divided by ``sum_j psi_j(x)`` (appendix, ``f(x)``);
    the normalisation is done in log space so that it never divides by an underflowed sum.
    """
    x = np.asarray(x, dtype=float)[..., None]
    log_psi = -widths * (x - centres) ** 2
    if not normalise:
        return np.exp(log_psi)
    log_psi -= log_psi.max(axis=-1, keepdims=True)
    psi = np.exp(log_psi)
    return psi / psi.sum(axis=-1, keepdims=True)
