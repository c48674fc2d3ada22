"""Typed, validated configuration of the synthetic human cohort (``params.yaml`` ``record:``).

Every section is a frozen dataclass without defaults: the values live in ``params.yaml`` and
``pipeline.config`` builds the tree (unknown, missing and mistyped keys are its errors). Each
dataclass checks its own ranges in ``__post_init__`` (``fixation_radius_px: must be > 0, got
-1``). The default values of ``params.yaml`` follow section III of Lukic et al. (see
:mod:`analysis.paper_values`).

Frames and units: SI units and radians; positions in the table frame (origin at the table marker
under the hand's start pose, x to the subject's right, y away from the subject, z up).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from artifacts.checks import check, check_each, check_in
from recording.vocabulary import (
    CONDITIONS,
    DEVICES,
    GLOVE_MAX_COUNT,
    GLOVE_SENSORS,
    HAND_DOF,
    IMU_JOINTS,
    Condition,
    Handedness,
)

N_JOINTS = len(IMU_JOINTS)
N_GLOVE = len(GLOVE_SENSORS)
N_HAND_DOF = len(HAND_DOF)


def _interval(v: tuple[float, float], key: str, lo: float = -math.inf) -> None:
    check(len(v) == 2 and v[0] <= v[1], key, "must be [low, high] with low <= high", v)
    check(v[0] >= lo, key, f"low end must be >= {lo}", v)


def _lengths(obj: object, n: int, keys: tuple[str, ...]) -> None:
    check_each(obj, keys, lambda v: len(v) == n, f"must have {n} entries")


def _non_negative(v: float) -> bool:
    return v >= 0


# ------------------------------------------------------------------------------------ sections


@dataclass(frozen=True)
class MovementTimeConfig:
    """Movement time of one condition: lognormal of mean ``mean_s`` (s, before the subject's
    speed factor) and coefficient of variation ``cv``."""

    mean_s: float
    cv: float

    def __post_init__(self) -> None:
        check(self.mean_s > 0.2, "mean_s", "must be > 0.2 s", self.mean_s)
        check_in(self, "cv", 0, 0.5, hi_open=True)


@dataclass(frozen=True)
class TimingConfig:
    """Trial time line (master clock, s).

    Recording starts at ``clocks.master_t0_s``; the start cue follows after ``pre_cue_s``; motion
    onset after the reaction time; the hand reaches the target after the movement time
    (``movement_time`` of the trial's condition, scaled by the subject's speed factor of sd
    ``subject_speed_sd``); ``grasped`` follows after ``grasp_delay_s``; recording ends
    ``post_grasp_s`` later (extended to the first sync pulse after the grasp). With probability
    ``grasp_event_drop_fraction`` a trial's ``grasped`` event is lost (the preprocessing then
    finds the grasp from the hand and the glove).
    """

    pre_cue_s: tuple[float, float]
    reaction_time_s: tuple[float, float]
    movement_time: dict[Condition, MovementTimeConfig]
    subject_speed_sd: float
    grasp_delay_s: tuple[float, float]
    post_grasp_s: float
    grasp_event_drop_fraction: float

    def __post_init__(self) -> None:
        _interval(self.pre_cue_s, "pre_cue_s", lo=0.1)
        _interval(self.reaction_time_s, "reaction_time_s", lo=0.0)
        check_in(self, "subject_speed_sd", 0, 0.5, hi_open=True)
        _interval(self.grasp_delay_s, "grasp_delay_s", lo=0.0)
        check(self.post_grasp_s >= 0.1, "post_grasp_s", "must be >= 0.1 s", self.post_grasp_s)
        check_in(self, "grasp_event_drop_fraction", 0, 1)


ReachProfile = Literal["minimum_jerk", "beta", "lognormal"]
REACH_PROFILES: tuple[str, ...] = get_args(ReachProfile)


@dataclass(frozen=True)
class ReachConfig:
    """Speed profile of the hand transport over the movement time T (``sim.human.reach``).

    ``profile``: ``minimum_jerk`` (Flash & Hogan 1985, the default), ``beta`` (a skewed bell:
    speed proportional to u^(a-1) (1-u)^(b-1) on u = (t - t_onset) / T, ``beta_shape`` = (a, b);
    a < b peaks early and decelerates over a long tail, minimum jerk is (3, 3)) or ``lognormal``
    (a sigma-lognormal speed, Plamondon 1995, of log-time sd ``lognormal_sigma``, cut at its
    ``lognormal_quantiles`` (q0, q1) of distance: the hand starts at the q0 quantile and stops
    against the target at the q1 quantile, i.e. at T, still at a few per cent of its peak
    speed). The path's shape (straight, or through the via-point) is the same for all; only its
    timing changes.
    """

    profile: ReachProfile
    beta_shape: tuple[float, float]
    lognormal_sigma: float
    lognormal_quantiles: tuple[float, float]

    def __post_init__(self) -> None:
        check(
            self.profile in REACH_PROFILES,
            "profile",
            f"must be one of {REACH_PROFILES}",
            self.profile,
        )
        check(
            len(self.beta_shape) == 2 and all(1.0 <= v <= 8.0 for v in self.beta_shape),
            "beta_shape",
            "must be [a, b] with 1 <= a, b <= 8",
            self.beta_shape,
        )
        check_in(self, "lognormal_sigma", 0.1, 1)
        q0, q1 = self.lognormal_quantiles
        check(
            0 < q0 < 0.05 and 0.9 <= q1 < 1,
            "lognormal_quantiles",
            "must be [q0, q1] with 0 < q0 < 0.05 and 0.9 <= q1 < 1",
            self.lognormal_quantiles,
        )


@dataclass(frozen=True)
class CameraConfig:
    """Head-mounted scene camera: pinhole intrinsics (px) and a fixed pose looking at the table."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]

    def __post_init__(self) -> None:
        check(
            self.width > 0 and self.height > 0,
            "width/height",
            "must be > 0",
            (self.width, self.height),
        )
        check(self.fx > 0 and self.fy > 0, "fx/fy", "must be > 0", (self.fx, self.fy))
        _lengths(self, 3, ("position", "look_at"))
        d = [a - b for a, b in zip(self.look_at, self.position, strict=True)]
        check(math.hypot(*d) > 1e-6, "look_at", "must differ from position", self.look_at)


