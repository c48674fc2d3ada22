"""One trial from raw recording to clean 25 Hz samples: ``preprocess_trial(recording, cfg)``.

Steps (each timed): per device stream, duplicate sequence numbers are dropped, spikes removed
(``outliers``), the moving average applied (``smoothing``); the clocks are fitted from the sync
pulses or, for a device without pulses, by cross-correlating its motion with the stereo hand
speed (``clocks``); each channel gets a smoothing spline on the master clock (``splines``) and
gaps are checked (``gaps``); the glove counts become the 9 hand DoF (``hand_calibration``); onset
and grasp are found (``segmentation``) and the states are evaluated on the common grid
(``states``). A data problem never raises: the trial comes back with ``rejected=True`` and the
reason. With ground truth (synthetic recordings), every step is scored against it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from analysis import transitions
from recording import vocabulary as fmt
from recording.reader import Recording
from recording.vocabulary import DEVICES, FRAME_COLUMNS

from . import clocks as clk
from . import hand_calibration as hc
from . import outliers, segmentation, smoothing, splines, states
from .config import ArrivalFitConfig, PreprocessConfig, ReachFitConfig
from .gaps import edge_gaps, find_gaps

STREAM_COLUMNS: dict[str, tuple[str, ...]] = FRAME_COLUMNS
"""Channels of each topic, in the order of the payload fields (= the rig's channel numbers)."""

TOPIC_OF: dict[str, str] = {spec.device: t for t, spec in fmt.TOPICS.items() if t in STREAM_COLUMNS}

TRIAL_COLUMNS: tuple[str, ...] = (
    "trial_id",
    "subject",
    "trial",
    "condition",
    "file",
    "duration_s",
    "n_samples",
    "partial",
    "rejected",
    "reason",
    "flags",
    "n_spikes_removed",
    "max_gap_s",
    "sync_residual_ms",
    "sync_method",
    *(f"offset_ms_{d}" for d in DEVICES),
    *(f"drift_ppm_{d}" for d in DEVICES),
    "t_onset_s",
    "t_grasp_s",
    "t_arrival_s",
    "arrival_end",
    "t_arrival_smooth_s",
    "t_arrival_stop_s",
    "arrival_stop_chi2",
    "onset_start_shape",
)


#: columns of ``gaze.parquet``: the gaze at the eye tracker's own samples (t: s since the onset,
#: master clock; retinal errors to the target and to the obstacle, px)
GAZE_COLUMNS = ["trial_id", "t", "xi_e_u", "xi_e_v", "gaze_obstacle_u", "gaze_obstacle_v"]


def sample_columns() -> list[str]:
    """Column order of ``samples.parquet``."""
    cols = [
        "trial_id",
        "subject",
        "condition",
        "t",
        "s",
        "xi_e_u",
        "xi_e_v",
        "xi_e_dot_u",
        "xi_e_dot_v",
        "gaze_obstacle_u",
        "gaze_obstacle_v",
        "xi_a_x",
        "xi_a_y",
        "xi_a_z",
        "xi_a_dot_x",
        "xi_a_dot_y",
        "xi_a_dot_z",
        "hand_x",
        "hand_y",
        "hand_z",
        "target_x",
        "target_y",
        "target_z",
        "obstacle_x",
        "obstacle_y",
        "obstacle_z",
    ]
    cols += [f"xi_h_{i}" for i in range(9)] + [f"xi_h_dot_{i}" for i in range(9)]
    cols += [f"q_h_{i}" for i in range(9)] + list(fmt.IMU_JOINTS)
    return cols


class TrialRejected(Exception):
    """A data problem that quarantines the trial (caught in ``preprocess_trial``)."""


@dataclass
class Stream:
    """One device stream through the steps. Times in s; ``x`` (n, k) channels."""

    device: str
    t_dev: np.ndarray
    seq: np.ndarray
    raw: np.ndarray
    x: np.ndarray | None = None
    spikes: np.ndarray | None = None
    sigma: np.ndarray | None = None
    clock: clk.ClockFit | None = None
    spline: splines.ChannelSplines | None = None

    @property
    def t_master(self) -> np.ndarray:
        assert self.clock is not None
        return self.clock.to_master(self.t_dev)


@dataclass
class TrialResult:
    """Output of one trial: the ``trials.parquet`` row, its samples (None when rejected), the
    comparison with the ground truth (None without truth), per-step times (s), on request the
    raw-vs-clean series for the Rerun view, and the margins: rows of the samples' form before
    the onset (t < 0) and after the grasp (``margins.parquet``), for the lag analysis to see a
    gaze that arrives before the onset and the hand at rest after the grasp; the gaze at the
    eye tracker's own samples over the same span (``gaze.parquet``, :func:`_tracker_gaze`); the
    onset fit's residual per candidate start shape, and per lognormal sd of
    ``segmentation.SIGMA_GRID`` (:func:`_refine_onset`)."""

    row: dict[str, Any]
    samples: pd.DataFrame | None
    truth: dict[str, Any] | None = None
    timings: dict[str, float] = field(default_factory=dict)
    view: dict[str, Any] | None = None
    margins: pd.DataFrame | None = None
    gaze: pd.DataFrame | None = None
    onset_evidence: dict[float, float] = field(default_factory=dict)
    onset_sd_evidence: dict[float, float] = field(default_factory=dict)


class SubjectShape(NamedTuple):
    """The start shape of a subject's reaches (:func:`preprocessing.cohort.choose_onset_shapes`)
    and, for a sigma-lognormal, its pooled sd; None: not known yet (the first pass)."""

    start: float | None = None
    sd: float | None = None


@dataclass
class OnsetEvidence:
    """What a first pass collects for the per-subject choice, in units of the noise variance:
    the residual sum of squares of each candidate start shape (``shapes``) and of the
    lognormal at each sd of ``segmentation.SIGMA_GRID`` (``sds``)."""

    shapes: dict[float, float] = field(default_factory=dict)
    sds: dict[float, float] = field(default_factory=dict)


class _Timer:
    def __init__(self) -> None:
        self.times: dict[str, float] = {}
        self._t = time.perf_counter()

    def lap(self, name: str) -> None:
        now = time.perf_counter()
        self.times[name] = self.times.get(name, 0.0) + now - self._t
        self._t = now


def _empty_row(rec_path, metadata: dict[str, str] | None) -> dict[str, Any]:
    from pathlib import Path

    path = Path(rec_path)
    meta = metadata or {}
    try:
        trial = int(meta.get("trial", -1))
    except ValueError:
        trial = -1
    row: dict[str, Any] = {c: np.nan for c in TRIAL_COLUMNS}
    row.update(
        trial_id=path.stem,
        subject=str(meta.get("subject", "")),
        trial=trial,
        condition=str(meta.get("condition", "")),
        file=path.name,
        n_samples=0,
        partial=False,
        rejected=False,
        reason="",
        flags="",
        n_spikes_removed=0,
        sync_method="",
        arrival_end="",
    )
    return row


def rejected_row(path, reason: str, metadata: dict[str, str] | None = None) -> dict[str, Any]:
    """A ``trials.parquet`` row of a trial that could not be used (e.g. an unreadable file)."""
    row = _empty_row(path, metadata)
    row.update(rejected=True, reason=reason)
    return row


# ------------------------------------------------------------------------------------ steps


def _streams(rec: Recording) -> dict[str, Stream]:
    out = {}
    for topic, cols in STREAM_COLUMNS.items():
        f = rec.frames[topic]
        seq = f["seq"].to_numpy(dtype=np.int64)
        keep = np.ones(seq.size, dtype=bool)
        keep[1:] = np.diff(seq) != 0  # a re-sent sample (same seq) counts once
        t = f["log_time_ns"].to_numpy(dtype=np.int64)[keep] * 1e-9
        raw = f[list(cols)].to_numpy(dtype=float)[keep] if set(cols) <= set(f.columns) else None
        if raw is None:
            raw = np.column_stack(
                [
                    f[c].to_numpy(dtype=float)[keep] if c in f else np.full(keep.sum(), np.nan)
                    for c in cols
                ]
            )
        dev = fmt.TOPICS[topic].device
        out[dev] = Stream(dev, t, seq[keep], raw)
    return out


def _clean(st: Stream, cfg: PreprocessConfig) -> None:
    rate = fmt.TOPICS[TOPIC_OF[st.device]].rate_hz
    oc = cfg.outliers
    width = outliers.window_samples(oc.window_s[st.device], rate)
    x, mask, _ = outliers.hampel(
        st.t_dev,
        st.raw,
        width,
        oc.threshold,
        oc.min_scale[st.device],
        oc.n_passes,
        oc.method[st.device],
        oc.prepass_threshold,
        oc.bandwidth_s[st.device],
    )
    st.spikes = mask
    # noise sd from second differences of the despiked series (robust; white noise: var 6 s^2)
    sigma = np.full(x.shape[1], np.nan)
    ok = np.isfinite(x).all(axis=0)
    if len(x) > 3 and ok.any():
        sigma[ok] = outliers.second_difference_sd(x[:, ok])
    w = cfg.smoothing.window_s[st.device]
    st.x = smoothing.moving_average(st.t_dev, x, w)
    st.sigma = sigma / smoothing.noise_reduction(st.t_dev, w)


def _fit_spline(st: Stream, cfg: PreprocessConfig, x: np.ndarray, sigma: np.ndarray):
    return splines.fit_splines(
        st.t_master, x, sigma, cfg.spline.smoothing[st.device], cfg.spline.degree
    )


def _motion_signal(spl: splines.ChannelSplines, t: np.ndarray, cols: slice) -> np.ndarray:
    v = spl(t, der=1)[:, cols]
    return np.linalg.norm(v, axis=1)


def _sync(
    rec: Recording, streams: dict[str, Stream], cfg: PreprocessConfig, flags: list[str]
) -> dict[str, str]:
    """Clock fit of every device from its pulses; returns {device: why it has no pulse clock}
    for the devices without one, and flags the pulses left out as late."""
    cc = cfg.clocks
    meta = rec.metadata
    t0 = float(meta.get("sync_t0_master_s", cc.pulse_t0_s))
    period = float(meta.get("sync_period_s", cc.pulse_period_s))
    sync = rec.frames.get("/sync")
    missing: dict[str, str] = {}
    for dev, st in streams.items():
        if sync is None:
            missing[dev] = "no /sync topic"
            continue
        sel = (sync["device"] == dev).to_numpy()
        try:
            st.clock = clk.fit_pulses(
                sync["log_time_ns"].to_numpy(dtype=np.int64)[sel] * 1e-9,
                sync["pulse"].to_numpy()[sel],
                t0,
                period,
                cc.outlier_ms,
                cc.min_pulses,
                cc.max_drift_ppm * 1e-6,
                cc.late_only,
                cc.min_stamps,
            )
        except clk.ClockError as exc:
            missing[dev] = str(exc)
            continue
        c = st.clock
        if c.n_dropped:
            flags.append(
                f"{dev}: {c.n_dropped} of {c.n_pulses + c.n_dropped} sync pulses off the clock "
                f"line (up to {c.dropped_ms:.1f} ms) left out"
            )
        if c.n_pulses == 1:
            flags.append(f"{dev}: clock from 1 sync pulse, drift taken as 0")
    return missing


def _xcorr_sync(
    streams: dict[str, Stream], missing: dict[str, str], cfg: PreprocessConfig, pinv: np.ndarray
) -> None:
    """Clocks of devices without pulses from their motion against a synced device's motion."""
    cc = cfg.clocks
    if not cc.motion_fallback:
        raise TrialRejected(
            "; ".join(f"{d}: {why}" for d, why in missing.items())
            + " (no motion alignment: clocks.motion_fallback is off)"
        )
    motion_dev = ["stereo", "imu", "glove"]
    unsyncable = [d for d in missing if d not in motion_dev]
    if unsyncable:
        raise TrialRejected(
            "; ".join(f"{d}: {missing[d]}" for d in unsyncable)
            + ", and no motion signal to align it by"
        )
    ref_order = [cc.reference] + [d for d in motion_dev if d != cc.reference]
    refs = [d for d in ref_order if d not in missing and d in motion_dev]
    if not refs:
        raise TrialRejected(
            "; ".join(f"{d}: {why}" for d, why in missing.items())
            + ": no synced device to align the motion to"
        )
    ref = streams[refs[0]]
    ref.spline = _device_spline(ref, cfg, pinv)
    t_ref = np.arange(ref.t_master[0], ref.t_master[-1], 1.0 / cc.xcorr_rate_hz)
    y_ref = _speed(ref, ref.spline, t_ref)
    for dev, why in missing.items():
        st = streams[dev]
        # motion of the device on its own clock: spline in device time (identity clock)
        st.clock = clk.ClockFit(0.0, 0.0, 0.0, "identity")
        spl = _device_spline(st, cfg, pinv)
        t_dev = np.arange(st.t_dev[0], st.t_dev[-1], 1.0 / cc.xcorr_rate_hz)
        try:
            st.clock = clk.fit_xcorr(
                t_ref,
                y_ref,
                t_dev,
                _speed(st, spl, t_dev),
                cc.xcorr_rate_hz,
                cc.xcorr_max_lag_s,
                cc.xcorr_onset_fraction,
            )
        except clk.ClockError as exc:
            raise TrialRejected(f"{dev}: {why}; motion alignment to {ref.device}: {exc}") from None


def _speed(st: Stream, spl: splines.ChannelSplines, t: np.ndarray) -> np.ndarray:
    """Speed of the device's motion (the hand's for the stereo tracker) at times t."""
    if st.device == "stereo":
        return _motion_signal(spl, t, slice(0, 3))
    return np.linalg.norm(spl(t, der=1), axis=1)


MIN_JERK_START = 3.0
"""The start shape of a minimum-jerk reach (its speed grows as (t - t_onset)^2)."""


def _refine_onset(
    stereo: Stream,
    t_cue: float,
    t_onset: float,
    t_grasp: float,
    fit: ReachFitConfig,
    flags: list[str],
    subject: SubjectShape,
    found: OnsetEvidence,
) -> float:
    """The onset of a smooth reach model fitted to the spike-free raw hand samples from
    ``fit.pre_s`` before the cue (``segmentation.fit_reach``).

    First the minimum-jerk bell, over the whole reach (to the grasp). When its rms residual
    exceeds ``fit.max_misfit`` times the samples' own noise (robust sd of their second
    differences), the reach is not minimum jerk: that is flagged and the onset taken from a
    beta bell of start shape 3 instead, with a fitted end shape, over the reach until the hand
    has covered ``fit.onset_fraction`` of its way (its end, where a reach may stop against
    the object, left out). With ``subject.start`` (the subject's, chosen over all their trials
    by :func:`preprocessing.cohort.choose_onset_shapes`) the onset is that beta bell's, with no
    gate: one trial's noise does not tell a start shape apart, and the minimum-jerk bell on a
    reach whose speed grows linearly starts 50 ms early. Start shape ``segmentation.LOGNORMAL``
    is a sigma-lognormal, whose onset is the time it has covered ``fit.lognormal_onset_quantile``
    of its way; it is fitted until the hand has covered ``fit.shape_fraction`` of its way, with
    the sd ``subject.sd`` (pooled over the condition's lognormal trials). Without a subject's
    shape, ``found`` receives the evidence of the head fits of the candidates of
    ``fit.candidates`` (when there are several), until ``fit.shape_fraction`` of the way
    (:func:`_shape_evidence`). The speed-based onset is kept, and the reason flagged, when the
    fit's rms residual exceeds ``fit.max_rms_m`` or its onset lies outside [cue - ``fit.pre_s``,
    grasp).
    """
    t = stereo.t_master
    # raw samples, with every sample that the spike filter flagged left out (not interpolated)
    clean = ~stereo.spikes[:, 0:3].any(axis=1) & np.isfinite(stereo.raw[:, 0:3]).all(axis=1)
    t_lo = t_cue - fit.pre_s
    sel = (t >= t_lo) & (t <= t_grasp) & clean
    if sel.sum() < 20:
        flags.append("onset fit: too few hand samples, speed-threshold onset kept")
        return t_onset
    T_guess = max(t_grasp - t_onset - 0.05, 0.2)
    xyz = stereo.raw[sel, 0:3]
    noise = float(np.mean(outliers.second_difference_sd(xyz)))
    grid = np.arange(t_cue, t_grasp, 0.005)
    hand = stereo.spline(grid)[:, 0:3]
    travelled = np.linalg.norm(hand - hand[0], axis=1)

    def until(fraction: float) -> np.ndarray:
        far = (travelled >= fraction * travelled[-1]) & (grid > t_onset)
        return sel & (t <= (float(grid[np.flatnonzero(far)[0]]) if far.any() else t_grasp))

    head, head_ln = until(fit.onset_fraction), until(fit.shape_fraction)

    def head_fit(a: float) -> tuple[float, float, tuple[float, float]]:
        h = head_ln if a == segmentation.LOGNORMAL else head
        t0, _, rms, shape = segmentation.fit_reach(
            t[h], stereo.raw[h, 0:3], t_onset, T_guess, (a,), q, subject.sd
        )
        return t0, rms, shape

    shapes = fit.candidates
    q = fit.lognormal_onset_quantile  # None: the lognormal is not a candidate
    if subject.start is not None:
        t0, rms, shape = head_fit(subject.start)
        model = (
            f"a sigma-lognormal (sd {shape[1]:.2f})"
            if shape[0] == segmentation.LOGNORMAL
            else f"a beta bell ({shape[0]:g}, {shape[1]:.2f})"
        )
        flags.append(f"onset from {model}: the subject's start shape")
    else:
        mj = segmentation.fit_reach_shapes(t[sel], xyz, t_onset, T_guess)[None]
        t0, rms, shape = mj.t_onset, mj.rms, mj.shape
        if len(shapes) > 1 and noise > 0:
            head_xyz = (t[head_ln], stereo.raw[head_ln, 0:3])
            _shape_evidence(head_xyz, t_onset, T_guess, mj, shapes, q, noise, found)
        if rms > fit.max_misfit * noise:
            t_mj, rms_mj = t0, rms
            t0, rms, shape = head_fit(MIN_JERK_START)
            flags.append(
                f"reach not minimum jerk (fit residual {rms_mj * 1e3:.2f} mm against "
                f"{noise * 1e3:.2f} mm of noise): onset from a beta bell ({shape[0]:g}, "
                f"{shape[1]:.2f}), {1e3 * (t0 - t_mj):+.0f} ms from the minimum-jerk one"
            )
    if not np.isfinite(t0) or not t_lo <= t0 < t_grasp:
        flags.append(
            f"onset fit outside its range ({t0 - t_cue:+.3f} s from the cue), "
            "speed-threshold onset kept"
        )
        return t_onset
    if rms > fit.max_rms_m:
        flags.append(
            f"onset fit residual {rms * 1e3:.1f} mm over {fit.max_rms_m * 1e3:g} mm, "
            "speed-threshold onset kept"
        )
        return t_onset
    return float(t0)


def _shape_evidence(
    head: tuple[np.ndarray, np.ndarray],
    t_onset: float,
    T_guess: float,
    mj: segmentation.ReachFit,
    shapes: tuple[float, ...],
    q: float,
    noise: float,
    found: OnsetEvidence,
) -> None:
    """The residual sum of squares (units of the noise variance ``noise**2``) of each start
    shape's fit to the head of the reach (``head``: times (n,) s, raw hand samples (n, 3) m),
    each from the minimum-jerk winner ``mj`` (a = 3, b = 3 is minimum jerk itself), into
    ``found.shapes``; with a lognormal among ``shapes``, that of the lognormal at each sd of
    ``segmentation.SIGMA_GRID``, from the trial's own lognormal fit, into ``found.sds``."""
    t, xyz = head
    warm = segmentation.fit_reach_shapes(
        t, xyz, t_onset, T_guess, shapes, init=(mj.via, mj.theta), onset_quantile=q
    )
    n = 3 * len(t)
    found.shapes.update({a: n * f.rms**2 / noise**2 for a, f in warm.items()})
    lognormal = warm.get(segmentation.LOGNORMAL)
    if lognormal is None:
        return
    init = (lognormal.via, lognormal.theta[:-1])
    for sd in segmentation.SIGMA_GRID:
        f = segmentation.fit_reach_shapes(
            t, xyz, t_onset, T_guess, (segmentation.LOGNORMAL,), init=init, onset_quantile=q,
            end_shape=sd,
        )[segmentation.LOGNORMAL]  # fmt: skip
        found.sds[sd] = n * f.rms**2 / noise**2


ARRIVAL_ENDS = ("smooth", "stop")
"""The two end shapes of the arrival fit: ``smooth`` (the hand meets rest with zero velocity and
acceleration, leading power 3), ``stop`` (stopped by the object at a finite speed, power 1)."""


def _arrival(
    stereo: Stream, t_onset: float, t_grasp: float, spec: ArrivalFitConfig, flags: list[str]
) -> dict[str, float]:
    """The two candidate times at which the hand comes to rest on the target (master clock, s)
    and the evidence between them.

    A motion-to-rest transition (:func:`analysis.transitions.fit_transition`) is fitted to the
    spike-free raw hand samples, where a stop against the object is still sharp (the clean
    samples' moving average and spline round it off), from the time the hand-target distance
    last exceeds ``spec.fraction`` of its value at the onset to
    ``spec.after_s`` after the grasp (the hand at rest): once for each end shape of
    ``ARRIVAL_ENDS``, with the leading powers ``spec.orders`` and
    ``spec.terms`` terms. ``arrival_stop_chi2`` is the reduction of the residual sum
    of squares from the smooth fit to a stop fit with one term more, in units of the samples'
    noise variance (robust, from second differences): under a smooth end about chi-square with
    3 degrees of freedom (one coefficient per axis), large for a stop. Which shape a trial gets
    is decided per subject over all their trials (:func:`preprocessing.cohort.choose_arrivals`):
    one trial's 3 mm noise does not tell them apart. A fit on its search bound gives NaN and
    is flagged.
    """
    out = {"t_arrival_smooth_s": np.nan, "t_arrival_stop_s": np.nan, "arrival_stop_chi2": np.nan}
    t = stereo.t_master
    clean = ~stereo.spikes[:, 0:3].any(axis=1) & np.isfinite(stereo.raw[:, 0:3]).all(axis=1)
    grid = np.arange(t_onset, t_grasp, 0.005)
    if grid.size < 2:
        flags.append("arrival fit: no reach between onset and grasp")
        return out
    pts = stereo.spline(grid)
    dist = np.linalg.norm(pts[:, 0:3] - pts[:, 3:6], axis=1)
    far = np.flatnonzero(dist >= spec.fraction * dist[0])
    t_lo = float(grid[far[-1]]) if far.size else t_onset
    t_hi = min(t_grasp + spec.after_s, float(t[-1]))
    sel = (t >= t_lo) & (t <= t_hi) & clean
    if sel.sum() < 12 or t_hi <= t_lo + 0.04:
        flags.append("arrival fit: too few hand samples")
        return out
    xyz = stereo.raw[sel, 0:3]
    fits = {}
    for end, order, n_terms in zip(ARRIVAL_ENDS, spec.orders, spec.terms, strict=True):
        fit = transitions.fit_transition(t[sel], xyz, "end", (t_lo + 0.02, t_hi), (order,), n_terms)
        if not np.isfinite(fit.t):
            flags.append(f"arrival fit ({end} end) failed: no monotone approach")
            continue
        if fit.on_bound:
            where = "end: the hand still moves" if fit.t > 0.5 * (t_lo + t_hi) else "start"
            flags.append(f"arrival fit ({end} end) on its search bound at the {where}")
            continue
        fits[end] = fit
        out[f"t_arrival_{end}_s"] = float(fit.t)
    # the evidence for a stop: the stop model with one term more than the smooth one (nested
    # enough for a chi-square; its time varies too much to be the arrival itself)
    test = transitions.fit_transition(
        t[sel], xyz, "end", (t_lo + 0.02, t_hi), (spec.orders[1],),
        spec.terms[0] + 1,
    )  # fmt: skip
    if "smooth" in fits and np.isfinite(test.rms):
        noise2 = float(np.mean(outliers.second_difference_sd(xyz))) ** 2
        drop = xyz.size * (fits["smooth"].rms ** 2 - test.rms**2)
        out["arrival_stop_chi2"] = float(drop / noise2)
    return out


def _device_spline(st: Stream, cfg: PreprocessConfig, pinv: np.ndarray):
    if st.device == "glove":
        q = hc.counts_to_dof(st.x, 0.0, pinv)  # offset does not matter for the derivative
        return _fit_spline(st, cfg, q, hc.dof_noise_sd(pinv, st.sigma))
    if st.device == "imu":
        return _fit_spline(st, cfg, st.x, st.sigma)
    return _fit_spline(st, cfg, st.x, st.sigma)


# ------------------------------------------------------------------------------------ truth


def _truth_spikes(rec: Recording, streams: dict[str, Stream]) -> dict[str, int]:
    tp = fn = fp = clean = 0
    for dev, st in streams.items():
        topic = TOPIC_OF[dev]
        truth = np.asarray(rec.truth.get("spikes", {}).get(topic, []), dtype=np.int64)
        k = st.raw.shape[1]
        present = np.isfinite(st.raw)
        is_spike = np.zeros_like(present)
        if truth.size:
            row_of = {int(s): i for i, s in enumerate(st.seq)}
            rows = np.array([row_of.get(int(s), -1) for s in truth[:, 0]])
            ok = (rows >= 0) & (truth[:, 1] < k)
            is_spike[rows[ok], truth[ok, 1]] = True
        det = st.spikes & present
        tp += int((det & is_spike).sum())
        fn += int((~det & is_spike & present).sum())
        fp += int((det & ~is_spike).sum())
        clean += int((present & ~is_spike).sum())
    return {"spikes_tp": tp, "spikes_fn": fn, "spikes_fp": fp, "clean_samples": clean}


def _truth_hand(rec: Recording, st: Stream) -> dict[str, float]:
    sig = rec.truth["signals"]["/stereo/points"]
    t_true = np.asarray(sig["t_master"], dtype=float)
    hand_true = np.asarray(sig["hand"], dtype=float)
    t0, t1 = rec.truth["t_onset"], rec.truth["t_grasp"]
    rows = np.flatnonzero((t_true[st.seq] >= t0) & (t_true[st.seq] <= t1))
    seq = st.seq[rows]
    raw_err = st.raw[rows, :3] - hand_true[seq]
    clean_err = st.spline(t_true[seq])[:, :3] - hand_true[seq]
    return {
        "hand_sse_raw": float((raw_err**2).sum()),
        "hand_sse_clean": float((clean_err**2).sum()),
        "hand_n": int(raw_err.size),
    }


# ------------------------------------------------------------------------------------ trial


def _calibrate_glove(
    rec: Recording, streams: dict[str, Stream], cfg: PreprocessConfig, flags: list[str]
) -> tuple[np.ndarray, np.ndarray]:
    """(offset (14,), pseudo-inverse (9, 14)) of the glove calibration without dead sensors."""
    if rec.glove_calibration is None:
        raise TrialRejected("no glove calibration in the recording metadata")
    offset = np.asarray(rec.glove_calibration["offset"], dtype=float)
    gain = np.asarray(rec.glove_calibration["gain"], dtype=float)
    dead = hc.dead_sensors(
        streams["glove"].raw, cfg.glove.dead_sd_counts, cfg.glove.saturated_fraction
    )
    pinv, cond = hc.calibration_pinv(gain, ~dead)
    if dead.any():
        names = ", ".join(np.asarray(fmt.GLOVE_SENSORS)[dead])
        if cond > cfg.glove.max_condition:
            raise TrialRejected(
                f"dead glove sensor(s) {names}: the hand DoF are not observable from the "
                f"others (condition number {cond:.3g})"
            )
        flags.append(f"dead glove sensor(s) {names} left out of the calibration")
    return offset, pinv


def _synchronise(
    rec: Recording,
    streams: dict[str, Stream],
    cfg: PreprocessConfig,
    pinv: np.ndarray,
    row: dict[str, Any],
    flags: list[str],
) -> None:
    """Fit every device's clock (pulses, else motion cross-correlation); fills ``row``. Rejects
    the trial when a clock's residual exceeds ``clocks.max_residual_ms``."""
    missing = _sync(rec, streams, cfg, flags)
    if missing:
        _xcorr_sync(streams, missing, cfg, pinv)
        flags.append(
            " and ".join(f"{d} ({why})" for d, why in missing.items())
            + ": clock from motion cross-correlation"
        )
    fits = {d: streams[d].clock for d in DEVICES}
    for d, f in fits.items():
        row[f"offset_ms_{d}"] = f.offset_s * 1e3
        row[f"drift_ppm_{d}"] = f.drift * 1e6
    row["sync_method"] = "xcorr" if missing else "pulses"
    row["sync_residual_ms"] = float(max(f.residual_ms for f in fits.values()))
    worst = max(fits, key=lambda d: fits[d].residual_ms)
    if fits[worst].residual_ms > cfg.clocks.max_residual_ms:
        what = (
            "cross-correlation and motion-onset lags disagree by"
            if fits[worst].method == "xcorr"
            else "a kept sync pulse is off the clock line by"
        )
        raise TrialRejected(
            f"clock of {worst}: {what} {fits[worst].residual_ms:.1f} ms (max "
            f"{cfg.clocks.max_residual_ms:g} ms)"
        )


def _segment(
    rec: Recording,
    streams: dict[str, Stream],
    cfg: PreprocessConfig,
    flags: list[str],
    subject: SubjectShape,
    found: OnsetEvidence,
) -> tuple[float, float, float]:
    """(start cue, motion onset, grasp) in master-clock seconds; ``subject`` and ``found``:
    see :func:`_refine_onset`."""
    events = rec.frames["/events"]
    ev_t = events["log_time_ns"].to_numpy(dtype=np.int64) * 1e-9
    ev = events["event"].astype(str).to_numpy()
    if not (ev == "start_cue").any():
        raise TrialRejected("no start_cue event")
    t_cue = float(ev_t[ev == "start_cue"][0])
    grasp_ev = ev_t[(ev == "grasped") & (ev_t > t_cue)]
    stereo = streams["stereo"]
    t_end = float(min(st.t_master[-1] for st in streams.values()))
    sc = cfg.segmentation
    tg = np.arange(t_cue, t_end, 1.0 / sc.speed_rate_hz)
    if tg.size < 10:
        raise TrialRejected("the recording ends at the start cue")
    vel = stereo.spline(tg, der=1)[:, 0:3]
    speed = np.linalg.norm(vel, axis=1)
    t_onset = segmentation.detect_onset(
        tg, speed, t_cue, sc.onset_speed_mps, sc.min_motion_s, sc.fit_fractions, vel
    )
    if grasp_ev.size:
        t_grasp = float(grasp_ev[0])
    else:
        i_peak = int(np.argmax(speed))
        hs = stereo.spline(tg)
        dist = np.linalg.norm(hs[:, 0:3] - hs[:, 3:6], axis=1)
        q = streams["glove"].spline(tg)  # DoF up to a constant
        t_thr = segmentation.detect_grasp_fallback(
            tg, dist, q, float(tg[i_peak]), sc.at_target_m, sc.closed_fraction
        )
        t_grasp = _grasp_from_closing(streams["glove"], tg, q, float(tg[i_peak]), t_thr, sc)
        if np.isfinite(t_grasp):
            flags.append("no grasped event: grasp at the end of the glove's closing (fit)")
        else:
            t_grasp = t_thr
            flags.append(
                "no grasped event, and the glove's closing has no end in the data: grasp from "
                "the hand at the target with the glove closed (threshold, early)"
            )
    if t_grasp <= t_onset:
        raise TrialRejected(
            f"grasp at {t_grasp:.3f} s is not after the motion onset at {t_onset:.3f} s"
        )
    if sc.refine_onset:
        t_onset = _refine_onset(
            stereo, t_cue, t_onset, t_grasp, sc.reach_fit, flags, subject, found
        )
    return t_cue, t_onset, t_grasp


def _grasp_from_closing(
    glove: Stream, tg: np.ndarray, q: np.ndarray, t_after: float, t_thr: float, sc
) -> float:
    """The grasp as the end of the fingers' closing: a motion-to-rest transition
    (:func:`transitions.fit_transition`, leading powers ``sc.grasp_fit_orders``) fitted to the
    hand DoF (``q`` (n, 9) rad on the grid ``tg``, up to a constant) from the widest opening
    after ``t_after`` (the peak hand speed) to the end of the data; NaN when the fit lies on
    its search bound (the fingers still close at the end) or ends before the threshold time
    ``t_thr`` minus the closing's own duration (a misfit)."""
    q_end = q[-1]
    d = np.linalg.norm(q - q_end, axis=1)
    after = tg >= t_after
    i_open = int(np.flatnonzero(after)[0]) + int(np.argmax(d[after]))
    t_open = float(tg[i_open])
    t_dev = glove.t_master
    sel = (t_dev >= t_open) & (t_dev <= tg[-1])
    if sel.sum() < 8:
        return float("nan")
    qs = glove.spline(t_dev[sel])
    fit = transitions.fit_transition(
        t_dev[sel], qs, "end", (t_open + 0.02, float(tg[-1])), sc.grasp_fit_orders
    )
    if fit.on_bound or not np.isfinite(fit.t) or fit.t < t_open + 0.5 * (t_thr - t_open):
        return float("nan")
    return fit.t


def _check_gaps(streams: dict[str, Stream], cfg: PreprocessConfig, w0: float, w1: float) -> float:
    """The longest gap (s) of any device inside [w0, w1]; rejects a gap over its limit."""
    max_gap = 0.0
    for st in streams.values():
        topic = TOPIC_OF[st.device]
        period = 1.0 / fmt.TOPICS[topic].rate_hz
        gaps = find_gaps(st.t_master, period, cfg.gaps.gap_factor).within(w0, w1)
        g = max(gaps.max_duration(), edge_gaps(st.t_master, w0, w1))
        max_gap = max(max_gap, g)
        if g > cfg.gaps.max_gap_s[st.device]:
            where = gaps.start[np.argmax(gaps.duration)] if gaps.start.size else w0
            raise TrialRejected(
                f"{topic}: gap of {g:.3f} s at t={where:.3f} s (master) exceeds "
                f"{cfg.gaps.max_gap_s[st.device]:g} s"
            )
    return max_gap


def preprocess_trial(
    rec: Recording,
    cfg: PreprocessConfig,
    with_view: bool = False,
    start_shape: float | None = None,
    end_shape: float | None = None,
) -> TrialResult:
    """Clean, synchronise, segment and resample one trial (see the module docstring).

    ``start_shape``: the start shape of the subject's reaches, when known (the onset comes
    from that beta bell or lognormal, :func:`_refine_onset`), and ``end_shape`` the pooled sd
    of a lognormal; None on the first pass, which returns the evidence for each candidate
    shape in ``onset_evidence`` and for each lognormal sd in ``onset_sd_evidence``. Never
    raises for data problems: a bad trial returns ``row["rejected"] = True`` and the reason.
    """
    timer = _Timer()
    row = _empty_row(rec.path, rec.metadata)
    row["partial"] = bool(rec.partial)
    flags: list[str] = []
    found = OnsetEvidence()
    truth: dict[str, Any] | None = None
    streams: dict[str, Stream] = {}
    try:
        streams = _streams(rec)
        for st in streams.values():
            if st.t_dev.size < 8:
                raise TrialRejected(f"{TOPIC_OF[st.device]}: only {st.t_dev.size} samples")
        timer.lap("read_streams")
        for st in streams.values():
            _clean(st, cfg)
        row["n_spikes_removed"] = int(sum(int(st.spikes.sum()) for st in streams.values()))
        timer.lap("outliers_smoothing")
        offset, pinv = _calibrate_glove(rec, streams, cfg, flags)
        timer.lap("glove_calibration")
        _synchronise(rec, streams, cfg, pinv, row, flags)
        timer.lap("clocks")
        for st in streams.values():
            st.spline = _device_spline(st, cfg, pinv)
        timer.lap("splines")
        t_cue, t_onset, t_grasp = _segment(
            rec, streams, cfg, flags, SubjectShape(start_shape, end_shape), found
        )
        row["t_onset_s"], row["t_grasp_s"] = t_onset, t_grasp
        row["duration_s"] = t_grasp - t_onset
        row.update(
            _arrival(streams["stereo"], t_onset, t_grasp, cfg.segmentation.arrival_fit, flags)
        )
        row["t_arrival_s"], row["arrival_end"] = row["t_arrival_smooth_s"], "smooth"
        timer.lap("segmentation")
        row["max_gap_s"] = _check_gaps(streams, cfg, t_cue, t_grasp + cfg.gaps.margin_s)
        timer.lap("gaps")
        t_grid = t_onset + np.arange(0.0, t_grasp - t_onset + 1e-9, 1.0 / cfg.grid_hz)
        samples = _samples(streams, row, t_grid, t_onset, t_grasp, offset, pinv)
        row["n_samples"] = len(samples)
        t_margins = _margin_grid(streams, cfg, t_onset, t_grid)
        margins = _samples(streams, row, t_margins, t_onset, t_grasp, offset, pinv)
        t_all = np.r_[t_grid, t_margins]
        span = (float(t_all.min()), float(t_all.max()))
        gaze = _tracker_gaze(streams["gaze"], row["trial_id"], t_onset, span)
        timer.lap("states")
    except (TrialRejected, segmentation.SegmentationError, clk.ClockError) as exc:
        row.update(rejected=True, reason=str(exc), n_samples=0)
        samples = margins = gaze = None
    except (ValueError, np.linalg.LinAlgError) as exc:  # numerical trouble with odd data
        row.update(rejected=True, reason=f"{type(exc).__name__}: {exc}", n_samples=0)
        samples = margins = gaze = None
    row["flags"] = "; ".join(flags)

    if (
        rec.truth
        and "clocks" in rec.truth
        and streams
        and all(st.spikes is not None for st in streams.values())
    ):
        truth = _truth(rec, streams, row)
        timer.lap("truth")
    view = _view(rec, streams, row) if with_view and samples is not None else None
    return TrialResult(
        row=row,
        samples=samples,
        truth=truth,
        timings=timer.times,
        view=view,
        margins=margins,
        gaze=gaze,
        onset_evidence=found.shapes,
        onset_sd_evidence=found.sds,
    )


def _tracker_gaze(
    st: Stream, trial_id: str, t_onset: float, span: tuple[float, float]
) -> pd.DataFrame:
    """The gaze at the eye tracker's own samples within ``span`` (master clock, s; the cleaned
    values, which are the raw ones while ``smoothing.window_s.gaze`` is 0), without the samples
    the spike filter flagged: the retinal errors to the target and the obstacle (px),
    ``t`` since the onset. A gaze entry is placed between two of these samples: the spline
    through a saccade shorter than a sample period, read on the output grid, crosses a
    threshold near the saccade's end a grid step late (+12 ms on average at 25 Hz)."""
    t = st.t_master
    ok = ~st.spikes[:, 0:4].any(axis=1) & np.isfinite(st.x[:, 0:4]).all(axis=1)
    ok &= (t >= span[0]) & (t <= span[1])
    x = st.x[ok]
    xi_e, to_obstacle = states.eye_state(x[:, 0:2], x[:, 2:4]), x[:, 0:2] - x[:, 4:6]
    to_obstacle[st.spikes[ok, 4:6].any(axis=1)] = np.nan  # no obstacle: NaN already
    return pd.DataFrame(
        {
            "trial_id": trial_id,
            "t": t[ok] - t_onset,
            "xi_e_u": xi_e[:, 0],
            "xi_e_v": xi_e[:, 1],
            "gaze_obstacle_u": to_obstacle[:, 0],
            "gaze_obstacle_v": to_obstacle[:, 1],
        },
        columns=GAZE_COLUMNS,
    )


def _margin_grid(
    streams: dict[str, Stream], cfg: PreprocessConfig, t_onset: float, t_grid: np.ndarray
) -> np.ndarray:
    """The trial's grid continued ``cfg.margins_s`` before the onset and after the grasp, as
    far as every device has data (master clock, s)."""
    dt = 1.0 / cfg.grid_hz
    first = max(float(st.t_master[0]) for st in streams.values())
    last = min(float(st.t_master[-1]) for st in streams.values())
    before, after = cfg.margins_s
    n_pre = int(np.floor(min(before, t_onset - first) / dt + 1e-9))
    n_post = int(np.floor(min(after, last - t_grid[-1]) / dt + 1e-9))
    pre = t_onset - dt * np.arange(max(n_pre, 0), 0, -1)
    post = t_grid[-1] + dt * np.arange(1, max(n_post, 0) + 1)
    return np.concatenate([pre, post])


def _samples(streams, row, t, t_onset, t_grasp, offset, pinv) -> pd.DataFrame:
    """The ``samples.parquet`` rows of one trial at master times ``t`` (s)."""
    s = segmentation.phase(t, t_onset, t_grasp)
    gz, gz_d = streams["gaze"].spline(t), streams["gaze"].spline(t, der=1)
    st, st_d = streams["stereo"].spline(t), streams["stereo"].spline(t, der=1)
    gl = streams["glove"].spline
    q = gl(t) + _dof_offset(offset, pinv)
    q_dot = gl(t, der=1)
    q_grasp = gl(np.array([t_grasp]))[0] + _dof_offset(offset, pinv)
    imu = streams["imu"].spline(t)
    xi_e = states.eye_state(gz[:, 0:2], gz[:, 2:4])
    xi_e_dot = states.eye_state(gz_d[:, 0:2], gz_d[:, 2:4])
    xi_a = states.arm_state(st[:, 0:3], st[:, 3:6])
    xi_a_dot = states.arm_state(st_d[:, 0:3], st_d[:, 3:6])
    xi_h = states.hand_state(q, q_grasp)
    data: dict[str, Any] = {
        "t": t - t_onset,
        "s": s,
        "xi_e_u": xi_e[:, 0],
        "xi_e_v": xi_e[:, 1],
        "xi_e_dot_u": xi_e_dot[:, 0],
        "xi_e_dot_v": xi_e_dot[:, 1],
        "gaze_obstacle_u": gz[:, 0] - gz[:, 4],
        "gaze_obstacle_v": gz[:, 1] - gz[:, 5],
    }
    for i, ax in enumerate("xyz"):
        data[f"xi_a_{ax}"] = xi_a[:, i]
    for i, ax in enumerate("xyz"):
        data[f"xi_a_dot_{ax}"] = xi_a_dot[:, i]
    for j, name in enumerate(STREAM_COLUMNS["/stereo/points"]):
        data[name] = st[:, j]
    for i in range(9):
        data[f"xi_h_{i}"] = xi_h[:, i]
    for i in range(9):
        data[f"xi_h_dot_{i}"] = q_dot[:, i]
    for i in range(9):
        data[f"q_h_{i}"] = q[:, i]
    for j, name in enumerate(fmt.IMU_JOINTS):
        data[name] = imu[:, j]
    df = pd.DataFrame(data)
    df.insert(0, "condition", row["condition"])
    df.insert(0, "subject", row["subject"])
    df.insert(0, "trial_id", row["trial_id"])
    return df[sample_columns()]


def _dof_offset(offset: np.ndarray, pinv: np.ndarray) -> np.ndarray:
    """The constant that turns pinv @ counts into pinv @ (counts - offset)."""
    return -(pinv @ offset)


def _truth(rec: Recording, streams: dict[str, Stream], row: dict[str, Any]) -> dict[str, Any]:
    tr = rec.truth
    out: dict[str, Any] = {"trial_id": row["trial_id"], "rejected": row["rejected"]}
    out.update(_truth_spikes(rec, streams))
    if all(st.clock is not None for st in streams.values()):
        for d in DEVICES:
            c = tr["clocks"][d]
            out[f"offset_error_ms_{d}"] = (streams[d].clock.offset_s - c["offset_s"]) * 1e3
            out[f"drift_error_ppm_{d}"] = (streams[d].clock.drift - c["drift"]) * 1e6
            out[f"clock_method_{d}"] = streams[d].clock.method
    if np.isfinite(row["t_onset_s"]):
        out["onset_error_ms"] = (row["t_onset_s"] - tr["t_onset"]) * 1e3
        out["grasp_error_ms"] = (row["t_grasp_s"] - tr["t_grasp"]) * 1e3
        out["grasp_fallback"] = "no grasped event" in row["flags"]
    if "t_arm_at_target" in tr:
        out["t_arm_at_target"] = float(tr["t_arm_at_target"])
    if streams["stereo"].spline is not None and "signals" in tr:
        out.update(_truth_hand(rec, streams["stereo"]))
    return out


def _view(rec: Recording, streams: dict[str, Stream], row: dict[str, Any]) -> dict[str, Any]:
    """Raw (despiked=False) and cleaned series on the master clock for the Rerun view."""
    out: dict[str, Any] = {
        "trial_id": row["trial_id"],
        "t_onset": row["t_onset_s"],
        "t_grasp": row["t_grasp_s"],
        "series": {},
    }
    for dev, cols in (("stereo", (0, 1, 2)), ("gaze", (0, 1)), ("imu", (3, 6))):
        st = streams[dev]
        names = STREAM_COLUMNS[TOPIC_OF[dev]]
        t_raw = st.t_master
        t_c = np.arange(t_raw[0], t_raw[-1], 0.01)
        clean = st.spline(t_c)
        for j in cols:
            out["series"][f"{dev}/{names[j]}"] = {
                "t_raw": t_raw,
                "raw": st.raw[:, j],
                "t_clean": t_c,
                "clean": clean[:, j],
                "spikes": t_raw[st.spikes[:, j]],
                "spike_values": st.raw[st.spikes[:, j], j],
            }
    return out
