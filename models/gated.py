"""A SEDS field gated by a phase accumulator: fixation, then a saccade (eye DS of the CDS).

Human gaze holds still on its start point, then jumps to the target in one saccade. A first-order
field of the retinal error alone cannot represent that: at the start point it must be zero (the
gaze holds) and large (the gaze leaves) at once. The gated DS gives the eye one more, scalar,
state: a phase ``a`` that accumulates from 0 towards 1 (a LATER-type rise to threshold, Carpenter
& Williams 1995), and a gate ``g(a)`` that opens when ``a`` crosses a learned threshold:

    xi_dot = g(a) f(xi),      a_dot = k (1 - a),      a(0) = 0,
    g(a) = sigma((a - theta) / w) / sigma((1 - theta) / w),   sigma(x) = 1 / (1 + e^-x),

with ``f`` a SEDS field (:class:`models.seds.SEDS`). The system is autonomous in ``(xi, a)`` and
globally asymptotically stable: ``a -> 1`` whatever the start, ``g > 0`` everywhere and ``g(1) =
1``, so ``V(xi)`` of the SEDS field never increases and decreases strictly once ``a > 0``.
Direction comes from ``f`` alone (``g`` is a positive scalar), timing from the gate alone.

Learning (per-sample times ``t`` since each demonstration's onset):

* ``k = 3 / (phase_horizon * mean demonstration duration)``: ``a`` reaches 95 % after
  ``phase_horizon`` mean durations;
* the saccade onset of each demonstration is its first sample faster than ``onset_fraction`` of
  its peak speed; ``theta = a(mean onset time)``;
* ``w`` makes the gate rise from 10 % to 90 % in ``rise_time`` s at the threshold
  (``w = k (1 - theta) rise_time / (2 ln 9)``);
* ``f`` is fitted on the samples where the gate is at least half open, to the velocities divided
  by the gate and with weights ``g^2`` (so that ``g f`` fits the demonstrated velocity); the held
  samples only tell the gate when to open.
"""

from __future__ import annotations

import itertools
import math

import numpy as np

from models.seds import SEDS

__all__ = ["GatedDS", "gate", "phase_at", "saccade_onsets"]

_LN9 = math.log(9.0)


def phase_at(t: np.ndarray, rate: float, a0: float = 0.0) -> np.ndarray:
    """Closed form of ``a_dot = rate (1 - a)`` from ``a(0) = a0``: ``1 - (1 - a0) e^(-rate t)``."""
    return 1.0 - (1.0 - a0) * np.exp(-rate * np.asarray(t, dtype=float))


def gate(a: np.ndarray, threshold: float, width: float) -> np.ndarray:
    """``g(a) = sigma((a - theta) / w) / sigma((1 - theta) / w)`` (1 at a = 1, > 0 everywhere)."""
    a = np.asarray(a, dtype=float)
    top = 1.0 + math.exp(-(1.0 - threshold) / width)
    return top / (1.0 + np.exp(-(a - threshold) / width))


def saccade_onsets(t: np.ndarray, speed: np.ndarray, starts: np.ndarray, fraction: float):
    """Onset time of each demonstration: its first sample faster than ``fraction`` of its peak.

    ``t``, ``speed`` (n_samples,), ``starts`` (n_demos,) first-sample indices. Returns (n_demos,).
    """
    bounds = [*starts.tolist(), len(t)]
    out = []
    for i0, i1 in itertools.pairwise(bounds):
        s = speed[i0:i1]
        j = int(np.argmax(s > fraction * s.max()))
        out.append(float(t[i0 + j]))
    return np.asarray(out)


