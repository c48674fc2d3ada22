"""Versioned, self-describing model files without pickle.

One ``.npz`` per model: an entry ``__header__`` holding a JSON document (format name, format
version, model class, hyper-parameters, fitted scalars, dimensions, the list of arrays, producer)
and one entry per named array. Files are written to a temporary name in the same directory and
renamed, so a reader never sees a partial file. Loading uses ``allow_pickle=False``.
"""

from __future__ import annotations

import json
import os
from collections.abc import Callable
from pathlib import Path

import numpy as np

from models.cds import CDS, CDSConfig
from models.dmp import DMP, GraspPrimitives
from models.dmp.dmp import Primitive
from models.gated import GatedDS
from models.gmr import GMR
from models.rest_posture import RestPostureModel
from models.seds import SEDS

__all__ = ["FORMAT", "FORMAT_VERSION", "ModelFileError", "load_model", "read_header", "save_model"]

FORMAT = "reach-grasp-model"
FORMAT_VERSION = 2
_SUPPORTED_VERSIONS = (1, 2)
"""Version 2 adds the SEDS Lyapunov matrix, the gated eye (:class:`~models.gated.GatedDS`) and
the CDS's fitted coupling and speed constants; version 1 files load with their old meaning."""
_HEADER_KEY = "__header__"


class ModelFileError(ValueError):
    """A model file is missing, malformed, of another format or of an unsupported version."""


# ------------------------------------------------------------------ per-class (de)serialisers
def _gmr_dump(m: GMR, prefix: str = "") -> tuple[dict, dict]:
    arrays = {
        f"{prefix}priors": m.priors_,
        f"{prefix}means": m.means_,
        f"{prefix}covariances": m.covariances_,
    }
    fitted = {"n_dims": int(m.n_dims_)}
    if hasattr(m, "i_in_"):
        fitted["i_in"] = [int(i) for i in m.i_in_]
        fitted["i_out"] = [int(i) for i in m.i_out_]
    hyper = {
        "n_components": m.n_components,
        "random_state": m.random_state,
        "reg_covar": m.reg_covar,
        "max_iter": m.max_iter,
    }
    return {"hyper_parameters": hyper, "fitted": fitted}, arrays


def _gmr_load(head: dict, arrays: dict, prefix: str = "") -> GMR:
    m = GMR(**head["hyper_parameters"])
    m._set_params(
        arrays[f"{prefix}priors"], arrays[f"{prefix}means"], arrays[f"{prefix}covariances"]
    )
    if "i_in" in head["fitted"]:
        m.precompute(head["fitted"]["i_in"], head["fitted"]["i_out"])
    return m


_SEDS_FITTED = (
    "n_iter_",
    "converged_",
    "objective_value_",
    "length_scale_",
    "time_scale_",
    "stability_margin_",
)
_SEDS_HYPER = (
    "n_components",
    "objective",
    "max_iter",
    "tol",
    "random_state",
    "stability_margin",
    "max_samples",
    "max_auto_components",
    "reg_covar",
    "direction_weight",
    "lyapunov",
    "auto_criterion",
    "n_init",
    "min_convergence_rate",
    "speed_profile",
    "speed_bins",
    "speed_range",
)


def _seds_dump(m: SEDS, prefix: str = "") -> tuple[dict, dict]:
    arrays = {
        f"{prefix}priors": m.priors_,
        f"{prefix}means": m.means_,
        f"{prefix}covariances": m.covariances_,
        f"{prefix}A": m.A_,
        f"{prefix}attractor": m.attractor_,
        f"{prefix}lyapunov_matrix": m.lyapunov_matrix_,
    }
    if m.speed_knots_ is not None:
        arrays[f"{prefix}speed_knots"] = m.speed_knots_
    hyper = {k: getattr(m, k) for k in _SEDS_HYPER if hasattr(m, k)}
    fitted = {"n_dims": int(m.n_dims_), "n_components": int(m.n_components_)}
    for k in _SEDS_FITTED:
        if hasattr(m, k):
            v = getattr(m, k)
            fitted[k] = bool(v) if isinstance(v, bool | np.bool_) else float(v)
    return {"hyper_parameters": hyper, "fitted": fitted}, arrays


