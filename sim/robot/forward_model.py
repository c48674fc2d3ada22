"""A precomputed forward model of the eye-arm CDS: re-plans in a fraction of a control period.

The planner (:mod:`sim.robot.planning`, Lukic et al. section IV.B.3) predicts the palm path by
integrating the eye-arm part of the CDS (Algorithm 1 without the hand) until the arm is at its
attractor. Integrated step by step that is some 2,000 Euler sub-steps at the eye's stable step,
40-80 ms of Python, several control periods (16.7 ms). Two facts make it cheap:

1. The eye DS is a master that nothing feeds back into: its trajectory, hence the desired arm
   state ``xi_a~(t) = E[xi_a | Psi_e(xi_e(t))] - offset_a`` that the eye-arm coupling gives the
   arm at every time, depends on the start eye state ``xi_e0`` (2-D) alone. It is tabulated once
   per model on a grid of start eye states (Algorithm 1's Euler sub-steps, all grid nodes in one
   batch) and read by bilinear interpolation: the eye costs nothing at plan time.
2. Every reach segment starts from the same model arm state: the controller's reach frame maps
   the palm's start offset onto the model's typical start ``arm_ref`` (rotation and scale,
   :mod:`sim.robot.controller`). So the arm path of a segment start is a function of
   ``xi_e0`` too, and is tabulated on the same grid (:meth:`EyeArmLookup.segment_paths`).
   Any other start (a re-plan in the middle of a reach) integrates the arm DS alone for a
   batch of starts at once, or on Python floats for one (:meth:`EyeArmLookup.rollout`).

It integrates what :meth:`models.cds.CDS.step` does, as the controller calls it (4-tuples:
the gated eye from its phase ``a0``, :class:`EyeClock`): the open-gate eye tabulated over eye
time and read at the warped time ``tau(t; a0)``, the coupling's boost, ``Psi_e = max(0,
||xi_e|| - r) (1 + lambda (1 - a(t)))``, the arm's speed profile and calibrated speed
``s_a``. (Without the dead zone and the profile the predicted reach arrived 1.6x too late
and strayed 19-30 % of its start distance from Algorithm 1's in time.) The arm runs at its own
stable step ``h_a`` (``dt / n_arm``, which assumes the profile's peak speed), up to
:data:`MAX_STRIDE` of them at once where the profile is slower, reading the eye's desired arm
state at the end of each sub-step, as the multirate model of :mod:`sim.robot.planning` does
(at the middle of a longer step); the eye at its own stable step. Start eye states outside the
grid (``eye_grid_px``, model px) are clamped to its edge. The distance to Algorithm 1's Euler
path is bounded in the tests (``tests/test_planning.py``: at most 2 % of the start distance,
sample for sample) and the compute measured by ``benchmarks/bench_planning.py``.
"""

from __future__ import annotations

import math
import weakref

import numpy as np
from numpy.typing import ArrayLike, NDArray

from models.cds import CDS
from models.gated import gate, phase_at

__all__ = ["EyeArmLookup", "EyeClock", "lookup_for"]

#: the longest arm step, in table sub-steps ``h_a``, where the speed profile is slow: 3 keeps
#: the rollout within 1.1 % of the start distance of Algorithm 1's fixed-step Euler path on
#: the test model (2.4 % at 4, 3 % unbounded) and halves the cost of a far-gaze re-plan
MAX_STRIDE = 3


#: the gate counts as open (for the segment-start table) from ``g(a) = GATE_OPEN``: from there
#: on the start phase acts through the coupling's boost ``1 + lambda (1 - a)`` alone, and the
#: paths are linear enough in ``1 - a0`` to interpolate between that phase and the open gate
#: (within 0.3 % of the start distance of the exact integration on the trained model; between
#: the onset and there they are not: 6 % off with nodes 0.15 s apart, which is why those starts
#: are integrated)
GATE_OPEN = 0.95


def _substeps(dt: float, stable: float) -> int:
    return max(1, math.ceil(dt / stable))


