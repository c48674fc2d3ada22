"""Typed, validated configuration of the synthetic human cohort (``params.yaml`` ``record:``).

Every section is a frozen dataclass; :meth:`CohortConfig.from_dict` builds the whole tree from
plain YAML data, rejects unknown keys and checks ranges, with errors that name the offending key
(``record.gaze.fixation_radius_px: must be > 0, got -1``). Defaults follow section III of the
paper (Lukic et al.): 3 subjects x 8 trials x {free, obstacle}; gaze-to-target lag 46.69% +-
14.73% (free) and 44.45% +- 9.55% (obstacle) of the arm's movement time, gaze-to-obstacle lag
48.33% +- 14.51%; movement-time variability 13.62% / 12.35% of the mean; safety distance
0.142 +- 0.01 m.

Frames and units: SI units and radians; positions in the table frame (origin at the table marker
under the hand's start pose, x to the subject's right, y away from the subject, z up).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from dataclasses import dataclass, field
from typing import Any

#: Orders duplicated from ``stages.recording_format`` (``sim`` must not import ``stages``);
#: ``tests/test_human_rig.py`` asserts that they agree.
IMU_JOINTS: tuple[str, ...] = (
    "trunk_roll",
    "trunk_pitch",
    "trunk_yaw",
    "shoulder_flexion",
    "shoulder_abduction",
    "shoulder_rotation",
    "elbow_flexion",
    "elbow_pronation",
    "wrist_abduction",
    "wrist_flexion",
)
GLOVE_SENSORS: tuple[str, ...] = (
    "thumb_flex_1",
    "thumb_flex_2",
    "index_flex_1",
    "index_flex_2",
    "middle_flex_1",
    "middle_flex_2",
    "ring_flex_1",
    "ring_flex_2",
    "little_flex_1",
    "little_flex_2",
    "thumb_index_abd",
    "index_middle_abd",
    "middle_ring_abd",
    "ring_little_abd",
)
HAND_DOF: tuple[str, ...] = (
    "thumb_oppose",
    "thumb_proximal",
    "thumb_distal",
    "index_proximal",
    "index_distal",
    "middle_proximal",
    "middle_distal",
    "ring_little",
    "finger_adduction",
)
DEVICES: tuple[str, ...] = ("gaze", "imu", "glove", "stereo")
CONDITIONS: tuple[str, ...] = ("free", "obstacle")
GLOVE_MAX_COUNT = 4095

N_JOINTS = len(IMU_JOINTS)
N_GLOVE = len(GLOVE_SENSORS)
N_HAND_DOF = len(HAND_DOF)


class ConfigError(ValueError):
    """A cohort parameter is missing, unknown, of the wrong type or out of range."""


def _check(cond: bool, where: str, what: str, value: Any) -> None:
    if not cond:
        raise ConfigError(f"{where}: {what}, got {value!r}")


def _interval(v: tuple[float, float], where: str, lo: float = -math.inf) -> None:
    _check(len(v) == 2 and v[0] <= v[1], where, "must be [low, high] with low <= high", v)
    _check(v[0] >= lo, where, f"low end must be >= {lo}", v)


def _length(v: tuple, n: int, where: str) -> None:
    _check(len(v) == n, where, f"must have {n} entries", v)


# ------------------------------------------------------------------------------------ sections


@dataclass(frozen=True)
class TimingConfig:
    """Trial time line (master clock, s).

    Recording starts at ``clocks.master_t0_s``; the start cue follows after ``pre_cue_s``; motion
    onset after the reaction time; the hand reaches the target after the movement time
    (lognormal, coefficient of variation per condition); ``grasped`` follows after
    ``grasp_delay_s``; recording ends ``post_grasp_s`` later (extended to the first sync pulse
    after the grasp).
    """

    pre_cue_s: tuple[float, float] = (0.5, 1.0)
    reaction_time_s: tuple[float, float] = (0.2, 0.4)
    movement_time_free_s: float = 1.15
    movement_time_obstacle_s: float = 1.35
    movement_time_cv_free: float = 0.1362
    movement_time_cv_obstacle: float = 0.1235
    subject_speed_sd: float = 0.0
    grasp_delay_s: tuple[float, float] = (0.06, 0.14)
    post_grasp_s: float = 0.5

    def validate(self, where: str) -> None:
        _interval(self.pre_cue_s, f"{where}.pre_cue_s", lo=0.1)
        _interval(self.reaction_time_s, f"{where}.reaction_time_s", lo=0.0)
        for name in ("movement_time_free_s", "movement_time_obstacle_s"):
            _check(
                getattr(self, name) > 0.2, f"{where}.{name}", "must be > 0.2 s", getattr(self, name)
            )
        for name in ("movement_time_cv_free", "movement_time_cv_obstacle", "subject_speed_sd"):
            v = getattr(self, name)
            _check(0.0 <= v < 0.5, f"{where}.{name}", "must be in [0, 0.5)", v)
        _interval(self.grasp_delay_s, f"{where}.grasp_delay_s", lo=0.0)
        _check(
            self.post_grasp_s >= 0.1, f"{where}.post_grasp_s", "must be >= 0.1 s", self.post_grasp_s
        )


@dataclass(frozen=True)
class CameraConfig:
    """Head-mounted scene camera: pinhole intrinsics (px) and a fixed pose looking at the table."""

    width: int = 640
    height: int = 480
    fx: float = 520.0
    fy: float = 520.0
    cx: float = 320.0
    cy: float = 240.0
    position: tuple[float, float, float] = (0.04, -0.30, 0.50)
    look_at: tuple[float, float, float] = (0.03, 0.16, 0.0)

    def validate(self, where: str) -> None:
        _check(
            self.width > 0 and self.height > 0,
            f"{where}.width/height",
            "must be > 0",
            (self.width, self.height),
        )
        _check(self.fx > 0 and self.fy > 0, f"{where}.fx/fy", "must be > 0", (self.fx, self.fy))
        _length(self.position, 3, f"{where}.position")
        _length(self.look_at, 3, f"{where}.look_at")
        d = [a - b for a, b in zip(self.look_at, self.position, strict=True)]
        _check(math.hypot(*d) > 1e-6, f"{where}.look_at", "must differ from position", self.look_at)


@dataclass(frozen=True)
class SceneConfig:
    """Marker positions on the table (m, table frame) and the safety distance."""

    hand_start: tuple[float, float, float] = (0.0, 0.0, 0.03)
    target: tuple[float, float, float] = (0.05, 0.32, 0.08)
    obstacle: tuple[float, float, float] = (0.13, 0.14, 0.09)
    placement_sd_m: float = 0.004
    d_safety_mean_m: float = 0.142
    d_safety_sd_m: float = 0.01
    via_elevation_deg: float = 30.0
    camera: CameraConfig = field(default_factory=CameraConfig)

    def validate(self, where: str) -> None:
        for name in ("hand_start", "target", "obstacle"):
            _length(getattr(self, name), 3, f"{where}.{name}")
        _check(
            self.placement_sd_m >= 0, f"{where}.placement_sd_m", "must be >= 0", self.placement_sd_m
        )
        _check(
            0.03 < self.d_safety_mean_m < 0.4,
            f"{where}.d_safety_mean_m",
            "must be in (0.03, 0.4) m",
            self.d_safety_mean_m,
        )
        _check(
            0 <= self.d_safety_sd_m < self.d_safety_mean_m / 3,
            f"{where}.d_safety_sd_m",
            "must be in [0, d_safety_mean_m / 3)",
            self.d_safety_sd_m,
        )
        _check(
            0 <= self.via_elevation_deg <= 60,
            f"{where}.via_elevation_deg",
            "must be in [0, 60] deg",
            self.via_elevation_deg,
        )
        self.camera.validate(f"{where}.camera")


@dataclass(frozen=True)
class GazeConfig:
    """Gaze timing: landing lags as fractions of the arm's movement time, saccades, blinks.

    Target lag of a trial = subject mean (+ ``obstacle_lag_effect`` in obstacle trials) + sd * z.
    Subjects beyond ``subject_lag_means`` draw their mean from N(``lag_mean``,
    ``subject_lag_sd``). The obstacle lag (relative to the time of the hand's closest approach)
    is the subject mean + ``obstacle_fixation_lag_offset`` + ``lag_sd_to_obstacle`` * z', with
    corr(z, z') = ``lag_correlation``.
    """

    lag_mean: float = 0.4557
    subject_lag_means: tuple[float, ...] = (0.375, 0.456, 0.537)
    subject_lag_sd: float = 0.08
    lag_sd_free: float = 0.13
    lag_sd_obstacle: float = 0.085
    obstacle_lag_effect: float = 0.0
    obstacle_fixation_lag_offset: float = 0.0276
    lag_sd_to_obstacle: float = 0.13
    lag_correlation: float = 0.8
    lag_bounds: tuple[float, float] = (0.12, 0.9)
    fixation_radius_px: float = 25.0
    saccade_base_s: float = 0.025
    saccade_per_deg_s: float = 0.0022
    min_dwell_s: float = 0.08
    blink_rate: float = 0.8
    blink_max: int = 3
    blink_duration_s: tuple[float, float] = (0.1, 0.3)
    blink_margin_s: float = 0.15

    def validate(self, where: str) -> None:
        _interval(self.lag_bounds, f"{where}.lag_bounds", lo=0.02)
        _check(
            self.lag_bounds[1] < 1.0, f"{where}.lag_bounds", "high end must be < 1", self.lag_bounds
        )
        for i, m in enumerate(self.subject_lag_means):
            _check(
                self.lag_bounds[0] <= m <= self.lag_bounds[1],
                f"{where}.subject_lag_means[{i}]",
                "must lie within lag_bounds",
                m,
            )
        _check(
            self.lag_bounds[0] <= self.lag_mean <= self.lag_bounds[1],
            f"{where}.lag_mean",
            "must lie within lag_bounds",
            self.lag_mean,
        )
        for name in ("subject_lag_sd", "lag_sd_free", "lag_sd_obstacle", "lag_sd_to_obstacle"):
            v = getattr(self, name)
            _check(0 <= v < 0.5, f"{where}.{name}", "must be in [0, 0.5)", v)
        _check(
            abs(self.obstacle_lag_effect) < 0.5,
            f"{where}.obstacle_lag_effect",
            "must be in (-0.5, 0.5)",
            self.obstacle_lag_effect,
        )
        _check(
            -1 <= self.lag_correlation <= 1,
            f"{where}.lag_correlation",
            "must be in [-1, 1]",
            self.lag_correlation,
        )
        _check(
            self.fixation_radius_px > 0,
            f"{where}.fixation_radius_px",
            "must be > 0",
            self.fixation_radius_px,
        )
        _check(
            self.saccade_base_s > 0 and self.saccade_per_deg_s >= 0,
            f"{where}.saccade_*",
            "base must be > 0 and slope >= 0",
            (self.saccade_base_s, self.saccade_per_deg_s),
        )
        _check(self.min_dwell_s >= 0, f"{where}.min_dwell_s", "must be >= 0", self.min_dwell_s)
        _check(self.blink_rate >= 0, f"{where}.blink_rate", "must be >= 0", self.blink_rate)
        _check(self.blink_max >= 0, f"{where}.blink_max", "must be >= 0", self.blink_max)
        _interval(self.blink_duration_s, f"{where}.blink_duration_s", lo=0.02)
        _check(
            self.blink_duration_s[1] <= 0.5,
            f"{where}.blink_duration_s",
            "blinks longer than 0.5 s are not blinks",
            self.blink_duration_s,
        )
        _check(
            self.blink_margin_s >= 0, f"{where}.blink_margin_s", "must be >= 0", self.blink_margin_s
        )


@dataclass(frozen=True)
class ArmConfig:
    """Kinematic arm on a rotating trunk (m, rad) and the posture model of the IK.

    Chain (table frame): trunk base -> trunk yaw (z), pitch (x, + = forward lean), roll (y, + =
    lean right) -> shoulder (offset in the trunk frame) -> shoulder flexion (x), abduction (-y, +
    = arm out to the right), rotation (z) -> upper arm (-z) -> elbow flexion (x), pronation (z)
    -> forearm (-z) -> wrist abduction (y), flexion (x) -> hand centre offset. All angles zero:
    upright trunk, arm hanging down.

    Rest posture of the IK (secondary objective) moves from ``rest_start`` towards
    ``rest_goal_<condition>`` with the hand's progress; obstacle trials add ``rest_via_obstacle``
    times sin^2(pi * progress). Each trial scales the posture deltas by 1 + ``posture_trial_sd``
    * N(0, 1) per joint. Orders: ``IMU_JOINTS``.
    """

    trunk_base: tuple[float, float, float] = (-0.12, -0.25, -0.20)
    shoulder_offset: tuple[float, float, float] = (0.18, 0.0, 0.52)
    upper_arm_m: float = 0.30
    forearm_m: float = 0.26
    hand_offset: tuple[float, float, float] = (0.0, 0.015, -0.08)
    joint_weights: tuple[float, ...] = (6.0, 3.0, 3.0, 1.0, 1.0, 1.5, 1.0, 2.0, 3.0, 3.0)
    rest_start: tuple[float, ...] = (0.0, 0.02, 0.0, -0.15, 0.16, 0.28, 1.7, 0.2, 0.0, 0.15)
    rest_goal_free: tuple[float, ...] = (0.0, 0.12, 0.04, 0.6, 0.1, 0.12, 0.7, 0.3, 0.0, 0.03)
    rest_goal_obstacle: tuple[float, ...] = (0.0, 0.0, 0.04, 1.3, 0.1, 0.12, 0.85, 0.3, 0.0, 0.03)
    rest_via_obstacle: tuple[float, ...] = (0.0, 0.25, 0.15, 0.2, 0.4, 0.0, 0.3, 0.0, 0.0, 0.0)
    posture_trial_sd: float = 0.1
    ik_damping: float = 1e-3
    ik_null_gain: float = 0.8
    ik_max_iter: int = 200
    ik_tol_m: float = 1e-6

    def validate(self, where: str) -> None:
        for name in ("trunk_base", "shoulder_offset", "hand_offset"):
            _length(getattr(self, name), 3, f"{where}.{name}")
        for name in (
            "joint_weights",
            "rest_start",
            "rest_goal_free",
            "rest_goal_obstacle",
            "rest_via_obstacle",
        ):
            _length(getattr(self, name), N_JOINTS, f"{where}.{name}")
        _check(
            min(self.joint_weights) > 0,
            f"{where}.joint_weights",
            "must all be > 0",
            self.joint_weights,
        )
        _check(
            self.upper_arm_m > 0.1 and self.forearm_m > 0.1,
            f"{where}.upper_arm_m/forearm_m",
            "must be > 0.1 m",
            (self.upper_arm_m, self.forearm_m),
        )
        _check(
            0 <= self.posture_trial_sd < 0.5,
            f"{where}.posture_trial_sd",
            "must be in [0, 0.5)",
            self.posture_trial_sd,
        )
        _check(
            0 < self.ik_damping < 0.1, f"{where}.ik_damping", "must be in (0, 0.1)", self.ik_damping
        )
        _check(
            0 < self.ik_null_gain <= 1,
            f"{where}.ik_null_gain",
            "must be in (0, 1]",
            self.ik_null_gain,
        )
        _check(self.ik_max_iter >= 10, f"{where}.ik_max_iter", "must be >= 10", self.ik_max_iter)
        _check(0 < self.ik_tol_m < 1e-3, f"{where}.ik_tol_m", "must be in (0, 1e-3)", self.ik_tol_m)


@dataclass(frozen=True)
class HandConfig:
    """Preshape of the 9 hand DoF (rad, order ``HAND_DOF``) and the per-subject glove calibration.

    The hand opens from ``rest`` towards ``open`` (scaled per trial by 1 + ``peak_scale_sd`` *
    N(0, 1)), peaks at a fraction of the movement time drawn from ``peak_fraction``, and closes
    to ``grasp`` at the ``grasped`` event. Glove: counts = offset + gain @ hand_dof, with the
    nominal sensor-to-DoF gains (counts/rad) scaled by 1 + ``glove_gain_sd`` * N(0, 1), cross
    talk N(0, ``glove_crosstalk_sd``) and offsets uniform in ``glove_offset_range``.
    """

    rest: tuple[float, ...] = (0.3, 0.3, 0.3, 0.4, 0.4, 0.45, 0.45, 0.5, 0.1)
    open: tuple[float, ...] = (0.8, 0.05, 0.05, 0.05, 0.05, 0.05, 0.05, 0.1, 0.35)
    grasp: tuple[float, ...] = (0.9, 0.5, 0.4, 0.7, 0.6, 0.75, 0.6, 0.9, 0.15)
    peak_fraction: tuple[float, float] = (0.6, 0.8)
    peak_scale_sd: float = 0.08
    glove_gain_sd: float = 0.08
    glove_crosstalk_sd: float = 15.0
    glove_offset_range: tuple[float, float] = (300.0, 1200.0)

    def validate(self, where: str) -> None:
        for name in ("rest", "open", "grasp"):
            _length(getattr(self, name), N_HAND_DOF, f"{where}.{name}")
        _interval(self.peak_fraction, f"{where}.peak_fraction", lo=0.05)
        _check(
            self.peak_fraction[1] < 1.0,
            f"{where}.peak_fraction",
            "must end before 1",
            self.peak_fraction,
        )
        _check(
            0 <= self.peak_scale_sd < 0.3,
            f"{where}.peak_scale_sd",
            "must be in [0, 0.3)",
            self.peak_scale_sd,
        )
        _check(
            0 <= self.glove_gain_sd < 0.3,
            f"{where}.glove_gain_sd",
            "must be in [0, 0.3)",
            self.glove_gain_sd,
        )
        _check(
            self.glove_crosstalk_sd >= 0,
            f"{where}.glove_crosstalk_sd",
            "must be >= 0",
            self.glove_crosstalk_sd,
        )
        _interval(self.glove_offset_range, f"{where}.glove_offset_range", lo=0.0)
        _check(
            self.glove_offset_range[1] < GLOVE_MAX_COUNT / 2,
            f"{where}.glove_offset_range",
            "must stay below half the count range",
            self.glove_offset_range,
        )


@dataclass(frozen=True)
class ClockConfig:
    """Device clocks: t_device = t_master * (1 + drift) + offset_s; device sampling and sync.

    Sync pulse k fires at master time ``master_t0_s + k * sync_period_s`` and is stamped by every
    device on its own clock (plus N(0, ``sync_jitter_s``) latency).
    """

    master_t0_s: float = 0.0
    offset_range_s: tuple[float, float] = (0.02, 0.35)
    drift_sd: float = 3e-5
    sample_jitter_s: float = 0.0003
    sync_period_s: float = 1.0
    sync_jitter_s: float = 1e-4

    def validate(self, where: str) -> None:
        _check(self.master_t0_s >= 0, f"{where}.master_t0_s", "must be >= 0", self.master_t0_s)
        _interval(self.offset_range_s, f"{where}.offset_range_s")
        _check(
            self.master_t0_s + self.offset_range_s[0] >= 0.005,
            f"{where}.offset_range_s",
            "device clocks must stay positive: master_t0_s + low end must be >= 0.005 s",
            self.offset_range_s,
        )
        _check(
            0 <= self.drift_sd < 1e-3, f"{where}.drift_sd", "must be in [0, 1e-3)", self.drift_sd
        )
        _check(
            0 <= self.sample_jitter_s < 0.002,
            f"{where}.sample_jitter_s",
            "must be in [0, 0.002) s",
            self.sample_jitter_s,
        )
        _check(
            0.1 <= self.sync_period_s <= 5,
            f"{where}.sync_period_s",
            "must be in [0.1, 5] s",
            self.sync_period_s,
        )
        _check(
            0 <= self.sync_jitter_s < 0.002,
            f"{where}.sync_jitter_s",
            "must be in [0, 2 ms)",
            self.sync_jitter_s,
        )


@dataclass(frozen=True)
class RatesConfig:
    """Nominal device sampling rates (Hz, on each device's clock)."""

    gaze: float = 25.0
    imu: float = 25.0
    glove: float = 25.0
    stereo: float = 100.0

    def validate(self, where: str) -> None:
        for name in DEVICES:
            v = getattr(self, name)
            _check(5 <= v <= 1000, f"{where}.{name}", "must be in [5, 1000] Hz", v)


@dataclass(frozen=True)
class SensorConfig:
    """White noise (sd per channel), spikes, dropped and duplicated samples.

    A spike adds +-k * sd (k uniform in ``spike_sigma``) to one channel of one sample; each
    (sample, channel) is hit with probability ``spike_fraction``. Dropped samples are missing
    from the stream (their seq is skipped); a duplicated sample is emitted twice in a row.
    """

    gaze_px: float = 3.0
    object_px: float = 1.0
    imu_rad: float = 0.008
    glove_counts: float = 5.0
    stereo_hand_m: float = 0.003
    stereo_object_m: float = 0.002
    spike_fraction: float = 0.005
    spike_sigma: tuple[float, float] = (6.0, 12.0)
    drop_fraction: float = 0.01
    duplicate_fraction: float = 0.005

    def validate(self, where: str) -> None:
        for name in (
            "gaze_px",
            "object_px",
            "imu_rad",
            "glove_counts",
            "stereo_hand_m",
            "stereo_object_m",
        ):
            v = getattr(self, name)
            _check(v > 0, f"{where}.{name}", "must be > 0", v)
        for name in ("spike_fraction", "drop_fraction", "duplicate_fraction"):
            v = getattr(self, name)
            _check(0 <= v <= 0.05, f"{where}.{name}", "must be in [0, 0.05]", v)
        _interval(self.spike_sigma, f"{where}.spike_sigma", lo=3.0)


# -------------------------------------------------------------------------------------- cohort


@dataclass(frozen=True)
class CohortConfig:
    """The whole synthetic cohort: size, seed and every generator parameter (``record:``)."""

    seed: int = 20240607
    n_subjects: int = 3
    n_trials: int = 8
    conditions: tuple[str, ...] = CONDITIONS
    handedness: str = "right"
    randomise_order: bool = True
    timing: TimingConfig = field(default_factory=TimingConfig)
    scene: SceneConfig = field(default_factory=SceneConfig)
    gaze: GazeConfig = field(default_factory=GazeConfig)
    arm: ArmConfig = field(default_factory=ArmConfig)
    hand: HandConfig = field(default_factory=HandConfig)
    clocks: ClockConfig = field(default_factory=ClockConfig)
    rates: RatesConfig = field(default_factory=RatesConfig)
    sensors: SensorConfig = field(default_factory=SensorConfig)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, where: str = "record") -> None:
        _check(
            isinstance(self.seed, int) and self.seed >= 0,
            f"{where}.seed",
            "must be an integer >= 0",
            self.seed,
        )
        _check(
            1 <= self.n_subjects <= 99, f"{where}.n_subjects", "must be in [1, 99]", self.n_subjects
        )
        _check(1 <= self.n_trials <= 999, f"{where}.n_trials", "must be in [1, 999]", self.n_trials)
        _check(
            len(self.conditions) >= 1
            and len(set(self.conditions)) == len(self.conditions)
            and set(self.conditions) <= set(CONDITIONS),
            f"{where}.conditions",
            f"must be distinct values of {list(CONDITIONS)}",
            self.conditions,
        )
        _check(
            self.handedness == "right",
            f"{where}.handedness",
            "only 'right' is modelled",
            self.handedness,
        )
        for f in dataclasses.fields(self):
            sub = getattr(self, f.name)
            if dataclasses.is_dataclass(sub):
                sub.validate(f"{where}.{f.name}")

    @classmethod
    def from_dict(cls, data: dict[str, Any] | None) -> CohortConfig:
        """Build from the ``record:`` mapping of ``params.yaml``; missing keys take defaults."""
        return _build(cls, {} if data is None else data, "record")

    def to_dict(self) -> dict[str, Any]:
        """Plain (YAML/JSON-ready) mapping; ``from_dict(to_dict())`` round-trips."""
        return _plain(dataclasses.asdict(self))

    def replace(self, **changes: Any) -> CohortConfig:
        """A copy with top-level fields changed (validated)."""
        return dataclasses.replace(self, **changes)


# ------------------------------------------------------------------------------------ building


def _plain(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (tuple, list)):
        return [_plain(v) for v in x]
    return x


def _coerce(tp: Any, value: Any, where: str) -> Any:
    origin = typing.get_origin(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where)
    if origin is tuple:
        if not isinstance(value, (list, tuple)):
            raise ConfigError(f"{where}: must be a list, got {value!r}")
        args = typing.get_args(tp)
        item_tp = args[0]
        if len(args) > 1 and args[1] is not Ellipsis and len(value) != len(args):
            raise ConfigError(f"{where}: must have {len(args)} entries, got {value!r}")
        return tuple(_coerce(item_tp, v, f"{where}[{i}]") for i, v in enumerate(value))
    if origin in (types.UnionType, typing.Union):
        raise ConfigError(f"{where}: unsupported union type")  # pragma: no cover
    if tp is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{where}: must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError(f"{where}: must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{where}: must be a number, got {value!r}")
        if not math.isfinite(value):
            raise ConfigError(f"{where}: must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            raise ConfigError(f"{where}: must be a string, got {value!r}")
        return value
    raise ConfigError(f"{where}: unsupported type {tp}")  # pragma: no cover


def _build(cls: type, data: Any, where: str) -> Any:
    if not isinstance(data, dict):
        raise ConfigError(f"{where}: must be a mapping, got {data!r}")
    hints = typing.get_type_hints(cls)
    names = {f.name for f in dataclasses.fields(cls)}
    unknown = sorted(set(data) - names)
    if unknown:
        raise ConfigError(f"{where}: unknown key(s) {unknown}; known: {sorted(names)}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}") for k, v in data.items()}
    obj = cls(**kwargs)
    if cls is not CohortConfig:
        obj.validate(where)
    return obj