def _tuples(params: dict) -> dict:
    """JSON lists back to the tuples of the constructor arguments and config fields."""
    return {k: tuple(v) if isinstance(v, list) else v for k, v in params.items()}


def _seds_load(head: dict, arrays: dict, prefix: str = "") -> SEDS:
    m = SEDS(**_tuples(head["hyper_parameters"]))
    m._set_params(
        arrays[f"{prefix}priors"],
        arrays[f"{prefix}means"],
        arrays[f"{prefix}covariances"],
        arrays[f"{prefix}A"],
        arrays[f"{prefix}attractor"],
        arrays.get(f"{prefix}lyapunov_matrix"),
        arrays.get(f"{prefix}speed_knots"),
    )
    for k in _SEDS_FITTED:
        if k in head["fitted"]:
            setattr(m, k, head["fitted"][k])
    if "n_iter_" in head["fitted"]:
        m.n_iter_ = int(m.n_iter_)
    return m


_GATED_FITTED = ("rate_", "threshold_", "width_")


def _gated_dump(m: GatedDS, prefix: str = "") -> tuple[dict, dict]:
    ds_head, arrays = _seds_dump(m.ds_, f"{prefix}ds.")
    arrays[f"{prefix}onset_times"] = m.onset_times_
    fitted = {k.rstrip("_"): float(getattr(m, k)) for k in _GATED_FITTED}
    fitted.update(n_dims=int(m.n_dims_), ds=ds_head)
    return {"hyper_parameters": m.get_params(), "fitted": fitted}, arrays


def _gated_load(head: dict, arrays: dict, prefix: str = "") -> GatedDS:
    hyper = dict(head["hyper_parameters"])
    m = GatedDS(
        **{k: v for k, v in hyper.items() if k != "seds_params"}, **_tuples(hyper["seds_params"])
    )
    m.ds_ = _seds_load(head["fitted"]["ds"], arrays, f"{prefix}ds.")
    for k in _GATED_FITTED:
        setattr(m, k, float(head["fitted"][k.rstrip("_")]))
    m.onset_times_ = arrays[f"{prefix}onset_times"]
    m.n_dims_ = m.ds_.n_dims_
    m.attractor_ = m.ds_.attractor_
    return m


def _rest_dump(m: RestPostureModel) -> tuple[dict, dict]:
    g_head, arrays = _gmr_dump(m.gmr_, "gmr.")
    hyper = {
        "n_components": m.n_components,
        "random_state": m.random_state,
        "reg_covar": m.reg_covar,
    }
    return {"hyper_parameters": hyper, "fitted": {"n_dims": 7, "gmr": g_head}}, arrays


def _rest_load(head: dict, arrays: dict) -> RestPostureModel:
    m = RestPostureModel(**head["hyper_parameters"])
    m.gmr_ = _gmr_load(head["fitted"]["gmr"], arrays, "gmr.")
    m._finalize()
    return m


_CDS_PARTS = {
    "eye_": (None, None),  # SEDS or GatedDS: see _EYE_CLASSES
    "arm_": (_seds_dump, _seds_load),
    "hand_": (_seds_dump, _seds_load),
    "coupling_ea_": (_gmr_dump, _gmr_load),
    "coupling_ah_": (_gmr_dump, _gmr_load),
}


_EYE_CLASSES = {"SEDS": (_seds_dump, _seds_load), "GatedDS": (_gated_dump, _gated_load)}
_CDS_FITTED = {"speed_a_": 1.0, "eye_deadzone_": 0.0}
"""Fitted CDS scalars and their values for version-1 files (which had none of them)."""