class EyeClock:
    """The gated eye's clock of one CDS: phase, gate and eye time from a start phase.

    :meth:`models.cds.CDS.step` moves the eye at ``g(a) f_e(xi_e)`` with the phase ``a(t) =
    1 - (1 - a0) exp(-k t)``: the open-gate flow under the warped time ``tau(t) = int_0^t
    g(a(s)) ds`` (s). The phase from ``a0`` is the phase from 0 shifted by the onset time
    ``t0 = -ln(1 - a0) / k``, so one table of ``T(s) = tau(s; a0 = 0)`` gives every warp:
    ``tau(t; a0) = T(t0 + t) - T(t0)``. Past ``t_open`` (the gate within 1e-9 of open) the warp
    is the identity; an ungated eye (or ``a0`` None, 1) has ``t0 = inf``: open gate, no boost.
    """

    def __init__(self, cds: CDS, horizon_s: float, step: float) -> None:
        self.lam = float(cds.get_config()["coupling_phase_gain"])
        self.gated = cds.gated
        if not self.gated:
            self.rate, self.t_open, self.t_gate = 0.0, 0.0, 0.0
            return
        eye = cds.eye_
        self.rate = float(eye.rate_)
        thr, width = float(eye.threshold_), float(eye.width_)
        a_open = min(thr + 25.0 * width, 1.0 - 1e-12)
        #: onset time (s) past which the warp is the identity, and at which g = GATE_OPEN
        self.t_open = -math.log1p(-a_open) / self.rate
        top = 1.0 + math.exp(-(1.0 - thr) / width)
        a_g = min(thr - width * math.log(top / GATE_OPEN - 1.0), 1.0 - 1e-12)
        self.t_gate = max(0.0, -math.log1p(-a_g) / self.rate)
        s = np.arange(0.0, self.t_open + horizon_s + 2.0 * step, step)
        g = gate(1.0 - np.exp(-self.rate * s), thr, width)
        self._s = s
        self._T = np.concatenate([[0.0], np.cumsum(0.5 * step * (g[1:] + g[:-1]))])

    def onset_time(self, phase: ArrayLike | None) -> NDArray[np.float64]:
        """Time since the onset (s) of phases ``a0`` (B,) (None or >= 1: inf, the gate open)."""
        if phase is None or not self.gated:
            return np.full(np.size(phase) if phase is not None else 1, math.inf)
        a0 = np.atleast_1d(np.asarray(phase, dtype=float))
        with np.errstate(divide="ignore"):
            return np.where(a0 >= 1.0, math.inf, -np.log1p(-np.minimum(a0, 1.0)) / self.rate)

    def phase(self, t0: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Phase (B, J) at times ``t`` (J,) after starts at onset times ``t0`` (B,)."""
        if not self.gated:
            return np.ones((len(t0), len(t)))
        return phase_at(t0[:, None] + t[None], self.rate)

    def warp(self, t0: NDArray[np.float64], t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Eye time ``tau`` (B, J) (s) at times ``t`` (J,) after starts at ``t0`` (B,)."""
        tau = np.repeat(np.asarray(t, dtype=float)[None], len(t0), axis=0)
        warped = np.flatnonzero(t0 < self.t_open)
        if len(warped):
            a = t0[warped][:, None]
            tau[warped] = np.interp(a + t[None], self._s, self._T) - np.interp(a, self._s, self._T)
        return tau


class EyeArmLookup:
    """The eye-arm forward model of one CDS, tabulated over start eye states (module docstring).

    Parameters
    ----------
    cds : the fitted CDS.
    arm_ref : (3,) the model arm state every reach segment starts from.
    dt : sample step (s) of the returned paths.
    horizon_s : longest prediction (s).
    eye_grid_px : half side (model px) of the square grid of start eye states.
    eye_grid_n : nodes per side of that grid.
    stop_fraction : a path ends once the arm is within this fraction of its start distance (or
        the model's tolerance), as :func:`sim.robot.planning.predict_arm_path` does.
    """

    def __init__(
        self,
        cds: CDS,
        arm_ref: ArrayLike,
        dt: float,
        horizon_s: float,
        eye_grid_px: float,
        eye_grid_n: int,
        stop_fraction: float = 0.005,
    ) -> None:
        if eye_grid_n < 2 or not eye_grid_px > 0:
            raise ValueError(f"eye grid: need >= 2 nodes and a positive size, got {eye_grid_n}")
        cfg = cds.get_config()
        self.gain_a = float(cfg["alpha_a"]) * float(cds.speed_a_)
        self.beta_a = float(cfg["beta_a"])
        eye_field = _lean_field(cds.eye_field_)
        self.f_e = lambda e: eye_field(e)[0]
        self._arm_field = _lean_field(cds.arm_)
        self._arm_one = _one_field(cds.arm_)
        knots = cds.arm_.speed_knots_
        #: the arm's stable Euler step (s) and the speed profile's peak it assumes
        self.stable_step_a = cds.stable_dt(("arm",))
        self.s_max_a = 1.0 if knots is None else float(np.exp(np.max(knots[1])))
        self.c_ea = cds.coupling_ea_.conditional_.predict
        self.offset_a = np.asarray(cds.offset_a_, dtype=float)
        self.eye_deadzone = float(cds.eye_deadzone_)
        self.eye_tol = float(cds.eye_tol_)
        self.arm_tol = float(cds.arm_tol_)
        self.arm_ref = np.asarray(arm_ref, dtype=float)
        self.dt = float(dt)
        self.stop_fraction = float(stop_fraction)
        self.n_arm = _substeps(dt, self.stable_step_a)
        self.h_a = self.dt / self.n_arm
        self.n_eye = _substeps(self.h_a, cds.stable_dt(("eye",)))
        self.n_samples = max(1, math.ceil(horizon_s / dt))
        #: real time (s) at the end of every arm sub-step
        self.t_sub = self.h_a * np.arange(1, self.n_samples * self.n_arm + 1)
        self.clock = EyeClock(cds, self.n_samples * self.dt + 1.0, self.h_a / 16.0)
        self.axis = np.linspace(-eye_grid_px, eye_grid_px, eye_grid_n)
        g1, g2 = np.meshgrid(self.axis, self.axis, indexing="ij")
        nodes = np.column_stack([g1.ravel(), g2.ravel()])
        #: the open-gate eye's norm (G*G, J + 1) at eye times ``j h_a`` from every node, 0
        #: once it is at its attractor (the last column: every node is, or the horizon)
        self.norms = self._tabulate_eye(nodes)
        self.des_final = self.c_ea(np.zeros((1, 1)))[0] - self.offset_a
        #: start onset times (P,) (s) of the segment-start table: the onset, the gate's opening
        #: and the gate open (the last alone for an ungated eye); its model arm paths
        #: (P, G*G, n + 1, 3) from ``arm_ref``, every ``dt``
        gated = self.clock.gated
        self.phase_t0 = np.array([0.0, self.clock.t_gate, math.inf] if gated else [math.inf])
        a = np.repeat(self.arm_ref[None], len(nodes), axis=0)
        self.paths = np.stack(
            [
                self._arm(a, self._desired(self.norms, np.full(len(nodes), t0)), hold=True)
                for t0 in self.phase_t0
            ]
        )

    # -- tabulation -----------------------------------------------------------------------------
    def _tabulate_eye(self, e: NDArray[np.float64]) -> NDArray[np.float64]:
        """Integrate the open-gate eye DS from every node (batch Euler); its norm (N, J + 1)
        at the start and the end of every arm sub-step of eye time, 0 at the attractor."""
        e = e.copy()
        h_e = self.h_a / self.n_eye
        done = np.sqrt((e * e).sum(axis=1)) <= self.eye_tol
        norms = [np.where(done, 0.0, np.sqrt((e * e).sum(axis=1)))]
        for _ in range(self.n_samples * self.n_arm):
            for _ in range(self.n_eye):
                live = ~done
                if not live.any():
                    break
                e[live] = e[live] + h_e * self.f_e(e[live])
                done = np.sqrt((e * e).sum(axis=1)) <= self.eye_tol
            norms.append(np.where(done, 0.0, np.sqrt((e * e).sum(axis=1))))
            if done.all():
                break
        return np.stack(norms, axis=1)

    def _desired(self, norms: NDArray[np.float64], t0: NDArray[np.float64]) -> NDArray[np.float64]:
        """Desired arm states (B, J, 3) at the end of every arm sub-step (real time) until
        every eye is at its attractor (``des_final`` after), from eye-norm rows ``norms``
        (B, J_e + 1) of :meth:`_tabulate_eye` and start onset times ``t0`` (B,) (s): the norm
        read at the eye time :meth:`EyeClock.warp`, ``Psi_e = max(0, ||xi_e|| - r) (1 + lam
        (1 - a(t)))`` as in :meth:`models.cds.CDS.step`, then the eye-arm coupling."""
        clock, last = self.clock, norms.shape[1] - 1
        tau = clock.warp(t0, self.t_sub) / self.h_a  # eye time in table columns
        live = (tau < last).any(axis=0) | (norms[:, last] > 0.0).any()
        n_j = min(len(self.t_sub), int(np.flatnonzero(live)[-1]) + 2) if live.any() else 1
        u = np.minimum(tau[:, :n_j], last)
        i = np.minimum(u.astype(int), max(last - 1, 0))
        f = u - i
        rows = np.arange(len(norms))[:, None]
        j1 = np.minimum(i + 1, last)
        n_e = (1.0 - f) * norms[rows, i] + f * norms[rows, j1]
        boost = 1.0 + clock.lam * (1.0 - clock.phase(t0, self.t_sub[:n_j]))
        psi = np.maximum(n_e - self.eye_deadzone, 0.0) * boost
        des = self.c_ea(psi.reshape(-1, 1)) - self.offset_a
        return des.reshape(len(norms), n_j, 3)

    def _arm(
        self, a: NDArray[np.float64], des: NDArray[np.float64], hold: bool = False
    ) -> NDArray[np.float64]:
        """Batch Euler of the arm DS from ``a`` (B, 3) under the desired states ``des``
        (B, J, 3); samples every ``dt`` (B, n + 1, 3). ``hold``: run to the horizon (for the
        table) instead of stopping once every start has arrived. The arm's tolerance gate of
        :meth:`models.cds.CDS.step` is left out: below it the field moves the state by less
        than the tolerance (a fraction of a millimetre) before :meth:`_trim` ends the path.

        The step is the arm's stable step where its speed profile is at its peak and up to
        :data:`MAX_STRIDE` times longer where the profile is slower: ``m`` table sub-steps
        ``h_a`` at once, ``m = floor(h_s s_max / (h_a s))`` with ``h_s`` the stable step (which
        assumes ``s = s_max`` everywhere) and ``s`` the largest profile value of the batch at
        the last step (a far-away start creeps at a fifth of the peak speed while its eye
        saccades). A step of ``m`` sub-steps reads the desired state at its middle (at its end
        for ``m = 1``, as Algorithm 1 does): the arm tracks a moving desired state, and the
        end value would lead it by half a step."""
        a = a.copy()
        stop = np.maximum(self.arm_tol, self.stop_fraction * np.sqrt((a * a).sum(axis=1)))
        out = [a]
        n_des = des.shape[1]
        b = self.beta_a
        ratio = self.stable_step_a / self.h_a * self.s_max_a
        if len(a) == 1 and not hold:  # a re-plan: the same steps on floats
            return self._arm_one_path(a[0], des[0], float(stop[0]), ratio)
        f = self._arm_field
        m, j = 1, 0
        for k in range(self.n_samples):
            end = (k + 1) * self.n_arm
            while j < end:
                m = min(m, end - j)
                jj = j + m // 2  # the desired state at the step's middle
                d = des[:, jj] if jj < n_des else self.des_final
                v, s = f(b * (a - d))
                a = a + (self.gain_a * self.h_a * m) * v
                j += m
                m = max(1, min(MAX_STRIDE, int(ratio / float(s.max()))))
            out.append(a)
            if not hold and bool((np.einsum("bi,bi->b", a, a) <= stop * stop).all()):
                break
        return np.stack(out, axis=1)

    def _arm_one_path(
        self, a0: NDArray[np.float64], des: NDArray[np.float64], stop: float, ratio: float
    ) -> NDArray[np.float64]:
        """:meth:`_arm` for one start (3,) on Python floats (numpy's per-call overhead is the
        whole cost on three numbers): the same steps, (1, n + 1, 3)."""
        f, b, gh0 = self._arm_one, self.beta_a, self.gain_a * self.h_a
        table = des.tolist()
        final = self.des_final.tolist()
        n_des = len(table)
        x = a0.tolist()
        out = [x]
        stop2 = stop * stop
        m, j = 1, 0
        for k in range(self.n_samples):
            end = (k + 1) * self.n_arm
            while j < end:
                m = min(m, end - j)
                jj = j + m // 2
                d = table[jj] if jj < n_des else final
                v, s = f([b * (xi - di) for xi, di in zip(x, d, strict=True)])
                g = gh0 * m
                x = [xi + g * vi for xi, vi in zip(x, v, strict=True)]
                j += m
                m = max(1, min(MAX_STRIDE, int(ratio / s)))
            out.append(x)
            if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] <= stop2:
                break
        return np.asarray(out)[None]

    # -- queries --------------------------------------------------------------------------------
    def _weights(self, xi_e: NDArray[np.float64]) -> tuple[NDArray[np.int64], NDArray]:
        """Flat indices (B, 4) of the grid cell's corners and their bilinear weights (B, 4)."""
        ax = self.axis
        n = len(ax)
        step = ax[1] - ax[0]
        u = np.clip((xi_e - ax[0]) / step, 0.0, n - 1.0)
        i = np.minimum(np.floor(u).astype(int), n - 2)
        f = u - i
        i0, i1 = i[:, 0], i[:, 1]
        f0, f1 = f[:, 0], f[:, 1]
        idx = np.stack(
            [i0 * n + i1, (i0 + 1) * n + i1, i0 * n + i1 + 1, (i0 + 1) * n + i1 + 1], axis=1
        )
        w = np.stack([(1 - f0) * (1 - f1), f0 * (1 - f1), (1 - f0) * f1, f0 * f1], axis=1)
        return idx, w

    def _norm_rows(self, xi_e: ArrayLike) -> NDArray[np.float64]:
        """The tabulated eye norms (B, J + 1) from start eye states ``xi_e`` (B, 2) (bilinear)."""
        idx, w = self._weights(np.atleast_2d(np.asarray(xi_e, dtype=float)))
        return np.einsum("bc,bcj->bj", w, self.norms[idx])

    def _onsets(self, phase: ArrayLike | None, n: int) -> NDArray[np.float64]:
        """Onset times (n,) (s) of start phases ``phase`` (None: the gate open)."""
        return np.broadcast_to(self.clock.onset_time(phase), (n,)).astype(float)

    def desired_arm(self, xi_e: ArrayLike, phase: ArrayLike | None = None) -> NDArray[np.float64]:
        """The eye-arm coupling's desired arm state (B, J, 3) per arm sub-step from start eye
        states ``xi_e`` (B, 2) (model px) and start phases ``phase`` (B,) or one (None: the
        gate open)."""
        rows = self._norm_rows(xi_e)
        return self._desired(rows, self._onsets(phase, len(rows)))

    def segment_paths(
        self, xi_e: ArrayLike, phase: ArrayLike | None = None
    ) -> list[NDArray[np.float64]]:
        """Model arm paths (one (n_i, 3) array per start) of reach segments starting at
        ``arm_ref`` with start eye states ``xi_e`` (B, 2) and start phases ``phase`` (B,) or
        one (None: the gate open); each ends at its first sample within the stop tolerance.

        Read from the table (bilinear in the start eye state) at the onset (``a0 = 0``) and
        from the gate's opening on (linear in ``1 - a0`` between it and the open gate); a
        start in between, with the eye still held, is integrated (:meth:`rollout`, once per
        distinct start: the arm DS alone, on floats for one)."""
        e = np.atleast_2d(np.asarray(xi_e, dtype=float))
        t0 = self._onsets(phase, len(e))
        out: list[NDArray[np.float64] | None] = [None] * len(e)
        held = (t0 > 0.0) & (t0 < self.phase_t0[1 if len(self.phase_t0) > 1 else 0])
        if held.any():
            keys = np.column_stack([e[held], t0[held]])
            uniq, inv = np.unique(keys, axis=0, return_inverse=True)
            a0 = 1.0 - np.exp(-self.clock.rate * uniq[:, 2])
            starts = np.repeat(self.arm_ref[None], len(uniq), axis=0)
            paths = self.rollout(uniq[:, :2], starts, a0)
            for i, k in zip(np.flatnonzero(held), inv.ravel(), strict=True):
                out[i] = paths[k]
        rest = np.flatnonzero(~held)
        if len(rest):
            for i, p in zip(rest, self._table_paths(e[rest], t0[rest]), strict=True):
                out[i] = self._trim(p)
        return out

    def _table_paths(self, e: NDArray[np.float64], t0: NDArray[np.float64]) -> NDArray:
        """Segment-start paths (B, n + 1, 3) from the table at start onset times ``t0`` (B,)
        of 0 or at least the gate's opening (:meth:`segment_paths`)."""
        idx, w = self._weights(e)
        if len(self.phase_t0) == 1:  # an ungated eye: the open gate alone
            return np.einsum("bc,bcjk->bjk", w, self.paths[0][idx])
        u = np.exp(-self.clock.rate * t0)  # 1 - a0: 1 at the onset, 0 with the gate open
        u_gate = math.exp(-self.clock.rate * self.phase_t0[1])
        f = np.clip(u / u_gate, 0.0, 1.0)  # the gate's opening's share against the open gate
        lo = np.where(t0 <= 0.0, 0, 1)
        hi = np.where(t0 <= 0.0, 0, 2)
        f = np.where(t0 <= 0.0, 1.0, f)
        a = np.einsum("bc,bcjk->bjk", w, self.paths[lo[:, None], idx])
        b = np.einsum("bc,bcjk->bjk", w, self.paths[hi[:, None], idx])
        return f[:, None, None] * a + (1.0 - f)[:, None, None] * b

    def rollout(
        self, xi_e: ArrayLike, xi_a: ArrayLike, phase: ArrayLike | None = None
    ) -> list[NDArray[np.float64]]:
        """Model arm paths from any start states ``xi_e`` (B, 2), ``xi_a`` (B, 3) and start
        phases ``phase`` (B,) or one (None: the gate open): the arm DS integrated in one batch
        under the tabulated eye, warped to the phase."""
        a = np.atleast_2d(np.asarray(xi_a, dtype=float))
        paths = self._arm(a, self.desired_arm(xi_e, phase))
        return [self._trim(p) for p in paths]

    def _trim(self, path: NDArray[np.float64]) -> NDArray[np.float64]:
        norms = np.sqrt((path * path).sum(axis=1))
        stop = max(self.arm_tol, self.stop_fraction * float(norms[0]))
        arrived = np.flatnonzero(norms <= stop)
        return path[: int(arrived[0]) + 1] if len(arrived) else path


