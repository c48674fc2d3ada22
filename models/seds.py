"""Stable Estimator of Dynamical Systems (SEDS; Khansari-Zadeh & Billard 2011).

A GMM over ``(xi, xi_dot)`` whose GMR velocity field (Lukic et al., eq. 5)

    xi_dot = f(xi) = sum_k h_k(xi) (A_k xi + b_k)

is globally asymptotically stable at the attractor ``xi*`` when, for one positive definite P and
every k (SEDS conditions with the quadratic Lyapunov function ``V = (xi - xi*)^T P (xi - xi*)``),

    P A_k + A_k^T P negative definite,   b_k = -A_k xi*,

with ``A_k = Sigma_dx^k (Sigma_xx^k)^-1`` and ``b_k = mu_xdot^k - A_k mu_x^k``. Then
``f(xi) = sum_k h_k(xi) A_k (xi - xi*)`` and V decreases strictly. ``P = I`` is the original
SEDS (``lyapunov="euclidean"``); ``lyapunov="learned"`` fits P with the mixture, as the LPV-DS of
Figueroa & Billard (2018) does, which lets the demonstrations move away from the attractor in the
Euclidean sense (an opening hand, an arc over an obstacle) while V still decreases.

Parameterisation (the conditions hold at every iterate, not only at the solution):

    N_k = -(M_k M_k^T + eps I) + (W_k - W_k^T)      (M_k full, W_k strictly upper)
    A_k = Q N_k Q^-1,  P = Q^-T Q^-1               (Q lower, log-diagonal, Q_11 = 1; Q = I if
                                                     the Lyapunov function is Euclidean)
    log pi = log_softmax(logits),  Sigma_xx^k = L_k L_k^T   (L_k lower, log-diagonal)
    mu_xdot^k = A_k (mu_x^k - xi*),  Sigma_dx^k = A_k Sigma_xx^k,
    Sigma_dd^k = A_k Sigma_xx^k A_k^T + N_k^v       (N_k^v = R_k R_k^T, velocity noise),

so ``P A_k + A_k^T P = Q^-T (N_k + N_k^T) Q^-1 <= -2 eps Q^-T Q^-1`` and the joint Gaussian is that
of ``(xi, A_k (xi - xi*) + noise)``, positive definite. Along any solution
``V(t) <= V(0) exp(-2 eps t)``: ``eps`` (``stability_margin``) is a guaranteed convergence rate.

Objectives: mean squared velocity error (``"mse"``), optionally plus ``direction_weight`` times
the mean ``1 - cos`` between predicted and demonstrated velocities (the direction criterion of
the SEDS MSE variant), or the negative joint log-likelihood (``"likelihood"``). All are minimised
with L-BFGS-B and analytic gradients from an EM initialisation on ``[xi, xi_dot]`` projected onto
the stable set; the MSE objective is divided by that of the null field ``f = 0``, so ``tol`` is a
relative decrease per iteration, and a fit normally stops on it (``converged_``) before
``max_iter``.

Fitting runs on normalised data: ``z = (xi - xi*) / s_x`` and ``u = xi_dot * tau / s_x`` with a
scalar length scale ``s_x`` (RMS distance to the attractor) and time scale ``tau = s_x / mean
||xi_dot||``; ``eps`` is expressed in these units (rate 1 = the data's typical speed over its
typical distance; a demonstration lasts a few tau). If there are more than ``max_samples``
samples, a seeded random subset of that size is used for the optimisation (and the
initialisation). Optional per-sample weights scale each sample's share of the objective.

``n_components="auto"`` chooses K in ``1..max_auto_components``: by default (``auto_criterion=
"cv"``) with blocked cross-validation of the unconstrained GMR velocity error on the normalised
data (contiguous blocks of samples, i.e. pieces of demonstrations, are held out) and the
one-standard-error rule (the smallest K whose held-out error is within one standard error of the
best); ``"bic"`` is the Bayesian information criterion of an EM fit, which on densely sampled
smooth demonstrations keeps rewarding more components.
"""

from __future__ import annotations

import math
import time
import warnings
from bisect import bisect_right
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from scipy.special import logsumexp
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits  # a scikit-learn dependency

from models.gmr import ConditionalGMM, condition

__all__ = [
    "SEDS",
    "SedsShapes",
    "choose_n_components",
    "likelihood_objective",
    "mse_objective",
    "pack",
    "unpack",
]

_LOG_2PI = float(np.log(2.0 * np.pi))
_OBJECTIVE_NAMES = ("mse", "likelihood")
_LYAPUNOV = ("euclidean", "learned")
_AUTO_CRITERIA = ("cv", "bic")
_PRUNE_PRIOR = 1e-10
"""Components whose prior falls under this (relative to the largest) are dropped after fitting:
they contribute nothing, and ``log(0)`` priors would poison the responsibilities."""


@dataclass(frozen=True)
class SedsShapes:
    """Layout of the flat parameter vector (K components, d dims).

    ``with_noise``: velocity-noise factors R_k (likelihood objective); ``learn_lyapunov``: the
    Lyapunov factor Q (its lower triangle without Q_11) at the end of the vector.
    """

    n_components: int
    n_dims: int
    with_noise: bool
    learn_lyapunov: bool = False

    @property
    def n_tril(self) -> int:
        return self.n_dims * (self.n_dims + 1) // 2

    @property
    def n_triu(self) -> int:
        return self.n_dims * (self.n_dims - 1) // 2

    @property
    def sizes(self) -> list[int]:
        k, d = self.n_components, self.n_dims
        s = [k, k * d, k * self.n_tril, k * d * d, k * self.n_triu]
        if self.with_noise:
            s.append(k * self.n_tril)
        if self.learn_lyapunov:
            s.append(self.n_tril - 1)
        return s


def _tril_from_flat(flat: np.ndarray, d: int) -> np.ndarray:
    """(K, d(d+1)/2) -> lower triangular (K, d, d) with exp on the diagonal."""
    k = flat.shape[0]
    L = np.zeros((k, d, d))
    r, c = np.tril_indices(d)
    L[:, r, c] = flat
    di = np.arange(d)
    L[:, di, di] = np.exp(L[:, di, di])
    return L


def _tril_grad_to_flat(gL: np.ndarray, L: np.ndarray) -> np.ndarray:
    """Chain a gradient wrt L (K, d, d) to the flat log-diagonal parameters."""
    d = L.shape[1]
    g = np.tril(gL).copy()
    di = np.arange(d)
    g[:, di, di] *= L[:, di, di]
    r, c = np.tril_indices(d)
    return g[:, r, c]


def _tril_to_flat(L: np.ndarray) -> np.ndarray:
    d = L.shape[1]
    L = L.copy()
    di = np.arange(d)
    L[:, di, di] = np.log(L[:, di, di])
    r, c = np.tril_indices(d)
    return L[:, r, c]


