r"""ECVD extraction from a rendered stereo pair: edges -> 3D -> stereo -> segments -> noise.

Pipeline (all vectorised over pixels, groups and descriptors):

1. Edges (:func:`sim.vision.edges.detect_edges`) in both eyes.
2. Back-projection in the reference eye (:func:`edge_depth`): an edge pixel straddles a
   contour, which belongs to the nearer surface, so each edge point takes the *foreground*
   body of its 3 x 3 neighbourhood and that body's depth there, fitted as an affine function
   of the image position in inverse depth (exact for planes) and evaluated at the sub-pixel
   edge position; it becomes ``X = c + R (z (u - c_u) / f, z (v - c_v) / f, z)`` (world, m).
   Pixels of bodies without a label (robot, ground, background) are dropped.
3. Stereo (:func:`stereo_match`): ``X`` projected into the other eye must land within
   ``stereo_tolerance_px`` of an edge there, on the same body, and be visible there (the other
   eye's foreground depth within ``stereo_depth_tolerance`` of ``X``'s), so edges that one eye
   does not see (occluded, out of view) drop out as in stereo matching. Occluding contours
   crossing the epipolar lines steeply enough are re-made by triangulating the two eyes' rays
   (there the depth buffer is ill-conditioned: the surface grazes the ray).
4. Segments (:func:`fit_segments`): points are grouped by image cell (``cell_px`` squares of
   the reference eye), edge orientation bin (``n_orientation_bins`` over 180 degrees) and label;
   a group of at least ``min_points`` points gives one descriptor at its centroid, its
   direction regressed on the image coordinate along the edge (pooled over
   ``direction_support`` neighbouring cells along the edge), kept if the group is thinner than
   ``max_thickness`` (m) across its principal axis.
5. Vision noise (:func:`add_vision_noise`, seeded ``numpy.random.Generator``): each descriptor
   survives with probability ``1 - dropout``; its position is perturbed in the reference camera
   frame laterally by ``z pixel_noise_px / f`` and along the optical axis by ``z^2
   disparity_noise_px / (f b)`` (the stereo triangulation error; ``f`` focal px, ``b`` baseline
   m); its direction is turned by a Gaussian angle of ``direction_noise`` (rad) about a random
   axis normal to it.

The target's descriptors may instead come from its object model (Kroemer et al., section 3.1:
the model's ECVDs are projected into the scene at the estimated pose, so occluded parts of the
object are there too): :func:`object_model_descriptors` samples the model (the geometric
oracle of :mod:`sim.vision.oracle`), moves it by a pose-estimation error and adds the same
descriptor noise; :func:`with_object_model` swaps it in for the observed target descriptors.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage

from models.ecvd import ECVDs
from sim.shapes import Body
from sim.vision.edges import EdgeConfig, EdgeMap, detect_edges
from sim.vision.oracle import body_edges
from sim.vision.render import StereoPair, View


@dataclass(frozen=True)
class ECVDConfig:
    """Extraction and noise figures (px, m, rad; see the module docstring)."""

    edges: EdgeConfig
    reference_eye: str
    max_depth: float
    foreground_tolerance: float
    stereo_tolerance_px: float
    stereo_depth_tolerance: float
    min_epipolar_sine: float
    triangulation_tolerance: float
    cell_px: int
    n_orientation_bins: int
    min_points: int
    direction_support: int
    max_thickness: float
    # -- vision noise --
    pixel_noise_px: float
    disparity_noise_px: float
    direction_noise: float
    dropout: float
    # -- object model of the target (section 3.1) --
    model_spacing: float
    pose_position_noise: float
    pose_yaw_noise: float

    def __post_init__(self) -> None:
        if self.reference_eye not in ("left", "right"):
            raise ValueError(f"reference_eye must be 'left' or 'right', not {self.reference_eye!r}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must lie in [0, 1), got {self.dropout}")
        if self.cell_px < 1 or self.min_points < 2 or self.n_orientation_bins < 1:
            raise ValueError("need cell_px >= 1, min_points >= 2 and n_orientation_bins >= 1")
        noise = (self.pixel_noise_px, self.disparity_noise_px, self.direction_noise)
        if min(noise) < 0.0 or self.pose_position_noise < 0.0 or self.pose_yaw_noise < 0.0:
            raise ValueError("noise figures must be >= 0")

    def noiseless(self) -> ECVDConfig:
        """The same extraction without noise or dropout (for comparisons with the oracle)."""
        return replace(
            self,
            pixel_noise_px=0.0,
            disparity_noise_px=0.0,
            direction_noise=0.0,
            dropout=0.0,
            pose_position_noise=0.0,
            pose_yaw_noise=0.0,
        )


_OFFSETS = np.array([(di, dj) for di in (-1, 0, 1) for dj in (-1, 0, 1)])


def body_to_label(bodies: NDArray, labels: Mapping[int, int]) -> NDArray[np.int64]:
    """ECVD labels of PyBullet unique ids (any shape); -1 for ids not in ``labels``."""
    bodies = np.asarray(bodies, dtype=np.int64)
    if not labels:
        return np.full(bodies.shape, -1, dtype=np.int64)
    ids = np.array(sorted(labels), dtype=np.int64)
    lut = np.array([labels[i] for i in ids], dtype=np.int64)
    pos = np.clip(np.searchsorted(ids, bodies), 0, len(ids) - 1)
    return np.where(ids[pos] == bodies, lut[pos], -1)


def foreground(view: View, labels: Mapping[int, int]) -> tuple[NDArray, NDArray]:
    """Per pixel, the nearest depth (m) in its 3 x 3 neighbourhood and the ECVD label of the
    body seen there (-1: no labelled body), both (H, W)."""
    h, w = view.shape
    depth = np.pad(view.depth, 1, mode="edge")
    seg = np.pad(view.segmentation, 1, mode="edge")
    stack = np.stack([depth[1 + di : 1 + di + h, 1 + dj : 1 + dj + w] for di, dj in _OFFSETS])
    segs = np.stack([seg[1 + di : 1 + di + h, 1 + dj : 1 + dj + w] for di, dj in _OFFSETS])
    k = np.argmin(stack, axis=0)[None]
    z = np.take_along_axis(stack, k, 0)[0]
    return z, body_to_label(np.take_along_axis(segs, k, 0)[0], labels)


@dataclass(frozen=True)
class EdgePoints:
    """3D edge points of the reference eye: ``points`` (N, 3) world m, ``labels`` (N,), image
    ``uv`` (N, 2) px, edge ``tangent`` (N, 2), ``rows, cols`` (N,) pixel indices and
    ``occluding`` (N,) whether the edge is an occluding contour."""

    points: NDArray[np.float64]
    labels: NDArray[np.int64]
    uv: NDArray[np.float64]
    tangent: NDArray[np.float64]
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    occluding: NDArray[np.bool_]

    def take(self, keep: NDArray[np.bool_]) -> EdgePoints:
        """The points where ``keep``."""
        return EdgePoints(*(a[keep] for a in (self.points, self.labels, self.uv, self.tangent,
                                               self.rows, self.cols, self.occluding)))  # fmt: skip

    def moved(self, points: NDArray) -> EdgePoints:
        """The same edge pixels at new 3D points."""
        return EdgePoints(points, self.labels, self.uv, self.tangent, self.rows, self.cols,
                          self.occluding)  # fmt: skip

    def __len__(self) -> int:
        return len(self.labels)


def edge_depth(
    view: View, edges: EdgeMap, labels: Mapping[int, int], tolerance: float
) -> tuple[NDArray[np.float64], NDArray[np.int64], NDArray[np.bool_]]:
    """Depth (m) of the foreground surface at each edge pixel's sub-pixel position, its label
    (-1: none) and whether the edge is an occluding contour (something lies more than
    ``tolerance`` behind the foreground in the neighbourhood).

    The foreground is the nearest labelled body in the 3 x 3 neighbourhood; its pixels there
    (within ``tolerance`` m of the nearest depth) fit the inverse depth as an affine function
    of the image position (exact for planes, ``1/z = a u + b v + c``), evaluated at the edge.
    Where fewer than three non-collinear pixels support the fit, the nearest depth is used.
    """
    depth = np.pad(view.depth, 1, mode="edge")
    seg = np.pad(view.segmentation, 1, mode="edge")
    i, j = edges.rows[:, None] + 1 + _OFFSETS[:, 0], edges.cols[:, None] + 1 + _OFFSETS[:, 1]
    z, body = depth[i, j], seg[i, j]  # (N, 9)
    k = np.argmin(z, axis=1)
    rows = np.arange(len(z))
    z_min, fg = z[rows, k], body[rows, k]
    support = (body == fg[:, None]) & (z <= z_min[:, None] + tolerance) & np.isfinite(z)
    # centred pixel positions of the neighbours relative to the edge point
    du = (j - 1) - edges.xy[:, :1]  # on the pixel grid: the same in image coordinates
    dv = (i - 1) - edges.xy[:, 1:]
    a = np.stack([du, dv, np.ones_like(du)], axis=2) * support[..., None]  # (N, 9, 3)
    inv_z = np.where(support, 1.0 / np.where(np.isfinite(z), z, 1.0), 0.0)
    ata = np.einsum("nki,nkj->nij", a, a)
    atb = np.einsum("nki,nk->ni", a, inv_z)
    det = np.linalg.det(ata)
    good = (support.sum(axis=1) >= 3) & (det > 1e-6)
    eye = np.eye(3)[None]
    rhs = np.where(good[:, None], atb, 0.0)[..., None]
    coef = np.linalg.solve(np.where(good[:, None, None], ata, eye), rhs)[..., 0]
    z_fit = np.where(good & (coef[:, 2] > 0.0), 1.0 / np.maximum(coef[:, 2], 1e-12), z_min)
    lab = body_to_label(fg, labels)
    occluding = np.any(~(z <= z_min[:, None] + tolerance), axis=1)
    return z_fit, lab, occluding


def back_project_edges(
    view: View,
    edges: EdgeMap,
    labels: Mapping[int, int],
    max_depth: float,
    tolerance: float,
) -> EdgePoints:
    """Edge pixels of ``view`` as 3D points on their foreground surface (step 2), labelled;
    ``tolerance`` (m) as in :func:`edge_depth`."""
    z, lab, occluding = edge_depth(view, edges, labels, tolerance)
    keep = np.isfinite(z) & (z <= max_depth) & (lab >= 0)
    uv = view.pixel_to_image(edges.xy[keep])
    pts = view.back_project(uv, z[keep])
    return EdgePoints(pts, lab[keep], uv, edges.tangent[keep],
                      edges.rows[keep], edges.cols[keep], occluding[keep])  # fmt: skip


def _rays(view: View, uv: NDArray) -> NDArray[np.float64]:
    """Unit viewing rays (N, 3, world) through pixels ``uv`` (N, 2)."""
    d = view.back_project(uv, np.ones(len(uv))) - view.position
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def edge_plane_normals(view: View, uv: NDArray, tangent: NDArray) -> NDArray[np.float64]:
    """Unit normals (N, 3, world) of the planes through the camera centre and the image edge
    lines (point ``uv``, direction ``tangent``, px)."""
    n = np.cross(_rays(view, uv), _rays(view, uv + tangent))
    return n / np.linalg.norm(n, axis=1, keepdims=True)


def triangulate(
    c1: NDArray, d1: NDArray, c2: NDArray, d2: NDArray
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Midpoints (N, 3) of the closest points of rays ``c1 + s d1`` and ``c2 + t d2`` (unit
    ``d``), and the distance (N,) between the rays (m)."""
    w = c1 - c2
    b = np.sum(d1 * d2, axis=1)
    dd, e = np.sum(d1 * w, axis=1), np.sum(d2 * w, axis=1)
    den = np.maximum(1.0 - b * b, 1e-12)
    s = (b * e - dd) / den
    t = (e - b * dd) / den
    p1, p2 = c1 + s[:, None] * d1, c2 + t[:, None] * d2
    return 0.5 * (p1 + p2), np.linalg.norm(p1 - p2, axis=1)


