"""Cohort and trial generation: from (config, spec) to streams, metadata and ground truth.

Master-clock time line of a trial (s): recording start ``clocks.master_t0_s`` -> start cue ->
motion onset (reaction time) -> hand at target (onset + movement time T) -> ``grasped`` -> end.
Every random draw of a trial comes from one generator seeded by (cfg.seed, subject, trial,
condition) through ``numpy.random.SeedSequence``; subject-level parameters (mean lag, glove
calibration, speed) come from generators seeded by (cfg.seed, subject) only, so each trial is
generated independently of the others (parallel == serial). The faults of the sync line and
of the event log (``clocks.sync.faults``, ``timing.grasp_event_drop_fraction``) draw from a
second generator of the trial, so switching them on leaves every other draw of the trial as it
was.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from recording.vocabulary import CONDITIONS, DEVICES, GLOVE_SENSORS, HAND_DOF, IMU_JOINTS

from . import arm_ik, clocks, gaze, hand, reach, sensors
from .config import CohortConfig, SyncFaultsConfig

_KEY_ORDER, _KEY_SUBJECT, _KEY_TRIAL = 0, 1, 2
_SUB_LAG, _SUB_GLOVE, _SUB_SPEED = 0, 1, 2
_TRIAL_FAULTS = 0


@dataclass(frozen=True)
class TrialSpec:
    """A trial to generate: subject index (0-based), trial (1-based), condition, position in the
    subject's randomised session (0-based) and the trial's seed."""

    subject_index: int
    trial: int
    condition: str
    session_order: int
    seed: int

    @property
    def subject(self) -> str:
        return f"S{self.subject_index + 1:02d}"


@dataclass
class SyntheticTrial:
    """One generated trial: metadata, calibrations, ground truth (JSON-ready) and the streams.

    ``streams[topic][field]`` are numpy arrays in emission order (see ``sim.human`` docs).
    """

    metadata: dict[str, Any]
    glove_calibration: dict[str, list]
    camera_intrinsics: dict[str, float]
    truth: dict[str, Any]
    streams: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)


# ----------------------------------------------------------------------------------- seeding


def _rng(cfg: CohortConfig, *key: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence(cfg.seed, spawn_key=key))


def trial_specs(cfg: CohortConfig) -> list[TrialSpec]:
    """All trials, ordered subjects x trials x conditions; ``session_order`` is the seeded random
    presentation order within each subject's session (as in the paper) when
    ``cfg.randomise_order``, else trials in turn with conditions alternating."""
    specs = []
    for s in range(cfg.n_subjects):
        pairs = [(t, c) for t in range(1, cfg.n_trials + 1) for c in cfg.conditions]
        if cfg.randomise_order:
            perm = _rng(cfg, _KEY_ORDER, s).permutation(len(pairs))
        else:
            perm = np.arange(len(pairs))
        order = {pairs[int(p)]: i for i, p in enumerate(perm)}
        for t, c in pairs:
            ss = np.random.SeedSequence(cfg.seed, spawn_key=(_KEY_TRIAL, s, t, CONDITIONS.index(c)))
            seed = int(ss.generate_state(1, np.uint64)[0])
            specs.append(TrialSpec(s, t, c, order[(t, c)], seed))
    return specs


# ---------------------------------------------------------------------------------- subjects


def subject_parameters(cfg: CohortConfig, subject_index: int) -> dict[str, Any]:
    """Per-subject latent parameters (independent of the trials)."""
    g = cfg.gaze
    if subject_index < len(g.subject_lag_means):
        lag_mean = g.subject_lag_means[subject_index]
    else:
        r = _rng(cfg, _KEY_SUBJECT, subject_index, _SUB_LAG)
        lag_mean = float(np.clip(r.normal(g.lag_mean, g.subject_lag_sd), *g.lag_bounds))
    speed = float(
        np.exp(
            cfg.timing.subject_speed_sd
            * _rng(cfg, _KEY_SUBJECT, subject_index, _SUB_SPEED).standard_normal()
        )
    )
    offset, gain = hand.draw_glove_calibration(
        cfg.hand, _rng(cfg, _KEY_SUBJECT, subject_index, _SUB_GLOVE)
    )
    return {
        "lag_mean": float(lag_mean),
        "speed_factor": speed,
        "glove_offset": offset,
        "glove_gain": gain,
    }


# ------------------------------------------------------------------------------------ trials


def _r(x: Any, decimals: int) -> Any:
    return np.round(np.asarray(x, float), decimals).tolist()


def _lognormal(rng: np.random.Generator, mean: float, cv: float) -> float:
    s2 = np.log1p(cv**2)
    return float(mean * np.exp(np.sqrt(s2) * rng.standard_normal() - 0.5 * s2))


@dataclass(frozen=True)
class _Timeline:
    """Master-clock times of one trial (s) and the device clocks."""

    dev_clocks: dict[str, Any]
    t0: float
    t_cue: float
    t_onset: float
    T: float
    T_mean: float
    cv: float
    t_arrive: float
    t_grasp: float
    t_end: float
    pulses: np.ndarray
    reach: Any

    def phase(self, t: np.ndarray) -> np.ndarray:
        """The hand path's parameter at master times t (the speed profile's timing)."""
        return reach.path_parameter((t - self.t_onset) / self.T, self.reach)

    def path_time(self, s: float) -> float:
        """Master time at which the hand path's parameter is s."""
        return self.t_onset + reach.path_time(s, self.reach) * self.T