LOG_SCALE_RANGE = (-7.0, 5.0)
"""Bounds of the log-diagonal of the Cholesky factors (normalised units, data RMS 1): Gaussian
standard deviations stay in [9e-4, 150]. Without them the MSE objective, which does not see the
covariances directly, can shrink one to exp(-700) = 0, and the fitted model cannot be used."""

LYAPUNOV_LOG_RANGE = (-2.5, 2.5)
"""Bounds of the log-diagonal of Q (Q_11 = 1): the Lyapunov function's axes stay within a ratio
of e^5 ~ 150 of each other, which keeps ``A_k = Q N_k Q^-1`` well conditioned."""


def log_scale_bounds(shapes: SedsShapes) -> list[tuple[float | None, float | None]]:
    """L-BFGS-B bounds: :data:`LOG_SCALE_RANGE` on the log-diagonals of L (and R),
    :data:`LYAPUNOV_LOG_RANGE` on those of Q, else free."""
    k, d = shapes.n_components, shapes.n_dims
    r, c = np.tril_indices(d)
    diag = np.tile(r == c, k)
    sizes = shapes.sizes
    free = [(None, None)]
    out = free * (sizes[0] + sizes[1])
    out += [LOG_SCALE_RANGE if is_d else (None, None) for is_d in diag]
    out += free * (sizes[3] + sizes[4])
    if shapes.with_noise:
        out += [LOG_SCALE_RANGE if is_d else (None, None) for is_d in diag]
    if shapes.learn_lyapunov:
        out += [LYAPUNOV_LOG_RANGE if is_d else (None, None) for is_d in (r == c)[1:]]
    return out


def _q_from_flat(flat: np.ndarray, d: int) -> np.ndarray:
    """Lyapunov factor Q (d, d): lower, exp on the diagonal, Q_11 = 1 (flat has n_tril - 1)."""
    return _tril_from_flat(np.concatenate([[0.0], flat])[None], d)[0]


def unpack(theta: np.ndarray, shapes: SedsShapes, eps: float) -> dict[str, np.ndarray]:
    """Flat parameters -> logits, log_pi, pi, mu, L, M, N, Q, Qinv, A, and R (noise factor)."""
    k, d = shapes.n_components, shapes.n_dims
    parts = np.split(theta, np.cumsum(shapes.sizes)[:-1])
    logits = parts[0]
    log_pi = logits - logsumexp(logits)
    mu = parts[1].reshape(k, d)
    L = _tril_from_flat(parts[2].reshape(k, shapes.n_tril), d)
    M = parts[3].reshape(k, d, d)
    W = np.zeros((k, d, d))
    r, c = np.triu_indices(d, 1)
    W[:, r, c] = parts[4].reshape(k, shapes.n_triu)
    N = -(M @ M.transpose(0, 2, 1)) - eps * np.eye(d) + W - W.transpose(0, 2, 1)
    out = {"logits": logits, "log_pi": log_pi, "pi": np.exp(log_pi), "mu": mu, "L": L, "M": M}
    if shapes.with_noise:
        out["R"] = _tril_from_flat(parts[5].reshape(k, shapes.n_tril), d)
    if shapes.learn_lyapunov:
        Q = _q_from_flat(parts[-1], d)
        Qinv = np.linalg.inv(Q)
        A = Q @ N @ Qinv
    else:
        Q = Qinv = np.eye(d)
        A = N
    out.update(N=N, Q=Q, Qinv=Qinv, A=A)
    return out


def pack(
    logits: np.ndarray,
    mu: np.ndarray,
    L: np.ndarray,
    M: np.ndarray,
    skew: np.ndarray,
    R: np.ndarray | None = None,
    Q: np.ndarray | None = None,
) -> np.ndarray:
    """Inverse of :func:`unpack` (skew: (K, d, d) skew-symmetric part of N; Q: Lyapunov factor
    with ``Q_11 = 1``, only when it is learned)."""
    d = mu.shape[1]
    r, c = np.triu_indices(d, 1)
    parts = [logits, mu.ravel(), _tril_to_flat(L).ravel(), M.ravel(), skew[:, r, c].ravel()]
    if R is not None:
        parts.append(_tril_to_flat(R).ravel())
    if Q is not None:
        parts.append(_tril_to_flat(Q[None])[0, 1:])
    return np.concatenate(parts)


def _chain_A(gA: np.ndarray, p: dict, shapes: SedsShapes) -> list[np.ndarray]:
    """Gradient wrt A (K, d, d) -> flat gradients wrt M, the strict upper triangle of W, and Q.

    ``A = Q N Q^-1``: ``dJ/dN = Q^T G Q^-T`` and ``dJ/dQ = sum_k (G Q^-T N^T - A^T G Q^-T)``.
    """
    M, d = p["M"], shapes.n_dims
    if shapes.learn_lyapunov:
        QiT = p["Qinv"].T
        gN = p["Q"].T @ gA @ QiT
    else:
        gN = gA
    gM = -(gN + gN.transpose(0, 2, 1)) @ M
    gS = gN - gN.transpose(0, 2, 1)
    r, c = np.triu_indices(d, 1)
    out = [gM.ravel(), gS[:, r, c].ravel()]
    if shapes.learn_lyapunov:
        gQ = np.sum(gA @ QiT @ p["N"].transpose(0, 2, 1) - p["A"].transpose(0, 2, 1) @ gA @ QiT, 0)
        out.append(_tril_grad_to_flat(gQ[None], p["Q"][None])[0, 1:])
    return out


def _gauss_terms(Z: np.ndarray, mu: np.ndarray, L: np.ndarray, reg_covar: float = 0.0):
    """Pieces of N(z; mu_k, L L^T + reg_covar I) in (K, N, ...) layout: D, Sinv, logdet (K,),
    maha (K, N). The gradient wrt L of a function of Sigma_k is ``2 dJ/dSigma_k L_k``."""
    d = L.shape[1]
    if reg_covar:
        L = np.linalg.cholesky(L @ L.transpose(0, 2, 1) + reg_covar * np.eye(d))
    Linv = np.linalg.inv(L)
    Sinv = Linv.transpose(0, 2, 1) @ Linv
    D = Z[None, :, :] - mu[:, None, :]
    Y = D @ Linv.transpose(0, 2, 1)
    maha = np.sum(Y * Y, axis=2)
    logdet = 2.0 * np.log(L[:, np.arange(d), np.arange(d)]).sum(axis=1)
    return D, Sinv, logdet, maha


def _cov_grad(g: np.ndarray, D: np.ndarray, Sinv: np.ndarray) -> np.ndarray:
    """d/dSigma_k of sum_n g_kn log N(d_kn; 0, Sigma_k): 0.5 sum g (S^-1 d d^T S^-1 - S^-1)."""
    E = D @ Sinv
    return 0.5 * ((g[:, :, None] * E).transpose(0, 2, 1) @ E - g.sum(axis=1)[:, None, None] * Sinv)


def _softmax_cols(s: np.ndarray) -> np.ndarray:
    """Softmax over components (axis 0) of s (K, N)."""
    e = np.exp(s - s.max(axis=0, keepdims=True))
    return e / e.sum(axis=0, keepdims=True)


