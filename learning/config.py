"""Typed configuration of the learning procedure (``params.yaml`` ``train:``).

Frozen dataclasses without defaults, built by ``pipeline.config``. The SEDS options split in two
on purpose: ``selection.grid`` holds the options that cross-validation chooses per DS (number of
Gaussians, objective, iterations), ``seds`` the ones it does not search; so no option can be set
in one place and silently replaced from the other. The lag definition is not here: the train
stage measures lags with ``analysis.lag`` (:class:`analysis.lag.LagParams`), as the analyze
stage does.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from artifacts.checks import check, check_each, check_in
from recording.vocabulary import Condition


def _not_empty(v: tuple) -> bool:
    return len(v) > 0


@dataclass(frozen=True)
class SedsOptions:
    """SEDS options shared by the three DS and not searched (:class:`models.seds.SEDS`)."""

    tol: float
    stability_margin: float
    max_samples: int

    def __post_init__(self) -> None:
        check_each(self, ("tol", "stability_margin"), lambda v: v > 0, "must be > 0")
        check(self.max_samples >= 10, "max_samples", "must be >= 10", self.max_samples)


@dataclass(frozen=True)
class CouplingOptions:
    """The CDS beyond its three DS (:class:`models.cds.CDSConfig`): the couplings' number of
    Gaussians, the gains alpha and beta of Algorithm 1, the tolerances (None: ``rel_tol`` times
    the mean start norm), anchoring, the EM regulariser of the couplings, and the human timing:
    ``eye_model`` (``gated``: fixation, then a saccade, :class:`models.gated.GatedDS`; ``seds``:
    the paper's first-order eye), ``coupling_deadzone`` and ``coupling_phase_gain`` (``Psi_e``
    sees the eye's phase), ``calibrate_speed`` (the arm's overall speed from the
    demonstrations) and ``speed_profile`` (the DS whose speed follows the demonstrations' as a
    function of the distance)."""

    coupling_ea_components: int
    coupling_ah_components: int
    alpha_a: float
    alpha_h: float
    beta_a: float
    beta_h: float
    eye_tol: float | None
    arm_tol: float | None
    hand_tol: float | None
    rel_tol: float
    anchor_couplings: bool
    reg_covar: float
    eye_model: Literal["gated", "seds"]
    coupling_deadzone: float
    coupling_phase_gain: float
    calibrate_speed: bool
    speed_profile: tuple[Literal["eye", "arm", "hand"], ...]

    def __post_init__(self) -> None:
        components = ("coupling_ea_components", "coupling_ah_components")
        check_each(self, components, lambda v: v >= 1, "must be >= 1")
        check_in(self, "rel_tol", 0, 1, lo_open=True, hi_open=True)
        check(self.reg_covar >= 0, "reg_covar", "must be >= 0", self.reg_covar)
        check_in(self, "coupling_deadzone", 0, 1, hi_open=True)
        gain = self.coupling_phase_gain
        check(gain >= 0, "coupling_phase_gain", "must be >= 0", gain)


@dataclass(frozen=True)
class RestPostureOptions:
    """``P(q | x)``: number of Gaussians; ``frame`` of x, ``target`` (palm - target) or
    ``table`` (palm)."""

    n_components: int
    frame: Literal["target", "table"]

    def __post_init__(self) -> None:
        check(self.n_components >= 1, "n_components", "must be >= 1", self.n_components)


@dataclass(frozen=True)
class GridConfig:
    """The SEDS options model selection chooses per DS (every combination is tried)."""

    n_components: tuple[int, ...]
    objective: tuple[Literal["mse", "likelihood"], ...]
    max_iter: tuple[int, ...]

    def __post_init__(self) -> None:
        check_each(self, ("n_components", "objective", "max_iter"), _not_empty, "must not be empty")
        check_each(self, ("n_components", "max_iter"), lambda v: min(v) >= 1, "must be >= 1")

    def as_dict(self) -> dict[str, tuple]:
        return {"n_components": self.n_components, "objective": self.objective,
                "max_iter": self.max_iter}  # fmt: skip


@dataclass(frozen=True)
class SelectionConfig:
    """Grid search with ``n_folds``-fold cross-validation over trials (section V)."""

    n_folds: int
    grid: GridConfig

    def __post_init__(self) -> None:
        check(self.n_folds >= 2, "n_folds", "must be >= 2", self.n_folds)


@dataclass(frozen=True)
class TrainConfig:
    """The whole ``train:`` section. ``rollout_factor``: CDS rollouts last this many times the
    demonstration's duration; ``cds_conditions`` / ``rest_conditions``: the trial conditions each
    model learns from; ``seed``: folds and every estimator's ``random_state``."""

    seds: SedsOptions
    cds: CouplingOptions
    rest_posture: RestPostureOptions
    selection: SelectionConfig
    rollout_factor: float
    cds_conditions: tuple[Condition, ...]
    rest_conditions: tuple[Condition, ...]
    seed: int

    def __post_init__(self) -> None:
        check(self.rollout_factor >= 1, "rollout_factor", "must be >= 1", self.rollout_factor)
        conditions = ("cds_conditions", "rest_conditions")
        check_each(self, conditions, _not_empty, "must not be empty")
