"""Gaussian mixture models (EM) and Gaussian mixture regression (GMR).

A GMM over a joint vector ``z = (z_in, z_out)`` is conditioned on ``z_in`` (paper eq. 5):

    E[z_out | z_in] = sum_k h_k(z_in) (c_k + B_k z_in),
    B_k = Sigma_oi^k (Sigma_ii^k)^-1,   c_k = mu_o^k - B_k mu_i^k,
    h_k(z_in) = pi_k N(z_in; mu_i^k, Sigma_ii^k) / sum_j pi_j N(z_in; mu_i^j, Sigma_ii^j),
    Cov[z_out | z_in, k] = Sigma_oo^k - B_k Sigma_io^k.

Everything that does not depend on the query (``B_k``, ``c_k``, the Cholesky factors of the input
precisions and the log normalisers) is computed once by :func:`condition`, so a query is a few
small matrix products. Responsibilities are normalised in log space (log-sum-exp) from the
Cholesky factors of the precisions, so they stay finite arbitrarily far from the data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from scipy import linalg
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_limits  # a scikit-learn dependency

__all__ = [
    "GMR",
    "ConditionalGMM",
    "condition",
    "fit_gmm",
    "log_responsibilities",
    "precision_cholesky",
]

_LOG_2PI = float(np.log(2.0 * np.pi))


def precision_cholesky(covariances: np.ndarray) -> np.ndarray:
    """Upper factors ``P_k`` with ``Sigma_k^-1 = P_k P_k^T`` (scikit-learn's convention).

    covariances: (K, n, n). Returns (K, n, n). The squared Mahalanobis distance of ``x`` is
    ``||(x - mu_k) @ P_k||^2``.
    """
    covariances = np.asarray(covariances, dtype=float)
    out = np.empty_like(covariances)
    for k, cov in enumerate(covariances):
        try:
            chol = linalg.cholesky(cov, lower=True)
        except linalg.LinAlgError as exc:
            raise ValueError(
                f"covariance of component {k} is not positive definite; increase reg_covar or "
                "use fewer components"
            ) from exc
        out[k] = linalg.solve_triangular(chol, np.eye(cov.shape[0]), lower=True).T
    return out


def fit_gmm(
    X: np.ndarray,
    n_components: int,
    *,
    random_state: int = 0,
    reg_covar: float = 1e-6,
    max_iter: int = 200,
    n_init: int = 1,
    tol: float = 1e-4,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Fit a full-covariance GMM with EM (k-means initialisation, scikit-learn underneath).

    X: (n_samples, n_dims). Returns priors (K,), means (K, n_dims), covariances (K, n_dims, n_dims).
    """
    X = np.asarray(X, dtype=float)
    if X.ndim != 2 or X.shape[0] < n_components:
        raise ValueError(
            f"X must be (n_samples, n_dims) with n_samples >= n_components={n_components}; "
            f"got shape {X.shape}"
        )
    if not np.all(np.isfinite(X)):
        raise ValueError("X contains NaN or infinite values")
    gmm = GaussianMixture(
        n_components=n_components,
        covariance_type="full",
        reg_covar=reg_covar,
        max_iter=max_iter,
        n_init=n_init,
        tol=tol,
        random_state=random_state,
        init_params="kmeans",
    )
    with threadpool_limits(limits=1):  # small arrays: threaded BLAS only adds contention
        gmm.fit(X)
    return gmm.weights_.copy(), gmm.means_.copy(), gmm.covariances_.copy()


def gmm_bic(X: np.ndarray, n_components: int, *, random_state: int = 0, reg_covar: float = 1e-6):
    """Bayesian information criterion of a full-covariance EM fit (lower is better)."""
    gmm = GaussianMixture(
        n_components=n_components,
        covariance_type="full",
        reg_covar=reg_covar,
        random_state=random_state,
    ).fit(X)
    return float(gmm.bic(X))


def component_weights(z: list[float], blocks: tuple) -> tuple[list[float], float]:
    """The K unnormalised responsibilities of one query on Python floats and 1 / their sum:
    ``exp(log_norm_k - ||z_k||^2 / 2 - max)`` from the whitened inputs ``z`` (the K blocks
    ``z[a:b]`` of ``blocks = ((log_norm_k, a, b), ...)``; ``z`` may go on beyond them), for
    the single-query path of :class:`ConditionalGMM` (:class:`models.seds.SEDS`'s inlines the
    same lines, where the call would cost as much as one of them)."""
    hypot, exp = math.hypot, math.exp
    s = [ln - 0.5 * hypot(*z[a:b]) ** 2 for ln, a, b in blocks]
    top = max(s)
    e = [exp(v - top) for v in s]
    return e, 1.0 / sum(e)


@dataclass(frozen=True)
class ConditionalGMM:
    """A GMM conditioned on input dimensions, with everything query-independent precomputed.

    Attributes (K components, n_in inputs, n_out outputs):
        log_norm: (K,) ``log pi_k - 0.5 log|2 pi Sigma_ii^k|``.
        means_in: (K, n_in).
        prec_chol: (K, n_in, n_in), ``(Sigma_ii^k)^-1 = P P^T``.
        coef: (K, n_out, n_in), regression matrices ``B_k``.
        intercept: (K, n_out), ``c_k``.
        cond_cov: (K, n_out, n_out) or None, ``Sigma_oo^k - B_k Sigma_io^k``.
    """

    log_norm: np.ndarray
    means_in: np.ndarray
    prec_chol: np.ndarray
    coef: np.ndarray
    intercept: np.ndarray
    cond_cov: np.ndarray | None = None

    def __post_init__(self) -> None:
        k, n_in = self.means_in.shape
        n_out = self.intercept.shape[1]
        # flat layouts for the batch path: one matmul each for all components
        p_flat = np.ascontiguousarray(self.prec_chol.transpose(1, 0, 2).reshape(n_in, k * n_in))
        object.__setattr__(self, "_p_flat", p_flat)
        mp = np.einsum("ki,kij->kj", self.means_in, self.prec_chol).reshape(-1)
        object.__setattr__(self, "_mp_flat", mp)
        object.__setattr__(
            self, "_b_flat", np.ascontiguousarray(self.coef.reshape(k * n_out, n_in))
        )
        # block-summing matrix: (z * z) @ g_sum = -0.5 * per-component squared Mahalanobis
        g_sum = np.kron(np.eye(k), np.full((n_in, 1), -0.5))
        object.__setattr__(self, "_g_sum", g_sum)
        object.__setattr__(self, "_c_flat", self.intercept.reshape(-1).copy())
        object.__setattr__(self, "_shape", (k, n_in, n_out))
        object.__setattr__(self, "predict_list", self.make_predict_list())

    def __getstate__(self) -> dict:
        """Picklable state: the arrays, without the :meth:`make_predict_list` closure."""
        state = self.__dict__.copy()
        state.pop("predict_list", None)
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        object.__setattr__(self, "predict_list", self.make_predict_list())

    def query_matrix(self) -> np.ndarray:
        """``W`` (n_in + 1, K n_in + K n_out) of the single-query path: ``[x, 1] @ W`` is the
        components' whitened inputs ``z_k = (x - mu_k) P_k`` (K blocks of n_in), then their
        regressions ``c_k + B_k x`` (K blocks of n_out)."""
        top = np.hstack([self._p_flat, self._b_flat.T])
        return np.ascontiguousarray(
            np.vstack([top, np.concatenate([-self._mp_flat, self._c_flat])])
        )

    def scalar_basis(self) -> np.ndarray:
        """For a scalar input: ``[c_1 .. c_K, B_1 .. B_K]`` (2K, n_out), so that the conditional
        mean is ``w @ scalar_basis()`` with ``w`` from :meth:`make_scalar_weights`."""
        if self._shape[1] != 1:
            raise ValueError("scalar_basis needs a one-dimensional input")
        return np.vstack([self.intercept, self.coef[:, :, 0]])

    def make_scalar_weights(self) -> Callable[[float], list]:
        """For a scalar input x: ``w(x) = [h_1 .. h_K, x h_1 .. x h_K]`` (eq. 5's
        responsibilities, log-sum-exp normalised, on Python floats): the conditional mean is
        ``w(x) @ scalar_basis()``, linear in ``w``."""
        if self._shape[1] != 1:
            raise ValueError("make_scalar_weights needs a one-dimensional input")
        terms = tuple(
            zip(
                self.log_norm.tolist(),
                self.prec_chol[:, 0, 0].tolist(),
                self._mp_flat.tolist(),
                strict=True,
            )
        )
        exp = math.exp

        def weights(x: float) -> list:
            s = [ln - 0.5 * (x * p - m) ** 2 for ln, p, m in terms]
            top = max(s)
            e = [exp(v - top) for v in s]
            inv = 1.0 / sum(e)
            return [c * v for c in (inv, x * inv) for v in e]  # h, then x h

        return weights

    def make_predict_list(self) -> Callable[[list], list]:
        """The single-query conditional mean on Python floats: ``f(x)`` for a list x of n_in
        floats -> list of n_out floats (:meth:`predict_one`'s algebra).

        Tiny arrays make numpy's per-call overhead the whole cost, so the K (<= a few) log
        weights and their log-sum-exp run on floats, between one numpy product
        (:meth:`query_matrix`; none for a scalar input) and the weighted sum of the K
        regressions.
        """
        k, n_in, n_out = self._shape
        if n_in == 1:
            weights = self.make_scalar_weights()
            # basis.T.dot(w) is w @ basis, the same BLAS product without np.dot's dispatch
            mean = self.scalar_basis().T.dot

            def predict_list(x: list) -> list:
                return mean(weights(x[0])).tolist()

            return predict_list

        matvec = self.query_matrix().T.dot
        kn = k * n_in
        blocks = tuple(
            zip(self.log_norm.tolist(), range(0, kn, n_in), range(n_in, kn + 1, n_in), strict=True)
        )
        one = [1.0]

        def predict_list(x: list) -> list:
            y = matvec(x + one)
            e, inv = component_weights(y.tolist(), blocks)
            return y[kn:].reshape(k, n_out).T.dot([v * inv for v in e]).tolist()

        return predict_list

    @property
    def n_components(self) -> int:
        return self.means_in.shape[0]

    def responsibilities(self, X_in: np.ndarray) -> np.ndarray:
        """h_k(x) of eq. 5 for a batch X_in (n, n_in); rows sum to one. Returns (n, K)."""
        log_h = log_responsibilities(X_in, self.log_norm, self.means_in, self.prec_chol)
        return np.exp(log_h)

    def predict(
        self, X_in: np.ndarray, *, return_cov: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Conditional means (n, n_out) for X_in (n, n_in) (eq. 5); optionally covariances.

        The covariance is that of the mixture ``p(z_out | z_in)`` (law of total covariance).
        """
        X_in = np.atleast_2d(np.asarray(X_in, dtype=float))
        k, _, n_out = self._shape
        # same algebra as log_responsibilities, on the flat layouts (two BLAS products)
        z = X_in @ self._p_flat - self._mp_flat
        s = (z * z) @ self._g_sum + self.log_norm
        h = np.exp(s - s.max(axis=1, keepdims=True))
        h /= h.sum(axis=1, keepdims=True)  # (n, K)
        mu = (X_in @ self._b_flat.T + self._c_flat).reshape(-1, k, n_out)  # (n, K, n_out)
        mean = np.einsum("nk,nko->no", h, mu)
        if not return_cov:
            return mean
        if self.cond_cov is None:
            raise ValueError("conditional covariances were not precomputed (cond_cov is None)")
        dev = mu - mean[:, None, :]
        cov = np.einsum("nk,kab->nab", h, self.cond_cov) + np.einsum("nk,nka,nkb->nab", h, dev, dev)
        return mean, cov

    def predict_one(self, x: np.ndarray) -> np.ndarray:
        """Fast path for one query x (n_in,) -> (n_out,) (:meth:`make_predict_list`)."""
        return np.array(self.predict_list(np.asarray(x, dtype=float).tolist()))


def log_responsibilities(
    X_in: np.ndarray, log_norm: np.ndarray, means_in: np.ndarray, prec_chol: np.ndarray
) -> np.ndarray:
    """log h_k(x) (eq. 5), normalised with log-sum-exp. X_in (n, n_in) -> (n, K)."""
    z = np.einsum("ni,kij->nkj", X_in, prec_chol) - np.einsum("ki,kij->kj", means_in, prec_chol)
    s = log_norm[None, :] - 0.5 * np.einsum("nkj,nkj->nk", z, z)
    smax = s.max(axis=1, keepdims=True)
    return s - smax - np.log(np.exp(s - smax).sum(axis=1, keepdims=True))


def condition(
    priors: np.ndarray,
    means: np.ndarray,
    covariances: np.ndarray,
    i_in: Sequence[int],
    i_out: Sequence[int],
) -> ConditionalGMM:
    """Precompute GMR of ``z[i_out]`` on ``z[i_in]`` for a joint GMM (eq. 5)."""
    priors = np.asarray(priors, dtype=float)
    means = np.asarray(means, dtype=float)
    covariances = np.asarray(covariances, dtype=float)
    i_in = np.asarray(i_in, dtype=int).reshape(-1)
    i_out = np.asarray(i_out, dtype=int).reshape(-1)
    n_dims = means.shape[1]
    if i_in.size == 0 or i_out.size == 0:
        raise ValueError("i_in and i_out must be non-empty")
    if np.intersect1d(i_in, i_out).size or i_in.max() >= n_dims or i_out.max() >= n_dims:
        raise ValueError(f"i_in {i_in} and i_out {i_out} must be disjoint indices < {n_dims}")
    if np.any(priors <= 0):
        raise ValueError("all priors must be positive")
    s_ii = covariances[:, i_in][:, :, i_in]
    s_oi = covariances[:, i_out][:, :, i_in]
    s_oo = covariances[:, i_out][:, :, i_out]
    prec_chol = precision_cholesky(s_ii)
    prec = np.einsum("kij,klj->kil", prec_chol, prec_chol)
    coef = np.einsum("koi,kij->koj", s_oi, prec)
    intercept = means[:, i_out] - np.einsum("koi,ki->ko", coef, means[:, i_in])
    log_det_prec = np.log(np.abs(np.diagonal(prec_chol, axis1=1, axis2=2))).sum(axis=1)
    log_norm = np.log(priors) + log_det_prec - 0.5 * i_in.size * _LOG_2PI
    cond_cov = s_oo - np.einsum("koi,kpi->kop", coef, s_oi)
    cond_cov = 0.5 * (cond_cov + cond_cov.transpose(0, 2, 1))
    return ConditionalGMM(log_norm, means[:, i_in].copy(), prec_chol, coef, intercept, cond_cov)


class GMR:
    """GMM fitted with EM over joint data, regressed on any subset of its dimensions.

    Parameters
    ----------
    n_components : number of Gaussians K.
    random_state : seed of the EM initialisation.
    reg_covar : added to the covariance diagonals during EM (scikit-learn semantics).
    max_iter : EM iterations.

    Attributes
    ----------
    priors_ (K,), means_ (K, n_dims), covariances_ (K, n_dims, n_dims), n_dims_,
    i_in_, i_out_, conditional_ (:class:`ConditionalGMM`) after :meth:`precompute`.
    """

    def __init__(
        self,
        n_components: int = 4,
        *,
        random_state: int = 0,
        reg_covar: float = 1e-6,
        max_iter: int = 200,
    ) -> None:
        self.n_components = n_components
        self.random_state = random_state
        self.reg_covar = reg_covar
        self.max_iter = max_iter

    def fit(self, X: np.ndarray) -> GMR:
        """Fit the joint GMM on X (n_samples, n_dims) with EM."""
        X = np.asarray(X, dtype=float)
        priors, means, covs = fit_gmm(
            X,
            self.n_components,
            random_state=self.random_state,
            reg_covar=self.reg_covar,
            max_iter=self.max_iter,
        )
        self._set_params(priors, means, covs)
        return self

    def _set_params(self, priors: np.ndarray, means: np.ndarray, covs: np.ndarray) -> None:
        self.priors_ = np.asarray(priors, dtype=float)
        self.means_ = np.asarray(means, dtype=float)
        self.covariances_ = np.asarray(covs, dtype=float)
        self.n_dims_ = self.means_.shape[1]
        for name in ("i_in_", "i_out_", "conditional_"):
            self.__dict__.pop(name, None)

    @classmethod
    def from_params(
        cls, priors: np.ndarray, means: np.ndarray, covariances: np.ndarray, **hyper
    ) -> GMR:
        """A fitted GMR from given mixture parameters (no EM)."""
        model = cls(n_components=len(priors), **hyper)
        model._set_params(priors, means, covariances)
        return model

    def _check_fitted(self) -> None:
        if not hasattr(self, "means_"):
            raise RuntimeError("GMR is not fitted; call fit(X) first")

    def condition(self, i_in: Sequence[int], i_out: Sequence[int] | None = None) -> ConditionalGMM:
        """Return the precomputed regression of ``i_out`` (default: the rest) on ``i_in``."""
        self._check_fitted()
        i_in = [int(i) for i in np.atleast_1d(i_in)]
        if i_out is None:
            i_out = [i for i in range(self.n_dims_) if i not in i_in]
        return condition(self.priors_, self.means_, self.covariances_, i_in, i_out)

    def precompute(self, i_in: Sequence[int], i_out: Sequence[int] | None = None) -> GMR:
        """Store the regression of ``i_out`` on ``i_in`` for :meth:`predict`; returns self."""
        self.conditional_ = self.condition(i_in, i_out)
        self.i_in_ = np.atleast_1d(np.asarray(i_in, dtype=int))
        self.i_out_ = (
            np.setdiff1d(np.arange(self.n_dims_), self.i_in_)
            if i_out is None
            else np.atleast_1d(np.asarray(i_out, dtype=int))
        )
        return self

    def _conditional(self) -> ConditionalGMM:
        if not hasattr(self, "conditional_"):
            raise RuntimeError("call precompute(i_in, i_out) before predict")
        return self.conditional_

    def predict(
        self, X_in: np.ndarray, *, return_cov: bool = False
    ) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
        """Conditional means (n, n_out) of the precomputed outputs given X_in (n, n_in)."""
        cond = self._conditional()
        X_in = np.asarray(X_in, dtype=float)
        if X_in.ndim == 1:
            X_in = X_in.reshape(-1, cond.means_in.shape[1])
        if X_in.shape[1] != cond.means_in.shape[1]:
            raise ValueError(f"X_in must have {cond.means_in.shape[1]} columns, got {X_in.shape}")
        return cond.predict(X_in, return_cov=return_cov)

    def predict_one(self, x_in: np.ndarray) -> np.ndarray:
        """Fast single query x_in (n_in,) -> (n_out,)."""
        return self._conditional().predict_one(np.asarray(x_in, dtype=float))

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """Joint log density of X (n, n_dims) under the GMM (eq. 2-3)."""
        self._check_fitted()
        X = np.atleast_2d(np.asarray(X, dtype=float))
        pc = precision_cholesky(self.covariances_)
        z = np.einsum("ni,kij->nkj", X, pc) - np.einsum("ki,kij->kj", self.means_, pc)
        log_det = np.log(np.abs(np.diagonal(pc, axis1=1, axis2=2))).sum(axis=1)
        s = (
            np.log(self.priors_)
            + log_det
            - 0.5 * self.n_dims_ * _LOG_2PI
            - 0.5 * np.einsum("nkj,nkj->nk", z, z)
        )
        smax = s.max(axis=1, keepdims=True)
        return (smax + np.log(np.exp(s - smax).sum(axis=1, keepdims=True)))[:, 0]