@dataclass(frozen=True)
class SceneConfig:
    """Marker positions on the table (m, table frame) and the safety distance."""

    hand_start: tuple[float, float, float]
    target: tuple[float, float, float]
    obstacle: tuple[float, float, float]
    placement_sd_m: float
    d_safety_mean_m: float
    d_safety_sd_m: float
    via_elevation_deg: float
    camera: CameraConfig

    def __post_init__(self) -> None:
        _lengths(self, 3, ("hand_start", "target", "obstacle"))
        check(self.placement_sd_m >= 0, "placement_sd_m", "must be >= 0", self.placement_sd_m)
        check_in(self, "d_safety_mean_m", 0.03, 0.4, lo_open=True, hi_open=True, unit="m")
        check(
            0 <= self.d_safety_sd_m < self.d_safety_mean_m / 3,
            "d_safety_sd_m",
            "must be in [0, d_safety_mean_m / 3)",
            self.d_safety_sd_m,
        )
        check_in(self, "via_elevation_deg", 0, 60, unit="deg")


@dataclass(frozen=True)
class BlinkConfig:
    """Blinks of a trial: Poisson(``rate``) of them, at most ``max``, each lasting uniform
    ``duration_s``, none within ``margin_s`` of a saccade (:func:`sim.human.gaze.draw_blinks`)."""

    rate: float
    max: int
    duration_s: tuple[float, float]
    margin_s: float

    def __post_init__(self) -> None:
        check_each(self, ("rate", "max", "margin_s"), _non_negative, "must be >= 0")
        _interval(self.duration_s, "duration_s", lo=0.02)
        check(
            self.duration_s[1] <= 0.5,
            "duration_s",
            "blinks longer than 0.5 s are not blinks",
            self.duration_s,
        )


@dataclass(frozen=True)
class ObstacleFixationConfig:
    """The fixation of the obstacle in obstacle trials. Its lag (relative to the time of the
    hand's closest approach, a fraction of the movement time) is the subject mean +
    ``lag_offset`` + ``lag_sd`` * z', with corr(z, z') = ``lag_correlation`` (z: the target
    lag's draw), clipped to ``lag_bounds`` (a negative low end lets the gaze reach the obstacle
    before the motion onset)."""

    lag_offset: float
    lag_sd: float
    lag_correlation: float
    lag_bounds: tuple[float, float]

    def __post_init__(self) -> None:
        check_in(self, "lag_sd", 0, 0.5, hi_open=True)
        check_in(self, "lag_correlation", -1, 1)
        _interval(self.lag_bounds, "lag_bounds", lo=-0.5)
        check(self.lag_bounds[1] < 1.0, "lag_bounds", "high end must be < 1", self.lag_bounds)


