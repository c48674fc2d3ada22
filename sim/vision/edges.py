r"""Canny-like edge detection on colour images (scipy.ndimage, vectorised).

1. Gaussian smoothing (``sigma`` px) of each colour channel in [0, 1], Sobel derivatives
   normalised to intensity per pixel; per pixel the channel with the largest gradient gives
   ``(g_u, g_v)`` (the colour Canny of Di Zenzo's simplest form).
2. Non-maximum suppression along the gradient: a pixel is kept where its magnitude is not
   below the magnitudes bilinearly interpolated one pixel forward and back along the gradient.
3. Hysteresis: 8-connected chains of kept pixels above ``low`` that contain a pixel above
   ``high``.
4. Sub-pixel position along the gradient from the parabola through the three magnitudes,
   ``delta = (m_- - m_+) / (2 (m_- - 2 m_0 + m_+))`` px.

Positions are on the pixel grid: ``(x, y) = (j, i)`` at pixel (row ``i``, column ``j``), ``x``
to the right and ``y`` down; gradients are ``(d/dx, d/dy)``. Where on the image plane a grid
point lies depends on the renderer (:meth:`sim.vision.render.View.pixel_to_image`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy import ndimage


@dataclass(frozen=True)
class EdgeConfig:
    """Smoothing ``sigma`` (px) and hysteresis thresholds ``low < high`` on the gradient
    magnitude (intensity per px, channels in [0, 1])."""

    sigma: float
    low: float
    high: float

    def __post_init__(self) -> None:
        if self.sigma <= 0.0 or not 0.0 < self.low <= self.high:
            raise ValueError(f"need sigma > 0 and 0 < low <= high, got {self}")


@dataclass(frozen=True)
class EdgeMap:
    """Edges of one image.

    ``mask`` (H, W) edge pixels; ``magnitude`` (H, W) gradient magnitude; for the ``N`` edge
    pixels in row-major order: ``rows, cols`` (N,) their pixel indices, ``xy`` (N, 2) sub-pixel
    positions on the pixel grid (px), ``normal`` (N, 2) unit gradient directions and
    ``tangent`` (N, 2) unit edge directions (normal turned by +90 degrees), all with ``x``
    right and ``y`` down.
    """

    mask: NDArray[np.bool_]
    magnitude: NDArray[np.float64]
    rows: NDArray[np.int64]
    cols: NDArray[np.int64]
    xy: NDArray[np.float64]
    normal: NDArray[np.float64]
    tangent: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.rows)


def colour_gradients(rgb: NDArray, sigma: float) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """``(g_x, g_y)`` (H, W) of the channel with the largest gradient at each pixel."""
    img = np.asarray(rgb, dtype=float) / 255.0
    smooth = ndimage.gaussian_filter(img, sigma=(sigma, sigma, 0.0))
    diff, tri = np.array([-0.5, 0.0, 0.5]), np.array([0.25, 0.5, 0.25])  # Sobel / 8
    gu = ndimage.correlate1d(ndimage.correlate1d(smooth, diff, axis=1), tri, axis=0)
    gv = ndimage.correlate1d(ndimage.correlate1d(smooth, diff, axis=0), tri, axis=1)
    best = np.argmax(gu * gu + gv * gv, axis=2)[..., None]
    return np.take_along_axis(gu, best, 2)[..., 0], np.take_along_axis(gv, best, 2)[..., 0]


def non_max_suppression(
    magnitude: NDArray, gu: NDArray, gv: NDArray, candidates: NDArray[np.bool_]
) -> tuple[NDArray[np.bool_], NDArray[np.float64]]:
    """Local maxima along the gradient among ``candidates`` (H, W), and the sub-pixel offset
    (H, W) of the maximum along the unit gradient (px, 0 off the maxima)."""
    i, j = np.nonzero(candidates)
    m0 = magnitude[i, j]
    nu, nv = gu[i, j] / m0, gv[i, j] / m0
    fwd = ndimage.map_coordinates(magnitude, [i + nv, j + nu], order=1, mode="nearest")
    back = ndimage.map_coordinates(magnitude, [i - nv, j - nu], order=1, mode="nearest")
    keep = (m0 >= fwd) & (m0 > back)
    curv = back - 2.0 * m0 + fwd
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(curv < 0.0, 0.5 * (back - fwd) / curv, 0.0)
    maxima = np.zeros_like(candidates)
    maxima[i[keep], j[keep]] = True
    offset = np.zeros(magnitude.shape)
    offset[i[keep], j[keep]] = np.clip(delta[keep], -0.5, 0.5)
    return maxima, offset


def hysteresis(
    maxima: NDArray[np.bool_], magnitude: NDArray, low: float, high: float
) -> NDArray[np.bool_]:
    """Pixels of 8-connected chains of ``maxima`` above ``low`` holding one above ``high``."""
    weak = maxima & (magnitude >= low)
    labels, n = ndimage.label(weak, structure=np.ones((3, 3), dtype=bool))
    strong = np.zeros(n + 1, dtype=bool)
    strong[labels[weak & (magnitude >= high)]] = True
    strong[0] = False
    return strong[labels]


def detect_edges(rgb: NDArray, config: EdgeConfig) -> EdgeMap:
    """Edge map (module docstring) of an (H, W, 3) image."""
    cfg = config
    gu, gv = colour_gradients(rgb, cfg.sigma)
    mag = np.hypot(gu, gv)
    maxima, offset = non_max_suppression(mag, gu, gv, mag >= cfg.low)
    mask = hysteresis(maxima, mag, cfg.low, cfg.high)
    i, j = np.nonzero(mask)
    m = mag[i, j]
    normal = np.stack([gu[i, j] / m, gv[i, j] / m], axis=1)
    xy = np.stack([j, i], axis=1) + offset[i, j, None] * normal
    tangent = np.stack([-normal[:, 1], normal[:, 0]], axis=1)
    return EdgeMap(mask, mag, i, j, xy, normal, tangent)
