"""Eye-arm lag per trial (Lukic et al., section III.B).

Notation: per trial, ``t`` (s) is the time since the clean trial's motion onset (the first sample
of ``samples.parquet``), ``xi_e`` (px) the retinal error of the target (gaze minus target),
``xi_a`` (m) the hand centre minus the target in the table frame.

* Gaze arrival ``t_gaze``: the first time ``||xi_e||`` falls under the fixation threshold and
  stays under it for at least ``min_dwell_s`` (a fixation, not a saccade passing by). The
  crossing is interpolated linearly between samples; samples lost to blinks (NaN) are skipped.
* Arm arrival ``t_arm``: the time the hand comes to rest on the target. Near its end the
  remaining displacement behaves as ``r(t) = r_f + sum_j c_j tau^(p + j)`` with
  ``tau = t_arm - t`` (and ``r = r_f`` after ``t_arm``): p = 3 for a reach that ends with zero
  velocity and acceleration (Flash & Hogan's minimum-jerk model, the quintic tail
  ``c3 tau^3 + c4 tau^4 + c5 tau^5``), p = 1 for a hand stopped by the object at a finite speed
  (:mod:`analysis.transitions`). :func:`arm_arrival` fits this tail, per axis with a
  shared ``t_arm``, for each leading power of ``arm_tail_orders``, to the last part of the
  approach and the samples after the grasp (``margins.parquet``: the hand at rest) (method
  ``"tail"``, default); a fit on its search bound (the hand still moving at the end of the
  data) gives no arrival and says so, it never falls back silently. ``"speed"`` takes the last
  time the hand speed falls under a fraction of its peak, ``"grasp"`` the end of the clean
  trial.
* Lag to the target (percent): ``100 * t_gaze / t_arm``; negative when the gaze arrives before
  the motion onset (seen in the margin before the onset). A gaze already on the object at the
  start of the data, or first arriving after the grasp, has no lag (NaN, with the reason).
* Obstacle trials: gaze reaches the obstacle (``||gaze - obstacle||`` under the same threshold)
  at ``t_gaze_obstacle``; the hand's closest approach to the obstacle is at ``t_closest``
  (minimum of ``||hand - obstacle||``, refined by a parabola through the squared distances of the
  three samples around the minimum); lag to the obstacle = ``100 * t_gaze_obstacle / t_closest``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
import pandas as pd
from scipy.optimize import minimize_scalar

from analysis.transitions import fit_transition
from artifacts.checks import check, check_fields

ARM_METHODS = ("tail", "speed", "grasp")
ONSET_METHODS = ("fit", "clean")
CROSSINGS = ("linear", "midpoint")
GAZE_SOURCES = ("tracker", "grid")
ARRIVAL_SOURCES = ("samples", "trials")


@dataclass(frozen=True)
class LagParams:
    """The lag definition (``params.yaml`` ``analysis.lag:``), shared by the analyze and train
    stages so that human and model lags are measured the same way.

    ``fixation_threshold_px``: retinal error under which the gaze is on an object (px);
    ``min_dwell_s``: how long it must stay under (s); ``arm_method``: one of ``ARM_METHODS``;
    ``arm_tail_fraction``: the tail fit uses the samples whose remaining hand-target distance is
    under this fraction of the initial distance; ``arm_speed_fraction``: threshold of the
    ``"speed"`` method as a fraction of the peak hand speed; ``arm_tail_orders``: the leading
    powers the ``"tail"`` fit tries (3: a minimum-jerk end; 4: a flatter one, as after a long
    deceleration; 1: a stop at a finite speed), the first the prior, another one taken only when
    its residual is below the prior's by the factor ``1 + arm_order_margin``;
    ``onset_method``: ``"fit"`` refits the motion onset to the start of the reach
    (:func:`arm_onset_time`), ``"clean"`` takes the preprocessing's onset (the first clean
    sample, t = 0); ``gaze_crossing``: how the entry under the fixation threshold is placed
    between two samples (:func:`first_entry_time`); ``arm_arrival_from``: where a recorded
    trial's ``"tail"`` arrival comes from: ``"samples"`` fits it here to the clean samples,
    ``"trials"`` takes ``trials.parquet`` ``t_arrival_s``, fitted by the preprocessing to the
    raw hand samples (a model's rollout always gets its own fit); ``gaze_from``: where a
    recorded trial's gaze entries are placed: ``"tracker"`` between the eye tracker's own
    samples (``gaze.parquet``), ``"grid"`` between the clean samples (``samples.parquet``,
    whose spline through a saccade shorter than a sample period crosses a threshold near the
    saccade's end a grid step late, +12 ms on average at 25 Hz).
    """

    fixation_threshold_px: float
    min_dwell_s: float
    arm_method: Literal["tail", "speed", "grasp"]
    arm_tail_fraction: float
    arm_speed_fraction: float
    arm_tail_orders: tuple[int, ...]
    arm_order_margin: float
    onset_method: Literal["fit", "clean"]
    gaze_crossing: Literal["linear", "midpoint"]
    arm_arrival_from: Literal["samples", "trials"]
    gaze_from: Literal["tracker", "grid"]

    def __post_init__(self) -> None:
        checks = (
            (self.fixation_threshold_px > 0, "fixation_threshold_px", "must be > 0"),
            (self.min_dwell_s >= 0, "min_dwell_s", "must be >= 0"),
            (self.arm_method in ARM_METHODS, "arm_method", f"must be one of {ARM_METHODS}"),
            (self.onset_method in ONSET_METHODS, "onset_method", f"must be in {ONSET_METHODS}"),
            (self.gaze_crossing in CROSSINGS, "gaze_crossing", f"must be one of {CROSSINGS}"),
            (
                self.arm_arrival_from in ARRIVAL_SOURCES,
                "arm_arrival_from",
                f"must be one of {ARRIVAL_SOURCES}",
            ),
            (self.gaze_from in GAZE_SOURCES, "gaze_from", f"must be one of {GAZE_SOURCES}"),
            (0.05 <= self.arm_tail_fraction <= 0.9, "arm_tail_fraction", "must be in [0.05, 0.9]"),
            (0 < self.arm_speed_fraction < 0.5, "arm_speed_fraction", "must be in (0, 0.5)"),
            (
                len(self.arm_tail_orders) >= 1 and all(1 <= p <= 5 for p in self.arm_tail_orders),
                "arm_tail_orders",
                "must be a non-empty list of powers in 1..5",
            ),
            (self.arm_order_margin >= 0, "arm_order_margin", "must be >= 0"),
        )
        check_fields(self, checks)


@dataclass(frozen=True)
class ConvergenceLag:
    """The convergence lag of model rollouts and robot trials (``params.yaml``
    ``analysis.convergence``): gaze time over arm time, each the first time the state's norm
    falls under ``fraction`` of its start norm (:func:`models.cds.convergence_lag`)."""

    fraction: float

    def __post_init__(self) -> None:
        check(0 < self.fraction < 1, "fraction", "must be in (0, 1)", self.fraction)


def first_entry_time(
    t: np.ndarray,
    dist: np.ndarray,
    threshold: float,
    min_dwell_s: float = 0.0,
    crossing: str = "linear",
) -> float:
    """First time ``dist`` drops under ``threshold`` and stays under for ``min_dwell_s``.

    ``t`` (n,) increasing times (s), ``dist`` (n,) distances; NaN samples (blinks) are skipped. The
    entry crossing between the last sample above and the first under the threshold is
    interpolated linearly (``crossing="linear"``, right when the saccade spans several samples) or
    taken at the midpoint of the two samples (``"midpoint"``, unbiased when the saccade is faster
    than the sampling interval); the exit crossing is interpolated linearly. A dwell that lasts to
    the end of the trial counts even when shorter than ``min_dwell_s``. Returns NaN if never.
    """
    if crossing not in CROSSINGS:
        raise ValueError(f"crossing must be one of {CROSSINGS}, got {crossing!r}")
    t = np.asarray(t, dtype=float)
    d = np.asarray(dist, dtype=float)
    ok = np.isfinite(d) & np.isfinite(t)
    t, d = t[ok], d[ok]
    if len(t) == 0:
        return float("nan")
    under = d < threshold
    edges = np.diff(np.r_[0, under.astype(np.int8), 0])
    starts = np.flatnonzero(edges == 1)  # first index under
    ends = np.flatnonzero(edges == -1)  # first index above again (or len)

    def linear(i: int) -> float:  # crossing between samples i-1 and i
        d0, d1 = d[i - 1], d[i]
        w = (threshold - d0) / (d1 - d0) if d1 != d0 else 0.0
        return float(t[i - 1] + w * (t[i] - t[i - 1]))

    for i0, i1 in zip(starts, ends, strict=True):
        if i0 == 0:
            t_in = float(t[0])
        elif crossing == "midpoint":
            t_in = 0.5 * float(t[i0 - 1] + t[i0])
        else:
            t_in = linear(i0)
        if i1 == len(t):
            return t_in
        if linear(i1) - t_in >= min_dwell_s:
            return t_in
    return float("nan")


def _tail_cost(t: np.ndarray, r: np.ndarray, t_end: float) -> float:
    """Residual sum of squares of the quintic-tail model with a given end time (all axes)."""
    tau = np.clip(t_end - t, 0.0, None)
    basis = np.stack([np.ones_like(tau), tau**3, tau**4, tau**5], axis=1)
    coef, *_ = np.linalg.lstsq(basis, r, rcond=None)
    res = r - basis @ coef
    return float(np.sum(res**2))


def arm_arrival(
    t: np.ndarray,
    xi_a: np.ndarray,
    method: str = "tail",
    tail_fraction: float = 0.4,
    speed_fraction: float = 0.05,
    orders: tuple[int, ...] = (3,),
    order_margin: float = 0.0,
) -> tuple[float, str]:
    """(time, flag): when the hand reaches the target (s, same origin as ``t``) and, when it
    could not be found, why (``""`` otherwise).

    ``t`` (n,), ``xi_a`` (n, 3) hand minus target (m). See the module docstring for the methods.
    """
    t = np.asarray(t, dtype=float)
    xi_a = np.asarray(xi_a, dtype=float)
    ok = np.all(np.isfinite(xi_a), axis=1)
    t, xi_a = t[ok], xi_a[ok]
    if len(t) < 6:
        return float("nan"), "arm arrival: fewer than 6 hand samples"
    if method == "grasp":
        return float(t[-1]), ""
    if method == "speed":
        v = np.linalg.norm(np.gradient(xi_a, t, axis=0), axis=1)
        i_peak = int(np.argmax(v))
        thr = speed_fraction * v[i_peak]
        below = np.flatnonzero(v[i_peak:] < thr)
        if len(below) == 0:
            return float("nan"), "arm arrival: the hand speed never falls under the threshold"
        i = i_peak + int(below[0])
        w = (v[i - 1] - thr) / (v[i - 1] - v[i])
        return float(t[i - 1] + w * (t[i] - t[i - 1])), ""
    if method != "tail":
        raise ValueError(f"unknown arm arrival method {method!r}; choose from {ARM_METHODS}")
    dist = np.linalg.norm(xi_a, axis=1)
    far = np.flatnonzero(dist >= tail_fraction * dist[0])
    i0 = int(far[-1]) + 1 if len(far) else 0
    i0 = min(i0, len(t) - 6)
    lo, hi = float(t[i0]) + 0.02, float(t[-1]) + 0.02
    fit = fit_transition(t[i0:], xi_a[i0:], "end", (lo, hi), orders, 3, order_margin)
    if fit.on_bound:
        where = (
            "end: the hand still moves at the end of the data"
            if fit.t > 0.5 * (lo + hi)
            else ("start: no approach before it")
        )
        return float("nan"), f"arm arrival fit on its search bound at the {where}"
    return fit.t, ""


def _fit_end_time(t: np.ndarray, r: np.ndarray, margin: float) -> float:
    """End time of the quintic-tail model fitted to ``r`` (n, n_dims) at times ``t`` (n,),
    searched in ``[t[0] + 0.02, t[-1] + margin]`` (s)."""
    lo, hi = float(t[0]) + 0.02, float(t[-1]) + margin
    grid = np.linspace(lo, hi, 60)
    costs = np.array([_tail_cost(t, r, g) for g in grid])
    k = int(np.argmin(costs))
    a, b = grid[max(k - 1, 0)], grid[min(k + 1, len(grid) - 1)]
    res = minimize_scalar(
        lambda g: _tail_cost(t, r, g), bounds=(a, b), method="bounded", options={"xatol": 1e-5}
    )
    return float(res.x)


def arm_onset_time(t: np.ndarray, xi_a: np.ndarray, head_fraction: float = 0.4) -> float:
    """Motion onset (s, same origin as ``t``) from the start of the reach.

    The mirror image of the ``"tail"`` arrival fit: a reach starts with zero velocity and
    acceleration, so the displacement from the start behaves as ``c3 u^3 + c4 u^4 + c5 u^5``
    with ``u = t - t_onset``; fitted to the samples whose travelled distance is under
    ``head_fraction`` of the whole reach. The onset may lie before the first sample (the fit
    extrapolates), which makes the lag independent of the preprocessing's onset detector.
    """
    t = np.asarray(t, dtype=float)
    xi_a = np.asarray(xi_a, dtype=float)
    ok = np.all(np.isfinite(xi_a), axis=1)
    t, xi_a = t[ok], xi_a[ok]
    if len(t) < 6:
        return float("nan")
    travelled = np.linalg.norm(xi_a - xi_a[0], axis=1)
    total = float(np.linalg.norm(xi_a[-1] - xi_a[0]))
    near = np.flatnonzero(travelled <= head_fraction * total)
    i1 = max(int(near[-1]) + 1 if len(near) else 6, 6)
    tt, rr = t[:i1], xi_a[:i1]
    # Time reversal turns the start into an end: fit the tail of the reversed samples.
    return -_fit_end_time(-tt[::-1], rr[::-1], margin=0.2)


def closest_approach_time(t: np.ndarray, dist: np.ndarray) -> tuple[float, float]:
    """(time, distance) of the minimum of a sampled distance, refined below the sampling grid.

    A parabola through the squared distances of the three samples around the minimum (exact
    for a hand moving on a straight line at constant velocity near the closest approach).
    """
    t = np.asarray(t, dtype=float)
    d = np.asarray(dist, dtype=float)
    ok = np.isfinite(d)
    t, d = t[ok], d[ok]
    if len(t) == 0:
        return float("nan"), float("nan")
    i = int(np.argmin(d))
    if 0 < i < len(t) - 1:
        t3, d3 = t[i - 1 : i + 2], d[i - 1 : i + 2] ** 2
        c2, c1, c0 = np.polyfit(t3 - t3[1], d3, 2)
        if c2 > 0:
            dt = float(np.clip(-c1 / (2 * c2), t3[0] - t3[1], t3[2] - t3[1]))
            d2 = c0 + c1 * dt + c2 * dt * dt
            return float(t3[1] + dt), float(np.sqrt(max(d2, 0.0)))
    return float(t[i]), float(d[i])


def gaze_entry(
    t: np.ndarray,
    dist: np.ndarray,
    params: LagParams,
    t_end: float,
    what: str,
    dwell_at_start: bool = True,
) -> tuple[float, str]:
    """(time, flag): the gaze's first entry on an object (:func:`first_entry_time`) when it lies
    within the data and not after ``t_end`` (the grasp); NaN and the reason otherwise. A dwell
    already in progress at the first sample counts as an entry there only with
    ``dwell_at_start`` (a model's rollout, which starts where it starts); a recording's gaze may
    have arrived any time before its first sample."""
    te = first_entry_time(
        t, dist, params.fixation_threshold_px, params.min_dwell_s, params.gaze_crossing
    )
    if not np.isfinite(te):
        return te, f"gaze never on the {what}"
    t0 = float(np.min(t[np.isfinite(dist)]))
    if te <= t0 and not dwell_at_start:
        return float("nan"), f"gaze on the {what} since the start of the data ({t0:+.2f} s)"
    if te > t_end:
        return float("nan"), f"gaze reaches the {what} only after the grasp"
    return te, ""


def target_lag(
    t: np.ndarray,
    xi_e: np.ndarray,
    xi_a: np.ndarray,
    params: LagParams,
    t_end: float | None = None,
    dwell_at_start: bool = True,
    t_arm: float | None = None,
    gaze: tuple[np.ndarray, np.ndarray] | None = None,
) -> dict[str, float | str]:
    """The gaze-to-target lag of one reach, human or model (the definition of the module).

    ``t`` (n,) s from the onset, ``xi_e`` (n, 2) px, ``xi_a`` (n, 3) m; the samples may extend
    before the onset (t < 0) and after the grasp at ``t_end`` (default: the last sample);
    ``dwell_at_start``: see :func:`gaze_entry`; ``t_arm``: the arm arrival (s, same origin as
    ``t``) when it is known already (a recording's, fitted by the preprocessing to the raw hand
    samples: ``trials.parquet`` ``t_arrival_s``); NaN gives no lag, with the reason flagged;
    ``gaze``: the gaze entry's own samples (times (m,) s, same origin, and retinal errors
    (m, 2) px: the eye tracker's), instead of ``t``, ``xi_e``.
    Returns ``t_onset``, ``t_gaze_target``, ``t_arm_at_target``, ``movement_time_s`` (s),
    ``lag_target`` (%) and ``lag_flags`` (why a figure is missing; ``""`` when none is).
    """
    t = np.asarray(t, dtype=float)
    t_end = float(t[-1]) if t_end is None else float(t_end)
    t_e, e = (t, xi_e) if gaze is None else (np.asarray(gaze[0], float), np.asarray(gaze[1]))
    t_g, g_flag = gaze_entry(
        t_e, np.hypot(e[:, 0], e[:, 1]), params, t_end, "target", dwell_at_start
    )
    after = t >= 0
    reach = after & (t <= t_end)
    # the tail fit sees the hand at rest after the grasp; "grasp" and "speed" end at the grasp
    arm = after if params.arm_method == "tail" else reach
    if t_arm is not None:
        t_a = float(t_arm)
        a_flag = "" if np.isfinite(t_a) else (
            "arm arrival: no fit of the raw hand samples (see the trial's flags)"
        )  # fmt: skip
    else:
        t_a, a_flag = arm_arrival(
            t[arm], xi_a[arm], params.arm_method, params.arm_tail_fraction,
            params.arm_speed_fraction, params.arm_tail_orders, params.arm_order_margin,
        )  # fmt: skip
    t0 = (
        arm_onset_time(t[reach], xi_a[reach], params.arm_tail_fraction)
        if params.onset_method == "fit"
        else 0.0
    )
    return {
        "t_onset": t0,
        "t_gaze_target": t_g,
        "t_arm_at_target": t_a,
        "movement_time_s": t_a - t0,
        "lag_target": _pct(t_g - t0, t_a - t0),
        "lag_flags": "; ".join(f for f in (g_flag, a_flag) if f),
    }


@dataclass(frozen=True)
class ReachLag:
    """The lag (%) of one reach whose arm arrival is known, a robot trial's: :func:`target_lag`
    as a picklable callable (``sim.robot.trials.TrialConfig.target_lag``), so the robot is
    measured as the humans and the model rollouts are.

    Called as ``lag(t, xi_e, xi_a, t_arm)``: ``t`` (n,) s since the reach's start (the
    controller's start or a perturbation: a rollout's start, gaze dwell counted from there),
    ``xi_e`` (n, 2) model px, ``xi_a`` (n, 3) m, ``t_arm`` the arrival (s); NaN when undefined."""

    params: LagParams

    def __call__(self, t: np.ndarray, xi_e: np.ndarray, xi_a: np.ndarray, t_arm: float) -> float:
        return float(target_lag(t, xi_e, xi_a, self.params, t_arm=t_arm)["lag_target"])


def trial_lag(
    trial: pd.DataFrame,
    params: LagParams,
    margins: pd.DataFrame | None = None,
    t_arm: float | None = None,
    gaze: pd.DataFrame | None = None,
) -> dict[str, float | str]:
    """Lag figures of one clean trial (rows of ``samples.parquet`` of one ``trial_id``, and its
    rows of ``margins.parquet`` when given: the gaze before the onset, the hand after the
    grasp); ``t_arm``: the preprocessing's arm arrival (s since the onset), None to fit it
    here (:func:`arm_arrival`); ``gaze``: its rows of ``gaze.parquet`` (the eye tracker's
    samples), which then place the gaze entries, None: the clean samples do.

    Returns ``t_onset``, ``t_gaze_target``, ``t_arm_at_target``, ``movement_time_s``,
    ``lag_target`` (percent, from the onset), and for obstacle
    trials ``t_gaze_obstacle``, ``t_closest_obstacle``, ``lag_obstacle`` (percent) and
    ``d_min_obstacle`` (m); NaN where not defined, and ``lag_flags`` saying why. Times in s
    since the trial's onset.
    """
    trial = trial.sort_values("t")
    t_end = float(trial["t"].iloc[-1])
    full = trial if margins is None or not len(margins) else (
        pd.concat([trial, margins], ignore_index=True).sort_values("t")
    )  # fmt: skip
    t_all = full["t"].to_numpy(float)
    xi_e = full[["xi_e_u", "xi_e_v"]].to_numpy(float)
    xi_a = full[["xi_a_x", "xi_a_y", "xi_a_z"]].to_numpy(float)
    src = full if gaze is None else gaze.sort_values("t")  # where the gaze entries are placed
    t_src = src["t"].to_numpy(float)
    seen = (t_src, src[["xi_e_u", "xi_e_v"]].to_numpy(float))
    target = target_lag(
        t_all, xi_e, xi_a, params, t_end, dwell_at_start=False, t_arm=t_arm, gaze=seen
    )
    if gaze is not None and not len(gaze):
        target["lag_flags"] = "; ".join(
            f for f in ("no eye-tracker samples in gaze.parquet", target["lag_flags"]) if f
        )
    t0 = target["t_onset"]
    out = {
        **target,
        "t_gaze_obstacle": float("nan"),
        "t_closest_obstacle": float("nan"),
        "lag_obstacle": float("nan"),
        "d_min_obstacle": float("nan"),
    }
    obstacle = trial[["obstacle_x", "obstacle_y", "obstacle_z"]].to_numpy(float)
    if np.isfinite(obstacle).all(axis=1).any():
        t = trial["t"].to_numpy(float)
        hand = trial[["hand_x", "hand_y", "hand_z"]].to_numpy(float)
        t_c, d_min = closest_approach_time(t, np.linalg.norm(hand - obstacle, axis=1))
        g_o = np.hypot(
            src["gaze_obstacle_u"].to_numpy(float), src["gaze_obstacle_v"].to_numpy(float)
        )
        t_go, o_flag = gaze_entry(t_src, g_o, params, t_end, "obstacle", dwell_at_start=False)
        out.update(
            t_gaze_obstacle=t_go,
            t_closest_obstacle=t_c,
            lag_obstacle=_pct(t_go - t0, t_c - t0),
            d_min_obstacle=d_min,
            lag_flags="; ".join(f for f in (out["lag_flags"], o_flag) if f),
        )
    return out


def trial_lags(
    samples: pd.DataFrame,
    trials: pd.DataFrame,
    params: LagParams,
    margins: pd.DataFrame | None = None,
    gaze: pd.DataFrame | None = None,
) -> pd.DataFrame:
    """One row per kept trial: ids, condition, movement time and the lag figures.

    ``samples``: ``samples.parquet``; ``trials``: ``trials.parquet`` (rejected trials and trials
    without samples are left out); ``margins``: ``margins.parquet`` or None. Columns: trial_id,
    subject, trial, condition, duration_s, and those of :func:`trial_lag`. With
    ``params.arm_method == "tail"`` and ``params.arm_arrival_from == "trials"`` the arm arrival
    is the trials table's ``t_arrival_s`` (fitted by the preprocessing to the raw hand samples);
    else it is fitted here to the clean samples. With ``params.gaze_from == "tracker"`` the
    gaze entries are placed between the samples of ``gaze`` (``gaze.parquet``).
    """
    use_arrival = params.arm_method == "tail" and params.arm_arrival_from == "trials"
    if use_arrival and "t_arrival_s" not in trials.columns:
        raise ValueError(
            "analysis.lag.arm_arrival_from is 'trials' but the trials table has no t_arrival_s "
            "column (written by the preprocess stage since the raw-sample arrival fit)"
        )
    if params.gaze_from == "tracker" and gaze is None:
        raise ValueError(
            "analysis.lag.gaze_from is 'tracker' but there is no gaze table (gaze.parquet, "
            "written by the preprocess stage since the gaze at the tracker's samples)"
        )
    kept = trials[~trials["rejected"].astype(bool)]
    rows = []
    groups = dict(tuple(samples.groupby("trial_id", sort=False)))
    extra = {} if margins is None else dict(tuple(margins.groupby("trial_id", sort=False)))
    tracked, none = {}, None
    if params.gaze_from == "tracker":
        tracked, none = dict(tuple(gaze.groupby("trial_id", sort=False))), gaze.iloc[:0]
    for rec in kept.itertuples(index=False):
        g = groups.get(rec.trial_id)
        if g is None or len(g) == 0:
            continue
        row = {
            "trial_id": rec.trial_id,
            "subject": rec.subject,
            "trial": int(rec.trial),
            "condition": rec.condition,
            "duration_s": float(rec.duration_s),
        }
        t_arm = float(rec.t_arrival_s) - float(rec.t_onset_s) if use_arrival else None
        seen = tracked.get(rec.trial_id, none) if params.gaze_from == "tracker" else None
        row.update(trial_lag(g, params, extra.get(rec.trial_id), t_arm, seen))
        rows.append(row)
    cols = [
        "trial_id",
        "subject",
        "trial",
        "condition",
        "duration_s",
        "movement_time_s",
        "t_onset",
        "t_gaze_target",
        "t_arm_at_target",
        "lag_target",
        "t_gaze_obstacle",
        "t_closest_obstacle",
        "lag_obstacle",
        "d_min_obstacle",
        "lag_flags",
    ]
    return pd.DataFrame(rows, columns=cols)


def summarise_lags(lags: pd.DataFrame) -> dict[str, dict[str, float]]:
    """Per condition: mean and sd (ddof=1) of the target lag (percent), the trial count, and the
    movement-time variability (sd as percent of the mean). ``to_obstacle``: the obstacle lag.
    """
    out: dict[str, dict[str, float]] = {}
    for cond, g in lags.groupby("condition", sort=True):
        lag = g["lag_target"].dropna()
        mt = g["movement_time_s"].dropna()
        dur = g["duration_s"].dropna()
        out[str(cond)] = {
            "mean": _mean(lag),
            "sd": _sd(lag),
            "n": len(lag),
            "n_undetected": int(g["lag_target"].isna().sum()),
            "movement_time_mean_s": _mean(mt),
            "duration_cv_pct": 100.0 * _sd(mt) / _mean(mt) if len(mt) > 1 else float("nan"),
            "trial_duration_cv_pct": 100.0 * _sd(dur) / _mean(dur)
            if len(dur) > 1
            else float("nan"),
        }
    obs = lags["lag_obstacle"].dropna()
    out["to_obstacle"] = {"mean": _mean(obs), "sd": _sd(obs), "n": len(obs)}
    return out


def _pct(num: float, den: float) -> float:
    return 100.0 * num / den if np.isfinite(den) and den > 0 else float("nan")


def _mean(x: pd.Series) -> float:
    return float(np.mean(x)) if len(x) else float("nan")


def _sd(x: pd.Series) -> float:
    return float(np.std(x, ddof=1)) if len(x) > 1 else float("nan")