def _timeline(
    cfg: CohortConfig, sub: dict[str, Any], obstacle_trial: bool, rng: np.random.Generator
) -> _Timeline:
    """Clocks, cue, onset, movement time, grasp and end; at least one sync pulse after the
    grasp."""
    tm, ck = cfg.timing, cfg.clocks
    dev_clocks = clocks.draw_clocks(ck, rng)
    t0 = ck.master_t0_s
    t_cue = t0 + rng.uniform(*tm.pre_cue_s)
    t_onset = t_cue + rng.uniform(*tm.reaction_time_s)
    mt = tm.movement_time["obstacle" if obstacle_trial else "free"]
    T_mean, cv = mt.mean_s, mt.cv
    T = _lognormal(rng, T_mean * sub["speed_factor"], cv)
    t_arrive = t_onset + T
    t_grasp = t_arrive + rng.uniform(*tm.grasp_delay_s)
    t_end = t_grasp + tm.post_grasp_s
    pulses = clocks.sync_pulse_times(ck, t_end)
    if not np.any(pulses > t_grasp):
        t_end = t0 + ck.sync.period_s * (len(pulses)) + 0.02
        pulses = clocks.sync_pulse_times(ck, t_end)
    return _Timeline(
        dev_clocks, t0, t_cue, t_onset, T, T_mean, cv, t_arrive, t_grasp, t_end, pulses, cfg.reach
    )


@dataclass(frozen=True)
class _Scene:
    """Table-frame positions (m) and the hand path of one trial."""

    x0: np.ndarray
    target: np.ndarray
    obstacle: np.ndarray
    d_intended: float
    path: Any
    d_real: float | None = None
    t_close: float | None = None


def _scene(
    cfg: CohortConfig,
    spec: TrialSpec,
    tl: _Timeline,
    obstacle_trial: bool,
    rng: np.random.Generator,
) -> _Scene:
    """Marker placements and the reach: straight, or through the via-point at the drawn safety
    distance in obstacle trials."""
    sc = cfg.scene
    x0 = np.asarray(sc.hand_start, float)
    target = np.asarray(sc.target, float) + rng.normal(0.0, sc.placement_sd_m, 3)
    obstacle = np.asarray(sc.obstacle, float) + rng.normal(0.0, sc.placement_sd_m, 3)
    d_intended = float(rng.normal(sc.d_safety_mean_m, sc.d_safety_sd_m))
    if not obstacle_trial:
        return _Scene(x0, target, obstacle, d_intended, reach.free_reach(x0, target))
    path, s_close, d_real = reach.plan_obstacle_reach(
        x0, target, obstacle, d_intended, np.radians(sc.via_elevation_deg)
    )
    if not 0.1 < s_close < 0.9 or abs(d_real - d_intended) > 1e-4:
        raise RuntimeError(
            f"{spec.subject} trial {spec.trial}: the hand cannot pass the obstacle at "
            f"{d_intended:.3f} m before reaching the target (closest approach at s="
            f"{s_close:.2f}, {d_real:.3f} m); move record.scene.obstacle away from the target"
        )
    return _Scene(x0, target, obstacle, d_intended, path, d_real, tl.path_time(s_close))


