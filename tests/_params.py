"""The repository's ``params.yaml`` as typed configs, with overrides, for tests.

Configs carry no defaults (``params.yaml`` is the one source of numbers), so a test builds its
config from the real file through the real loader and changes only what it tests:
``config("record", CohortConfig, n_subjects=1, **{"gaze.lag_sd_free": 0.0})``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, TypeVar

from pipeline.config import load_params

T = TypeVar("T")

PARAMS_FILE = Path(__file__).resolve().parents[1] / "params.yaml"


def config(key: str, cls: type[T], **overrides: Any) -> T:
    """Section ``key`` of the repository's params as ``cls``; ``overrides`` are dotted keys
    inside the section (``trial.timeout_s``), given with ``**{...}`` where they hold dots."""
    return load_params(PARAMS_FILE).section(key, cls, stage="test", overrides=overrides)


def raw(key: str) -> Any:
    """The plain YAML data of a section (for tests that write a modified params file)."""
    from pipeline.config import get_dotted

    return get_dotted(load_params(PARAMS_FILE).data, key)


def world_config():
    """The robot world of the validate stage (``validate.trial.world``)."""
    from sim.robot.world import WorldConfig

    return config("validate.trial.world", WorldConfig)


def grasp_criteria():
    """The success criteria of the validate stage (``validate.trial.criteria``)."""
    from sim.robot.grasp_check import GraspCriteria

    return config("validate.trial.criteria", GraspCriteria)


def clutter_config(**overrides):
    """The clutter scenes of the validate_dmp stage (``validate_dmp.scenes``)."""
    from sim.robot.clutter_scene import ClutterConfig

    return config("validate_dmp.scenes", ClutterConfig, **overrides)


def vision_config(**overrides):
    """The stereo vision of the validate_dmp stage (``validate_dmp.vision``)."""
    from sim.vision.observe import VisionConfig

    return config("validate_dmp.vision", VisionConfig, **overrides)


def clutter_scenes(seed: int = 0):
    """The scenes of ``seed`` for the validate stage's robot world."""
    from sim.robot.clutter_scene import draw_scenes

    return draw_scenes(seed, clutter_config(), world_config())


def clutter_scene(seed: int, index: int):
    """Scene ``index`` of ``seed`` for the validate stage's robot world."""
    from sim.robot.clutter_scene import draw_scene

    return draw_scene(seed, index, clutter_config(), world_config())
