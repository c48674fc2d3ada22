"""Grasp DMPs for the clutter tests: both methods' models from synthetic demonstrations
(minimum-jerk reaches of a human's length, the human preshape of the fingers), written as the
train_dmp stage writes them."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from _params import config

from learning.dmp_demos import PrimitivesConfig, fit_primitives
from models.dmp import final_direction
from models.model_io import save_model
from stages.train_dmp import FILES


def synthetic_demos(n: int = 6, seed: int = 0) -> list[dict]:
    rng = np.random.default_rng(seed)
    demos = []
    for k in range(n):
        dur = rng.uniform(1.1, 1.4)
        t = np.arange(0.0, dur + 1e-9, 0.04)
        s = t / t[-1]
        s = 10 * s**3 - 15 * s**4 + 6 * s**5
        hand = np.stack([0.32 * s, -0.05 * s, 0.05 * s], axis=1) * rng.uniform(0.95, 1.05)
        opening = 0.8 + 0.18 * np.sin(np.pi * s) ** 2 - 0.1 * s
        demos.append(
            {
                "trial_id": f"demo{k}",
                "t": t,
                "hand": hand,
                "approach": final_direction(hand, 0.25),
                "opening": opening,
            }
        )
    return demos


def write_models(folder: Path) -> Path:
    models = fit_primitives(synthetic_demos(), config("train_dmp.primitives", PrimitivesConfig))
    for key, m in models.items():
        save_model(Path(folder) / FILES[key], m)
    return Path(folder)