@dataclass(frozen=True)
class SaccadeConfig:
    """Saccade duration = ``base_s`` + ``per_deg_s`` * amplitude (deg), the main sequence."""

    base_s: float
    per_deg_s: float

    def __post_init__(self) -> None:
        check(self.base_s > 0, "base_s", "must be > 0", self.base_s)
        check(self.per_deg_s >= 0, "per_deg_s", "must be >= 0", self.per_deg_s)


@dataclass(frozen=True)
class GazeConfig:
    """Gaze timing: landing lags as fractions of the arm's movement time, saccades, blinks.

    Target lag of a trial = subject mean (+ ``obstacle_lag_effect`` in obstacle trials) + sd * z.
    Subjects beyond ``subject_lag_means`` draw their mean from N(``lag_mean``,
    ``subject_lag_sd``). The lag of the fixation of the obstacle: ``obstacle_fixation``.
    """

    lag_mean: float
    subject_lag_means: tuple[float, ...]
    subject_lag_sd: float
    lag_sd_free: float
    lag_sd_obstacle: float
    obstacle_lag_effect: float
    lag_bounds: tuple[float, float]
    obstacle_fixation: ObstacleFixationConfig
    fixation_radius_px: float
    saccades: SaccadeConfig
    min_dwell_s: float
    blinks: BlinkConfig

    def __post_init__(self) -> None:
        _interval(self.lag_bounds, "lag_bounds", lo=0.02)
        check(self.lag_bounds[1] < 1.0, "lag_bounds", "high end must be < 1", self.lag_bounds)
        for i, m in enumerate(self.subject_lag_means):
            check(
                self.lag_bounds[0] <= m <= self.lag_bounds[1],
                f"subject_lag_means[{i}]",
                "must lie within lag_bounds",
                m,
            )
        check(
            self.lag_bounds[0] <= self.lag_mean <= self.lag_bounds[1],
            "lag_mean",
            "must lie within lag_bounds",
            self.lag_mean,
        )
        spreads = ("subject_lag_sd", "lag_sd_free", "lag_sd_obstacle")
        check_in(self, spreads, 0, 0.5, hi_open=True)
        check_in(self, "obstacle_lag_effect", -0.5, 0.5, lo_open=True, hi_open=True)
        check(
            self.fixation_radius_px > 0,
            "fixation_radius_px",
            "must be > 0",
            self.fixation_radius_px,
        )
        check(self.min_dwell_s >= 0, "min_dwell_s", "must be >= 0", self.min_dwell_s)


@dataclass(frozen=True)
class PostureConfig:
    """Rest posture of the IK (its secondary objective; rad, order ``IMU_JOINTS``).

    It moves from ``start`` towards the ``goal_<condition>`` with the hand's progress; obstacle
    trials add ``via_obstacle`` times sin^2(pi * progress). Each trial scales the posture deltas
    by 1 + ``trial_sd`` * N(0, 1) per joint.
    """

    start: tuple[float, ...]
    goal_free: tuple[float, ...]
    goal_obstacle: tuple[float, ...]
    via_obstacle: tuple[float, ...]
    trial_sd: float

    def __post_init__(self) -> None:
        _lengths(self, N_JOINTS, ("start", "goal_free", "goal_obstacle", "via_obstacle"))
        check_in(self, "trial_sd", 0, 0.5, hi_open=True)