def stereo_match(
    points: EdgePoints,
    ref: View,
    other: View,
    other_edges: EdgeMap,
    labels: Mapping[int, int],
    config: ECVDConfig,
) -> tuple[EdgePoints, NDArray[np.bool_]]:
    """Stereo confirmation and triangulation (step 3).

    The depth-buffer point predicts where the other eye sees the edge; the nearest edge pixel
    there (within ``stereo_tolerance_px``, same body, visible: foreground depth within
    ``stereo_depth_tolerance``) is the match. On occluding contours, whose depth the buffer
    gives badly (the surface grazes the ray), where the matched edge crosses the epipolar line
    of the reference pixel at an angle whose sine is at least ``min_epipolar_sine``, the
    crossing is the sub-pixel correspondence and the point is re-made by triangulating the two
    rays; a triangulation more than ``triangulation_tolerance`` from the depth point is a false
    match and drops the point. Elsewhere (surface edges, and contours along the epipolar line,
    where stereo cannot localise them) the depth-buffer point is kept. Returns the points
    and which of them were confirmed.
    """
    cfg = config
    h, w = other.shape
    uv, z = other.project(points.points)
    pix = uv - np.asarray(other.sample_offset)
    inside = (z > 0.0) & np.all((pix >= -0.5) & (pix < np.array([w, h]) - 0.5), axis=1)
    j, i = other.image_to_pixel(uv).T
    dist, (ni, nj) = ndimage.distance_transform_edt(~other_edges.mask, return_indices=True)
    z_fg, lab_fg = foreground(other, labels)
    ok = (
        inside
        & (dist[i, j] <= cfg.stereo_tolerance_px)
        & (np.abs(z_fg[i, j] - z) <= cfg.stereo_depth_tolerance)
        & (lab_fg[i, j] == points.labels)
    )
    # the matched edge pixel's sub-pixel position and tangent
    index = np.full(other.shape, -1, dtype=np.int64)
    index[other_edges.rows, other_edges.cols] = np.arange(len(other_edges))
    k = index[ni[i, j], nj[i, j]]
    m_uv, m_t = other.pixel_to_image(other_edges.xy[k]), other_edges.tangent[k]
    # epipolar line of each reference pixel in the other image, through two depths on its ray
    c_ref = ref.position
    ray = _rays(ref, points.uv)
    depth = np.linalg.norm(points.points - c_ref, axis=1)
    p1, _ = other.project(c_ref + (0.9 * depth)[:, None] * ray)
    p2, _ = other.project(c_ref + (1.1 * depth)[:, None] * ray)
    eps = p2 - p1
    eps /= np.linalg.norm(eps, axis=1, keepdims=True)
    cross = eps[:, 0] * m_t[:, 1] - eps[:, 1] * m_t[:, 0]
    well = ok & points.occluding & (np.abs(cross) >= cfg.min_epipolar_sine)
    # crossing m_uv + t m_t on the epipolar line p1 + s eps: cross(eps, m_uv - p1 + t m_t) = 0
    r = m_uv - p1
    t = -(eps[:, 0] * r[:, 1] - eps[:, 1] * r[:, 0]) / np.where(well, cross, 1.0)
    well &= np.abs(t) <= cfg.stereo_tolerance_px + 1.0
    x = points.points.copy()
    if np.any(well):
        n_well = int(well.sum())
        corr = m_uv[well] + t[well, None] * m_t[well]
        tri, _ = triangulate(
            np.broadcast_to(c_ref, (n_well, 3)),
            ray[well],
            np.broadcast_to(other.position, (n_well, 3)),
            _rays(other, corr),
        )
        near = np.linalg.norm(tri - x[well], axis=1) <= cfg.triangulation_tolerance
        idx = np.flatnonzero(well)
        x[idx[near]] = tri[near]
        ok[idx[~near]] = False
    return points.moved(x), ok