@dataclass(frozen=True)
class _GazePlan:
    """The head camera, the objects' image positions (px), the saccades and the blinks."""

    cam: Any
    p_hand0: np.ndarray
    p_target: np.ndarray
    p_obst: np.ndarray
    lag_sd: float
    t_land_t: float
    t_land_o: float | None
    saccades: list
    lag_adjusted: bool
    blinks: list


def _obstacle_saccades(cfg, sub, tl, scene, cam_pts, t_land_t, z1, z2):
    """Saccades to the obstacle, then the target, keeping their order and a dwell between."""
    g, fx = cfg.gaze, cfg.scene.camera.fx
    p_hand0, p_target, p_obst = cam_pts
    fix = g.obstacle_fixation
    lo, R = fix.lag_bounds[0], g.fixation_radius_px

    def dur(a, b):
        amp = float(np.linalg.norm(b - a))
        return gaze.saccade_duration(amp, fx, g.saccades.base_s, g.saccades.per_deg_s)

    zo = fix.lag_correlation * z1 + np.sqrt(1.0 - fix.lag_correlation**2) * z2
    lag_o = float(
        np.clip(
            sub["lag_mean"] + fix.lag_offset + fix.lag_sd * zo,
            *fix.lag_bounds,
        )
    )
    span = scene.t_close - tl.t_onset
    t_land_o = tl.t_onset + lag_o * span
    sac_o = gaze.saccade_landing(p_hand0, p_obst, t_land_o, dur(p_hand0, p_obst), R)
    sac_t = gaze.saccade_landing(p_obst, p_target, t_land_t, dur(p_obst, p_target), R)
    latest_o_end = sac_t.t_start - g.min_dwell_s
    adjusted = False
    if sac_o.t_start + sac_o.duration > latest_o_end:
        adjusted = True
        shift = sac_o.t_start + sac_o.duration - latest_o_end
        t_land_o_new = max(t_land_o - shift, tl.t_onset + lo * span)
        sac_o = gaze.saccade_landing(p_hand0, p_obst, t_land_o_new, sac_o.duration, R)
        rest = sac_o.t_start + sac_o.duration - latest_o_end
        if rest > 0:
            t_land_t += rest
            sac_t = gaze.saccade_landing(p_obst, p_target, t_land_t, sac_t.duration, R)
        t_land_o = t_land_o_new
    return [sac_o, sac_t], t_land_t, t_land_o, adjusted


def _gaze_plan(
    cfg: CohortConfig,
    sub: dict[str, Any],
    tl: _Timeline,
    scene: _Scene,
    obstacle_trial: bool,
    rng: np.random.Generator,
) -> _GazePlan:
    """Landing lags (subject mean + condition effect + noise), saccades that land there, and
    blinks kept away from the saccades."""
    g, sc = cfg.gaze, cfg.scene
    cam = gaze.Camera.from_config(sc.camera)
    p_hand0, p_target, p_obst = cam.project(np.stack([scene.x0, scene.target, scene.obstacle]))
    z1, z2 = rng.standard_normal(2)
    lag_sd = g.lag_sd_obstacle if obstacle_trial else g.lag_sd_free
    effect = g.obstacle_lag_effect if obstacle_trial else 0.0
    lag_t = float(np.clip(sub["lag_mean"] + effect + lag_sd * z1, *g.lag_bounds))
    t_land_t = tl.t_onset + lag_t * tl.T
    t_land_o, adjusted = None, False
    if obstacle_trial:
        saccades, t_land_t, t_land_o, adjusted = _obstacle_saccades(
            cfg, sub, tl, scene, (p_hand0, p_target, p_obst), t_land_t, z1, z2
        )
    else:
        amp = float(np.linalg.norm(p_target - p_hand0))
        d = gaze.saccade_duration(amp, sc.camera.fx, g.saccades.base_s, g.saccades.per_deg_s)
        saccades = [gaze.saccade_landing(p_hand0, p_target, t_land_t, d, g.fixation_radius_px)]
    margin = g.blinks.margin_s
    protected = [(s.t_start - margin, s.t_start + s.duration + margin) for s in saccades]
    blinks = gaze.draw_blinks(rng, g.blinks, (tl.t0 + 0.1, tl.t_end - 0.1), protected)
    return _GazePlan(
        cam, p_hand0, p_target, p_obst, lag_sd, t_land_t, t_land_o, saccades, adjusted, blinks
    )