@dataclass(frozen=True)
class IKConfig:
    """The damped, weighted least-squares IK (:func:`sim.human.arm_ik.solve_ik`): per-joint
    ``joint_weights`` (order ``IMU_JOINTS``; a heavier joint moves less), the damping, the gain
    of the null-space pull towards the rest posture, the iteration limit and the position
    tolerance (m)."""

    joint_weights: tuple[float, ...]
    damping: float
    null_gain: float
    max_iter: int
    tol_m: float

    def __post_init__(self) -> None:
        _lengths(self, N_JOINTS, ("joint_weights",))
        check(
            min(self.joint_weights) > 0,
            "joint_weights",
            "must all be > 0",
            self.joint_weights,
        )
        check_in(self, "damping", 0, 0.1, lo_open=True, hi_open=True)
        check_in(self, "null_gain", 0, 1, lo_open=True)
        check(self.max_iter >= 10, "max_iter", "must be >= 10", self.max_iter)
        check(0 < self.tol_m < 1e-3, "tol_m", "must be in (0, 1e-3)", self.tol_m)


@dataclass(frozen=True)
class ArmConfig:
    """Kinematic arm on a rotating trunk (m, rad), its rest ``posture`` and its ``ik``.

    Chain (table frame): trunk base -> trunk yaw (z), pitch (x, + = forward lean), roll (y, + =
    lean right) -> shoulder (offset in the trunk frame) -> shoulder flexion (x), abduction (-y, +
    = arm out to the right), rotation (z) -> upper arm (-z) -> elbow flexion (x), pronation (z)
    -> forearm (-z) -> wrist abduction (y), flexion (x) -> hand centre offset. All angles zero:
    upright trunk, arm hanging down.
    """

    trunk_base: tuple[float, float, float]
    shoulder_offset: tuple[float, float, float]
    upper_arm_m: float
    forearm_m: float
    hand_offset: tuple[float, float, float]
    posture: PostureConfig
    ik: IKConfig

    def __post_init__(self) -> None:
        _lengths(self, 3, ("trunk_base", "shoulder_offset", "hand_offset"))
        check(
            self.upper_arm_m > 0.1 and self.forearm_m > 0.1,
            "upper_arm_m/forearm_m",
            "must be > 0.1 m",
            (self.upper_arm_m, self.forearm_m),
        )


@dataclass(frozen=True)
class HandConfig:
    """Preshape of the 9 hand DoF (rad, order ``HAND_DOF``) and the per-subject glove calibration.

    The hand opens from ``rest`` towards ``open`` (scaled per trial by 1 + ``peak_scale_sd`` *
    N(0, 1)), peaks at a fraction of the movement time drawn from ``peak_fraction``, and closes
    to ``grasp`` at the ``grasped`` event. Glove: counts = offset + gain @ hand_dof, with the
    nominal sensor-to-DoF gains (counts/rad) scaled by 1 + ``glove_gain_sd`` * N(0, 1), cross
    talk N(0, ``glove_crosstalk_sd``) and offsets uniform in ``glove_offset_range``.
    """

    rest: tuple[float, ...]
    open: tuple[float, ...]
    grasp: tuple[float, ...]
    peak_fraction: tuple[float, float]
    peak_scale_sd: float
    glove_gain_sd: float
    glove_crosstalk_sd: float
    glove_offset_range: tuple[float, float]

    def __post_init__(self) -> None:
        _lengths(self, N_HAND_DOF, ("rest", "open", "grasp"))
        _interval(self.peak_fraction, "peak_fraction", lo=0.05)
        check(
            self.peak_fraction[1] < 1.0,
            "peak_fraction",
            "must end before 1",
            self.peak_fraction,
        )
        spreads = ("peak_scale_sd", "glove_gain_sd")
        check_in(self, spreads, 0, 0.3, hi_open=True)
        check(
            self.glove_crosstalk_sd >= 0,
            "glove_crosstalk_sd",
            "must be >= 0",
            self.glove_crosstalk_sd,
        )
        _interval(self.glove_offset_range, "glove_offset_range", lo=0.0)
        check(
            self.glove_offset_range[1] < GLOVE_MAX_COUNT / 2,
            "glove_offset_range",
            "must stay below half the count range",
            self.glove_offset_range,
        )


@dataclass(frozen=True)
class SyncFaultsConfig:
    """Faults of the sync line. Each (pulse, device) stamp is late by uniform ``late_s`` with
    probability ``late_fraction`` and lost with probability ``missing_fraction``; each (trial,
    device) has no pulses at all with probability ``unsynced_fraction``."""

    late_fraction: float
    late_s: tuple[float, float]
    missing_fraction: float
    unsynced_fraction: float

    def __post_init__(self) -> None:
        check_in(self, ("late_fraction", "missing_fraction", "unsynced_fraction"), 0, 1)
        _interval(self.late_s, "late_s", lo=0.0)
        check(self.late_s[1] <= 0.5, "late_s", "must be <= 0.5 s", self.late_s)