def _group_sums(inv: NDArray, g: int, values: NDArray) -> NDArray[np.float64]:
    """Per-group sums (g, ...) of ``values`` (N, ...)."""
    flat = values.reshape(len(values), -1)
    out = np.stack([np.bincount(inv, flat[:, k], g) for k in range(flat.shape[1])], axis=1)
    return out.reshape(g, *values.shape[1:])


def _neighbour_groups(uniq: NDArray, t_bar: NDArray, n_bins: int, support: int) -> NDArray:
    """Indices (g, K) of each group's neighbours along its image edge direction: the cells
    ``k * round(t_bar)`` away for ``|k| <= support``, in the same and adjacent orientation bins
    (cyclic), same label; ``-1`` where there is none (the group itself included)."""
    ci, cj, b, lab = uniq.T
    lab_ids, lab_idx = np.unique(lab, return_inverse=True)
    pad = support + 1
    shape = (ci.max() + 2 * pad + 1, cj.max() + 2 * pad + 1, n_bins, len(lab_ids))
    lut = np.full(shape, -1, dtype=np.int64)
    lut[ci + pad, cj + pad, b, lab_idx] = np.arange(len(uniq))
    step = np.rint(t_bar[:, ::-1]).astype(np.int64)  # (row, column) step along the edge
    ks = np.arange(-support, support + 1)
    out = [
        lut[ci + pad + k * step[:, 0], cj + pad + k * step[:, 1], (b + db) % n_bins, lab_idx]
        for k in ks
        for db in (-1, 0, 1)
    ]
    return np.stack(out, axis=1)


