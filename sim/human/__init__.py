"""Synthetic human recording rig: a seeded cohort of reach-and-grasp trials with ground truth.

Usage::

    cfg = load_params("params.yaml").section("record", CohortConfig, stage="record")
    for spec in trial_specs(cfg):              # subjects x trials x conditions
        trial = generate_trial(cfg, spec)      # deterministic from (cfg, spec) alone

A :class:`SyntheticTrial` holds ``metadata``, ``glove_calibration``, ``camera_intrinsics``, the
JSON-ready ``truth`` (latent times, lags, clocks, corruption, noise-free signals) and
``streams[topic][field]`` (numpy arrays in emission order, ``log_time_ns`` on each device's own
clock; ``/sync`` is pulse-major, each device's times nondecreasing; ``/events`` on the master
clock). Modules: ``reach`` (minimum-jerk with via-point), ``arm_ik`` (arm model + vectorised IK),
``gaze`` (head camera, saccades, blinks), ``hand`` (preshape, glove), ``clocks``, ``sensors``,
``cohort`` (assembly). Frames, units and orders are those of ``recording.vocabulary``.
"""

from .cohort import SyntheticTrial, TrialSpec, generate_trial, subject_parameters, trial_specs
from .config import CohortConfig

__all__ = [
    "CohortConfig",
    "SyntheticTrial",
    "TrialSpec",
    "generate_trial",
    "subject_parameters",
    "trial_specs",
]