@dataclass(frozen=True)
class SyncConfig:
    """The sync box: pulse k fires at master time ``clocks.master_t0_s + k * period_s`` and is
    stamped by every device on its own clock (plus N(0, ``jitter_s``) latency), with the
    ``faults`` of the line."""

    period_s: float
    jitter_s: float
    faults: SyncFaultsConfig

    def __post_init__(self) -> None:
        check_in(self, "period_s", 0.1, 5, unit="s")
        check(0 <= self.jitter_s < 0.002, "jitter_s", "must be in [0, 2 ms)", self.jitter_s)


@dataclass(frozen=True)
class ClockConfig:
    """Device clocks: t_device = t_master * (1 + drift) + offset_s; device sampling and
    ``sync`` pulses."""

    master_t0_s: float
    offset_range_s: tuple[float, float]
    drift_sd: float
    sample_jitter_s: float
    sync: SyncConfig

    def __post_init__(self) -> None:
        check(self.master_t0_s >= 0, "master_t0_s", "must be >= 0", self.master_t0_s)
        _interval(self.offset_range_s, "offset_range_s")
        check(
            self.master_t0_s + self.offset_range_s[0] >= 0.005,
            "offset_range_s",
            "device clocks must stay positive: master_t0_s + low end must be >= 0.005 s",
            self.offset_range_s,
        )
        check(0 <= self.drift_sd < 1e-3, "drift_sd", "must be in [0, 1e-3)", self.drift_sd)
        check_in(self, "sample_jitter_s", 0, 0.002, hi_open=True, unit="s")


@dataclass(frozen=True)
class RatesConfig:
    """Nominal device sampling rates (Hz, on each device's clock)."""

    gaze: float
    imu: float
    glove: float
    stereo: float

    def __post_init__(self) -> None:
        check_in(self, DEVICES, 5, 1000, unit="Hz")


@dataclass(frozen=True)
class SensorConfig:
    """White noise (sd per channel), spikes, dropped and duplicated samples.

    A spike adds +-k * sd (k uniform in ``spike_sigma``) to one channel of one sample; each
    (sample, channel) is hit with probability ``spike_fraction``. Dropped samples are missing
    from the stream (their seq is skipped); a duplicated sample is emitted twice in a row.
    """

    gaze_px: float
    object_px: float
    imu_rad: float
    glove_counts: float
    stereo_hand_m: float
    stereo_object_m: float
    spike_fraction: float
    spike_sigma: tuple[float, float]
    drop_fraction: float
    duplicate_fraction: float

    def __post_init__(self) -> None:
        noise = (
            "gaze_px",
            "object_px",
            "imu_rad",
            "glove_counts",
            "stereo_hand_m",
            "stereo_object_m",
        )
        check_each(self, noise, lambda v: v > 0, "must be > 0")
        faults = ("spike_fraction", "drop_fraction", "duplicate_fraction")
        check_in(self, faults, 0, 0.05)
        _interval(self.spike_sigma, "spike_sigma", lo=3.0)


# -------------------------------------------------------------------------------------- cohort


@dataclass(frozen=True)
class CohortConfig:
    """The whole synthetic cohort: size, seed and every generator parameter (``record:``)."""

    seed: int
    n_subjects: int
    n_trials: int
    conditions: tuple[Condition, ...]
    handedness: Handedness  # only a right-handed reach is modelled
    randomise_order: bool
    timing: TimingConfig
    reach: ReachConfig
    scene: SceneConfig
    gaze: GazeConfig
    arm: ArmConfig
    hand: HandConfig
    clocks: ClockConfig
    rates: RatesConfig
    sensors: SensorConfig

    def __post_init__(self) -> None:
        check(self.seed >= 0, "seed", "must be an integer >= 0", self.seed)
        check_in(self, "n_subjects", 1, 99)
        check_in(self, "n_trials", 1, 999)
        check(
            len(self.conditions) >= 1 and len(set(self.conditions)) == len(self.conditions),
            "conditions",
            f"must be distinct values of {list(CONDITIONS)}",
            self.conditions,
        )
