"""Rerun view of the learned models (stage ``train``): ``out/rerun/train.rrd``.

One tab per model: the data, the Gaussians (2-sigma ellipses, or ellipsoids in 3D), the velocity
field or DS streamlines from random starts, the CDS reproductions from the trial starts; the
couplings and the rest posture against their dominant coordinates; the CDS rollouts over time
beside the human demonstrations.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from artifacts import rerun_file
from learning.demos import rest_xy, stack
from models.cds import CDS
from models.rest_posture import RestPostureModel
from models.seds import SEDS
from recording.vocabulary import REST_JOINTS

_DATA, _GAUSS, _STREAM, _REPRO = ([150, 150, 150], [255, 140, 0], [80, 160, 255], [0, 210, 90])
_PALETTE = [[255, 99, 71], [65, 105, 225], [50, 205, 50], [238, 130, 238]]


def _ellipse(mu: np.ndarray, cov: np.ndarray, n_sd: float = 2.0, n: int = 48) -> np.ndarray:
    """Closed (n+1, 2) outline of the n_sd-sigma ellipse of a 2D Gaussian."""
    a = np.linspace(0.0, 2.0 * np.pi, n + 1)
    return mu + n_sd * np.c_[np.cos(a), np.sin(a)] @ np.linalg.cholesky(cov).T


def _ellipses(mu: np.ndarray, cov: np.ndarray) -> list[np.ndarray]:
    return [_ellipse(m, c) for m, c in zip(mu, cov, strict=True)]


def _ellipsoids(mu: np.ndarray, cov: np.ndarray, n_sd: float = 2.0) -> dict[str, np.ndarray]:
    """Centres, half sizes and xyzw quaternions of n_sd-sigma ellipsoids of (K, 3) Gaussians."""
    from scipy.spatial.transform import Rotation

    lam, V = np.linalg.eigh(cov)
    V = V * np.where(np.linalg.det(V) < 0, -1.0, 1.0)[:, None, None]
    return {
        "centers": mu,
        "half_sizes": n_sd * np.sqrt(np.maximum(lam, 0.0)),
        "quaternions": Rotation.from_matrix(V).as_quat(),
    }


def _streamline_dt(ds: SEDS, horizon_s: float = 6.0, n_steps: int = 600) -> float:
    """Euler step (s) of the streamlines: ``horizon / n_steps``, at most :meth:`SEDS.stable_dt`."""
    return min(horizon_s / n_steps, ds.stable_dt())


def _top2(X: np.ndarray) -> list[int]:
    return sorted(np.argsort(np.var(X, axis=0))[-2:].tolist())


def train_blueprint() -> Any:
    """Tabs: one view per learned model, and the CDS reproductions over time."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Tabs(
            rrb.Spatial2DView(name="eye DS xi_e (px)", origin="/eye"),
            rrb.Spatial3DView(name="arm DS xi_a (m)", origin="/arm"),
            rrb.Spatial2DView(name="hand DS xi_h (rad, 2 main DoF)", origin="/hand"),
            rrb.Spatial2DView(name="eye-arm coupling (normalised)", origin="/coupling_ea"),
            rrb.Spatial2DView(name="arm-hand coupling (normalised)", origin="/coupling_ah"),
            rrb.Spatial2DView(name="rest posture q | x (m, rad)", origin="/rest_posture"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="CDS ||xi_e|| (px)", origin="/cds/eye"),
                rrb.TimeSeriesView(name="CDS ||xi_a|| (m)", origin="/cds/arm"),
                rrb.TimeSeriesView(name="CDS ||xi_h|| (rad)", origin="/cds/hand"),
                name="CDS reproductions",
            ),
        ),
        collapse_panels=True,
    )