def _sample_weights(weights: np.ndarray | None, n: int) -> np.ndarray:
    if weights is None:
        return np.ones(n)
    return np.asarray(weights, dtype=float)


@dataclass(frozen=True)
class _Batch:
    """What a SEDS objective sees of one evaluation: normalised samples ``Z``, ``U`` (N, d),
    sample weights ``w`` (N,), the direction weight, and the gating's Gaussian terms of the
    current parameters (``logdet`` (K,), ``maha`` (K, N): ``_gauss_terms``)."""

    Z: np.ndarray
    U: np.ndarray
    w: np.ndarray
    direction_weight: float
    logdet: np.ndarray
    maha: np.ndarray


def _seds_objective(terms):
    """An objective ``(theta, Z, U, shapes, eps, direction_weight=0, weights=None, reg_covar=0)
    -> (J, dJ/dtheta)`` from ``terms(p, batch, shapes) -> (J, g, rest)``: ``g`` (K, N) is dJ/ds_kn
    for the scores ``s_kn = log pi_k - 0.5 log det Sigma_xx^k - 0.5 maha_kn + ...``, whose chain
    rule through the logits, ``mu`` and ``L`` is common to the objectives; ``rest`` the
    gradients of the blocks after ``L``, in ``theta``'s order. ``Sigma_xx^k = L_k L_k^T +
    reg_covar I``; ``weights`` default 1."""

    def objective(
        theta: np.ndarray,
        Z: np.ndarray,
        U: np.ndarray,
        shapes: SedsShapes,
        eps: float,
        direction_weight: float = 0.0,
        weights: np.ndarray | None = None,
        reg_covar: float = 0.0,
    ) -> tuple[float, np.ndarray]:
        p = unpack(theta, shapes, eps)
        w = _sample_weights(weights, Z.shape[0])
        D, Sinv, logdet, maha = _gauss_terms(Z, p["mu"], p["L"], reg_covar)
        J, g, rest = terms(p, _Batch(Z, U, w, direction_weight, logdet, maha), shapes)
        g_logits = g.sum(axis=1) - p["pi"] * g.sum()
        g_mu = np.einsum("kij,kj->ki", Sinv, np.sum(g[:, :, None] * D, axis=1))
        gL = _tril_grad_to_flat(2.0 * _cov_grad(g, D, Sinv) @ p["L"], p["L"])
        return J, np.concatenate([g_logits, g_mu.ravel(), gL.ravel(), *rest])

    objective.__name__ = objective.__qualname__ = terms.__name__
    objective.__doc__ = terms.__doc__
    return objective


@_seds_objective
def mse_objective(p: dict, b: _Batch, shapes: SedsShapes) -> tuple[float, np.ndarray, list]:
    """SEDS-MSE with a direction term, and its gradient (normalised units):

    ``J = 1/N sum_n w_n (0.5 ||f(z_n) - u_n||^2 + direction_weight (1 - cos(f(z_n), u_n)))``,
    the cosine term over samples with non-zero f and u; ``w_n`` sample weights (default 1);
    ``Sigma_xx^k = L_k L_k^T + reg_covar I``.
    """
    Z, U, w, direction_weight = b.Z, b.U, b.w, b.direction_weight
    n = Z.shape[0]
    h = _softmax_cols(p["log_pi"][:, None] - 0.5 * b.logdet[:, None] - 0.5 * b.maha)  # (K, N)
    Yk = Z[None] @ p["A"].transpose(0, 2, 1)  # (K, N, d): A_k z_n
    f = np.sum(h[:, :, None] * Yk, axis=0)
    r = f - U
    J = 0.5 * float(np.sum(w * np.sum(r * r, axis=1))) / n
    G = (w / n)[:, None] * r  # dJ/df_n
    if direction_weight:
        nf, nu = np.linalg.norm(f, axis=1), np.linalg.norm(U, axis=1)
        ok = (nf > 1e-12) & (nu > 1e-12)
        cos = np.zeros(n)
        cos[ok] = np.sum(f[ok] * U[ok], axis=1) / (nf[ok] * nu[ok])
        J += direction_weight * float(np.sum(w[ok] * (1.0 - cos[ok]))) / n
        dcos = np.zeros_like(f)
        dcos[ok] = U[ok] / (nf[ok] * nu[ok])[:, None] - (cos[ok] / nf[ok] ** 2)[:, None] * f[ok]
        G -= (direction_weight * w / n)[:, None] * dcos
    gA = (h[:, :, None] * G[None]).transpose(0, 2, 1) @ Z
    g = h * np.sum((Yk - f[None]) * G[None], axis=2)  # dJ/ds_kn
    return J, g, _chain_A(gA, p, shapes)


@_seds_objective
def likelihood_objective(p: dict, b: _Batch, shapes: SedsShapes) -> tuple[float, np.ndarray, list]:
    """SEDS-likelihood: ``J = -1/N sum_n w_n log p(z_n, u_n)`` (eq. 2-4 with the SEDS
    constraints, ``Sigma_xx^k = L_k L_k^T + reg_covar I``); ``direction_weight`` is not used by
    this objective."""
    Z, U, w, A, R = b.Z, b.U, b.w, p["A"], p["R"]
    n, d = Z.shape
    Ek = U[None] - Z[None] @ A.transpose(0, 2, 1)  # velocity residuals e_kn
    Rinv = np.linalg.inv(R)
    Ninv = Rinv.transpose(0, 2, 1) @ Rinv
    Ye = Ek @ Rinv.transpose(0, 2, 1)
    # a line-search probe with a near-singular noise factor R overflows here: that component's
    # density is then exactly 0 (t = -inf), which logsumexp handles
    with np.errstate(over="ignore"):
        maha_e = np.sum(Ye * Ye, axis=2)
    logdet_n = 2.0 * np.log(R[:, np.arange(d), np.arange(d)]).sum(axis=1)
    t = (
        p["log_pi"][:, None]
        - 0.5 * (b.logdet + logdet_n)[:, None]
        - 0.5 * (b.maha + maha_e)
        - d * _LOG_2PI
    )
    lse = logsumexp(t, axis=0)
    J = -float(np.sum(w * lse)) / n
    g = -(w / n)[None] * np.exp(t - lse[None])  # dJ/dt_kn
    gR = _tril_grad_to_flat(2.0 * _cov_grad(g, Ek, Ninv) @ R, R)
    gA = (g[:, :, None] * (Ek @ Ninv)).transpose(0, 2, 1) @ Z
    gM, gW, *gQ = _chain_A(gA, p, shapes)
    return J, g, [gM, gW, gR.ravel(), *gQ]


_OBJECTIVES = {"mse": mse_objective, "likelihood": likelihood_objective}


