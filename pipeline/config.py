"""Loading ``params.yaml``: every tunable number of the pipeline, one section per stage.

Each stage's typed config (a frozen dataclass with ``from_dict``) lives beside the code that uses
it; this module only reads the file and hands out sections, with errors that name the file.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml

DEFAULT_PARAMS = Path("params.yaml")


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the file and the key."""


def load_params(path: Path | str = DEFAULT_PARAMS) -> dict[str, Any]:
    """The whole params file as a dict."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: params file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level")
    return data


def section(params: dict[str, Any], name: str, path: Path | str = DEFAULT_PARAMS) -> dict:
    """One section of the params, or a clear error when it is missing."""
    if name not in params or not isinstance(params[name], dict):
        raise ConfigError(f"{path}: missing section {name!r}")
    return params[name]