@dataclass(frozen=True)
class _Signals:
    """Noise-free device signals on each device's sample times (master clock, s)."""

    samples: dict[str, Any]
    t_st: np.ndarray
    hand_st: np.ndarray
    t_imu: np.ndarray
    angles: np.ndarray
    t_gz: np.ndarray
    gaze_px: np.ndarray
    in_blink: np.ndarray
    t_gl: np.ndarray
    hand_dof: np.ndarray
    t_peak: float
    f_peak: float
    peak_scale: float


def _signals(
    cfg: CohortConfig,
    tl: _Timeline,
    scene: _Scene,
    plan: _GazePlan,
    obstacle_trial: bool,
    rng: np.random.Generator,
) -> _Signals:
    """Hand preshape and arm-posture draws, then every device's noise-free samples: the stereo
    hand path, the IK joint angles with the moving rest posture, the gaze, the hand DoF."""
    f_peak = rng.uniform(*cfg.hand.peak_fraction)
    t_peak = tl.t_onset + f_peak * tl.T
    peak_scale = float(1.0 + cfg.hand.peak_scale_sd * rng.standard_normal())
    posture = cfg.arm.posture
    n_j = len(IMU_JOINTS)
    q_start = np.asarray(posture.start, float)
    goal = np.asarray(posture.goal_obstacle if obstacle_trial else posture.goal_free, float)
    scale_goal = 1.0 + posture.trial_sd * rng.standard_normal(n_j)
    scale_via = 1.0 + posture.trial_sd * rng.standard_normal(n_j)
    via = np.asarray(posture.via_obstacle, float) if obstacle_trial else np.zeros(n_j)
    ck = cfg.clocks
    samples = {
        d: clocks.device_sample_times(
            tl.dev_clocks[d], getattr(cfg.rates, d), tl.t0, tl.t_end, ck.sample_jitter_s, rng
        )
        for d in DEVICES
    }
    t_st = samples["stereo"][1]
    t_imu = samples["imu"][1]
    prog = scene.path.progress(tl.phase(t_imu))[:, None]
    q_rest = (
        q_start + prog * (goal - q_start) * scale_goal + np.sin(np.pi * prog) ** 2 * via * scale_via
    )
    angles, _ = arm_ik.solve_ik(scene.path.position(tl.phase(t_imu)), q_rest, cfg.arm)
    t_gz = samples["gaze"][1]
    in_blink = np.zeros(t_gz.shape[0], bool)
    for a, b in plan.blinks:
        in_blink |= (t_gz >= a) & (t_gz <= b)
    t_gl = samples["glove"][1]
    return _Signals(
        samples=samples,
        t_st=t_st,
        hand_st=scene.path.position(tl.phase(t_st)),
        t_imu=t_imu,
        angles=angles,
        t_gz=t_gz,
        gaze_px=gaze.gaze_path(t_gz, plan.p_hand0, plan.saccades),
        in_blink=in_blink,
        t_gl=t_gl,
        hand_dof=hand.preshape(t_gl, cfg.hand, tl.t_onset, t_peak, tl.t_grasp, peak_scale),
        t_peak=t_peak,
        f_peak=f_peak,
        peak_scale=peak_scale,
    )


@dataclass
class _Streams:
    """The emitted streams and, per topic, where the sensors corrupted them."""

    streams: dict[str, dict[str, np.ndarray]] = field(default_factory=dict)
    spikes: dict[str, list] = field(default_factory=dict)
    dropped: dict[str, list] = field(default_factory=dict)
    duplicated: dict[str, list] = field(default_factory=dict)
    channels: dict[str, list[str]] = field(default_factory=dict)
    faults: dict[str, Any] = field(default_factory=dict)

    def emit(
        self,
        topic: str,
        log_time_s: np.ndarray,
        fields: dict[str, np.ndarray],
        sd: dict[str, float],
        sn: Any,
        rng: np.random.Generator,
        absent: np.ndarray | None = None,
        integer: str | None = None,
    ) -> None:
        """Corrupt ``fields`` (noise, spikes, drops, duplicates) and store the stream."""
        cs = sensors.corrupt(fields, sd, sn, rng, absent)
        out = {"log_time_ns": clocks.to_ns(log_time_s)[cs.order], "seq": cs.order.astype(np.int64)}
        for k, v in cs.fields.items():
            v = hand.quantise_counts(v) if k == integer else v
            out[k] = v[cs.order]
        self.streams[topic] = out
        self.spikes[topic] = cs.spikes.tolist()
        self.dropped[topic] = cs.dropped.tolist()
        self.duplicated[topic] = cs.duplicated.tolist()
        self.channels[topic] = [f"{k}[{i}]" for k, v in fields.items() for i in range(v.shape[1])]


