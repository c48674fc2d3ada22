"""The one loader of ``params.yaml``: plain YAML in, typed frozen dataclasses out.

Every stage's configuration is a frozen dataclass declared beside the code that uses it (the
synthetic rig's :class:`sim.human.CohortConfig`, the preprocessing's
:class:`preprocessing.PreprocessConfig`, ...). This module builds them from a params file, and it
is the only code that does:

* strict: a key the dataclass does not declare, a missing key, or a value of the wrong type is an
  error naming the file, the dotted key and the known keys, in one format everywhere
  (``params.yaml: record.gaze.radius: unknown key; known: [...]``);
* the dataclasses carry no defaults, so ``params.yaml`` is the one source of numbers;
* a field declared with ``metadata={"param": False}`` is set by a stage at run time (the robot's
  ``d_safety``, which comes from the human analysis) and is not accepted from the file;
* range checks stay with the dataclasses: a ``__post_init__`` raises ``ValueError("key: what,
  got value")`` and the loader prefixes the file and the section;
* every leaf handed to code is recorded with the stage that asked for it, so
  ``pipeline params`` can say which stage reads which number and ``--check`` can find a leaf that
  no stage reads.

Supported field types: dataclasses, ``bool``, ``int``, ``float``, ``str``, ``Literal[...]``,
``X | None``, ``tuple[X, ...]`` and fixed ``tuple[X, Y]``, and ``dict[K, V]`` (with
``K = Literal[...]`` the keys must be exactly the literal values).
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Mapping
from pathlib import Path
from typing import Any, Literal, TypeVar

import yaml

T = TypeVar("T")

DEFAULT_PARAMS = Path("params.yaml")


class ConfigError(ValueError):
    """A params file that cannot be used; the message names the file and the dotted key."""


# ---------------------------------------------------------------------------------- building
def _fail(where: str, what: str) -> typing.NoReturn:
    raise _BuildError(f"{where}: {what}")


class _BuildError(ValueError):
    pass


def _type_name(tp: Any) -> str:
    return getattr(tp, "__name__", None) or str(tp).replace("typing.", "")


def _coerce(tp: Any, value: Any, where: str, leaf: typing.Callable[[str], None]) -> Any:
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if dataclasses.is_dataclass(tp):
        return _build(tp, value, where, leaf)
    if origin in (types.UnionType, typing.Union):
        if value is None and type(None) in args:
            leaf(where)
            return None
        (inner,) = [a for a in args if a is not type(None)]
        return _coerce(inner, value, where, leaf)
    if origin is dict:
        key_tp, value_tp = args
        if not isinstance(value, Mapping):
            _fail(where, f"must be a mapping, got {value!r}")
        if typing.get_origin(key_tp) is Literal:
            allowed = list(typing.get_args(key_tp))
            if set(value) != set(allowed):
                _fail(where, f"must give exactly the keys {allowed}, got {sorted(value)}")
        return {str(k): _coerce(value_tp, v, f"{where}.{k}", leaf) for k, v in value.items()}
    leaf(where)
    if origin is tuple:
        if not isinstance(value, list | tuple):
            _fail(where, f"must be a list, got {value!r}")
        if len(args) == 2 and args[1] is Ellipsis:
            types_ = [args[0]] * len(value)
        else:
            types_ = list(args)
            if len(value) != len(types_):
                _fail(where, f"must have {len(types_)} entries, got {value!r}")
        return tuple(
            _scalar(t, v, f"{where}[{i}]")
            for i, (t, v) in enumerate(zip(types_, value, strict=True))
        )
    return _scalar(tp, value, where)


def _scalar(tp: Any, value: Any, where: str) -> Any:
    if typing.get_origin(tp) is Literal:
        allowed = list(typing.get_args(tp))
        if value not in allowed or isinstance(value, bool) != any(
            isinstance(a, bool) for a in allowed
        ):
            _fail(where, f"must be one of {allowed}, got {value!r}")
        return value
    if tp is bool:
        if not isinstance(value, bool):
            _fail(where, f"must be true or false, got {value!r}")
        return value
    if tp is int:
        if isinstance(value, bool) or not isinstance(value, int):
            _fail(where, f"must be an integer, got {value!r}")
        return value
    if tp is float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            _fail(where, f"must be a number, got {value!r}")
        if not math.isfinite(value):
            _fail(where, f"must be finite, got {value!r}")
        return float(value)
    if tp is str:
        if not isinstance(value, str):
            _fail(where, f"must be a string, got {value!r}")
        return value
    _fail(where, f"unsupported type {_type_name(tp)} in the config dataclass")


def _build(cls: type[T], data: Any, where: str, leaf: typing.Callable[[str], None]) -> T:
    if not isinstance(data, Mapping):
        _fail(where, f"must be a mapping of {sorted(f.name for f in dataclasses.fields(cls))}")
    hints = typing.get_type_hints(cls)
    fields = {
        f.name: f for f in dataclasses.fields(cls) if f.init and f.metadata.get("param", True)
    }
    unknown = sorted(set(data) - set(fields))
    if unknown:
        _fail(f"{where}.{unknown[0]}", f"unknown key; known: {sorted(fields)}")
    missing = [
        n
        for n, f in fields.items()
        if n not in data
        and f.default is dataclasses.MISSING
        and f.default_factory is dataclasses.MISSING
    ]
    if missing:
        _fail(f"{where}.{missing[0]}", f"missing; {cls.__name__} needs {sorted(fields)}")
    kwargs = {k: _coerce(hints[k], v, f"{where}.{k}", leaf) for k, v in data.items()}
    try:
        return cls(**kwargs)
    except _BuildError:
        raise
    except ValueError as exc:  # a __post_init__ range check: "key: what, got value"
        key, sep, what = str(exc).partition(": ")
        _fail(f"{where}.{key}" if sep else where, what if sep else str(exc))


def build(cls: type[T], data: Any, where: str = "params") -> T:
    """``cls`` built from plain data (a YAML mapping); raises :class:`ConfigError`."""
    try:
        return _build(cls, data, where, lambda _: None)
    except _BuildError as exc:
        raise ConfigError(str(exc)) from None


def set_dotted(data: dict[str, Any], key: str, value: Any) -> None:
    """Set ``a.b.c`` in nested mappings (in place), creating mappings on the way."""
    *path, last = key.split(".")
    for k in path:
        data = data.setdefault(k, {})
    data[last] = value


def get_dotted(data: Mapping[str, Any], key: str) -> Any:
    """The value at ``a.b.c``; KeyError naming the first missing part."""
    node: Any = data
    for part in key.split("."):
        if not isinstance(node, Mapping) or part not in node:
            raise KeyError(part)
        node = node[part]
    return node


def leaves(data: Any, prefix: str = "") -> list[str]:
    """Dotted keys of every non-mapping value in nested mappings (lists are leaves)."""
    if not isinstance(data, Mapping) or (prefix and not data):
        return [prefix]
    out = []
    for k, v in data.items():
        out.extend(leaves(v, f"{prefix}.{k}" if prefix else str(k)))
    return out


# ------------------------------------------------------------------------------- the file
class Params:
    """A loaded params file that hands typed sections to stages and remembers what it handed.

    ``reads`` maps each dotted leaf that went into a config object to the stages that asked.
    """

    def __init__(self, path: Path | str, data: Mapping[str, Any]) -> None:
        self.path = Path(path)
        self.data = data
        self.reads: dict[str, set[str]] = {}

    def section(
        self,
        key: str,
        cls: type[T],
        *,
        stage: str,
        overrides: Mapping[str, Any] | None = None,
    ) -> T:
        """The section at dotted ``key`` as ``cls``; ``overrides`` (dotted keys inside the
        section, e.g. from command-line flags) replace values of the file."""
        try:
            raw = get_dotted(self.data, key)
        except KeyError as exc:
            raise ConfigError(f"{self.path}: {key}: missing section ({exc.args[0]!r})") from None
        raw = _deep_copy(raw)
        for k, v in (overrides or {}).items():
            if v is not None:
                set_dotted(raw, k, v)

        def leaf(where: str) -> None:
            self.reads.setdefault(where, set()).add(stage)

        try:
            return _build(cls, raw, key, leaf)
        except _BuildError as exc:
            raise ConfigError(f"{self.path}: {exc}") from None

    def leaves(self) -> list[str]:
        return leaves(self.data)


def _deep_copy(x: Any) -> Any:
    if isinstance(x, Mapping):
        return {k: _deep_copy(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_deep_copy(v) for v in x]
    return x


def load_params(path: Path | str = DEFAULT_PARAMS) -> Params:
    """Read a params file (YAML, safe loader); errors name the file."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{path}: params file not found")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise ConfigError(f"{path}: not valid YAML: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{path}: expected a mapping of sections at the top level")
    return Params(path, data)