def _lean_field(seds) -> callable:
    """The batch velocity of a fitted :class:`models.seds.SEDS` for states (B, d) and its speed
    profile ``s`` (B,) (:meth:`models.seds.SEDS.speed_scale`; ones without one): ``s`` times
    the GMR conditional mean (:func:`_lean_predict`), the field :meth:`models.cds.CDS.step`
    integrates."""
    f = _lean_predict(seds.conditional_)
    knots = getattr(seds, "speed_knots_", None)
    if knots is None:
        return lambda x: (f(x), np.ones(len(x)))
    lr, ls = (np.ascontiguousarray(k) for k in knots)
    p, x_star = seds.lyapunov_matrix_, seds.attractor_

    def predict(x: NDArray[np.float64]) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        d = x - x_star
        v = np.einsum("bi,ij,bj->b", d, p, d)
        s = np.exp(np.interp(0.5 * np.log(np.maximum(v, 1e-300)), lr, ls))
        return s[:, None] * f(x), s

    return predict


def _one_field(seds) -> callable:
    """:func:`_lean_field` for one state, on a list of d floats: the SEDS's single-state fast
    path (:meth:`models.seds.SEDS._make_predict_list`), the velocity with the speed profile
    and the profile value ``s``."""
    return seds._make_predict_list(with_speed=True)