def stable_projection(A: np.ndarray, eps: float) -> tuple[np.ndarray, np.ndarray]:
    """Nearest-in-spirit stable parameters: (M, skew) with -(M M^T + eps I) + skew ~ A.

    The symmetric part's eigenvalues are clipped to at most ``-2 eps``; the skew part is kept.
    """
    sym = 0.5 * (A + A.transpose(0, 2, 1))
    skew = 0.5 * (A - A.transpose(0, 2, 1))
    lam, V = np.linalg.eigh(sym)
    lam = np.minimum(lam, -2.0 * eps)
    M = V * np.sqrt(-lam - eps)[:, None, :]
    return M, skew


def _weighted_cov_factor(E: np.ndarray, w: np.ndarray, floor: float) -> np.ndarray:
    """Cholesky factors of weighted covariances of residuals E (K, N, d), weights w (K, N)."""
    d = E.shape[2]
    cov = (
        (w[:, :, None] * E).transpose(0, 2, 1) @ E / np.maximum(w.sum(axis=1), 1e-12)[:, None, None]
    )
    cov += floor * np.eye(d)
    return np.linalg.cholesky(cov)


def initial_lyapunov_factor(Z: np.ndarray, U: np.ndarray, sharpness: float = 10.0) -> np.ndarray:
    """Lyapunov factor Q (Q_11 = 1) under which the demonstrations head for the attractor.

    Minimises ``mean_n softplus(s c_n) / s`` over Q, with ``c_n`` the cosine between
    ``y_n = Q^-1 z_n`` and ``v_n = Q^-1 u_n``: a demonstrated velocity that increases
    ``V = |Q^-1 z|^2`` (c_n > 0) costs the most, one that decreases it fast gains a little.
    Samples at the attractor or at rest are left out. Normalised units.
    """
    d = Z.shape[1]
    ok = (np.linalg.norm(Z, axis=1) > 1e-6) & (np.linalg.norm(U, axis=1) > 1e-6)
    Z, U = Z[ok], U[ok]
    if d == 1 or len(Z) == 0:
        return np.eye(d)

    n = len(Z)

    def cost(flat: np.ndarray) -> tuple[float, np.ndarray]:
        Q = _q_from_flat(flat, d)
        Qi = np.linalg.inv(Q)
        Y, V = Z @ Qi.T, U @ Qi.T
        ny, nv = np.linalg.norm(Y, axis=1), np.linalg.norm(V, axis=1)
        c = np.sum(Y * V, axis=1) / (ny * nv)
        J = float(np.sum(np.logaddexp(0.0, sharpness * c))) / (n * sharpness)
        gc = (1.0 / (1.0 + np.exp(-sharpness * c)) / n)[:, None]  # dJ/dc_n
        gY = gc * (V / (ny * nv)[:, None] - (c / ny**2)[:, None] * Y)
        gV = gc * (Y / (ny * nv)[:, None] - (c / nv**2)[:, None] * V)
        gQi = gY.T @ Z + gV.T @ U
        gQ = -Qi.T @ gQi @ Qi.T
        return J, _tril_grad_to_flat(gQ[None], Q[None])[0, 1:]

    r, c = np.tril_indices(d)
    bounds = [LYAPUNOV_LOG_RANGE if is_d else (None, None) for is_d in (r == c)[1:]]
    res = minimize(cost, np.zeros(len(bounds)), jac=True, method="L-BFGS-B", bounds=bounds)
    return _q_from_flat(res.x, d)


def speed_profile_knots(
    V: np.ndarray,
    speed: np.ndarray,
    field_speed: np.ndarray,
    n_bins: int = 12,
    clip: tuple[float, float] = (0.2, 5.0),
) -> np.ndarray:
    """Knots (2, n_bins) of a speed profile ``log s`` against ``log sqrt(V)``.

    The field ``f`` fixes the direction (and V's decrease); the profile rescales its speed,
    ``xi_dot = s(xi) f(xi)`` with ``s = exp(interp(log sqrt(V(xi)), knots))``, so that the
    speed along the demonstrations follows theirs as a function of the distance to the
    attractor in the Lyapunov metric (a first-order field alone leaves the attractor
    exponentially slowly, and starts at full speed). Per bin of equal sample count in
    ``log sqrt(V)``: the median of ``log(|xi_dot| / |f|)``, clipped to ``log clip``; samples at the
    attractor or at rest are left out. ``s`` is positive and bounded, so V still decreases.
    """
    ok = (V > 0) & (field_speed > 1e-12) & (speed > 1e-3 * np.mean(speed))
    if ok.sum() < 2 * n_bins:
        return np.zeros((2, 1))
    lr = 0.5 * np.log(V[ok])
    ls = np.log(speed[ok] / field_speed[ok])
    order = np.argsort(lr)
    bins = np.array_split(order, n_bins)
    knots = np.array([[np.median(lr[b]), np.median(ls[b])] for b in bins]).T
    knots[1] = np.clip(knots[1], np.log(clip[0]), np.log(clip[1]))
    return knots


def _gmm(K: int, seed: int, max_iter: int = 300) -> GaussianMixture:
    return GaussianMixture(
        K, covariance_type="full", reg_covar=1e-6, random_state=seed, max_iter=max_iter
    )


def _fit_gmm_quiet(gm: GaussianMixture, X: np.ndarray) -> GaussianMixture:
    with warnings.catch_warnings():  # an unconverged EM is only a starting point / a score here
        warnings.simplefilter("ignore", ConvergenceWarning)
        return gm.fit(X)


def choose_n_components(
    ZU: np.ndarray,
    max_components: int,
    *,
    criterion: str = "cv",
    n_folds: int = 5,
    seed: int = 0,
) -> tuple[int, np.ndarray]:
    """Number of Gaussians for joint data ZU (n, 2d) = normalised ``[z, u]`` in sample order.

    ``"cv"``: ``n_folds`` contiguous blocks are held out in turn; the score of K is the held-out
    RMS error of the unconstrained GMR velocity ``E[u | z]`` of an EM fit on the other blocks; the
    smallest K within one standard error (over folds) of the best wins. ``"bic"``: lowest BIC.
    Returns (K, scores (max_components,)).
    """
    if criterion not in _AUTO_CRITERIA:
        raise ValueError(f"auto_criterion must be one of {_AUTO_CRITERIA}, got {criterion!r}")
    n, d2 = ZU.shape
    d = d2 // 2
    ks = np.arange(1, max_components + 1)
    if criterion == "bic":
        scores = np.array([_fit_gmm_quiet(_gmm(int(k), seed), ZU).bic(ZU) for k in ks])
        return int(ks[int(np.argmin(scores))]), scores
    blocks = np.array_split(np.arange(n), n_folds)
    err = np.full((len(ks), n_folds), np.inf)
    for j, test in enumerate(blocks):
        train = np.setdiff1d(np.arange(n), test)
        for i, k in enumerate(ks):
            if len(train) < 2 * k:
                continue
            gm = _fit_gmm_quiet(_gmm(int(k), seed), ZU[train])
            cond = condition(
                gm.weights_, gm.means_, gm.covariances_, list(range(d)), list(range(d, d2))
            )
            res = cond.predict(ZU[test, :d]) - ZU[test, d:]
            err[i, j] = np.sqrt(np.mean(np.sum(res * res, axis=1)))
    mean = err.mean(axis=1)
    se = err.std(axis=1, ddof=1) / np.sqrt(n_folds)
    best = int(np.argmin(mean))
    ok = np.flatnonzero(mean <= mean[best] + se[best])
    return int(ks[ok[0]]), mean