def log_ds_2d(stream, root: str, ds: SEDS, X: np.ndarray, dims: list[int], repro: list) -> None:
    """A DS in the plane of ``dims``: data, Gaussians, field (2-D), streamlines, reproductions."""
    import rerun as rr

    d = ds.n_dims_
    radius = 0.5 if d == 2 else 0.004
    stream.log(f"{root}/data", rr.Points2D(X[:, dims], colors=[_DATA], radii=[radius]), static=True)
    cov = ds.covariances_[:, dims][:, :, dims]
    stream.log(
        f"{root}/gaussians",
        rr.LineStrips2D(_ellipses(ds.means_[:, dims], cov), colors=[_GAUSS]),
        static=True,
    )
    lo, hi = X.min(axis=0), X.max(axis=0)
    span = hi - lo
    if d == 2:  # velocity field on a grid over the data's box, arrows scaled to 1/20 of the box
        axes = (np.linspace(lo[i] - 0.2 * span[i], hi[i] + 0.2 * span[i], 15) for i in range(2))
        g = np.stack(np.meshgrid(*axes), -1).reshape(-1, 2)
        v = ds.predict(g)
        v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-12) * 0.05 * span.max()
        stream.log(
            f"{root}/field", rr.Arrows2D(vectors=v, origins=g, colors=[_STREAM]), static=True
        )
    starts = lo + np.random.default_rng(0).uniform(-0.2, 1.2, size=(12, d)) * span
    lines = ds.rollout(starts, _streamline_dt(ds), 600).transpose(1, 0, 2)[:, :, dims]
    stream.log(f"{root}/streamlines", rr.LineStrips2D(list(lines), colors=[_STREAM]), static=True)
    stream.log(
        f"{root}/reproductions",
        rr.LineStrips2D([r[:, dims] for r in repro], colors=[_REPRO]),
        static=True,
    )
    stream.log(
        f"{root}/attractor",
        rr.Points2D([ds.attractor_[dims]], colors=[[255, 0, 0]], radii=[2.0 if d == 2 else 0.01]),
        static=True,
    )


def log_arm_3d(stream, arm: SEDS, xa: np.ndarray, repro: list) -> None:
    """The arm DS in 3D: data, Gaussian ellipsoids, streamlines, reproductions, attractor."""
    import rerun as rr

    stream.log("/arm/data", rr.Points3D(xa, colors=[_DATA], radii=[0.002]), static=True)
    stream.log(
        "/arm/gaussians",
        rr.Ellipsoids3D(
            **_ellipsoids(arm.means_[:, :3], arm.covariances_[:, :3, :3]),
            colors=[_GAUSS],
            fill_mode="majorwireframe",
        ),
        static=True,
    )
    lo, hi = xa.min(axis=0), xa.max(axis=0)
    starts = lo + np.random.default_rng(0).uniform(-0.2, 1.2, size=(16, 3)) * (hi - lo)
    lines = arm.rollout(starts, _streamline_dt(arm), 600).transpose(1, 0, 2)
    stream.log("/arm/streamlines", rr.LineStrips3D(list(lines), colors=[_STREAM]), static=True)
    stream.log("/arm/reproductions", rr.LineStrips3D(repro, colors=[_REPRO]), static=True)
    stream.log(
        "/arm/attractor",
        rr.Points3D([arm.attractor_], colors=[[255, 0, 0]], radii=[0.008]),
        static=True,
    )


def log_coupling(stream, root: str, g: Any, master: np.ndarray, slave: np.ndarray) -> None:
    """A coupling as (Psi, main slave dimension), each axis divided by its data range."""
    import rerun as rr

    psi = np.linalg.norm(master, axis=1)
    j = int(np.argmax(np.var(slave, axis=0)))
    scale = np.array([np.ptp(psi) or 1.0, np.ptp(slave[:, j]) or 1.0])
    pts = np.c_[psi, slave[:, j]] / scale
    stream.log(f"{root}/data", rr.Points2D(pts, colors=[_DATA], radii=[0.004]), static=True)
    idx = [0, 1 + j]
    mu = g.means_[:, idx] / scale
    cov = g.covariances_[:, idx][:, :, idx] / np.outer(scale, scale)
    stream.log(
        f"{root}/gaussians", rr.LineStrips2D(_ellipses(mu, cov), colors=[_GAUSS]), static=True
    )
    grid = np.linspace(0.0, psi.max() * 1.1, 200)
    reg = g.predict(grid[:, None])[:, j]
    stream.log(
        f"{root}/regression",
        rr.LineStrips2D([np.c_[grid, reg] / scale], colors=[_STREAM]),
        static=True,
    )