def fit_segments(
    points: EdgePoints,
    view: View,
    cell_px: int,
    n_bins: int,
    min_points: int,
    max_thickness: float,
    direction_support: int = 1,
) -> ECVDs:
    """One descriptor per (cell, orientation bin, label) group of points (step 4).

    Position: the centroid of the group's 3D points. Direction: the 3D line through the points
    regressed on their image coordinate ``s`` along the mean image edge direction (``D =
    cov(X, s) / var(s)``, unbiased by depth noise, unlike the points' principal axis), kept in
    the plane through the camera centre and the image edge (where the image measures it
    best). The regression pools the group with its neighbours along the edge
    (``direction_support`` cells each way, adjacent orientation bins), which averages out the
    pixel staircase of slanted edges. Groups of fewer than ``min_points`` points or whose
    spread across their principal axis exceeds ``max_thickness`` (m) are dropped.
    """
    if len(points) == 0:
        return ECVDs(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, dtype=np.int64))
    angle = np.mod(np.arctan2(points.tangent[:, 1], points.tangent[:, 0]), np.pi)
    b = np.minimum((angle / np.pi * n_bins).astype(np.int64), n_bins - 1)
    key = np.stack([points.rows // cell_px, points.cols // cell_px, b, points.labels], axis=1)
    uniq, inv, count = np.unique(key, axis=0, return_inverse=True, return_counts=True)
    inv = inv.ravel()
    g = len(uniq)
    x = points.points
    mean = _group_sums(inv, g, x) / count[:, None]
    d = x - mean[inv]
    cov = _group_sums(inv, g, d[:, :, None] * d[:, None, :]) / count[:, None, None]
    evals, evecs = np.linalg.eigh(cov)
    thickness = np.sqrt(np.maximum(evals[:, 1], 0.0))
    # raw moments per group (centred on the image / the points' mean: no cancellation), pooled
    uv = points.uv - points.uv.mean(axis=0)
    xc = x - x.mean(axis=0)
    doubled = np.stack([np.cos(2 * angle), np.sin(2 * angle)], axis=1)
    stats = np.concatenate(
        [
            count[:, None].astype(float),
            _group_sums(inv, g, doubled),
            _group_sums(inv, g, uv),
            _group_sums(inv, g, (uv[:, :, None] * uv[:, None, :]).reshape(-1, 4)),
            _group_sums(inv, g, xc),
            _group_sums(inv, g, (xc[:, :, None] * uv[:, None, :]).reshape(-1, 6)),
        ],
        axis=1,
    )
    own = 0.5 * np.arctan2(stats[:, 2], stats[:, 1])
    nb = _neighbour_groups(
        uniq, np.stack([np.cos(own), np.sin(own)], axis=1), n_bins, direction_support
    )
    padded = np.vstack([stats, np.zeros((1, stats.shape[1]))])
    pooled = padded[nb].sum(axis=1)  # index -1 picks the zero row
    n_p, dbl, s_uv = pooled[:, 0], pooled[:, 1:3], pooled[:, 3:5]
    s_uvuv, s_x, s_xuv = pooled[:, 5:9].reshape(-1, 2, 2), pooled[:, 9:12], pooled[:, 12:18]
    theta = 0.5 * np.arctan2(dbl[:, 1], dbl[:, 0])
    t_bar = np.stack([np.cos(theta), np.sin(theta)], axis=1)
    sum_s = np.sum(s_uv * t_bar, axis=1)
    var_s = np.einsum("gi,gij,gj->g", t_bar, s_uvuv, t_bar) - sum_s**2 / n_p
    cov_xs = np.einsum("gij,gj->gi", s_xuv.reshape(-1, 3, 2), t_bar) - s_x * (sum_s / n_p)[:, None]
    slope = cov_xs / np.maximum(var_s, 1e-12)[:, None]
    uv_mean = s_uv / n_p[:, None] + points.uv.mean(axis=0)
    n = edge_plane_normals(view, uv_mean, t_bar)
    slope -= n * np.sum(slope * n, axis=1, keepdims=True)
    norm = np.linalg.norm(slope, axis=1, keepdims=True)
    direction = np.where(norm > 1e-9, slope / np.maximum(norm, 1e-12), evecs[:, :, 2])
    keep = (count >= min_points) & (thickness <= max_thickness)
    return ECVDs(mean[keep], direction[keep], uniq[keep, 3])


def random_unit_normals(directions: NDArray, rng: np.random.Generator) -> NDArray[np.float64]:
    """A uniformly random unit vector normal to each direction (N, 3)."""
    a = rng.normal(size=directions.shape)
    a -= directions * np.sum(a * directions, axis=1, keepdims=True)
    n = np.linalg.norm(a, axis=1, keepdims=True)
    return a / np.where(n > 1e-12, n, 1.0)


def add_vision_noise(
    descriptors: ECVDs,
    view: View,
    baseline: float,
    config: ECVDConfig,
    rng: np.random.Generator,
) -> ECVDs:
    """Dropout, stereo position noise and direction noise of step 5 (reference ``view``)."""
    cfg = config
    keep = rng.random(len(descriptors)) >= cfg.dropout
    v, e, lab = descriptors.positions[keep], descriptors.directions[keep], descriptors.labels[keep]
    local = view.to_camera(v)
    z = local[:, 2:3]
    f = view.focal_px
    sigma = np.concatenate(
        [
            np.repeat(z * cfg.pixel_noise_px / f, 2, axis=1),
            z**2 * cfg.disparity_noise_px / (f * baseline),
        ],
        axis=1,
    )
    local = local + sigma * rng.normal(size=local.shape)
    v = local @ view.rotation.T + view.position
    angle = cfg.direction_noise * rng.normal(size=(len(e), 1))
    e = np.cos(angle) * e + np.sin(angle) * random_unit_normals(e, rng)
    return ECVDs(v, e, lab)


def extract_ecvds(
    pair: StereoPair,
    labels: Mapping[int, int],
    config: ECVDConfig,
    rng: np.random.Generator | None = None,
) -> ECVDs:
    """ECVDs (world frame) of a stereo pair; ``labels`` maps PyBullet unique ids (the
    segmentation's values) to ECVD labels, bodies not in it are ignored. ``rng`` is required
    unless the config is noiseless."""
    cfg = config
    ref, other = pair.eye(cfg.reference_eye), pair.other(cfg.reference_eye)
    e_ref, e_other = detect_edges(ref.rgb, cfg.edges), detect_edges(other.rgb, cfg.edges)
    pts = back_project_edges(ref, e_ref, labels, cfg.max_depth, cfg.foreground_tolerance)
    pts, ok = stereo_match(pts, ref, other, e_other, labels, cfg)
    segs = fit_segments(
        pts.take(ok),
        ref,
        cfg.cell_px,
        cfg.n_orientation_bins,
        cfg.min_points,
        cfg.max_thickness,
        cfg.direction_support,
    )
    return _noisy(segs, ref, pair.baseline, cfg, rng)


def _noisy(
    d: ECVDs, view: View, baseline: float, cfg: ECVDConfig, rng: np.random.Generator | None
) -> ECVDs:
    noisy = cfg.dropout > 0 or cfg.pixel_noise_px > 0 or cfg.disparity_noise_px > 0
    noisy = noisy or cfg.direction_noise > 0
    if not noisy:
        return d
    if rng is None:
        raise ValueError("vision noise needs a seeded numpy Generator (rng), or a noiseless config")
    return add_vision_noise(d, view, baseline, cfg, rng)


def rigid_yaw(d: ECVDs, centre: ArrayLike, yaw: float, shift: ArrayLike) -> ECVDs:
    """Descriptors turned by ``yaw`` (rad) about the vertical through ``centre`` and moved by
    ``shift`` (3,) m: a pose-estimation error."""
    c, s = np.cos(yaw), np.sin(yaw)
    r = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    o = np.asarray(centre, dtype=float)
    return ECVDs(
        (d.positions - o) @ r.T + o + np.asarray(shift, float), d.directions @ r.T, d.labels
    )


def object_model_descriptors(
    body: Body,
    view: View,
    baseline: float,
    config: ECVDConfig,
    rng: np.random.Generator | None = None,
) -> ECVDs:
    """The body's ECVD model (its oracle edges every ``model_spacing`` m, silhouettes as seen
    from ``view``) at a pose estimate off by ``pose_position_noise`` (m, per axis) and
    ``pose_yaw_noise`` (rad), with the descriptor noise and dropout of step 5."""
    cfg = config
    model = body_edges(body, cfg.model_spacing, viewpoint=view.position)
    if cfg.pose_position_noise > 0.0 or cfg.pose_yaw_noise > 0.0:
        if rng is None:
            raise ValueError("pose noise needs a seeded numpy Generator (rng)")
        shift = rng.normal(0.0, cfg.pose_position_noise, 3)
        model = rigid_yaw(model, body.position, rng.normal(0.0, cfg.pose_yaw_noise), shift)
    return _noisy(model, view, baseline, cfg, rng)


def with_object_model(scene: ECVDs, model: ECVDs, label: int) -> ECVDs:
    """``scene`` with its descriptors of ``label`` replaced by ``model`` (labelled ``label``)."""
    relabelled = ECVDs(model.positions, model.directions, np.full(len(model), label))
    return ECVDs.concatenate([scene.select(label, keep=False), relabelled])
