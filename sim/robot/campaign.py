"""A campaign of robot trials: the seeded trial specs of a run, the models, and the map.

Every trial is deterministic in its seed and rebuilds its world, so the results are the same for
any number of workers; they come back in spec order (method, scenario, seed).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

from sim.robot.trials import ROW_COLUMNS, TrialConfig, TrialModels, TrialSpec, run_trial

SWEEP_FAILURES: tuple[str, ...] = ("crashed", "wall_timeout", "worker_lost", "non_finite")
"""Failure classes of trials that gave no result: an exception escaped the trial, it ran past
the wall-clock limit, its worker process died (twice), or its result held non-finite values."""
_SWEEP_CLASS = {
    "error": "crashed",
    "timeout": "wall_timeout",
    "worker_lost": "worker_lost",
    "non_finite": "non_finite",
}

MapFn = Callable[[Callable, Sequence], list]


def load_models(models_dir: Path | str) -> TrialModels:
    """The CDS (``cds.npz``, required) and the rest posture (``rest_posture.npz``, optional)."""
    from models.model_io import load_model

    d = Path(models_dir)
    path = d / "cds.npz"
    if not path.is_file():
        raise FileNotFoundError(f"{path}: no trained CDS; run the `train` stage first")
    rest_path = d / "rest_posture.npz"
    rest = load_model(rest_path) if rest_path.is_file() else None
    return TrialModels(load_model(path), rest)


@functools.lru_cache(maxsize=4)
def _cached_models(models_dir: str) -> TrialModels:
    return load_models(models_dir)


def _run_item(spec: TrialSpec, models_dir: str, cfg: TrialConfig):
    row, log = run_trial(spec, _cached_models(models_dir), cfg)
    return row, (log if spec.record_links else None)


def trial_specs(
    experiment: str,
    methods: Sequence[str],
    scenarios: Sequence[str],
    n_trials: int,
    seed: int,
    rerun_trials: int,
) -> list[TrialSpec]:
    """Every trial of a run in a fixed order (method, scenario, seed ``seed .. seed + n - 1``);
    the first ``rerun_trials`` of each scenario of the first method keep their link log."""
    return [
        TrialSpec(experiment, method, scenario, seed + i, i < rerun_trials and method == methods[0])
        for method in methods
        for scenario in scenarios
        for i in range(n_trials)
    ]


def run_campaign(
    specs: Sequence[TrialSpec], models_dir: Path | str, cfg: TrialConfig, map_fn: MapFn | None
) -> list[tuple[dict[str, Any], dict[str, Any] | None]]:
    """(row, log or None) of every trial through ``map_fn`` (default: serial), in spec order."""
    load_models(models_dir)  # fail early with a clear message
    fn = functools.partial(_run_item, models_dir=str(Path(models_dir).resolve()), cfg=cfg)
    if map_fn is None:
        return [fn(s) for s in specs]
    return map_fn(fn, list(specs), keys=spec_key, on_failure=failed_trial)


def spec_key(spec: TrialSpec) -> str:
    return f"{spec.method}/{spec.scenario}/seed{spec.seed}"


def failed_trial(spec: TrialSpec, failure: Any) -> tuple[dict[str, Any], None]:
    """The row of a trial that gave no result (see :data:`SWEEP_FAILURES`), with its cause."""
    row: dict[str, Any] = dict.fromkeys(ROW_COLUMNS)
    row.update(
        experiment=spec.experiment,
        method=spec.method,
        scenario=spec.scenario,
        seed=int(spec.seed),
        success=False,
        failure=_SWEEP_CLASS.get(failure.kind, "crashed"),
        cause=f"{failure.kind}: {failure.message}",
    )
    return row, None