def log_rest_posture(stream, rest: RestPostureModel, x: np.ndarray, q: np.ndarray) -> None:
    """Each rest joint against the dominant hand coordinate: data, E[q | x], Gaussians."""
    import rerun as rr

    i = int(np.argmax(np.var(x, axis=0)))
    q_hat = rest.predict(x)
    order = np.argsort(x[:, i])
    for jn, name in enumerate(REST_JOINTS):
        color = [_PALETTE[jn]]
        root = f"/rest_posture/{name}"
        stream.log(
            f"{root}/data", rr.Points2D(np.c_[x[:, i], q[:, jn]], colors=color, radii=[0.002]),
            static=True,
        )  # fmt: skip
        stream.log(
            f"{root}/E_q_given_x",
            rr.Points2D(np.c_[x[order, i], q_hat[order, jn]], colors=[[255] * 3], radii=[0.0015]),
            static=True,
        )
        idx = [i, 3 + jn]
        mu = rest.gmr_.means_[:, idx]
        cov = rest.gmr_.covariances_[:, idx][:, :, idx]
        stream.log(
            f"{root}/gaussians", rr.LineStrips2D(_ellipses(mu, cov), colors=color), static=True
        )


def log_reproductions(stream, demos: Sequence[Mapping], paths: Sequence, n: int = 6) -> None:
    """The norms of the CDS rollouts and of the human demos over time (first ``n`` trials)."""
    import rerun as rr

    for d, r in list(zip(demos, paths, strict=True))[:n]:
        for part, key in (("eye", "xi_e"), ("arm", "xi_a"), ("hand", "xi_h")):
            for kind, arr, t in (("cds", getattr(r, key), r.t), ("human", d[key], d["t"])):
                stream.send_columns(
                    f"/cds/{part}/{d['trial_id']}/{kind}",
                    indexes=[rr.TimeColumn("t", duration=t)],
                    columns=rr.Scalars.columns(scalars=np.linalg.norm(arr, axis=1)),
                )


def write_train_view(
    model: CDS,
    rest: RestPostureModel,
    demos: Sequence[Mapping],
    rest_demos: Sequence[Mapping],
    paths: Sequence,
    rest_frame: str,
    path: Path | str,
) -> Path:
    """Write ``path`` (.rrd): every learned model with its data, and the CDS rollouts over time."""
    import rerun as rr

    frame = "palm - target" if rest_frame == "target" else "palm"
    with rerun_file(path, "reach_grasp_train", "train", train_blueprint()) as stream:
        stream.log(
            "/",
            rr.TextDocument(
                "Learned models (stage train). Gaussians: 2-sigma outlines; blue: DS streamlines "
                "from random starts or the velocity field; green: CDS reproductions from the "
                "trial starts; grey: data. Couplings are drawn with each axis divided by its data "
                f"range. Rest posture: x = {frame} (m, table frame)."
            ),
            static=True,
        )
        xe, xa, xh = (stack(demos, k) for k in ("xi_e", "xi_a", "xi_h"))
        log_ds_2d(stream, "/eye", model.eye_field_, xe, [0, 1], [r.xi_e for r in paths])
        log_ds_2d(stream, "/hand", model.hand_, xh, _top2(xh), [r.xi_h for r in paths])
        log_arm_3d(stream, model.arm_, xa, [r.xi_a for r in paths])
        log_coupling(stream, "/coupling_ea", model.coupling_ea_, xe, xa)
        log_coupling(stream, "/coupling_ah", model.coupling_ah_, xa, xh)
        log_rest_posture(stream, rest, *rest_xy(rest_demos, rest_frame))
        log_reproductions(stream, demos, paths)
    return Path(path)