class GatedDS:
    """Phase-gated SEDS (see module docstring).

    Parameters
    ----------
    phase_horizon : the phase reaches 95 % after this many mean demonstration durations.
    onset_fraction : a demonstration's saccade starts at its first sample faster than this
        fraction of its peak speed.
    rise_time : 10-90 % rise time (s) of the gate.
    min_gate : samples with a gate under this are left out of the field's fit.
    **seds_params : hyper-parameters of the :class:`~models.seds.SEDS` field (``n_components``,
        ``objective``, ``max_iter``, ...), stored in ``seds_params``.

    Attributes
    ----------
    ds_ : the fitted SEDS field f; rate_ (1/s) k; threshold_ theta; width_ w;
    onset_times_ (n_demos,) s; n_dims_; attractor_.
    """

    def __init__(
        self,
        *,
        phase_horizon: float = 1.0,
        onset_fraction: float = 0.2,
        rise_time: float = 0.04,
        min_gate: float = 0.5,
        **seds_params,
    ) -> None:
        self.phase_horizon = phase_horizon
        self.onset_fraction = onset_fraction
        self.rise_time = rise_time
        self.min_gate = min_gate
        self.seds_params = seds_params

    def get_params(self) -> dict:
        """Hyper-parameters (the SEDS field's ones under ``seds_params``)."""
        return {
            "phase_horizon": self.phase_horizon,
            "onset_fraction": self.onset_fraction,
            "rise_time": self.rise_time,
            "min_gate": self.min_gate,
            "seds_params": dict(self.seds_params),
        }

    def fit(
        self,
        X: np.ndarray,
        X_dot: np.ndarray,
        t: np.ndarray,
        attractor: np.ndarray | None = None,
    ) -> GatedDS:
        """Fit on concatenated demonstrations X, X_dot (n_samples, n_dims) with ``t``
        (n_samples,) the sample times (s): a new demonstration starts where t does not increase,
        and its onset is its first sample."""
        X = np.asarray(X, dtype=float)
        X_dot = np.asarray(X_dot, dtype=float)
        t = np.asarray(t, dtype=float)
        if t.shape != (X.shape[0],) or not np.all(np.isfinite(t)) or np.any(t < 0):
            raise ValueError(f"t must be ({X.shape[0]},) finite times >= 0; got {t.shape}")
        if not (self.phase_horizon > 0 and 0 < self.onset_fraction < 1 and self.rise_time > 0):
            raise ValueError("phase_horizon and rise_time must be > 0, onset_fraction in (0, 1)")
        if not 0 < self.min_gate < 1:
            raise ValueError(f"min_gate must be in (0, 1), got {self.min_gate}")
        starts = np.flatnonzero(np.r_[True, np.diff(t) <= 0])
        ends = np.r_[starts[1:], len(t)] - 1
        t = t - np.repeat(t[starts], ends - starts + 1)  # time since each demo's first sample
        duration = float(np.mean(t[ends]))
        if not duration > 0:
            raise ValueError("demonstrations must last longer than one sample")
        self.rate_ = 3.0 / (self.phase_horizon * duration)
        speed = np.linalg.norm(X_dot, axis=1)
        self.onset_times_ = saccade_onsets(t, speed, starts, self.onset_fraction)
        t_on = float(np.mean(self.onset_times_))
        self.threshold_ = float(phase_at(t_on, self.rate_))
        self.width_ = self.rate_ * (1.0 - self.threshold_) * self.rise_time / (2.0 * _LN9)
        g = gate(phase_at(t, self.rate_), self.threshold_, self.width_)
        use = g >= self.min_gate
        if use.sum() < 2:
            raise ValueError("too few samples after the saccade onsets to fit the field")
        self.ds_ = SEDS(**self.seds_params).fit(
            X[use], X_dot[use] / g[use, None], attractor=attractor, sample_weight=g[use] ** 2
        )
        self.n_dims_ = self.ds_.n_dims_
        self.attractor_ = self.ds_.attractor_
        return self

    def _check_fitted(self) -> SEDS:
        if not hasattr(self, "ds_"):
            raise RuntimeError("GatedDS is not fitted; call fit(X, X_dot, t) first")
        return self.ds_

    @property
    def conditional_(self):
        """The field's GMR conditional (:attr:`SEDS.conditional_`): the DS with the gate open
        (``g(1) = 1``), as code that steps the CDS without a phase integrates the eye."""
        return self._check_fitted().conditional_

    def phase(self, t: np.ndarray, a0: float = 0.0) -> np.ndarray:
        """Phase at times t (s) from ``a(0) = a0``."""
        self._check_fitted()
        return phase_at(t, self.rate_, a0)

    def gate(self, a: np.ndarray) -> np.ndarray:
        """Gate g(a)."""
        self._check_fitted()
        return gate(a, self.threshold_, self.width_)

    def predict(self, X: np.ndarray, a: np.ndarray | None = None) -> np.ndarray:
        """Velocities ``g(a) f(X)`` for states X (n_samples, n_dims) and phases a (n_samples,);
        without phases the gate is open (``g(1) = 1``: the field alone, as :meth:`CDS.step`
        without a phase, and as a field plot draws it)."""
        ds = self._check_fitted()
        if a is None:
            return ds.predict(X)
        return self.gate(a)[:, None] * ds.predict(X)

    def rollout(
        self, x0: np.ndarray, dt: float, n_steps: int, a0: float = 0.0
    ) -> tuple[np.ndarray, np.ndarray]:
        """Forward Euler of xi from x0 (d,), the phase in closed form: (n_steps+1, d), (n+1,)."""
        ds = self._check_fitted()
        a = phase_at(np.arange(n_steps + 1) * dt, self.rate_, a0)
        g = self.gate(a)
        out = np.empty((n_steps + 1, self.n_dims_))
        x = np.asarray(x0, dtype=float).copy()
        out[0] = x
        for i in range(n_steps):
            x = x + dt * g[i] * ds.predict_one(x)
            out[i + 1] = x
        return out, a
