# ruff: noqa
"""Frozen copy of ``models/seds.py`` as of commit 96f29cb (before issue 13), for side-by-side
benchmarks only (``bench_seds_shapes.py``): "today's" SEDS. Not part of the library.

Original docstring:

Stable Estimator of Dynamical Systems (SEDS; Khansari-Zadeh & Billard 2011).

A GMM over ``(xi, xi_dot)`` whose GMR velocity field (Lukic et al., eq. 5)

    xi_dot = f(xi) = sum_k h_k(xi) (A_k xi + b_k)

is globally asymptotically stable at the attractor ``xi*`` when, for every k (SEDS conditions),

    A_k + A_k^T negative definite,   b_k = -A_k xi*,

with ``A_k = Sigma_dx^k (Sigma_xx^k)^-1`` and ``b_k = mu_xdot^k - A_k mu_x^k``. Then
``f(xi) = sum_k h_k(xi) A_k (xi - xi*)`` and ``V = ||xi - xi*||^2`` decreases strictly.

Parameterisation (the conditions hold at every iterate, not only at the solution):

    A_k = -(M_k M_k^T + eps I) + (W_k - W_k^T)      (M_k full, W_k strictly upper)
    pi = softmax(logits),  Sigma_xx^k = L_k L_k^T   (L_k lower, log-diagonal)
    mu_xdot^k = A_k (mu_x^k - xi*),  Sigma_dx^k = A_k Sigma_xx^k,
    Sigma_dd^k = A_k Sigma_xx^k A_k^T + N_k         (N_k = R_k R_k^T, velocity noise),

so the joint Gaussian is that of ``(xi, A_k (xi - xi*) + noise)`` and is positive definite. The
objectives are the SEDS ones: mean squared velocity error (``"mse"``), or the negative joint
log-likelihood (``"likelihood"``). Both are minimised with L-BFGS-B and analytic gradients, from an
EM initialisation on ``[xi, xi_dot]`` projected onto the stable set.

Fitting runs on normalised data: ``z = (xi - xi*) / s_x`` and ``u = xi_dot * tau / s_x`` with a
scalar length scale ``s_x`` (RMS distance to the attractor) and time scale ``tau = s_x / mean
||xi_dot||``; ``eps`` (``stability_margin``) is expressed in these units (rate 1 = the data's
typical speed over its typical distance). If there are more than ``max_samples`` samples, a
seeded random subset of that size is used for the optimisation (the EM initialisation too).

``n_components="auto"`` chooses K in ``1..max_auto_components`` by the Bayesian information
criterion of an EM fit of the normalised joint data ``[z, u]``.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass

import numpy as np
from scipy.optimize import minimize
from sklearn.exceptions import ConvergenceWarning
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits  # a scikit-learn dependency

from models.gmr import ConditionalGMM

__all__ = ["SEDS", "SedsShapes", "likelihood_objective", "mse_objective", "pack", "unpack"]

_LOG_2PI = float(np.log(2.0 * np.pi))


@dataclass(frozen=True)
class SedsShapes:
    """Layout of the flat parameter vector (K components, d dims)."""

    n_components: int
    n_dims: int
    with_noise: bool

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
        return [*s, k * self.n_tril] if self.with_noise else s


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


def log_scale_bounds(shapes: SedsShapes) -> list[tuple[float | None, float | None]]:
    """L-BFGS-B bounds: :data:`LOG_SCALE_RANGE` on the log-diagonals of L (and R), else free."""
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
    return out


def unpack(theta: np.ndarray, shapes: SedsShapes, eps: float) -> dict[str, np.ndarray]:
    """Flat parameters -> logits, pi, mu, L, M, Wu (strict upper), A, and R (noise factor)."""
    k, d = shapes.n_components, shapes.n_dims
    parts = np.split(theta, np.cumsum(shapes.sizes)[:-1])
    logits = parts[0]
    pi = np.exp(logits - logits.max())
    pi /= pi.sum()
    mu = parts[1].reshape(k, d)
    L = _tril_from_flat(parts[2].reshape(k, shapes.n_tril), d)
    M = parts[3].reshape(k, d, d)
    W = np.zeros((k, d, d))
    r, c = np.triu_indices(d, 1)
    W[:, r, c] = parts[4].reshape(k, shapes.n_triu)
    A = -(M @ M.transpose(0, 2, 1)) - eps * np.eye(d) + W - W.transpose(0, 2, 1)
    out = {"logits": logits, "pi": pi, "mu": mu, "L": L, "M": M, "A": A}
    if shapes.with_noise:
        out["R"] = _tril_from_flat(parts[5].reshape(k, shapes.n_tril), d)
    return out


def pack(
    logits: np.ndarray,
    mu: np.ndarray,
    L: np.ndarray,
    M: np.ndarray,
    skew: np.ndarray,
    R: np.ndarray | None = None,
) -> np.ndarray:
    """Inverse of :func:`unpack` (skew: (K, d, d) skew-symmetric part of A)."""
    d = mu.shape[1]
    r, c = np.triu_indices(d, 1)
    parts = [logits, mu.ravel(), _tril_to_flat(L).ravel(), M.ravel(), skew[:, r, c].ravel()]
    if R is not None:
        parts.append(_tril_to_flat(R).ravel())
    return np.concatenate(parts)


def _chain_A(gA: np.ndarray, M: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradient wrt A -> gradients wrt M and the strict upper triangle of W."""
    d = M.shape[1]
    gM = -(gA + gA.transpose(0, 2, 1)) @ M
    gS = gA - gA.transpose(0, 2, 1)
    r, c = np.triu_indices(d, 1)
    return gM, gS[:, r, c]


