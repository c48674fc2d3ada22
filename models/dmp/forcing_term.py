r"""Forcing term of the DMPs and its imitation by (locally weighted) regression.

Kroemer et al., appendix:

.. math::  f(x) = \frac{\sum_{j=1}^M \Psi_j(x) w_j x}{\sum_{i=1}^M \Psi_i(x)}

with Gaussian basis functions ``Psi_j`` on the phase ``x``. The weights are learned from a
demonstration by locally weighted regression (Ijspeert et al. 2002), one weighted least-squares
problem per basis function; a global least-squares fit of the same model is offered as well.
"""

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.dmp.canonical_system import basis_activations


def design_matrix(
    x: ArrayLike, centres: NDArray[np.float64], widths: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Features ``psi_j(x) x / sum_i psi_i(x)``, shape ``x.shape + (n_basis,)``."""
    x = np.asarray(x, dtype=float)
    return basis_activations(x, centres, widths) * x[..., None]


def forcing_term(
    x: ArrayLike,
    weights: NDArray[np.float64],
    centres: NDArray[np.float64],
    widths: NDArray[np.float64],
) -> NDArray[np.float64]:
    """``f(x)`` of the appendix for every dimension, shape ``x.shape + (n_dims,)``.

    ``weights`` has shape (n_dims, n_basis).
    """
    return design_matrix(x, centres, widths) @ weights.T


def lwr_weights(
    x: NDArray[np.float64],
    f_target: NDArray[np.float64],
    centres: NDArray[np.float64],
    widths: NDArray[np.float64],
    amplitude: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Locally weighted regression of the forcing weights (Ijspeert et al. 2002).

    For every basis function ``j`` independently,
    ``w_j = sum_t psi_j(x_t) x_t f_t / sum_t psi_j(x_t) x_t^2``
    (unnormalised ``psi`` as the locality weights). ``x`` (n_steps,), ``f_target``
    (n_steps, n_dims); returns (n_dims, n_basis).

    With ``amplitude`` (n_steps, n_dims) the targets are raw forcings ``F_t = a_t f(x_t)`` of
    demonstrations with different amplitudes ``a_t``, pooled, and each weight minimises
    ``sum_t psi_j (F_t - a_t w_j x_t)^2``:
    ``w_j = sum_t psi_j a_t x_t F_t / sum_t psi_j a_t^2 x_t^2`` (for one demonstration this is
    the formula above with ``f = F / a``, but a demonstration of small amplitude is not blown up
    by the division).
    """
    psi = basis_activations(x, centres, widths, normalise=False)  # (n_steps, n_basis)
    a = np.ones_like(f_target) if amplitude is None else np.asarray(amplitude, dtype=float)
    num = (psi * x[:, None]).T @ (a * f_target)  # (n_basis, n_dims)
    den = (psi * x[:, None] ** 2).T @ (a * a)  # (n_basis, n_dims)
    if np.any(den <= 0.0):
        raise ValueError(
            "a basis function has no support on the demonstration's phase; "
            "use fewer basis functions or a longer demonstration"
        )
    return (num / den).T


def least_squares_weights(
    x: NDArray[np.float64],
    f_target: NDArray[np.float64],
    centres: NDArray[np.float64],
    widths: NDArray[np.float64],
    regularization: float = 0.0,
    amplitude: NDArray[np.float64] | None = None,
) -> NDArray[np.float64]:
    """Global (ridge) least squares of the same normalised-basis model, returns (n_dims, n_basis).

    Solved with ``numpy.linalg.lstsq`` on the stacked system
    ``[X; sqrt(lambda) I] w = [f; 0]`` (no normal equations, no silent jitter). With
    ``amplitude`` (n_steps,) every row is weighted by its demonstration's amplitude (the fit of
    the raw forcing ``a f`` of pooled demonstrations; one dimension at a time).
    """
    if regularization < 0.0:
        raise ValueError(f"regularization must be >= 0, got {regularization}")
    X = design_matrix(x, centres, widths)
    if amplitude is not None:
        a = np.asarray(amplitude, dtype=float)[:, None]
        X, f_target = a * X, a * f_target
    n_basis = X.shape[1]
    if regularization > 0.0:
        X = np.vstack([X, np.sqrt(regularization) * np.eye(n_basis)])
        f_target = np.vstack([f_target, np.zeros((n_basis, f_target.shape[1]))])
    w, *_ = np.linalg.lstsq(X, f_target, rcond=None)
    return w.T