def _cds_dump(m: CDS) -> tuple[dict, dict]:
    fitted: dict = {
        "n_dims": {"xi_e": 2, "xi_a": 3, "xi_h": 9},
        "eye_tol": m.eye_tol_,
        "arm_tol": m.arm_tol_,
        "hand_tol": m.hand_tol_,
        "eye_class": type(m.eye_).__name__,
        **{k.rstrip("_"): float(getattr(m, k)) for k in _CDS_FITTED},
    }
    arrays: dict = {}
    for name, (dump, _) in _CDS_PARTS.items():
        if name == "eye_":
            dump = _EYE_CLASSES[type(m.eye_).__name__][0]
        part_head, part_arrays = dump(getattr(m, name), f"{name.rstrip('_')}.")
        fitted[name.rstrip("_")] = part_head
        arrays.update(part_arrays)
    hyper = {"config": m.get_config(), "random_state": m.random_state}
    return {"hyper_parameters": hyper, "fitted": fitted}, arrays


def _cds_load(head: dict, arrays: dict) -> CDS:
    hyper = head["hyper_parameters"]
    fitted = head["fitted"]
    config = _tuples(hyper["config"])
    if "eye_model" not in config:  # version 1: a first-order eye and Psi_e = ||xi_e||
        config.update(eye_model="seds", coupling_deadzone=0.0, coupling_phase_gain=0.0)
    m = CDS(CDSConfig(**config), random_state=hyper["random_state"])
    for name, (_, load) in _CDS_PARTS.items():
        key = name.rstrip("_")
        if name == "eye_":
            load = _EYE_CLASSES[fitted.get("eye_class", "SEDS")][1]
        setattr(m, name, load(fitted[key], arrays, f"{key}."))
    m.eye_tol_ = fitted["eye_tol"]
    m.arm_tol_ = fitted["arm_tol"]
    m.hand_tol_ = fitted["hand_tol"]
    for k, default in _CDS_FITTED.items():
        setattr(m, k, float(fitted.get(k.rstrip("_"), default)))
    m._finalize()
    return m


_DMP_HYPER = (
    "n_weights_per_dim",
    "alpha_z",
    "beta_z",
    "alpha_x",
    "overlap",
    "eta",
    "regression",
    "regularization",
    "min_amplitude",
)
_DMP_ARRAYS = ("weights_", "centres_", "widths_", "y0_", "g_", "amplitude_T_", "unscaled_dims_")


def _dmp_dump(m: DMP, prefix: str = "") -> tuple[dict, dict]:
    arrays = {f"{prefix}{k.rstrip('_')}": np.asarray(getattr(m, k)) for k in _DMP_ARRAYS}
    # model arrays hold numbers (load_model checks it): the boolean mask goes as uint8
    arrays[f"{prefix}unscaled_dims"] = arrays[f"{prefix}unscaled_dims"].astype(np.uint8)
    fitted = {
        "n_dims": int(m.n_dims_),
        "n_demos": int(getattr(m, "n_demos_", 1)),
        "alpha_x": float(m.alpha_x_),
        "beta_z": float(m.beta_z_),
        "tau": float(m.tau_),
    }
    return {"hyper_parameters": {k: getattr(m, k) for k in _DMP_HYPER}, "fitted": fitted}, arrays


def _dmp_load(head: dict, arrays: dict, prefix: str = "") -> DMP:
    m = DMP(**head["hyper_parameters"])
    for k in _DMP_ARRAYS:
        setattr(m, k, np.array(arrays[f"{prefix}{k.rstrip('_')}"]))
    m.unscaled_dims_ = m.unscaled_dims_.astype(bool)
    f = head["fitted"]
    m.n_dims_, m.n_demos_ = int(f["n_dims"]), int(f["n_demos"])
    m.alpha_x_, m.beta_z_, m.tau_ = float(f["alpha_x"]), float(f["beta_z"]), float(f["tau"])
    m.primitive_ = Primitive(
        m.weights_, m.centres_, m.widths_, float(m.alpha_z), m.beta_z_, m.alpha_x_, m.tau_
    )
    return m


_GRASP_HYPER = (
    "n_weights_per_dim",
    "alpha_z",
    "alpha_x",
    "eta",
    "task_frame",
    "n_fingers",
    "regression",
    "min_amplitude",
)