def _gauss_terms(Z: np.ndarray, mu: np.ndarray, L: np.ndarray):
    """Pieces of N(z; mu_k, L L^T) in (K, N, ...) layout: D, Sinv, logdet (K,), maha (K, N)."""
    d = L.shape[1]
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


def mse_objective(
    theta: np.ndarray, Z: np.ndarray, U: np.ndarray, shapes: SedsShapes, eps: float
) -> tuple[float, np.ndarray]:
    """SEDS-MSE: J = 1/(2N) sum_n ||f(z_n) - u_n||^2 and its gradient (normalised units)."""
    p = unpack(theta, shapes, eps)
    pi, mu, L, M, A = p["pi"], p["mu"], p["L"], p["M"], p["A"]
    n = Z.shape[0]
    D, Sinv, logdet, maha = _gauss_terms(Z, mu, L)
    h = _softmax_cols(np.log(pi)[:, None] - 0.5 * logdet[:, None] - 0.5 * maha)  # (K, N)
    Yk = Z[None] @ A.transpose(0, 2, 1)  # (K, N, d): A_k z_n
    f = np.sum(h[:, :, None] * Yk, axis=0)
    r = f - U
    J = 0.5 * float(np.sum(r * r)) / n
    gA = (h[:, :, None] * r[None]).transpose(0, 2, 1) @ Z / n
    g = h * np.sum((Yk - f[None]) * r[None], axis=2) / n  # dJ/ds_kn
    g_logits = g.sum(axis=1) - pi * g.sum()
    g_mu = np.einsum("kij,kj->ki", Sinv, np.sum(g[:, :, None] * D, axis=1))
    gL = _tril_grad_to_flat(2.0 * _cov_grad(g, D, Sinv) @ L, L)
    gM, gW = _chain_A(gA, M)
    return J, np.concatenate([g_logits, g_mu.ravel(), gL.ravel(), gM.ravel(), gW.ravel()])


