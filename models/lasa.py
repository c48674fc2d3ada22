"""Loader for demonstrations in the LASA handwriting ``.mat`` format.

A file holds ``demos``: a struct array, or (as in the published data set) a cell array of structs,
each with ``pos`` (2 x N), ``vel`` (2 x N), ``acc`` (2 x N), ``t`` (1 x N) and ``dt`` (scalar, s).
A top-level ``dt`` is used when a demo has none; ``acc`` is differentiated from ``vel`` when absent.
Arrays are returned sample-major: ``pos`` (N, n_dims).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.io

__all__ = ["LasaDemo", "LasaFormatError", "load_lasa"]


class LasaFormatError(ValueError):
    """The file is not a readable LASA-format demonstration file."""


@dataclass(frozen=True)
class LasaDemo:
    """One demonstration: pos, vel, acc (N, n_dims) in the file's units; t (N,) and dt in s."""

    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    t: np.ndarray
    dt: float


def _field(struct, name: str):
    return getattr(struct, name, None) if not isinstance(struct, dict) else struct.get(name)


def _matrix(value, name: str, where: str, n_dims: int | None) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise LasaFormatError(f"{where}: field '{name}' is not numeric") from exc
    if arr.ndim != 2:
        raise LasaFormatError(f"{where}: field '{name}' must be n_dims x N, got shape {arr.shape}")
    if n_dims is not None and arr.shape[0] != n_dims:
        raise LasaFormatError(f"{where}: field '{name}' has {arr.shape[0]} rows, expected {n_dims}")
    if not np.all(np.isfinite(arr)):
        raise LasaFormatError(f"{where}: field '{name}' contains NaN or infinite values")
    return arr.T.copy()


def load_lasa(path: str | Path) -> list[LasaDemo]:
    """Read every demonstration of a LASA-format ``.mat`` file (see module docstring)."""
    path = Path(path)
    try:
        data = scipy.io.loadmat(str(path), squeeze_me=True, struct_as_record=False)
    except FileNotFoundError:
        raise
    except Exception as exc:  # scipy raises several types for corrupt files
        raise LasaFormatError(f"{path}: not a readable MATLAB .mat file ({exc})") from exc
    if "demos" not in data:
        keys = sorted(k for k in data if not k.startswith("__"))
        raise LasaFormatError(f"{path}: no variable 'demos' (found {keys})")
    file_dt = data.get("dt")
    raw = np.atleast_1d(data["demos"]).ravel()
    if raw.size == 0:
        raise LasaFormatError(f"{path}: 'demos' is empty")
    demos = []
    for i, item in enumerate(raw):
        where = f"{path}: demos[{i}]"
        if _field(item, "pos") is None:
            raise LasaFormatError(f"{where}: missing field 'pos'")
        pos = _matrix(_field(item, "pos"), "pos", where, None)
        n, d = pos.shape
        if n < 3:
            raise LasaFormatError(f"{where}: needs at least 3 samples, got {n}")
        dt_val = _field(item, "dt")
        dt_val = file_dt if dt_val is None else dt_val
        t_val = _field(item, "t")
        t = None if t_val is None else np.asarray(t_val, dtype=float).ravel()
        if t is not None and t.shape != (n,):
            raise LasaFormatError(f"{where}: field 't' has {t.size} samples, 'pos' has {n}")
        if dt_val is None:
            if t is None:
                raise LasaFormatError(f"{where}: neither 'dt' nor 't' is given")
            dt_val = float(np.mean(np.diff(t)))
        dt = float(np.asarray(dt_val, dtype=float).ravel()[0])
        if not np.isfinite(dt) or dt <= 0:
            raise LasaFormatError(f"{where}: dt must be positive, got {dt}")
        if t is None:
            t = np.arange(n) * dt
        if _field(item, "vel") is None:
            raise LasaFormatError(f"{where}: missing field 'vel'")
        vel = _matrix(_field(item, "vel"), "vel", where, d)
        acc_val = _field(item, "acc")
        acc = np.gradient(vel, dt, axis=0) if acc_val is None else _matrix(acc_val, "acc", where, d)
        for name, arr in (("vel", vel), ("acc", acc)):
            if arr.shape[0] != n:
                raise LasaFormatError(
                    f"{where}: '{name}' has {arr.shape[0]} samples, 'pos' has {n}"
                )
        demos.append(LasaDemo(pos=pos, vel=vel, acc=acc, t=t, dt=dt))
    return demos
