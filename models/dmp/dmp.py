r"""Discrete DMP: transformation system, imitation and vectorised batch rollout.

Kroemer et al., appendix eq. 1, with the detractor ``u`` of section 2.2:

.. math::

    \ddot{y} = \alpha_z (\beta_z \tau^{-2} (g - y) - \tau^{-1} \dot{y})
               + a \tau^{-2} f(x) - \tau^{-2} u

(the appendix's reduced form ``... - tau y_dot`` for ``a = 0`` is a typo for ``tau^-1``).
All dimensions share one canonical system; the maths lives in pure functions
(:func:`dmp_acceleration`, :func:`target_forcing`, :func:`dmp_integrate`) and :class:`DMP` is a
thin scikit-learn style wrapper.
"""

import inspect
from dataclasses import KW_ONLY, dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.dmp.amplitude import kroemer_amplitude, standard_amplitude
from models.dmp.canonical_system import basis_centres, canonical_alpha, phase
from models.dmp.forcing_term import forcing_term, least_squares_weights, lwr_weights


class Coupling(Protocol):
    """Detractor ``u(x, y, yd)`` of section 2.2: (n_batch, n_dims) arrays to (n_batch, n_dims)."""

    def __call__(
        self, x: float, y: NDArray[np.float64], yd: NDArray[np.float64]
    ) -> NDArray[np.float64]: ...


@dataclass(frozen=True)
class Primitive:
    """Everything a rollout needs besides start, goal and amplitude.

    ``weights`` (n_dims, n_basis); ``centres``, ``widths`` (n_basis,); ``tau`` in s.
    """

    weights: NDArray[np.float64]
    centres: NDArray[np.float64]
    widths: NDArray[np.float64]
    alpha_z: float
    beta_z: float
    alpha_x: float
    tau: float


def dmp_acceleration(
    y: NDArray[np.float64],
    yd: NDArray[np.float64],
    g: NDArray[np.float64],
    af: NDArray[np.float64],
    tau: float,
    alpha_z: float,
    beta_z: float,
) -> NDArray[np.float64]:
    """Eq. 1 with the scaled forcing ``af = a f(x) - u`` already combined, all (..., n_dims)."""
    return alpha_z * (beta_z * (g - y) / tau**2 - yd / tau) + af / tau**2