def _grasp_dump(m: GraspPrimitives) -> tuple[dict, dict]:
    t_head, arrays = _dmp_dump(m.transport_, "transport.")
    f_head, f_arrays = _dmp_dump(m.fingers_, "fingers.")
    arrays.update(f_arrays)
    fitted = {
        "tau": float(m.tau_),
        "alpha_x": float(m.alpha_x_),
        "n_demos": int(m.n_demos_),
        "transport": t_head,
        "fingers": f_head,
    }
    return {"hyper_parameters": {k: getattr(m, k) for k in _GRASP_HYPER}, "fitted": fitted}, arrays


def _grasp_load(head: dict, arrays: dict) -> GraspPrimitives:
    m = GraspPrimitives(**head["hyper_parameters"])
    f = head["fitted"]
    m.transport_ = _dmp_load(f["transport"], arrays, "transport.")
    m.fingers_ = _dmp_load(f["fingers"], arrays, "fingers.")
    m.tau_, m.alpha_x_, m.n_demos_ = float(f["tau"]), float(f["alpha_x"]), int(f["n_demos"])
    return m


_REGISTRY: dict[str, tuple[type, Callable, Callable]] = {
    "DMP": (DMP, _dmp_dump, _dmp_load),
    "GraspPrimitives": (GraspPrimitives, _grasp_dump, _grasp_load),
    "GMR": (GMR, _gmr_dump, _gmr_load),
    "SEDS": (SEDS, _seds_dump, _seds_load),
    "GatedDS": (GatedDS, _gated_dump, _gated_load),
    "RestPostureModel": (RestPostureModel, _rest_dump, _rest_load),
    "CDS": (CDS, _cds_dump, _cds_load),
}


# ------------------------------------------------------------------------------- public API
def save_model(path: str | Path, model, *, created_by: str = "models.model_io") -> Path:
    """Write a fitted GMR, SEDS, GatedDS, RestPostureModel, CDS, DMP or GraspPrimitives to
    ``path`` (.npz); returns the path."""
    name = type(model).__name__
    if name not in _REGISTRY or not isinstance(model, _REGISTRY[name][0]):
        raise TypeError(f"cannot save {name}; supported: {sorted(_REGISTRY)}")
    try:
        head, arrays = _REGISTRY[name][1](model)
    except AttributeError as exc:
        raise ValueError(f"{name} is not fitted; fit it before saving ({exc})") from exc
    header = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "class": name,
        "module": type(model).__module__,
        "created_by": created_by,
        **head,
        "arrays": {
            k: {"shape": list(np.shape(v)), "dtype": str(np.asarray(v).dtype)}
            for k, v in sorted(arrays.items())
        },
    }
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    payload = {_HEADER_KEY: np.array(json.dumps(header, sort_keys=True))}
    payload.update({k: np.asarray(v) for k, v in arrays.items()})
    try:
        with open(tmp, "wb") as fh:
            np.savez(fh, **payload)
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def _open(path: Path) -> tuple[dict, dict]:
    if not path.exists():
        raise FileNotFoundError(f"model file not found: {path}")
    try:
        with np.load(path, allow_pickle=False) as npz:
            data = {k: npz[k] for k in npz.files}
    except Exception as exc:
        raise ModelFileError(f"{path}: not a readable .npz model file ({exc})") from exc
    if _HEADER_KEY not in data:
        raise ModelFileError(f"{path}: no '{_HEADER_KEY}' entry; not a {FORMAT} file")
    try:
        header = json.loads(str(data.pop(_HEADER_KEY)))
    except json.JSONDecodeError as exc:
        raise ModelFileError(f"{path}: header is not valid JSON ({exc})") from exc
    if not isinstance(header, dict) or header.get("format") != FORMAT:
        raise ModelFileError(f"{path}: format is {header.get('format')!r}, expected {FORMAT!r}")
    if header.get("version") not in _SUPPORTED_VERSIONS:
        raise ModelFileError(
            f"{path}: format version {header.get('version')!r} is not supported (this code reads "
            f"versions {list(_SUPPORTED_VERSIONS)}); re-train or upgrade the package"
        )
    return header, data


