"""Clean tables in the ``preprocess`` output format with known lags, for the analysis tests.

Independent of the synthetic rig and of the preprocessing on purpose: the analysis is tested on
data whose every latent time is known in closed form. Times in s since motion onset, positions in
m (table frame), gaze in px.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from recording.vocabulary import HAND_DOF, IMU_JOINTS

START = np.array([0.0, 0.0, 0.03])
TARGET = np.array([0.05, 0.32, 0.08])
OBSTACLE = np.array([0.13, 0.14, 0.09])
TARGET_PX = np.array([400.0, 200.0])
OBSTACLE_PX = np.array([470.0, 300.0])
GAZE_START_PX = np.array([300.0, 420.0])


@dataclass(frozen=True)
class FixtureCohort:
    """Cohort of the fixture: lag fractions of the movement time per subject, and effects."""

    seed: int = 0
    n_subjects: int = 3
    n_trials: int = 8
    subject_lag_means: tuple[float, ...] = (0.39, 0.46, 0.53)
    lag_sd: float = 0.08
    obstacle_dwell_s: float = 0.15
    obstacle_lag_effect: float = 0.0
    obstacle_lag_to_obstacle: float = 0.48
    movement_time_s: float = 1.2
    movement_time_cv: float = 0.13
    saccade_s: float = 0.03
    gaze_noise_px: float = 2.0
    hand_noise_m: float = 0.0005
    joint_noise_rad: float = 0.004
    effort_joints: tuple[str, ...] = ("trunk_yaw", "shoulder_abduction")
    effort_extra_rad: float = 0.15
    detour_m: float = 0.09
    rate_hz: float = 25.0


def _min_jerk(s: np.ndarray) -> np.ndarray:
    s = np.clip(s, 0.0, 1.0)
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def _hand(s: np.ndarray, obstacle: bool, detour: float) -> np.ndarray:
    h = _min_jerk(s)[:, None]
    x = START + (TARGET - START) * h
    if obstacle:  # a sideways detour away from the obstacle, vanishing at both ends
        side = np.array([-1.0, 0.0, 0.0])
        x = x + detour * 16.0 * (h * (1 - h)) ** 2 * side
    return x


def _gaze(t: np.ndarray, legs: list[tuple[float, np.ndarray]], dur: float) -> np.ndarray:
    """Piecewise-constant gaze with linear saccades of ``dur`` s ending at each leg's time."""
    g = np.tile(GAZE_START_PX, (len(t), 1))
    prev = GAZE_START_PX
    for t_land, goal in legs:
        w = np.clip((t - (t_land - dur)) / dur, 0.0, 1.0)[:, None]
        g = np.where(t[:, None] >= t_land - dur, prev + (goal - prev) * w, g)
        prev = goal
    return g


def _entry_time(t_land: float, start: np.ndarray, goal: np.ndarray, dur: float, thr: float):
    """Exact time the linear saccade (landing at ``t_land``) enters the radius ``thr``."""
    amp = float(np.linalg.norm(goal - start))
    return t_land - dur * thr / amp