def target_forcing(
    T: NDArray[np.float64],
    Y: NDArray[np.float64],
    tau: float,
    alpha_z: float,
    beta_z: float,
    amplitude: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Forcing that makes eq. 1 reproduce the demonstration ``Y`` (n_steps, n_dims).

    ``f_target = (tau^2 ydd - alpha_z (beta_z (g - y) - tau yd)) / a`` with ``g = Y[-1]`` and
    velocities/accelerations from second-order finite differences on ``T``.
    """
    Yd = np.gradient(Y, T, axis=0, edge_order=2)
    Ydd = np.gradient(Yd, T, axis=0, edge_order=2)
    g = Y[-1]
    return (tau**2 * Ydd - alpha_z * (beta_z * (g - Y) - tau * Yd)) / amplitude


def dmp_integrate(
    primitive: Primitive,
    T: NDArray[np.float64],
    y0: NDArray[np.float64],
    g: NDArray[np.float64],
    amplitude: NDArray[np.float64],
    yd0: NDArray[np.float64] | None = None,
    coupling: Coupling | None = None,
    n_substeps: int = 1,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Integrate eq. 1 with classical RK4 on the grid ``T`` (s, ``T[0]`` = movement start).

    ``y0, g, amplitude``: (n_batch, n_dims). The phase is evaluated in closed form, the forcing
    term once for all stage times, and every step is vectorised over the batch. ``coupling``
    returns the detractor ``u``, evaluated at every RK stage. Returns ``Y, Yd`` of shape
    (n_batch, n_steps, n_dims). Inputs are not modified.
    """
    if n_substeps < 1:
        raise ValueError(f"n_substeps must be >= 1, got {n_substeps}")
    p = primitive
    T = np.asarray(T, dtype=float)
    if T.ndim != 1 or np.any(np.diff(T) <= 0.0):
        raise ValueError("T must be a strictly increasing 1-D time grid")
    # stage times: for every (sub)step the start, midpoint and end
    fine = np.concatenate(
        [np.linspace(T[k], T[k + 1], n_substeps + 1)[:-1] for k in range(len(T) - 1)] + [T[-1:]]
    )
    h = np.diff(fine)
    t_stage = np.stack([fine[:-1], fine[:-1] + 0.5 * h, fine[1:]], axis=1)  # (n_fine-1, 3)
    x_stage = phase(t_stage - T[0], p.alpha_x, p.tau)
    f_stage = forcing_term(x_stage, p.weights, p.centres, p.widths)  # (n_fine-1, 3, n_dims)

    y = np.array(y0, dtype=float)
    yd = np.zeros_like(y) if yd0 is None else np.array(yd0, dtype=float)
    n_batch, n_dims = y.shape
    Y = np.empty((n_batch, len(T), n_dims))
    Yd = np.empty_like(Y)
    Y[:, 0], Yd[:, 0] = y, yd

    def acc(k: int, s: int, yy: NDArray[np.float64], vv: NDArray[np.float64]):
        af = amplitude * f_stage[k, s]
        if coupling is not None:
            af = af - coupling(float(x_stage[k, s]), yy, vv)
        return dmp_acceleration(yy, vv, g, af, p.tau, p.alpha_z, p.beta_z)

    for k in range(len(fine) - 1):
        dt = h[k]
        k1v, k1a = yd, acc(k, 0, y, yd)
        k2v = yd + 0.5 * dt * k1a
        k2a = acc(k, 1, y + 0.5 * dt * k1v, k2v)
        k3v = yd + 0.5 * dt * k2a
        k3a = acc(k, 1, y + 0.5 * dt * k2v, k3v)
        k4v = yd + dt * k3a
        k4a = acc(k, 2, y + dt * k3v, k4v)
        y = y + dt / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v)
        yd = yd + dt / 6.0 * (k1a + 2.0 * k2a + 2.0 * k3a + k4a)
        if (k + 1) % n_substeps == 0:
            i = (k + 1) // n_substeps
            Y[:, i], Yd[:, i] = y, yd
    return Y, Yd


_REGRESSIONS = {"lwr": lwr_weights, "least_squares": least_squares_weights}


