"""Checkpoints of finished items, so that an interrupted map resumes where it stopped.

A :class:`CheckpointStore` is a folder ``root/<function digest>/<item digest>.{json,pkl}``. The
function digest covers the function's identity (module, name and bytecode), its bound
parameters (``functools.partial`` arguments), the store's ``salt`` and the Python version; the
item digest covers the item's content. A changed parameter, item or salt therefore misses the
cache rather than returning a stale result. The salt is for what the digests cannot see: the
content of files that items name by path, or code that the function calls (pass a
:func:`fingerprint` of the stage's inputs, and the package version).

Results that are plain JSON data (dict with str keys, list, str, int, float, bool, None) are
stored as JSON; any other result is pickled. The pickles make this a **private, same-version
cache**: it is read back only by the same code that wrote it, it is never a pipeline output,
never a DVC ``out`` and never shared between machines or versions. Failures are not stored, so a
resumed run tries its failed items again. Every file is written under a temporary name and then
renamed (``os.replace``), so an interrupted write leaves no half file under a real name; a file
that cannot be read back counts as missing.
"""

from __future__ import annotations

import dataclasses
import enum
import functools
import hashlib
import json
import marshal
import os
import pickle
import shutil
import sys
import threading
import types
from collections.abc import Callable, Iterable
from pathlib import Path, PurePath
from typing import Any

_FORMAT = 1


def digest(obj: Any) -> str:
    """A hex digest of ``obj``'s content, equal across processes and runs for equal content.

    Dict entries and set elements are taken in a canonical order, numpy arrays by dtype, shape
    and bytes, dataclasses by field, functions by module, name and bytecode. Other objects fall
    back to their pickle, which is stable for the same object in practice; an unstable pickle
    can only cause a cache miss, never a wrong hit.
    """
    h = hashlib.sha256()
    _feed(h, obj)
    return h.hexdigest()[:32]


def _feed(h: Any, obj: Any) -> None:
    t = type(obj)
    h.update(t.__qualname__.encode() + b"\0")
    if obj is None or t in (bool, int, float, complex, str):
        h.update(repr(obj).encode() + b"\0")
    elif t in (bytes, bytearray):
        h.update(len(obj).to_bytes(8, "little") + bytes(obj))
    elif t in (list, tuple):
        h.update(len(obj).to_bytes(8, "little"))
        for x in obj:
            _feed(h, x)
    elif t is dict:
        h.update(len(obj).to_bytes(8, "little"))
        for kd, k in sorted((digest(k), k) for k in obj):
            h.update(kd.encode())
            _feed(h, obj[k])
    elif t in (set, frozenset):
        h.update("".join(sorted(digest(x) for x in obj)).encode())
    elif isinstance(obj, PurePath):
        h.update(str(obj).encode() + b"\0")
    elif isinstance(obj, enum.Enum):
        _feed(h, (t.__module__, obj.name))
    elif isinstance(obj, functools.partial):
        _feed(h, (obj.func, obj.args, obj.keywords))
    elif isinstance(obj, types.MethodType):
        _feed(h, (obj.__func__, obj.__self__))
    elif isinstance(obj, types.FunctionType):
        _feed(h, (obj.__module__, obj.__qualname__))
        h.update(marshal.dumps(obj.__code__))
        _feed(h, obj.__defaults__)
    elif isinstance(obj, type | types.BuiltinFunctionType):
        _feed(h, (obj.__module__, obj.__qualname__))
    elif dataclasses.is_dataclass(obj):
        _feed(h, (t.__module__, [(f.name, getattr(obj, f.name)) for f in dataclasses.fields(obj)]))
    elif _is_numpy(obj):
        import numpy as np

        a = np.ascontiguousarray(obj)
        if a.dtype.hasobject:
            _feed(h, a.tolist())
        else:
            _feed(h, (a.dtype.str, a.shape))
            h.update(a.tobytes())
    else:
        h.update(pickle.dumps(obj, protocol=5))


def _is_numpy(obj: Any) -> bool:
    np = sys.modules.get("numpy")
    return np is not None and isinstance(obj, np.ndarray | np.generic)


def fingerprint(paths: Iterable[Path | str]) -> str:
    """A digest of files' names, sizes and modification times (folders: every file below).

    Cheap (no file is read); use it as a store's ``salt`` for items that name input files.
    """
    entries = []
    for p in map(Path, paths):
        files = sorted(f for f in p.rglob("*") if f.is_file()) if p.is_dir() else [p]
        for f in files:
            st = f.stat() if f.exists() else None
            entries.append((str(f), st and st.st_size, st and st.st_mtime_ns))
    return digest(entries)


class CheckpointStore:
    """A folder of finished items' results (see the module docstring for what is guaranteed).

    ``root`` is created on first write; ``salt`` is mixed into every function digest.
    """

    def __init__(self, root: Path | str, salt: str = "") -> None:
        self.root = Path(root)
        self.salt = salt

    def __repr__(self) -> str:
        return f"CheckpointStore({str(self.root)!r}, salt={self.salt!r})"

    def bind(self, fn: Callable) -> BoundCheckpoint:
        """The part of the store that holds ``fn``'s results."""
        ns = digest((_FORMAT, sys.version_info[:2], self.salt, fn))
        return BoundCheckpoint(self.root / ns, _describe(fn))

    def clear(self) -> None:
        """Remove every stored result (call it once a stage has written its outputs)."""
        shutil.rmtree(self.root, ignore_errors=True)


class BoundCheckpoint:
    """The results of one function, by item digest."""

    def __init__(self, folder: Path, description: str) -> None:
        self.folder = folder
        self.description = description

    def load(self, item_digest: str) -> tuple[bool, Any]:
        """``(True, value)`` for a stored item; ``(False, None)`` when missing or unreadable."""
        for suffix, read in ((".json", _read_json), (".pkl", _read_pickle)):
            path = self.folder / f"{item_digest}{suffix}"
            try:
                return True, read(path)
            except FileNotFoundError:
                continue
            except Exception:  # a torn or foreign file: forget it and recompute the item
                path.unlink(missing_ok=True)
        return False, None

    def save(self, item_digest: str, value: Any) -> None:
        """Store ``value`` atomically (temporary name, then ``os.replace``)."""
        if not self.folder.is_dir():
            self.folder.mkdir(parents=True, exist_ok=True)
            _write_atomic(self.folder / "function.txt", self.description.encode() + b"\n")
        if _is_plain(value):
            data, suffix = json.dumps(value).encode(), ".json"
        else:
            data, suffix = pickle.dumps(value, protocol=5), ".pkl"
        _write_atomic(self.folder / f"{item_digest}{suffix}", data)


def _describe(fn: Callable) -> str:
    inner = fn.func if isinstance(fn, functools.partial) else fn
    name = f"{getattr(inner, '__module__', '?')}.{getattr(inner, '__qualname__', repr(inner))}"
    return f"{name} (private same-version cache of per-item results; safe to delete)"


def _write_atomic(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    try:
        tmp.write_bytes(data)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _read_json(path: Path) -> Any:
    return json.loads(path.read_bytes())


def _read_pickle(path: Path) -> Any:
    return pickle.loads(path.read_bytes())


def _is_plain(value: Any) -> bool:
    """True when JSON gives ``value`` back with the same types (no tuples, no int dict keys)."""
    t = type(value)
    if value is None or t in (bool, int, float, str):
        return True
    if t is list:
        return all(_is_plain(x) for x in value)
    if t is dict:
        return all(type(k) is str and _is_plain(v) for k, v in value.items())
    return False