class SEDS:
    """Stable Estimator of Dynamical Systems (see module docstring for the formulation).

    Parameters
    ----------
    n_components : K, or ``"auto"`` (see ``auto_criterion``, over ``1..max_auto_components``).
    objective : ``"mse"`` or ``"likelihood"``.
    max_iter : L-BFGS-B iterations.
    tol : L-BFGS-B objective decrease per iteration (``ftol``) that ends the fit; the MSE
        objective is divided by that of the null field f = 0, so ``tol`` is relative to it.
    random_state : seed for subsampling and the EM initialisation.
    stability_margin : eps, in normalised rate units: ``P A_k + A_k^T P <= -2 eps P``, so
        ``V`` decays at least as ``exp(-2 eps t / tau)``.
    max_samples : samples used for fitting (seeded random subset beyond that).
    max_auto_components : upper end of the search when ``n_components="auto"``.
    reg_covar : added to the diagonal of Sigma_xx^k in normalised units (data RMS 1), inside
        the objective as in the fitted model, so that degenerate data (e.g. 9 hand DoF moved by
        two synergies) still give usable, positive definite Gaussians; it does not touch A_k,
        so stability is unaffected.
    direction_weight : weight of the mean ``1 - cos`` term of the ``"mse"`` objective.
    lyapunov : ``"euclidean"`` (P = I, original SEDS) or ``"learned"`` (P fitted).
    auto_criterion : ``"cv"`` or ``"bic"`` (see :func:`choose_n_components`).
    min_convergence_rate : guaranteed decay rate (1/s, physical units) of the distance to the
        attractor in the Lyapunov metric, ``sqrt(V)``: ``eps = max(stability_margin,
        min_convergence_rate * tau)``; e.g. a few over the demonstrations' duration, so that
        every rollout arrives within a few durations.
    n_init : EM initialisations with different seeds; with a learned Lyapunov function each
        is run twice, from Q = I and from :func:`initial_lyapunov_factor`; the lowest objective
        wins.

    Attributes
    ----------
    priors_ (K,), means_ (K, 2d), covariances_ (K, 2d, 2d) over (xi, xi_dot);
    A_ (K, d, d), b_ (K, d), attractor_ (d,), lyapunov_matrix_ (d, d) P (largest eigenvalue 1),
    n_components_, n_dims_, n_iter_, converged_ (stopped on ``tol``, not on ``max_iter``),
    objective_value_ (normalised units), fit_time_ (s), length_scale_, time_scale_,
    stability_margin_ (the eps in use, normalised units),
    auto_scores_ (``"auto"`` only), conditional_ (for predict).
    """

    def __init__(
        self,
        n_components: int | str = 6,
        objective: str = "mse",
        max_iter: int = 1000,
        tol: float = 1e-6,
        random_state: int = 0,
        *,
        stability_margin: float = 0.1,
        max_samples: int = 2000,
        max_auto_components: int = 8,
        reg_covar: float = 0.1,
        direction_weight: float = 1.0,
        lyapunov: str = "learned",
        auto_criterion: str = "cv",
        n_init: int = 1,
        min_convergence_rate: float = 0.0,
        speed_profile: bool = False,
        speed_bins: int = 12,
        speed_range: tuple[float, float] = (0.2, 5.0),
    ) -> None:
        self.n_components = n_components
        self.objective = objective
        self.max_iter = max_iter
        self.tol = tol
        self.random_state = random_state
        self.stability_margin = stability_margin
        self.max_samples = max_samples
        self.max_auto_components = max_auto_components
        self.reg_covar = reg_covar
        self.direction_weight = direction_weight
        self.lyapunov = lyapunov
        self.auto_criterion = auto_criterion
        self.n_init = n_init
        self.min_convergence_rate = min_convergence_rate
        self.speed_profile = speed_profile
        self.speed_bins = speed_bins
        self.speed_range = speed_range

    # ------------------------------------------------------------------ fitting
    def _validate(self, X, X_dot, attractor, sample_weight):
        if self.objective not in _OBJECTIVES:
            raise ValueError(
                f"objective must be one of {sorted(_OBJECTIVES)}, got {self.objective!r}"
            )
        if self.lyapunov not in _LYAPUNOV:
            raise ValueError(f"lyapunov must be one of {_LYAPUNOV}, got {self.lyapunov!r}")
        if self.auto_criterion not in _AUTO_CRITERIA:
            raise ValueError(
                f"auto_criterion must be one of {_AUTO_CRITERIA}, got {self.auto_criterion!r}"
            )
        if not self.stability_margin > 0:
            raise ValueError(f"stability_margin must be > 0, got {self.stability_margin}")
        X = np.asarray(X, dtype=float)
        X_dot = np.asarray(X_dot, dtype=float)
        if X.ndim != 2 or X.shape != X_dot.shape:
            raise ValueError(
                f"X and X_dot must both be (n_samples, n_dims); got {X.shape} and {X_dot.shape}"
            )
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(X_dot))):
            raise ValueError("X or X_dot contains NaN or infinite values")
        d = X.shape[1]
        x_star = np.zeros(d) if attractor is None else np.asarray(attractor, dtype=float)
        if x_star.shape != (d,):
            raise ValueError(f"attractor must have shape ({d},), got {x_star.shape}")
        w = None
        if sample_weight is not None:
            w = np.asarray(sample_weight, dtype=float)
            if w.shape != (X.shape[0],) or not np.all(np.isfinite(w)) or np.any(w < 0):
                raise ValueError(
                    f"sample_weight must be ({X.shape[0]},), finite and >= 0; got {w.shape}"
                )
            if not w.sum() > 0:
                raise ValueError("sample_weight must not be all zero")
        return X, X_dot, x_star, w

    def fit(
        self,
        X: np.ndarray,
        X_dot: np.ndarray,
        attractor: np.ndarray | None = None,
        sample_weight: np.ndarray | None = None,
    ) -> SEDS:
        """Fit on concatenated demonstrations X, X_dot (n_samples, n_dims); attractor default 0;
        ``sample_weight`` (n_samples,) scales each sample's share of the objective.

        Runs with BLAS limited to one thread: the arrays are small and multi-threaded BLAS only
        adds contention (about 5x slower on a busy 2-core machine).
        """
        with threadpool_limits(limits=1):
            return self._fit(X, X_dot, attractor, sample_weight)

    def _fit(self, X, X_dot, attractor, sample_weight) -> SEDS:
        t0 = time.perf_counter()
        X, X_dot, x_star, w = self._validate(X, X_dot, attractor, sample_weight)
        rng = np.random.default_rng(self.random_state)
        n, d = X.shape
        if n > self.max_samples:
            idx = np.sort(rng.choice(n, size=self.max_samples, replace=False))
            X, X_dot = X[idx], X_dot[idx]
            w = None if w is None else w[idx]
        if w is not None:
            w = w / w.mean()
        # normalisation (see module docstring)
        s_x = float(np.sqrt(np.mean(np.sum((X - x_star) ** 2, axis=1)) / d))
        speed = float(np.mean(np.linalg.norm(X_dot, axis=1)))
        if s_x <= 0 or speed <= 0:
            raise ValueError("data must have non-zero spread around the attractor and speed")
        tau = s_x / speed
        Z = (X - x_star) / s_x
        U = X_dot * tau / s_x
        ZU = np.hstack([Z, U])
        seed = int(rng.integers(2**31 - 1))
        K = self._choose_k(ZU, seed)
        if ZU.shape[0] < K:
            raise ValueError(f"need at least n_components={K} samples, got {ZU.shape[0]}")
        eps = max(float(self.stability_margin), float(self.min_convergence_rate) * tau)
        shapes = SedsShapes(K, d, self.objective == "likelihood", self.lyapunov == "learned")
        bounds = log_scale_bounds(shapes)
        lo, hi = (np.array([np.nan if b[i] is None else b[i] for b in bounds]) for i in (0, 1))
        fun = _OBJECTIVES[self.objective]
        best = None
        inits = [(seed + i, q) for i in range(max(1, int(self.n_init))) for q in self._q_inits()]
        for init_seed, q_init in inits:
            theta0 = self._initial_theta(ZU, K, eps, init_seed, shapes, q_init)
            theta0 = np.where(np.isnan(lo), theta0, np.maximum(theta0, lo))
            theta0 = np.where(np.isnan(hi), theta0, np.minimum(theta0, hi))
            args = (Z, U, shapes, eps, float(self.direction_weight), w, float(self.reg_covar))
            scale = 1.0 / self._objective_scale(U, w)

            def scaled(theta, args=args, scale=scale):
                j, g = fun(theta, *args)
                return j * scale, g * scale

            res = minimize(
                scaled,
                theta0,
                jac=True,
                bounds=bounds,
                method="L-BFGS-B",
                options={"maxiter": self.max_iter, "ftol": self.tol, "gtol": 1e-9},
            )
            res.j_unscaled = float(res.fun) / scale
            if best is None or res.j_unscaled < best.j_unscaled:
                best = res
        self._set_from_normalised(best.x, shapes, eps, Z, U, x_star, s_x, tau)
        self.stability_margin_ = eps
        if self.speed_profile:
            self._set_params(
                self.priors_,
                self.means_,
                self.covariances_,
                self.A_,
                self.attractor_,
                self.lyapunov_matrix_,
                speed_profile_knots(
                    self.lyapunov_value(X),
                    np.linalg.norm(X_dot, axis=1),
                    np.linalg.norm(self.conditional_.predict(X), axis=1),
                    int(self.speed_bins),
                    tuple(self.speed_range),
                ),
            )
        self.n_iter_ = int(best.nit)
        self.converged_ = bool(best.success and best.nit < self.max_iter)
        self.objective_value_ = best.j_unscaled
        self.fit_time_ = time.perf_counter() - t0
        return self

    def _choose_k(self, ZU: np.ndarray, seed: int) -> int:
        if self.n_components != "auto":
            if not isinstance(self.n_components, int | np.integer) or self.n_components < 1:
                raise ValueError(
                    f"n_components must be a positive int or 'auto', got {self.n_components!r}"
                )
            return int(self.n_components)
        k, scores = choose_n_components(
            ZU, int(self.max_auto_components), criterion=self.auto_criterion, seed=seed
        )
        self.auto_scores_ = scores
        return k

    def _objective_scale(self, U: np.ndarray, w: np.ndarray | None) -> float:
        """The MSE objective of the null field f = 0 (with the direction term at its chance value
        1), so that ``tol`` is relative to it; 1 for the likelihood (already per sample)."""
        if self.objective != "mse":
            return 1.0
        w = np.ones(len(U)) if w is None else w
        return float(np.mean(w * 0.5 * np.sum(U * U, axis=1))) + float(self.direction_weight)

    def _q_inits(self) -> tuple[str, ...]:
        return ("identity", "data") if self.lyapunov == "learned" else ("identity",)

    @staticmethod
    def _initial_theta(
        ZU: np.ndarray, K: int, eps: float, seed: int, shapes: SedsShapes, q_init: str
    ):
        """EM on [z, u]; A_k by responsibility-weighted least squares, projected to be stable;
        Q = I or :func:`initial_lyapunov_factor` (``q_init`` "identity" or "data")."""
        d = ZU.shape[1] // 2
        Z, U = ZU[:, :d], ZU[:, d:]
        gm = _fit_gmm_quiet(_gmm(K, seed), ZU)
        h = gm.predict_proba(ZU)
        mu = gm.means_[:, :d]
        Sxx = gm.covariances_[:, :d, :d] + 1e-6 * np.eye(d)
        zz = np.einsum("nk,ni,nj->kij", h, Z, Z) + 1e-6 * np.eye(d)
        uz = np.einsum("nk,ni,nj->kij", h, U, Z)
        A = np.linalg.solve(zz.transpose(0, 2, 1), uz.transpose(0, 2, 1)).transpose(0, 2, 1)
        Q = None
        if shapes.learn_lyapunov:
            Q = initial_lyapunov_factor(Z, U) if q_init == "data" else np.eye(d)
            A = np.linalg.solve(Q, A) @ Q  # N_k = Q^-1 A_k Q, projected below
        M, skew = stable_projection(A, eps)
        logits = np.log(np.maximum(gm.weights_, 1e-12))
        R = None
        if shapes.with_noise:
            Ak = -(M @ M.transpose(0, 2, 1)) - eps * np.eye(d) + skew
            E = U[None] - Z[None] @ Ak.transpose(0, 2, 1)
            R = _weighted_cov_factor(E, h.T, 1e-4)
        return pack(logits, mu, np.linalg.cholesky(Sxx), M, skew, R, Q)

    def _set_from_normalised(self, theta, shapes, eps, Z, U, x_star, s_x, tau) -> None:
        p = unpack(theta, shapes, eps)
        keep = p["pi"] >= _PRUNE_PRIOR * p["pi"].max()
        d = shapes.n_dims
        A_n = p["A"]
        S_n = p["L"] @ p["L"].transpose(0, 2, 1) + float(self.reg_covar) * np.eye(d)
        if shapes.with_noise:
            N_n = p["R"] @ p["R"].transpose(0, 2, 1)
        else:  # velocity noise: responsibility-weighted residual covariance
            _, _, logdet, maha = _gauss_terms(Z, p["mu"], p["L"], float(self.reg_covar))
            h = _softmax_cols(p["log_pi"][:, None] - 0.5 * logdet[:, None] - 0.5 * maha)
            E = U[None] - Z[None] @ A_n.transpose(0, 2, 1)
            R = _weighted_cov_factor(E, h, 1e-6)
            N_n = R @ R.transpose(0, 2, 1)
        A = A_n / tau
        Sxx = s_x**2 * S_n
        mu_x = x_star + s_x * p["mu"]
        mu_d = np.einsum("kij,kj->ki", A, mu_x - x_star)
        Sdx = A @ Sxx
        Sdd = Sdx @ A.transpose(0, 2, 1) + (s_x / tau) ** 2 * N_n
        cov = np.block([[Sxx, Sdx.transpose(0, 2, 1)], [Sdx, Sdd]])
        priors = p["pi"][keep] / p["pi"][keep].sum()
        P = p["Qinv"].T @ p["Qinv"]
        self._set_params(
            priors,
            np.hstack([mu_x, mu_d])[keep],
            0.5 * (cov + cov.transpose(0, 2, 1))[keep],
            A[keep],
            x_star,
            P / np.linalg.eigvalsh(P)[-1],
        )
        self.length_scale_ = s_x
        self.time_scale_ = tau

    def _set_params(
        self, priors, means, covariances, A, attractor, lyapunov_matrix=None, speed_knots=None
    ) -> None:
        """Set learned parameters and precompute the velocity regression (also used by loading)."""
        self.priors_ = np.asarray(priors, dtype=float)
        if np.any(self.priors_ <= 0):
            raise ValueError("all priors must be positive; drop the empty components")
        self.means_ = np.asarray(means, dtype=float)
        self.covariances_ = np.asarray(covariances, dtype=float)
        self.A_ = np.asarray(A, dtype=float)
        self.attractor_ = np.asarray(attractor, dtype=float)
        d = self.A_.shape[1]
        self.lyapunov_matrix_ = (
            np.eye(d) if lyapunov_matrix is None else np.asarray(lyapunov_matrix, dtype=float)
        )
        self.b_ = -np.einsum("kij,j->ki", self.A_, self.attractor_)
        self.n_dims_ = d
        self.n_components_ = len(self.priors_)
        Sxx = self.covariances_[:, :d, :d]
        L = np.linalg.cholesky(Sxx)
        P = np.linalg.inv(L).transpose(0, 2, 1)
        log_norm = (
            np.log(self.priors_)
            - np.log(np.diagonal(L, axis1=1, axis2=2)).sum(axis=1)
            - 0.5 * d * _LOG_2PI
        )
        Sdd = self.covariances_[:, d:, d:]
        Sdx = self.covariances_[:, d:, :d]
        cond_cov = Sdd - Sdx @ self.A_.transpose(0, 2, 1)
        self.conditional_ = ConditionalGMM(
            log_norm,
            self.means_[:, :d].copy(),
            P,
            self.A_.copy(),
            self.b_.copy(),
            0.5 * (cond_cov + cond_cov.transpose(0, 2, 1)),
        )
        self.speed_knots_ = None if speed_knots is None else np.asarray(speed_knots, dtype=float)
        self._predict_list = self._make_predict_list()
        self._predict_one = self._make_predict_one()

    def __getstate__(self) -> dict:
        """Picklable state: without the single-state closures, which :meth:`__setstate__`
        rebuilds from the same arrays."""
        state = self.__dict__.copy()
        state.pop("_predict_one", None)
        state.pop("_predict_list", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        if "conditional_" in state:
            self._predict_list = self._make_predict_list()
            self._predict_one = self._make_predict_one()

    def _make_predict_one(self):
        """The single-state velocity on arrays, (d,) -> (d,) (:meth:`_make_predict_list`)."""
        predict_list, array = self._predict_list, np.array

        def predict_one(x: np.ndarray) -> np.ndarray:
            return array(predict_list(x.tolist()))

        return predict_one

    def _make_predict_list(
        self, pre: np.ndarray | None = None, with_speed: bool = False, euler: bool = False
    ):
        """The single-state velocity on Python floats: the GMR (eq. 5) times the speed profile
        if there is one, from one numpy product; the K log weights, their log-sum-exp, the
        weighted sum and ``np.interp`` on the knots (a bisection) run on floats, since numpy's
        per-call overhead is the whole cost on a few numbers.

        ``pre`` None: ``f(x)`` for a list x of d floats -> list of d floats. ``pre`` (m, d):
        ``f(q) = velocity at u = q @ pre`` for a list q of m floats whose last is 1 (an affine
        map, e.g. Algorithm 1's ``beta (xi - xi~)`` of a coupling's weights), folded into the
        product. The product gives each component's whitened input ``z_k = (u - mu_k) P_k``,
        its regression ``c_k + A_k u`` and, with a profile, ``C (u - xi*)`` with ``C^T C = P``
        (so ``log sqrt(V) = log ||C (u - xi*)||``); without ``pre`` the ``u - xi*`` that enters
        it is taken on floats, exactly as :meth:`speed_scale` does. ``with_speed``: return the
        velocity and the profile value ``s`` (1 without a profile), for a caller that adapts its
        step to it.

        ``euler``: ``f(q, h)``, the forward-Euler step ``xi + h f`` as an array (d,) from the
        state ``xi``, the query's first d numbers (:meth:`CDS.step`): the product also copies
        ``xi`` (identity columns), and the weighted sum ``sum_k (h w_k) (c_k + A_k u) + 1 xi``
        is the second product (no loop over d floats, no array from a list; the same value to
        round-off).
        """
        cond = self.conditional_
        k, d, _ = cond._shape
        kn, n_mu = k * d, 2 * k * d
        W = cond.query_matrix()  # rows: u, 1; columns: z_k, then c_k + A_k u
        profile = self.speed_knots_ is not None
        x_star = self.attractor_.tolist()
        if profile:  # rows u - xi*: columns C^T (P = C^T C)
            C_T = np.linalg.cholesky(self.lyapunov_matrix_)
            W = np.block([[W, np.zeros((d + 1, d))], [np.zeros((d, W.shape[1])), C_T]])
            lr, ls = self.speed_knots_[0].tolist(), self.speed_knots_[1].tolist()
            slopes = [
                (b1 - b0) / (a1 - a0)
                for a0, a1, b0, b1 in zip(lr, lr[1:], ls, ls[1:], strict=False)
            ]
            lo, hi, s_lo, s_hi = lr[0], lr[-1], ls[0], ls[-1]
        if pre is not None:
            pre = np.asarray(pre, dtype=float)
            last = np.zeros((len(pre), 1))
            last[-1] = 1.0
            rows = [pre, last] + ([pre - last * self.attractor_] if profile else [])
            W = np.hstack(rows) @ W
        if euler:  # columns z_k, [C (u - xi*)], c_k + A_k u, xi (the query's first d)
            W = np.hstack([W[:, :kn], W[:, n_mu:], W[:, kn:n_mu], np.eye(len(W), d)])
            at_c = kn  # C (u - xi*) in the product
            rest = slice(kn + d if profile else kn, None)
        else:  # columns z_k, c_k + A_k u, [C (u - xi*)]
            at_c = n_mu
            rest = slice(kn, n_mu)
        n_z = at_c + d if profile else kn  # the leading entries needed as floats
        # W.T.dot(q) is q @ W, the same BLAS product without np.dot's dispatch
        matvec = np.ascontiguousarray(W).T.dot
        blocks = tuple(
            zip(cond.log_norm.tolist(), range(0, kn, d), range(d, kn + 1, d), strict=True)
        )
        exp, log, hypot, bisect = math.exp, math.log, math.hypot, bisect_right
        one = [1.0]
        n_sum = k + 1 if euler else k  # rows of the weighted sum

        def predict_list(x: list, h: float = 1.0):
            if pre is not None:
                y = matvec(x)
            elif profile:
                y = matvec(x + one + [a - b for a, b in zip(x, x_star)])  # noqa: B905
            else:
                y = matvec(x + one)
            z = y[:n_z].tolist()
            # component_weights, inlined (a call costs as much as one of its lines here)
            s = [ln - 0.5 * hypot(*z[a:b]) ** 2 for ln, a, b in blocks]
            top = max(s)
            e = [exp(v - top) for v in s]
            scale = 1.0 / sum(e)
            speed = 1.0
            if profile:
                r = hypot(*z[at_c:])  # sqrt(V(u))
                ln_s = s_lo
                if r > 0.0:
                    lv = log(r)
                    if lv >= hi:
                        ln_s = s_hi
                    elif lv > lo:  # np.interp
                        j = bisect(lr, lv) - 1
                        ln_s = slopes[j] * (lv - lr[j]) + ls[j]
                speed = exp(ln_s)
                scale *= speed
            regressions = y[rest].reshape(n_sum, d).T  # (d, K [+ 1]): c_k + A_k u [, xi]
            if euler:
                scale *= h
                return regressions.dot([v * scale for v in e] + one)
            out = regressions.dot([v * scale for v in e]).tolist()
            return (out, speed) if with_speed else out

        return predict_list

    def speed_scale(self, X: np.ndarray) -> np.ndarray:
        """Speed profile s(X) (n_samples,) (ones without a profile); see
        :func:`speed_profile_knots`."""
        self._check_fitted()
        X = np.asarray(X, dtype=float)
        if self.speed_knots_ is None:
            return np.ones(len(X))
        v = self.lyapunov_value(X)
        lv = 0.5 * np.log(np.maximum(v, 1e-300))
        return np.exp(np.interp(lv, self.speed_knots_[0], self.speed_knots_[1]))

    # --------------------------------------------------------------- prediction
    def _check_fitted(self) -> ConditionalGMM:
        if not hasattr(self, "conditional_"):
            raise RuntimeError("SEDS is not fitted; call fit(X, X_dot) first")
        return self.conditional_

    def predict(self, X: np.ndarray) -> np.ndarray:
        """Velocities f(X) (eq. 5) for states X (n_samples, n_dims) -> (n_samples, n_dims)."""
        cond = self._check_fitted()
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != self.n_dims_:
            raise ValueError(f"X must be (n_samples, {self.n_dims_}), got {X.shape}")
        if self.speed_knots_ is None:
            return cond.predict(X)
        return self.speed_scale(X)[:, None] * cond.predict(X)

    def predict_one(self, x: np.ndarray) -> np.ndarray:
        """Fast velocity for one state x (n_dims,)."""
        self._check_fitted()
        return self._predict_one(np.asarray(x, dtype=float))

    def rollout(self, x0: np.ndarray, dt: float, n_steps: int) -> np.ndarray:
        """Forward Euler from x0 (d,) -> (n_steps+1, d), or (n, d) -> (n_steps+1, n, d)."""
        cond = self._check_fitted()
        x0 = np.asarray(x0, dtype=float)
        if x0.shape[-1] != self.n_dims_ or x0.ndim > 2:
            raise ValueError(f"x0 must be ({self.n_dims_},) or (n, {self.n_dims_}), got {x0.shape}")
        out = np.empty((n_steps + 1, *x0.shape))
        out[0] = x0
        x = x0.copy()
        del cond
        step = self._predict_one if x0.ndim == 1 else self.predict
        with threadpool_limits(limits=1):
            for t in range(n_steps):
                x = x + dt * step(x)
                out[t + 1] = x
        return out

    def lyapunov_value(self, X: np.ndarray) -> np.ndarray:
        """``V(X) = (x - xi*)^T P (x - xi*)`` for states X (n_samples, n_dims) -> (n_samples,)."""
        self._check_fitted()
        D = np.asarray(X, dtype=float) - self.attractor_
        return np.einsum("ni,ij,nj->n", D, self.lyapunov_matrix_, D)

    def max_eig_lyapunov(self) -> float:
        """Largest eigenvalue of any ``P A_k + A_k^T P`` (negative for a stable model, 1/s)."""
        self._check_fitted()
        PA = self.lyapunov_matrix_ @ self.A_
        return float(np.max(np.linalg.eigvalsh(PA + PA.transpose(0, 2, 1))))

    def max_eig_sym_A(self) -> float:
        """Largest eigenvalue of any A_k + A_k^T (the Euclidean SEDS condition, 1/s); may be
        positive for a stable model with a learned Lyapunov function (see
        :meth:`max_eig_lyapunov`)."""
        self._check_fitted()
        return float(np.max(np.linalg.eigvalsh(self.A_ + self.A_.transpose(0, 2, 1))))

    def is_stable(self) -> bool:
        """True if every ``P A_k + A_k^T P`` is negative definite (SEDS condition)."""
        return self.max_eig_lyapunov() < 0

    def euler_rate(self, gain: float = 1.0) -> float:
        """``|gain| max_k ||A_k||_P`` (1/s): the fastest linear rate of ``gain * f`` in the
        Lyapunov metric, ``||A||_P = ||C A C^-1||_2`` with ``C^T C = P`` (the Euclidean 2-norm
        when P = I)."""
        self._check_fitted()
        C = np.linalg.cholesky(self.lyapunov_matrix_).T
        A_P = C @ self.A_ @ np.linalg.inv(C)
        s_max = 1.0 if self.speed_knots_ is None else float(np.exp(self.speed_knots_[1].max()))
        return abs(gain) * s_max * float(np.max(np.linalg.norm(A_P, ord=2, axis=(1, 2))))

    def stable_dt(self, gain: float = 1.0) -> float:
        """Largest forward-Euler step (s) for ``xi_dot = gain * f(xi)``: ``0.5 / euler_rate``.

        Euler on ``xi_dot = g A_k xi`` is monotone in V for ``dt <= 1 / (g ||A_k||_P)``; half of
        that leaves room for the responsibilities' share of the Jacobian. SEDS makes the
        continuous-time field stable, not a forward-Euler map with an arbitrary step.
        """
        return 0.5 / max(self.euler_rate(gain), 1e-12)