@dataclass(frozen=True)
class _Drawn:
    """What a trial has drawn before its streams: the subject, time line, scene, gaze plan and
    noise-free signals (with the config and the condition)."""

    cfg: CohortConfig
    sub: dict[str, Any]
    obstacle_trial: bool
    tl: _Timeline
    scene: _Scene
    plan: _GazePlan
    sig: _Signals


def _emit_streams(d: _Drawn, rng: np.random.Generator, faults: np.random.Generator) -> _Streams:
    """The four device streams through the sensor models, the sync pulses (one message per
    pulse per device, pulse-major, with latency jitter and the sync-line faults of
    :func:`_sync_faults`) and the events (the ``grasped`` event lost with probability
    ``timing.grasp_event_drop_fraction``)."""
    cfg, sub, tl, scene, plan, sig = d.cfg, d.sub, d.tl, d.scene, d.plan, d.sig
    obstacle_trial = d.obstacle_trial
    sn = cfg.sensors
    out = _Streams()
    n_gz, n_st = sig.t_gz.shape[0], sig.t_st.shape[0]
    gz_fields = {"gaze_px": sig.gaze_px, "target_px": np.tile(plan.p_target, (n_gz, 1))}
    gz_sd = {"gaze_px": sn.gaze_px, "target_px": sn.object_px, "obstacle_px": sn.object_px}
    st_fields = {"hand": sig.hand_st, "target": np.tile(scene.target, (n_st, 1))}
    st_sd = {"hand": sn.stereo_hand_m, "target": sn.stereo_object_m, "obstacle": sn.stereo_object_m}
    if obstacle_trial:
        gz_fields["obstacle_px"] = np.tile(plan.p_obst, (n_gz, 1))
        st_fields["obstacle"] = np.tile(scene.obstacle, (n_st, 1))
    t_dev = {d: sig.samples[d][0] for d in DEVICES}
    out.emit("/gaze", t_dev["gaze"], gz_fields, gz_sd, sn, rng, absent=sig.in_blink)
    out.emit("/imu/joints", t_dev["imu"], {"angles": sig.angles}, {"angles": sn.imu_rad}, sn, rng)
    counts = hand.glove_counts(sig.hand_dof, sub["glove_offset"], sub["glove_gain"])
    out.emit(
        "/glove", t_dev["glove"], {"counts": counts}, {"counts": sn.glove_counts}, sn, rng,
        integer="counts",
    )  # fmt: skip
    out.emit("/stereo/points", t_dev["stereo"], st_fields, st_sd, sn, rng)
    n_p = tl.pulses.shape[0]
    sync_t = np.stack([tl.dev_clocks[d].to_device(tl.pulses) for d in DEVICES], axis=1)
    sync_t = sync_t + rng.normal(0.0, cfg.clocks.sync.jitter_s, size=sync_t.shape)
    late, kept = _sync_faults(cfg.clocks.sync.faults, sync_t.shape, faults)
    sync_t = sync_t + late
    pulse = np.repeat(np.arange(n_p, dtype=np.int64), len(DEVICES))
    device = np.tile(np.array(DEVICES), n_p)
    keep = kept.ravel()
    out.streams["/sync"] = {
        "log_time_ns": clocks.to_ns(sync_t.ravel())[keep],
        "pulse": pulse[keep],
        "device": device[keep],
    }
    events = (["start_cue", "grasped"], [tl.t_cue, tl.t_grasp])
    grasp_lost = bool(faults.random() < cfg.timing.grasp_event_drop_fraction)
    if grasp_lost:
        events = (["start_cue"], [tl.t_cue])
    out.streams["/events"] = {
        "log_time_ns": clocks.to_ns(np.array(events[1])),
        "event": np.array(events[0]),
    }
    if (late > 0).any() or not kept.all() or grasp_lost:
        out.faults = {
            "late_pulses": [
                [int(k), DEVICES[j], float(late[k, j])] for k, j in np.argwhere(late > 0)
            ],
            "missing_pulses": [[int(k), DEVICES[j]] for k, j in np.argwhere(~kept)],
            "grasp_event_lost": grasp_lost,
        }
    return out