def _as_demo(T: ArrayLike, Y: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    T = np.asarray(T, dtype=float)
    Y = np.asarray(Y, dtype=float)
    if Y.ndim == 1:
        Y = Y[:, None]
    if T.ndim != 1 or Y.ndim != 2 or len(T) != len(Y):
        raise ValueError(f"T must be (n_steps,), Y (n_steps, n_dims); got {T.shape}, {Y.shape}")
    if len(T) < 3 or np.any(np.diff(T) <= 0.0):
        raise ValueError("T must be strictly increasing with at least 3 samples")
    return T, Y


def _demonstrations(T, Y) -> list[tuple[NDArray[np.float64], NDArray[np.float64]]]:
    """One ``(T, Y)`` or lists of them as a list of validated demonstrations."""
    several = isinstance(T, list | tuple) and len(T) > 0 and np.ndim(T[0]) == 1
    if not several:
        return [_as_demo(T, Y)]
    if not isinstance(Y, list | tuple) or len(Y) != len(T):
        raise ValueError(f"got {len(T)} time grids but {len(Y)} demonstrations")
    demos = [_as_demo(Td, Yd) for Td, Yd in zip(T, Y, strict=True)]
    if len({Yd.shape[1] for _, Yd in demos}) != 1:
        raise ValueError("every demonstration must have the same number of dimensions")
    return demos


@dataclass(eq=False)
class DMP:
    """Discrete DMPs for ``n_dims`` dimensions sharing one canonical system (appendix eq. 1).

    Parameters
    ----------
    n_weights_per_dim : number of Gaussian basis functions ``M`` per dimension.
    alpha_z, beta_z : transformation-system gains; ``beta_z=None`` gives ``alpha_z / 4``
        (critically damped).
    alpha_x : canonical-system constant; ``None`` gives ``-ln(0.01)`` (x(tau) = 0.01).
    overlap : height at which neighbouring basis functions cross.
    eta : ``None`` for the standard amplitude ``a = g - y0``; a value in [0, 1] for the
        supervisory amplitude ``|eta (g - y0) + (1 - eta)(g_T - y0_T)|`` (section 2.3).
    regression : ``"lwr"`` (locally weighted regression, as in the paper) or
        ``"least_squares"`` (global fit of the same model).
    regularization : ridge coefficient for ``"least_squares"``.
    min_amplitude : a dimension whose training amplitude ``|a_T|`` is below this value is
        learned and replayed with ``a = 1`` (pure shape, no scaling), instead of dividing by
        ``a_T ~ 0``; such dimensions are listed in ``unscaled_dims_``.

    Attributes
    ----------
    weights_ : (n_dims, n_weights_per_dim) forcing weights.
    centres_, widths_ : (n_weights_per_dim,) basis functions on the phase.
    alpha_x_, beta_z_ : resolved constants. tau_ : demonstration duration in s.
    y0_, g_ : (n_dims,) start and goal of the demonstration (``y0_T, g_T``).
    amplitude_T_ : (n_dims,) training amplitude. unscaled_dims_ : (n_dims,) bool.
    primitive_ : :class:`Primitive` bundling the above for :func:`dmp_integrate`.
    """

    _: KW_ONLY
    n_weights_per_dim: int = 10
    alpha_z: float = 25.0
    beta_z: float | None = None
    alpha_x: float | None = None
    overlap: float = 0.8
    eta: float | None = None
    regression: str = "lwr"
    regularization: float = 0.0
    min_amplitude: float = 1e-6

    # -- amplitude -------------------------------------------------------------------------
    def _raw_amplitude(self, g: NDArray[np.float64], y0: NDArray[np.float64]):
        if self.eta is None:
            return standard_amplitude(g, y0)
        return kroemer_amplitude(g, y0, self.g_, self.y0_, self.eta)

    def amplitude(self, y0: ArrayLike, g: ArrayLike) -> NDArray[np.float64]:
        """Amplitude ``a`` used in a rollout from ``y0`` to ``g`` (..., n_dims)."""
        a = self._raw_amplitude(np.asarray(g, dtype=float), np.asarray(y0, dtype=float))
        return np.where(self.unscaled_dims_, 1.0, a)

    # -- estimator API ---------------------------------------------------------------------
    def fit(self, T, Y) -> "DMP":
        """Imitate demonstrations: ``T`` (n_steps,) in s and ``Y`` (n_steps, n_dims), or lists
        of them (several demonstrations, each with its own length and duration).

        With several demonstrations the start ``y0_`` and goal ``g_`` are their means,
        ``tau_`` the mean duration, each demonstration's phase runs on its own duration and its
        forcing is scaled by its own amplitude (``a = g_d - y0_d``, or the supervisory amplitude
        against the mean start and goal); the weights pool every sample (``lwr``:
        :func:`~models.dmp.forcing_term.lwr_weights` with ``amplitude``; ``least_squares``:
        the amplitude-scaled design per dimension).
        """
        demos = _demonstrations(T, Y)
        if self.regression not in _REGRESSIONS:
            raise ValueError(f"regression must be one of {sorted(_REGRESSIONS)}")
        if self.eta is not None and not 0.0 <= self.eta <= 1.0:
            raise ValueError(f"eta must lie in [0, 1], got {self.eta}")
        self.alpha_x_ = canonical_alpha(0.01) if self.alpha_x is None else float(self.alpha_x)
        self.beta_z_ = self.alpha_z / 4.0 if self.beta_z is None else float(self.beta_z)
        self.tau_ = float(np.mean([Td[-1] - Td[0] for Td, _ in demos]))
        self.n_dims_ = demos[0][1].shape[1]
        self.n_demos_ = len(demos)
        self.y0_ = np.mean([Yd[0] for _, Yd in demos], axis=0)
        self.g_ = np.mean([Yd[-1] for _, Yd in demos], axis=0)
        self.centres_, self.widths_ = basis_centres(
            self.n_weights_per_dim, self.alpha_x_, self.overlap
        )
        a_T = self._raw_amplitude(self.g_, self.y0_)
        self.unscaled_dims_ = np.abs(a_T) < self.min_amplitude
        self.amplitude_T_ = np.where(self.unscaled_dims_, 1.0, a_T)
        xs, forces, amps = [], [], []
        for Td, Yd in demos:
            tau_d = float(Td[-1] - Td[0])
            a_d = np.where(self.unscaled_dims_, 1.0, self._raw_amplitude(Yd[-1], Yd[0]))
            forces.append(target_forcing(Td, Yd, tau_d, self.alpha_z, self.beta_z_, 1.0))
            amps.append(np.broadcast_to(a_d, Yd.shape))
            xs.append(phase(Td - Td[0], self.alpha_x_, tau_d))
        x, F, A = np.concatenate(xs), np.vstack(forces), np.vstack(amps)
        if self.regression == "lwr":
            self.weights_ = lwr_weights(x, F, self.centres_, self.widths_, A)
        else:
            self.weights_ = np.vstack(
                [
                    least_squares_weights(
                        x, F[:, k : k + 1] / A[:, k : k + 1], self.centres_, self.widths_,
                        self.regularization, A[:, k],
                    )
                    for k in range(self.n_dims_)
                ]
            )  # fmt: skip
        self.primitive_ = Primitive(
            self.weights_,
            self.centres_,
            self.widths_,
            float(self.alpha_z),
            self.beta_z_,
            self.alpha_x_,
            self.tau_,
        )
        return self

    def predict(
        self,
        T: ArrayLike,
        y0: ArrayLike | None = None,
        g: ArrayLike | None = None,
        *,
        yd0: ArrayLike | None = None,
        tau: float | None = None,
        coupling: Coupling | None = None,
        n_substeps: int = 1,
        return_velocity: bool = False,
    ):
        """Positions on the time grid ``T`` (s, ``T[0]`` = start) from ``y0`` to ``g``.

        ``y0, g``: (n_dims,) or a batch (n_batch, n_dims), defaulting to the demonstration's.
        Returns (n_steps, n_dims) for unbatched input, else (n_batch, n_steps, n_dims); with
        ``return_velocity`` also the velocities.
        """
        y0 = self.y0_ if y0 is None else np.asarray(y0, dtype=float)
        g = self.g_ if g is None else np.asarray(g, dtype=float)
        batched = y0.ndim == 2 or g.ndim == 2 or (yd0 is not None and np.ndim(yd0) == 2)
        y0, g = np.broadcast_arrays(np.atleast_2d(y0), np.atleast_2d(g))
        if y0.shape[1] != self.n_dims_:
            raise ValueError(f"y0/g must have {self.n_dims_} dimensions, got {y0.shape[1]}")
        if yd0 is not None:
            yd0 = np.broadcast_to(np.atleast_2d(np.asarray(yd0, dtype=float)), y0.shape)
        prim = self.primitive_
        if tau is not None:
            prim = Primitive(**{**prim.__dict__, "tau": float(tau)})
        Y, Yd = dmp_integrate(
            prim,
            np.asarray(T, dtype=float),
            y0,
            g,
            self.amplitude(y0, g),
            yd0,
            coupling,
            n_substeps,
        )
        if not batched:
            Y, Yd = Y[0], Yd[0]
        return (Y, Yd) if return_velocity else Y

    def rollout(
        self,
        y0: ArrayLike | None = None,
        g: ArrayLike | None = None,
        *,
        dt: float = 0.01,
        run_time: float | None = None,
        tau: float | None = None,
        **kwargs,
    ):
        """Open-loop rollout on ``T = 0, dt, ..., run_time`` (default ``tau``); returns ``T, Y``.

        Keyword arguments are passed to :meth:`predict` (``yd0``, ``coupling``, ...).
        """
        duration = self.tau_ if tau is None else tau
        run_time = duration if run_time is None else run_time
        T = np.arange(round(run_time / dt) + 1) * dt
        out = self.predict(T, y0, g, tau=tau, **kwargs)
        return (T, *out) if isinstance(out, tuple) else (T, out)


class DMPBuilder:
    """Base of the estimators that fit :class:`DMP` s with their own DMP hyper-parameters.

    :meth:`_dmp` builds an unfitted :class:`DMP` from those of the estimator's constructor
    arguments that are DMP hyper-parameters (same name); the others keep the DMP's defaults.
    """

    def _dmp(self) -> DMP:
        own = inspect.signature(type(self)).parameters
        shared = [k for k in inspect.signature(DMP).parameters if k in own]
        return DMP(**{k: getattr(self, k) for k in shared})