def read_header(path: str | Path) -> dict:
    """The JSON header of a model file (validated format and version)."""
    return _open(Path(path))[0]


def _check_arrays(path: Path, header: dict, arrays: dict) -> None:
    """Every array as the header lists it (shape, dtype), finite numbers, nothing unlisted."""
    listed = header.get("arrays")
    if not isinstance(listed, dict):
        raise ModelFileError(f"{path}: header field 'arrays' must map each array to its shape")
    missing = sorted(set(listed) - set(arrays))
    if missing:
        raise ModelFileError(f"{path}: arrays listed in the header are missing: {missing}")
    unlisted = sorted(set(arrays) - set(listed))
    if unlisted:
        raise ModelFileError(f"{path}: arrays not listed in the header: {unlisted}")
    for name, spec in sorted(listed.items()):
        arr = arrays[name]
        if not isinstance(spec, dict) or not {"shape", "dtype"} <= set(spec):
            raise ModelFileError(f"{path}: header field 'arrays.{name}' needs shape and dtype")
        if list(arr.shape) != list(spec["shape"]):
            raise ModelFileError(
                f"{path}: array {name!r} has shape {tuple(arr.shape)}, the header says "
                f"{tuple(spec['shape'])}"
            )
        if str(arr.dtype) != spec["dtype"]:
            raise ModelFileError(
                f"{path}: array {name!r} has dtype {arr.dtype}, the header says {spec['dtype']}"
            )
        if arr.dtype.kind not in "biuf":
            raise ModelFileError(
                f"{path}: array {name!r} has dtype {arr.dtype}; model arrays hold numbers or flags"
            )
        if arr.dtype.kind == "f" and not np.isfinite(arr).all():
            raise ModelFileError(f"{path}: array {name!r} holds NaN or infinite values")


def _check_mixtures(path: Path, arrays: dict) -> None:
    """The shapes of every mixture in the file agree: priors (K,), means (K, D), covariances
    (K, D, D), and for SEDS A (K, d, d) and attractor (d,) with D = 2 d."""
    for name in sorted(arrays):
        if not name.endswith("priors"):
            continue
        p = name[: -len("priors")]
        k = arrays[name].shape[0] if arrays[name].ndim == 1 else -1
        means = arrays.get(f"{p}means")
        d = means.shape[1] if means is not None and means.ndim == 2 else -1
        expected = {f"{p}priors": (k,), f"{p}means": (k, d), f"{p}covariances": (k, d, d)}
        if f"{p}A" in arrays:
            expected.update({f"{p}A": (k, d // 2, d // 2), f"{p}attractor": (d // 2,)})
        for key, shape in expected.items():
            got = arrays[key].shape if key in arrays else None
            if k < 1 or d < 1 or got != shape:
                raise ModelFileError(
                    f"{path}: array {key!r} has shape {got}, expected {shape} from "
                    f"{p}priors {arrays[name].shape} and {p}means "
                    f"{None if means is None else means.shape}"
                )


def load_model(path: str | Path):
    """Load a model written by :func:`save_model`; no pickle involved. A malformed file raises
    :class:`ModelFileError` naming the file and the field (header key or array)."""
    path = Path(path)
    header, arrays = _open(path)
    cls = header.get("class")
    if cls not in _REGISTRY:
        raise ModelFileError(f"{path}: unknown model class {cls!r}; known: {sorted(_REGISTRY)}")
    _check_arrays(path, header, arrays)
    _check_mixtures(path, arrays)
    try:
        return _REGISTRY[cls][2](header, arrays)
    except KeyError as exc:
        raise ModelFileError(f"{path}: {cls} file lacks header field {exc.args[0]!r}") from exc
    except (TypeError, ValueError, AttributeError, np.linalg.LinAlgError) as exc:
        raise ModelFileError(f"{path}: inconsistent {cls} file ({exc})") from exc