def _sync_faults(
    sf: SyncFaultsConfig, shape: tuple[int, int], faults: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(lateness (s), kept) of each (pulse, device) stamp: late by uniform ``late_s`` with
    probability ``late_fraction``, lost with probability ``missing_fraction``, and every stamp
    of a device lost with probability ``unsynced_fraction`` (per device). All draws are made
    whatever the fractions, so one fault's setting leaves the others' draws."""
    u_late, u_miss = faults.random(shape), faults.random(shape)
    amount = faults.uniform(*sf.late_s, size=shape)
    u_dev = faults.random(shape[1])
    late = np.where(u_late < sf.late_fraction, amount, 0.0)
    kept = (u_miss >= sf.missing_fraction) & (u_dev >= sf.unsynced_fraction)[None, :]
    return late, kept


def _truth(d: _Drawn, st: _Streams) -> dict[str, Any]:
    """The generator's ground truth of one trial (JSON-ready)."""
    cfg, sub, tl, scene, plan, sig = d.cfg, d.sub, d.tl, d.scene, d.plan, d.sig
    obstacle_trial = d.obstacle_trial
    g, T = cfg.gaze, tl.T
    truth: dict[str, Any] = {
        "generator": "sim.human",
        "clocks": {
            d: {"offset_s": tl.dev_clocks[d].offset_s, "drift": tl.dev_clocks[d].drift}
            for d in DEVICES
        },
        "sync": {
            "t0_master_s": tl.t0,
            "period_s": cfg.clocks.sync.period_s,
            "n_pulses": int(tl.pulses.shape[0]),
        },
        "t_record_start": tl.t0,
        "t_record_end": float(tl.t_end),
        "t_start_cue": float(tl.t_cue),
        "t_onset": float(tl.t_onset),
        "t_arm_at_target": float(tl.t_arrive),
        "t_grasp": float(tl.t_grasp),
        "reaction_time": float(tl.t_onset - tl.t_cue),
        "movement_time": float(T),
        "t_gaze_target": float(plan.t_land_t),
        "gaze_lag_target": float((plan.t_land_t - tl.t_onset) / T),
        "fixation_radius_px": float(g.fixation_radius_px),
        "t_aperture_peak": float(sig.t_peak),
        "aperture_peak_fraction": float(sig.f_peak),
        "aperture_peak": sig.peak_scale,
        "saccades": [
            {
                "t_start": float(s.t_start),
                "duration": float(s.duration),
                "from_px": _r(s.p_from, 4),
                "to_px": _r(s.p_to, 4),
            }
            for s in plan.saccades
        ],
        "blinks": [[float(a), float(b)] for a, b in plan.blinks],
        "objects": {
            "hand_start": _r(scene.x0, 6),
            "target": _r(scene.target, 6),
            "hand_start_px": _r(plan.p_hand0, 4),
            "target_px": _r(plan.p_target, 4),
        },
        "subject_params": {
            "lag_mean": sub["lag_mean"],
            "lag_mean_condition": sub["lag_mean"]
            + (g.obstacle_lag_effect if obstacle_trial else 0.0),
            "lag_sd": plan.lag_sd,
            "speed_factor": sub["speed_factor"],
            "movement_time_mean": tl.T_mean * sub["speed_factor"],
            "movement_time_cv": tl.cv,
        },
        "channels": st.channels,
        "spikes": st.spikes,
        "dropped": st.dropped,
        "duplicated": st.duplicated,
        "blinked": {"/gaze": np.flatnonzero(sig.in_blink).tolist()},
        "signals": {
            "/gaze": {"t_master": _r(sig.t_gz, 6), "gaze_px": _r(sig.gaze_px, 4)},
            "/imu/joints": {"t_master": _r(sig.t_imu, 6), "angles": _r(sig.angles, 6)},
            "/glove": {
                "t_master": _r(sig.t_gl, 6),
                "hand_dof": _r(sig.hand_dof, 6),
                "aperture": _r(hand.aperture(sig.hand_dof, cfg.hand), 6),
            },
            "/stereo/points": {"t_master": _r(sig.t_st, 6), "hand": _r(sig.hand_st, 6)},
        },
    }
    if obstacle_trial:
        _add_obstacle_truth(truth, tl, scene, plan)
    if cfg.reach.profile != "minimum_jerk":
        truth["reach_profile"] = _profile_truth(cfg, sig)
    if st.faults:
        truth["faults"] = st.faults
    return truth


def _add_obstacle_truth(
    truth: dict[str, Any], tl: _Timeline, scene: _Scene, plan: _GazePlan
) -> None:
    """The obstacle trial's part of the ground truth, added to ``truth`` in place."""
    truth.update(
        {
            "t_gaze_obstacle": float(plan.t_land_o),
            "t_closest_obstacle": float(scene.t_close),
            "gaze_lag_obstacle": float((plan.t_land_o - tl.t_onset) / (scene.t_close - tl.t_onset)),
            "d_safety": scene.d_real,
            "d_safety_intended": scene.d_intended,
            "via_point": _r(scene.path.via_point, 6),
            "t_via": float(tl.path_time(scene.path.s_v)),
            "lag_adjusted": plan.lag_adjusted,
        }
    )
    truth["objects"].update({"obstacle": _r(scene.obstacle, 6), "obstacle_px": _r(plan.p_obst, 4)})


def _profile_truth(cfg: CohortConfig, sig: _Signals) -> dict[str, Any]:
    """The speed profile of a reach that is not minimum jerk, and the hand's peak speed (m/s, of
    the noise-free stereo samples)."""
    rc = cfg.reach
    v = np.linalg.norm(np.gradient(sig.hand_st, sig.t_st, axis=0), axis=1)
    out: dict[str, Any] = {"profile": rc.profile}
    if rc.profile == "beta":
        out["beta_shape"] = list(rc.beta_shape)
    else:
        out["lognormal_sigma"] = rc.lognormal_sigma
        out["lognormal_quantiles"] = list(rc.lognormal_quantiles)
    out["peak_speed_mps"] = float(v.max())
    return out


def generate_trial(cfg: CohortConfig, spec: TrialSpec) -> SyntheticTrial:
    """Generate one trial, deterministically from (cfg, spec): time line, scene, gaze plan,
    noise-free signals, sensor streams and truth, each drawing from one seeded generator in
    that order."""
    if spec.condition not in cfg.conditions:
        raise ValueError(f"condition {spec.condition!r} not in record.conditions {cfg.conditions}")
    rng = np.random.default_rng(spec.seed)
    obstacle_trial = spec.condition == "obstacle"
    sub = subject_parameters(cfg, spec.subject_index)
    tl = _timeline(cfg, sub, obstacle_trial, rng)
    scene = _scene(cfg, spec, tl, obstacle_trial, rng)
    plan = _gaze_plan(cfg, sub, tl, scene, obstacle_trial, rng)
    sig = _signals(cfg, tl, scene, plan, obstacle_trial, rng)
    faults = np.random.default_rng(np.random.SeedSequence(spec.seed, spawn_key=(_TRIAL_FAULTS,)))
    drawn = _Drawn(cfg, sub, obstacle_trial, tl, scene, plan, sig)
    st = _emit_streams(drawn, rng, faults)
    metadata = {
        "subject": spec.subject,
        "trial": spec.trial,
        "condition": spec.condition,
        "handedness": cfg.handedness,
        "session_order": spec.session_order,
        "seed": str(spec.seed),
        "sync_period_s": cfg.clocks.sync.period_s,
        "sync_t0_master_s": tl.t0,
        "joint_names": list(IMU_JOINTS),
        "glove_sensors": list(GLOVE_SENSORS),
        "hand_dof": list(HAND_DOF),
    }
    return SyntheticTrial(
        metadata=metadata,
        glove_calibration={
            "offset": sub["glove_offset"].tolist(),
            "gain": sub["glove_gain"].tolist(),
        },
        camera_intrinsics=plan.cam.intrinsics(),
        truth=_truth(drawn, st),
        streams=st.streams,
    )