def likelihood_objective(
    theta: np.ndarray, Z: np.ndarray, U: np.ndarray, shapes: SedsShapes, eps: float
) -> tuple[float, np.ndarray]:
    """SEDS-likelihood: J = -1/N sum_n log p(z_n, u_n) (eq. 2-4 with the SEDS constraints)."""
    p = unpack(theta, shapes, eps)
    pi, mu, L, M, A, R = p["pi"], p["mu"], p["L"], p["M"], p["A"], p["R"]
    n, d = Z.shape
    D, Sinv, logdet, maha = _gauss_terms(Z, mu, L)
    Ek = U[None] - Z[None] @ A.transpose(0, 2, 1)  # velocity residuals e_kn
    Rinv = np.linalg.inv(R)
    Ninv = Rinv.transpose(0, 2, 1) @ Rinv
    Ye = Ek @ Rinv.transpose(0, 2, 1)
    maha_e = np.sum(Ye * Ye, axis=2)
    logdet_n = 2.0 * np.log(R[:, np.arange(d), np.arange(d)]).sum(axis=1)
    t = (
        np.log(pi)[:, None]
        - 0.5 * (logdet + logdet_n)[:, None]
        - 0.5 * (maha + maha_e)
        - d * _LOG_2PI
    )
    tmax = t.max(axis=0, keepdims=True)
    lse = tmax[0] + np.log(np.exp(t - tmax).sum(axis=0))
    J = -float(lse.mean())
    g = -np.exp(t - lse[None]) / n  # dJ/dt_kn
    g_logits = g.sum(axis=1) - pi * g.sum()
    g_mu = np.einsum("kij,kj->ki", Sinv, np.sum(g[:, :, None] * D, axis=1))
    gL = _tril_grad_to_flat(2.0 * _cov_grad(g, D, Sinv) @ L, L)
    gR = _tril_grad_to_flat(2.0 * _cov_grad(g, Ek, Ninv) @ R, R)
    gA = (g[:, :, None] * (Ek @ Ninv)).transpose(0, 2, 1) @ Z
    gM, gW = _chain_A(gA, M)
    return J, np.concatenate(
        [g_logits, g_mu.ravel(), gL.ravel(), gM.ravel(), gW.ravel(), gR.ravel()]
    )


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