def make_clean_tables(
    cohort: FixtureCohort = FixtureCohort(), threshold_px: float = 25.0
) -> tuple[pd.DataFrame, pd.DataFrame, pd.DataFrame]:
    """``(trials, samples, truth)``: the two clean tables and one truth row per trial.

    truth columns: trial_id, subject, condition, gaze_lag_target, gaze_lag_obstacle (fractions of
    the movement time / of the closest-approach time), movement_time, d_safety (m).
    """
    rng = np.random.default_rng(cohort.seed)
    trials, samples, truth = [], [], []
    dt = 1.0 / cohort.rate_hz
    grid = np.linspace(0, 1, 4001)
    for si in range(cohort.n_subjects):
        subject = f"S{si + 1:02d}"
        mean = cohort.subject_lag_means[si % len(cohort.subject_lag_means)]
        scale = 1.0 + 0.1 * rng.standard_normal(len(IMU_JOINTS))
        base = 0.2 * rng.standard_normal(len(IMU_JOINTS))
        for k in range(cohort.n_trials):
            for cond in ("free", "obstacle"):
                obst = cond == "obstacle"
                cv = cohort.movement_time_cv
                T = cohort.movement_time_s * float(np.exp(cv * rng.standard_normal() - cv**2 / 2))
                delay = float(rng.uniform(0.06, 0.14))
                dur = T + delay
                t = np.arange(0.0, dur + 1e-9, dt)
                s_arm = t / T
                hand = _hand(s_arm, obst, cohort.detour_m)
                hand = hand + cohort.hand_noise_m * rng.standard_normal(hand.shape)
                lag = mean + (cohort.obstacle_lag_effect if obst else 0.0)
                lag = float(np.clip(lag + cohort.lag_sd * rng.standard_normal(), 0.15, 0.85))
                legs: list[tuple[float, np.ndarray]] = []
                lag_o, d_safe = float("nan"), float("nan")
                if obst:
                    d_grid = np.linalg.norm(_hand(grid, True, cohort.detour_m) - OBSTACLE, axis=1)
                    i = int(np.argmin(d_grid))
                    t_close, d_safe = grid[i] * T, float(d_grid[i])
                    frac = float(
                        np.clip(
                            cohort.obstacle_lag_to_obstacle + 0.05 * rng.standard_normal(), 0.2, 0.8
                        )
                    )
                    frac = min(
                        frac, (lag * T - cohort.saccade_s - cohort.obstacle_dwell_s) / t_close
                    )
                    e_obs = frac * t_close
                    land_o = e_obs + cohort.saccade_s * threshold_px / float(
                        np.linalg.norm(OBSTACLE_PX - GAZE_START_PX)
                    )
                    legs.append((land_o, OBSTACLE_PX))
                    lag_o = frac
                    prev = OBSTACLE_PX
                else:
                    prev = GAZE_START_PX
                amp_t = float(np.linalg.norm(TARGET_PX - prev))
                land_t = lag * T + cohort.saccade_s * threshold_px / amp_t
                legs.append((land_t, TARGET_PX))
                gaze = _gaze(t, legs, cohort.saccade_s)
                gaze = gaze + cohort.gaze_noise_px * rng.standard_normal(gaze.shape)
                extra = np.array(
                    [
                        cohort.effort_extra_rad if (obst and j in cohort.effort_joints) else 0.0
                        for j in IMU_JOINTS
                    ]
                )
                amp = (0.3 + extra) * scale
                q = base + amp * _min_jerk(s_arm)[:, None]
                q = q + cohort.joint_noise_rad * rng.standard_normal(q.shape)
                trial_id = f"{subject}_T{k + 1:02d}_{cond}"
                n = len(t)
                df = pd.DataFrame(
                    {
                        "trial_id": trial_id,
                        "subject": subject,
                        "condition": cond,
                        "t": t,
                        "s": t / dur,
                    }
                )
                xi_e = gaze - TARGET_PX
                df["xi_e_u"], df["xi_e_v"] = xi_e[:, 0], xi_e[:, 1]
                go = gaze - OBSTACLE_PX if obst else np.full_like(gaze, np.nan)
                df["gaze_obstacle_u"], df["gaze_obstacle_v"] = go[:, 0], go[:, 1]
                for a, c in enumerate("xyz"):
                    df[f"xi_a_{c}"] = hand[:, a] - TARGET[a]
                    df[f"hand_{c}"] = hand[:, a]
                    df[f"target_{c}"] = TARGET[a]
                    df[f"obstacle_{c}"] = OBSTACLE[a] if obst else np.nan
                for h in range(len(HAND_DOF)):
                    df[f"q_h_{h}"] = 0.0
                for j, name in enumerate(IMU_JOINTS):
                    df[name] = q[:, j]
                samples.append(df)
                trials.append(
                    {
                        "trial_id": trial_id,
                        "subject": subject,
                        "trial": k + 1,
                        "condition": cond,
                        "file": f"{trial_id}.mcap",
                        "duration_s": dur,
                        "n_samples": n,
                        "partial": False,
                        "rejected": False,
                        "reason": "",
                        "t_onset_s": 1.0,
                        "t_grasp_s": 1.0 + dur,
                    }
                )
                truth.append(
                    {
                        "trial_id": trial_id,
                        "subject": subject,
                        "condition": cond,
                        "gaze_lag_target": lag,
                        "gaze_lag_obstacle": lag_o,
                        "movement_time": T,
                        "d_safety": d_safe,
                    }
                )
    return pd.DataFrame(trials), pd.concat(samples, ignore_index=True), pd.DataFrame(truth)
