"""Cohort and trial generation: from (config, spec) to streams, metadata and ground truth.

Master-clock time line of a trial (s): recording start ``clocks.master_t0_s`` -> start cue ->
motion onset (reaction time) -> hand at target (onset + movement time T) -> ``grasped`` -> end.
Every random draw of a trial comes from one generator seeded by (cfg.seed, subject, trial,
condition) through ``numpy.random.SeedSequence``; subject-level parameters (mean lag, glove
calibration, speed) come from generators seeded by (cfg.seed, subject) only, so each trial is
generated independently of the others (parallel == serial).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from . import arm_ik, clocks, gaze, hand, reach, sensors
from .config import CONDITIONS, DEVICES, GLOVE_SENSORS, HAND_DOF, IMU_JOINTS, CohortConfig

_KEY_ORDER, _KEY_SUBJECT, _KEY_TRIAL = 0, 1, 2
_SUB_LAG, _SUB_GLOVE, _SUB_SPEED = 0, 1, 2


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


def generate_trial(cfg: CohortConfig, spec: TrialSpec) -> SyntheticTrial:
    """Generate one trial, deterministically from (cfg, spec)."""
    if spec.condition not in cfg.conditions:
        raise ValueError(f"condition {spec.condition!r} not in record.conditions {cfg.conditions}")
    rng = np.random.default_rng(spec.seed)
    obstacle_trial = spec.condition == "obstacle"
    sub = subject_parameters(cfg, spec.subject_index)
    tm, g, ck = cfg.timing, cfg.gaze, cfg.clocks

    # --- clocks and time line (master s)
    dev_clocks = clocks.draw_clocks(ck, rng)
    t0 = ck.master_t0_s
    t_cue = t0 + rng.uniform(*tm.pre_cue_s)
    t_onset = t_cue + rng.uniform(*tm.reaction_time_s)
    T_mean = tm.movement_time_obstacle_s if obstacle_trial else tm.movement_time_free_s
    cv = tm.movement_time_cv_obstacle if obstacle_trial else tm.movement_time_cv_free
    T = _lognormal(rng, T_mean * sub["speed_factor"], cv)
    t_arrive = t_onset + T
    t_grasp = t_arrive + rng.uniform(*tm.grasp_delay_s)
    t_end = t_grasp + tm.post_grasp_s
    pulses = clocks.sync_pulse_times(ck, t_end)
    if not np.any(pulses > t_grasp):  # at least one pulse after the grasp
        t_end = t0 + ck.sync_period_s * (len(pulses)) + 0.02
        pulses = clocks.sync_pulse_times(ck, t_end)

    # --- scene and hand path (table frame, m)
    sc = cfg.scene
    x0 = np.asarray(sc.hand_start, float)
    target = np.asarray(sc.target, float) + rng.normal(0.0, sc.placement_sd_m, 3)
    obstacle = np.asarray(sc.obstacle, float) + rng.normal(0.0, sc.placement_sd_m, 3)
    d_intended = float(rng.normal(sc.d_safety_mean_m, sc.d_safety_sd_m))
    if obstacle_trial:
        path, s_close, d_real = reach.plan_obstacle_reach(
            x0, target, obstacle, d_intended, np.radians(sc.via_elevation_deg)
        )
        if not 0.1 < s_close < 0.9 or abs(d_real - d_intended) > 1e-4:
            raise RuntimeError(
                f"{spec.subject} trial {spec.trial}: the hand cannot pass the obstacle at "
                f"{d_intended:.3f} m before reaching the target (closest approach at s="
                f"{s_close:.2f}, {d_real:.3f} m); move record.scene.obstacle away from the target"
            )
        t_close = t_onset + s_close * T
    else:
        path = reach.free_reach(x0, target)

    # --- gaze plan
    cam = gaze.Camera.from_config(sc.camera)
    p_hand0, p_target, p_obst = cam.project(np.stack([x0, target, obstacle]))
    R = g.fixation_radius_px
    z1, z2 = rng.standard_normal(2)
    lo, hi = g.lag_bounds
    lag_sd = g.lag_sd_obstacle if obstacle_trial else g.lag_sd_free
    lag_t = float(
        np.clip(
            sub["lag_mean"] + (g.obstacle_lag_effect if obstacle_trial else 0.0) + lag_sd * z1,
            lo,
            hi,
        )
    )

    def dur(a: np.ndarray, b: np.ndarray) -> float:
        return saccade_duration_px(float(np.linalg.norm(b - a)))

    def saccade_duration_px(amp: float) -> float:
        return gaze.saccade_duration(amp, sc.camera.fx, g.saccade_base_s, g.saccade_per_deg_s)

    t_land_t = t_onset + lag_t * T
    saccades: list[gaze.Saccade] = []
    lag_adjusted = False
    if obstacle_trial:
        zo = g.lag_correlation * z1 + np.sqrt(1.0 - g.lag_correlation**2) * z2
        lag_o = float(
            np.clip(
                sub["lag_mean"] + g.obstacle_fixation_lag_offset + g.lag_sd_to_obstacle * zo, lo, hi
            )
        )
        t_land_o = t_onset + lag_o * (t_close - t_onset)
        sac_o = gaze.saccade_landing(p_hand0, p_obst, t_land_o, dur(p_hand0, p_obst), R)
        sac_t = gaze.saccade_landing(p_obst, p_target, t_land_t, dur(p_obst, p_target), R)
        latest_o_end = sac_t.t_start - g.min_dwell_s
        if sac_o.t_start + sac_o.duration > latest_o_end:  # keep fixation order and a dwell
            lag_adjusted = True
            shift = sac_o.t_start + sac_o.duration - latest_o_end
            t_land_o_new = max(t_land_o - shift, t_onset + lo * (t_close - t_onset))
            sac_o = gaze.saccade_landing(p_hand0, p_obst, t_land_o_new, sac_o.duration, R)
            rest = sac_o.t_start + sac_o.duration - latest_o_end
            if rest > 0:
                t_land_t += rest
                sac_t = gaze.saccade_landing(p_obst, p_target, t_land_t, sac_t.duration, R)
            t_land_o = t_land_o_new
        saccades = [sac_o, sac_t]
    else:
        saccades = [gaze.saccade_landing(p_hand0, p_target, t_land_t, dur(p_hand0, p_target), R)]
    protected = [
        (s.t_start - g.blink_margin_s, s.t_start + s.duration + g.blink_margin_s) for s in saccades
    ]
    blinks = gaze.draw_blinks(
        rng, g.blink_rate, g.blink_max, g.blink_duration_s, (t0 + 0.1, t_end - 0.1), protected
    )

    # --- hand preshape and arm posture parameters
    f_peak = rng.uniform(*cfg.hand.peak_fraction)
    t_peak = t_onset + f_peak * T
    peak_scale = float(1.0 + cfg.hand.peak_scale_sd * rng.standard_normal())
    arm = cfg.arm
    q_start = np.asarray(arm.rest_start, float)
    goal = np.asarray(arm.rest_goal_obstacle if obstacle_trial else arm.rest_goal_free, float)
    scale_goal = 1.0 + arm.posture_trial_sd * rng.standard_normal(len(IMU_JOINTS))
    scale_via = 1.0 + arm.posture_trial_sd * rng.standard_normal(len(IMU_JOINTS))
    via = np.asarray(arm.rest_via_obstacle, float) if obstacle_trial else np.zeros(len(IMU_JOINTS))

    # --- device samples (device and master clocks)
    rates = {d: getattr(cfg.rates, d) for d in DEVICES}
    samples = {
        d: clocks.device_sample_times(dev_clocks[d], rates[d], t0, t_end, ck.sample_jitter_s, rng)
        for d in DEVICES
    }

    def phase(t: np.ndarray) -> np.ndarray:
        return (t - t_onset) / T

    # stereo
    t_st = samples["stereo"][1]
    hand_st = path.position(phase(t_st))
    # imu: IK of the hand path with the rest posture moving with the hand's progress
    t_imu = samples["imu"][1]
    prog = path.progress(phase(t_imu))[:, None]
    q_rest = (
        q_start + prog * (goal - q_start) * scale_goal + np.sin(np.pi * prog) ** 2 * via * scale_via
    )
    angles, _ = arm_ik.solve_ik(path.position(phase(t_imu)), q_rest, arm)
    # gaze
    t_gz = samples["gaze"][1]
    gaze_px = gaze.gaze_path(t_gz, p_hand0, saccades)
    in_blink = np.zeros(t_gz.shape[0], bool)
    for a, b in blinks:
        in_blink |= (t_gz >= a) & (t_gz <= b)
    # glove
    t_gl = samples["glove"][1]
    hand_dof = hand.preshape(t_gl, cfg.hand, t_onset, t_peak, t_grasp, peak_scale)
    offset, gain = sub["glove_offset"], sub["glove_gain"]

    # --- sensors
    sn = cfg.sensors
    streams: dict[str, dict[str, np.ndarray]] = {}
    spikes: dict[str, list] = {}
    dropped: dict[str, list] = {}
    duplicated: dict[str, list] = {}
    channels: dict[str, list[str]] = {}

    def emit(
        topic: str,
        device: str,
        fields: dict[str, np.ndarray],
        sd: dict[str, float],
        absent: np.ndarray | None = None,
        integer: str | None = None,
    ) -> None:
        cs = sensors.corrupt(fields, sd, sn, rng, absent)
        out = {
            "log_time_ns": clocks.to_ns(samples[device][0])[cs.order],
            "seq": cs.order.astype(np.int64),
        }
        for k, v in cs.fields.items():
            v = hand.quantise_counts(v) if k == integer else v
            out[k] = v[cs.order]
        streams[topic] = out
        spikes[topic] = cs.spikes.tolist()
        dropped[topic] = cs.dropped.tolist()
        duplicated[topic] = cs.duplicated.tolist()
        channels[topic] = [f"{k}[{i}]" for k, v in fields.items() for i in range(v.shape[1])]

    n_gz, n_st = t_gz.shape[0], t_st.shape[0]
    gz_fields = {"gaze_px": gaze_px, "target_px": np.tile(p_target, (n_gz, 1))}
    gz_sd = {"gaze_px": sn.gaze_px, "target_px": sn.object_px, "obstacle_px": sn.object_px}
    st_fields = {"hand": hand_st, "target": np.tile(target, (n_st, 1))}
    st_sd = {"hand": sn.stereo_hand_m, "target": sn.stereo_object_m, "obstacle": sn.stereo_object_m}
    if obstacle_trial:
        gz_fields["obstacle_px"] = np.tile(p_obst, (n_gz, 1))
        st_fields["obstacle"] = np.tile(obstacle, (n_st, 1))
    emit("/gaze", "gaze", gz_fields, gz_sd, absent=in_blink)
    emit("/imu/joints", "imu", {"angles": angles}, {"angles": sn.imu_rad})
    emit(
        "/glove",
        "glove",
        {"counts": hand.glove_counts(hand_dof, offset, gain)},
        {"counts": sn.glove_counts},
        integer="counts",
    )
    emit("/stereo/points", "stereo", st_fields, st_sd)

    # --- sync pulses (one message per pulse per device, pulse-major) and events
    n_p = pulses.shape[0]
    sync_t = np.stack([dev_clocks[d].to_device(pulses) for d in DEVICES], axis=1)
    sync_t = sync_t + rng.normal(0.0, ck.sync_jitter_s, size=sync_t.shape)
    streams["/sync"] = {
        "log_time_ns": clocks.to_ns(sync_t.ravel()),
        "pulse": np.repeat(np.arange(n_p, dtype=np.int64), len(DEVICES)),
        "device": np.tile(np.array(DEVICES), n_p),
    }
    streams["/events"] = {
        "log_time_ns": clocks.to_ns(np.array([t_cue, t_grasp])),
        "event": np.array(["start_cue", "grasped"]),
    }

    # --- truth
    t_land_o_val = t_land_o if obstacle_trial else None
    truth: dict[str, Any] = {
        "generator": "sim.human",
        "clocks": {
            d: {"offset_s": dev_clocks[d].offset_s, "drift": dev_clocks[d].drift} for d in DEVICES
        },
        "sync": {"t0_master_s": t0, "period_s": ck.sync_period_s, "n_pulses": int(n_p)},
        "t_record_start": t0,
        "t_record_end": float(t_end),
        "t_start_cue": float(t_cue),
        "t_onset": float(t_onset),
        "t_arm_at_target": float(t_arrive),
        "t_grasp": float(t_grasp),
        "reaction_time": float(t_onset - t_cue),
        "movement_time": float(T),
        "t_gaze_target": float(t_land_t),
        "gaze_lag_target": float((t_land_t - t_onset) / T),
        "fixation_radius_px": float(R),
        "t_aperture_peak": float(t_peak),
        "aperture_peak_fraction": float(f_peak),
        "aperture_peak": peak_scale,
        "saccades": [
            {
                "t_start": float(s.t_start),
                "duration": float(s.duration),
                "from_px": _r(s.p_from, 4),
                "to_px": _r(s.p_to, 4),
            }
            for s in saccades
        ],
        "blinks": [[float(a), float(b)] for a, b in blinks],
        "objects": {
            "hand_start": _r(x0, 6),
            "target": _r(target, 6),
            "hand_start_px": _r(p_hand0, 4),
            "target_px": _r(p_target, 4),
        },
        "subject_params": {
            "lag_mean": sub["lag_mean"],
            "lag_mean_condition": sub["lag_mean"]
            + (g.obstacle_lag_effect if obstacle_trial else 0.0),
            "lag_sd": lag_sd,
            "speed_factor": sub["speed_factor"],
            "movement_time_mean": T_mean * sub["speed_factor"],
            "movement_time_cv": cv,
        },
        "channels": channels,
        "spikes": spikes,
        "dropped": dropped,
        "duplicated": duplicated,
        "blinked": {"/gaze": np.flatnonzero(in_blink).tolist()},
        "signals": {
            "/gaze": {"t_master": _r(t_gz, 6), "gaze_px": _r(gaze_px, 4)},
            "/imu/joints": {"t_master": _r(t_imu, 6), "angles": _r(angles, 6)},
            "/glove": {
                "t_master": _r(t_gl, 6),
                "hand_dof": _r(hand_dof, 6),
                "aperture": _r(hand.aperture(hand_dof, cfg.hand), 6),
            },
            "/stereo/points": {"t_master": _r(t_st, 6), "hand": _r(hand_st, 6)},
        },
    }
    if obstacle_trial:
        truth.update(
            {
                "t_gaze_obstacle": float(t_land_o_val),
                "t_closest_obstacle": float(t_close),
                "gaze_lag_obstacle": float((t_land_o_val - t_onset) / (t_close - t_onset)),
                "d_safety": d_real,
                "d_safety_intended": d_intended,
                "via_point": _r(path.via_point, 6),
                "t_via": float(t_onset + path.s_v * T),
                "lag_adjusted": lag_adjusted,
            }
        )
        truth["objects"].update({"obstacle": _r(obstacle, 6), "obstacle_px": _r(p_obst, 4)})
    metadata = {
        "subject": spec.subject,
        "trial": spec.trial,
        "condition": spec.condition,
        "handedness": cfg.handedness,
        "session_order": spec.session_order,
        "seed": str(spec.seed),
        "sync_period_s": ck.sync_period_s,
        "sync_t0_master_s": t0,
        "joint_names": list(IMU_JOINTS),
        "glove_sensors": list(GLOVE_SENSORS),
        "hand_dof": list(HAND_DOF),
    }
    return SyntheticTrial(
        metadata=metadata,
        glove_calibration={"offset": offset.tolist(), "gain": gain.tolist()},
        camera_intrinsics=cam.intrinsics(),
        truth=truth,
        streams=streams,
    )