class SEDS:
    """Stable Estimator of Dynamical Systems (see module docstring for the formulation).

    Parameters
    ----------
    n_components : K, or ``"auto"`` (BIC over ``1..max_auto_components``).
    objective : ``"mse"`` or ``"likelihood"``.
    max_iter : L-BFGS-B iterations.
    tol : L-BFGS-B relative objective tolerance (``ftol``).
    random_state : seed for subsampling and the EM initialisation.
    stability_margin : eps, in normalised rate units: A_k + A_k^T <= -2 eps I.
    max_samples : samples used for fitting (seeded random subset beyond that).
    max_auto_components : upper end of the BIC search when ``n_components="auto"``.
    reg_covar : added to the diagonal of the fitted Sigma_xx^k in normalised units (data RMS 1),
        so that degenerate data (e.g. 9 hand DoF moved by two synergies) still give usable,
        positive definite Gaussians; it does not touch A_k, so stability is unaffected.

    Attributes
    ----------
    priors_ (K,), means_ (K, 2d), covariances_ (K, 2d, 2d) over (xi, xi_dot);
    A_ (K, d, d), b_ (K, d), attractor_ (d,), n_components_, n_dims_, n_iter_, converged_,
    objective_value_ (normalised units), fit_time_ (s), conditional_ (for predict).
    """

    def __init__(
        self,
        n_components: int | str = 6,
        objective: str = "mse",
        max_iter: int = 500,
        tol: float = 1e-9,
        random_state: int = 0,
        *,
        stability_margin: float = 1e-2,
        max_samples: int = 2000,
        max_auto_components: int = 8,
        reg_covar: float = 1e-6,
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

    # ------------------------------------------------------------------ fitting
    def _validate(self, X, X_dot, attractor):
        if self.objective not in _OBJECTIVES:
            raise ValueError(
                f"objective must be one of {sorted(_OBJECTIVES)}, got {self.objective!r}"
            )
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
        return X, X_dot, x_star

    def fit(self, X: np.ndarray, X_dot: np.ndarray, attractor: np.ndarray | None = None) -> SEDS:
        """Fit on concatenated demonstrations X, X_dot (n_samples, n_dims); attractor default 0.

        Runs with BLAS limited to one thread: the arrays are small and multi-threaded BLAS only
        adds contention (about 5x slower on a busy 2-core machine).
        """
        with threadpool_limits(limits=1):
            return self._fit(X, X_dot, attractor)

    def _fit(self, X: np.ndarray, X_dot: np.ndarray, attractor: np.ndarray | None) -> SEDS:
        t0 = time.perf_counter()
        X, X_dot, x_star = self._validate(X, X_dot, attractor)
        rng = np.random.default_rng(self.random_state)
        n, d = X.shape
        if n > self.max_samples:
            idx = np.sort(rng.choice(n, size=self.max_samples, replace=False))
            X, X_dot = X[idx], X_dot[idx]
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
        eps = float(self.stability_margin)
        shapes = SedsShapes(K, d, self.objective == "likelihood")
        theta0 = self._initial_theta(ZU, K, eps, seed, shapes.with_noise)
        bounds = log_scale_bounds(shapes)
        lo, hi = (np.array([np.nan if b[i] is None else b[i] for b in bounds]) for i in (0, 1))
        theta0 = np.where(np.isnan(lo), theta0, np.maximum(theta0, lo))
        theta0 = np.where(np.isnan(hi), theta0, np.minimum(theta0, hi))
        res = minimize(
            _OBJECTIVES[self.objective],
            theta0,
            args=(Z, U, shapes, eps),
            jac=True,
            bounds=bounds,
            method="L-BFGS-B",
            options={"maxiter": self.max_iter, "ftol": self.tol, "gtol": 1e-10},
        )
        self._set_from_normalised(res.x, shapes, eps, Z, U, x_star, s_x, tau)
        self.n_iter_ = int(res.nit)
        self.converged_ = bool(res.success)
        self.objective_value_ = float(res.fun)
        self.fit_time_ = time.perf_counter() - t0
        return self

    def _choose_k(self, ZU: np.ndarray, seed: int) -> int:
        if self.n_components != "auto":
            if not isinstance(self.n_components, int | np.integer) or self.n_components < 1:
                raise ValueError(
                    f"n_components must be a positive int or 'auto', got {self.n_components!r}"
                )
            return int(self.n_components)
        best_k, best_bic = 1, np.inf
        for k in range(1, self.max_auto_components + 1):
            gm = GaussianMixture(k, covariance_type="full", reg_covar=1e-6, random_state=seed)
            bic = gm.fit(ZU).bic(ZU)
            if bic < best_bic:
                best_k, best_bic = k, bic
        return best_k

    @staticmethod
    def _initial_theta(ZU: np.ndarray, K: int, eps: float, seed: int, with_noise: bool):
        """EM on [z, u]; A_k by responsibility-weighted least squares, projected to be stable."""
        d = ZU.shape[1] // 2
        Z, U = ZU[:, :d], ZU[:, d:]
        gm = GaussianMixture(K, covariance_type="full", reg_covar=1e-6, random_state=seed)
        with warnings.catch_warnings():  # an unconverged EM is only a starting point here
            warnings.simplefilter("ignore", ConvergenceWarning)
            gm.fit(ZU)
        h = gm.predict_proba(ZU)
        mu = gm.means_[:, :d]
        Sxx = gm.covariances_[:, :d, :d] + 1e-6 * np.eye(d)
        zz = np.einsum("nk,ni,nj->kij", h, Z, Z) + 1e-6 * np.eye(d)
        uz = np.einsum("nk,ni,nj->kij", h, U, Z)
        A = np.linalg.solve(zz.transpose(0, 2, 1), uz.transpose(0, 2, 1)).transpose(0, 2, 1)
        M, skew = stable_projection(A, eps)
        logits = np.log(np.maximum(gm.weights_, 1e-12))
        R = None
        if with_noise:
            Ak = -(M @ M.transpose(0, 2, 1)) - eps * np.eye(d) + skew
            E = U[None] - Z[None] @ Ak.transpose(0, 2, 1)
            R = _weighted_cov_factor(E, h.T, 1e-4)
        return pack(logits, mu, np.linalg.cholesky(Sxx), M, skew, R)

    def _set_from_normalised(self, theta, shapes, eps, Z, U, x_star, s_x, tau) -> None:
        p = unpack(theta, shapes, eps)
        d = shapes.n_dims
        A_n = p["A"]
        S_n = p["L"] @ p["L"].transpose(0, 2, 1) + float(self.reg_covar) * np.eye(d)
        if shapes.with_noise:
            N_n = p["R"] @ p["R"].transpose(0, 2, 1)
        else:  # velocity noise: responsibility-weighted residual covariance
            _, _, logdet, maha = _gauss_terms(Z, p["mu"], p["L"])
            h = _softmax_cols(np.log(p["pi"])[:, None] - 0.5 * logdet[:, None] - 0.5 * maha)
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
        self._set_params(
            p["pi"], np.hstack([mu_x, mu_d]), 0.5 * (cov + cov.transpose(0, 2, 1)), A, x_star
        )
        self.n_components_ = shapes.n_components
        self.n_dims_ = d
        self.length_scale_ = s_x
        self.time_scale_ = tau

    def _set_params(self, priors, means, covariances, A, attractor) -> None:
        """Set learned parameters and precompute the velocity regression (also used by loading)."""
        self.priors_ = np.asarray(priors, dtype=float)
        self.means_ = np.asarray(means, dtype=float)
        self.covariances_ = np.asarray(covariances, dtype=float)
        self.A_ = np.asarray(A, dtype=float)
        self.attractor_ = np.asarray(attractor, dtype=float)
        self.b_ = -np.einsum("kij,j->ki", self.A_, self.attractor_)
        d = self.A_.shape[1]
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
        return cond.predict(X)

    def predict_one(self, x: np.ndarray) -> np.ndarray:
        """Fast velocity for one state x (n_dims,)."""
        return self._check_fitted().predict_one(np.asarray(x, dtype=float))

    def rollout(self, x0: np.ndarray, dt: float, n_steps: int) -> np.ndarray:
        """Forward Euler from x0 (d,) -> (n_steps+1, d), or (n, d) -> (n_steps+1, n, d)."""
        cond = self._check_fitted()
        x0 = np.asarray(x0, dtype=float)
        if x0.shape[-1] != self.n_dims_ or x0.ndim > 2:
            raise ValueError(f"x0 must be ({self.n_dims_},) or (n, {self.n_dims_}), got {x0.shape}")
        out = np.empty((n_steps + 1, *x0.shape))
        out[0] = x0
        x = x0.copy()
        step = cond.predict_one if x0.ndim == 1 else cond.predict
        with threadpool_limits(limits=1):
            for t in range(n_steps):
                x = x + dt * step(x)
                out[t + 1] = x
        return out

    def max_eig_sym_A(self) -> float:
        """Largest eigenvalue of any A_k + A_k^T (negative for a stable model, 1/s)."""
        self._check_fitted()
        return float(np.max(np.linalg.eigvalsh(self.A_ + self.A_.transpose(0, 2, 1))))

    def is_stable(self) -> bool:
        """True if every A_k + A_k^T is negative definite (SEDS condition)."""
        return self.max_eig_sym_A() < 0

    def euler_rate(self, gain: float = 1.0) -> float:
        """``|gain| max_k ||A_k||_2`` (1/s): the fastest linear rate of ``gain * f``."""
        self._check_fitted()
        return abs(gain) * float(np.max(np.linalg.norm(self.A_, ord=2, axis=(1, 2))))

    def stable_dt(self, gain: float = 1.0) -> float:
        """Largest forward-Euler step (s) for ``xi_dot = gain * f(xi)``: ``0.5 / euler_rate``.

        Euler on ``xi_dot = g A_k xi`` is monotone for ``dt <= 1 / (g ||A_k||_2)``; half of that
        leaves room for the responsibilities' share of the Jacobian. SEDS makes the
        continuous-time field stable, not a forward-Euler map with an arbitrary step.
        """
        return 0.5 / max(self.euler_rate(gain), 1e-12)