def _lean_predict(cond) -> callable:
    """The batch conditional mean of a :class:`models.gmr.ConditionalGMM` (eq. 5) for inputs
    (B, n_in) with its constant parts bound once: the same algebra as ``predict``, fewer calls."""
    k = cond.n_components
    n_in = cond.means_in.shape[1]
    p = np.ascontiguousarray(cond.prec_chol.transpose(1, 0, 2).reshape(n_in, k * n_in))
    mp = np.einsum("ki,kij->kj", cond.means_in, cond.prec_chol).reshape(-1)
    g = np.kron(np.eye(k), np.full((n_in, 1), -0.5))
    ln = np.asarray(cond.log_norm, dtype=float)
    coef_t = np.ascontiguousarray(cond.coef.reshape(-1, n_in).T)  # (n_in, K * n_out)
    c = cond.intercept.reshape(-1)
    n_out = cond.intercept.shape[1]

    def predict(x: NDArray[np.float64]) -> NDArray[np.float64]:
        z = x @ p - mp
        s = (z * z) @ g + ln
        h = np.exp(s - s.max(axis=1, keepdims=True))
        mu = (x @ coef_t + c).reshape(-1, k, n_out)
        return np.einsum("bk,bko->bo", h, mu) / h.sum(axis=1, keepdims=True)

    return predict


_CACHE: weakref.WeakKeyDictionary[CDS, dict[tuple, EyeArmLookup]] = weakref.WeakKeyDictionary()


def lookup_for(cds: CDS, arm_ref: ArrayLike, **settings: float) -> EyeArmLookup:
    """``EyeArmLookup(cds, arm_ref, **settings)``, built once per process, model and settings
    (about 0.5 s; every trial of a worker reuses it)."""
    ref = tuple(float(v) for v in np.asarray(arm_ref, dtype=float))
    key = (ref, *sorted((k, float(v)) for k, v in settings.items()))
    per = _CACHE.setdefault(cds, {})
    if key not in per:
        per[key] = EyeArmLookup(cds, arm_ref, **settings)
    return per[key]
