"""Canny-like edges: sub-pixel location, orientation, thresholds and hysteresis."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from _params import vision_config

from sim.vision.edges import detect_edges, hysteresis

EDGES = vision_config().ecvd.edges


def half_plane(angle: float, offset: float, shape=(60, 80), dark=40, bright=200) -> np.ndarray:
    """An anti-aliased straight step edge: bright where ``n . (x, y) > offset`` (pixel grid),
    ``n = (cos angle, sin angle)``; 8 x 8 supersampling per pixel."""
    h, w = shape
    k = 8
    sub = (np.arange(k) + 0.5) / k - 0.5
    y, x = np.mgrid[0:h, 0:w].astype(float)
    xs = x[..., None, None] + sub[None, None, None, :]
    ys = y[..., None, None] + sub[None, None, :, None]
    inside = (np.cos(angle) * xs + np.sin(angle) * ys > offset).mean(axis=(2, 3))
    grey = dark + (bright - dark) * inside
    return np.repeat(grey[..., None], 3, axis=2).round().astype(np.uint8)


def test_vertical_step_is_found_at_its_sub_pixel_position():
    img = half_plane(0.0, 40.3)
    e = detect_edges(img, EDGES)
    inner = (e.rows > 5) & (e.rows < 55)
    assert inner.sum() >= 45  # one edge pixel per row
    np.testing.assert_allclose(e.xy[inner, 0], 40.3, atol=0.15)
    np.testing.assert_allclose(np.abs(e.normal[inner, 0]), 1.0, atol=1e-3)
    np.testing.assert_allclose(np.abs(e.tangent[inner, 1]), 1.0, atol=1e-3)


@pytest.mark.parametrize("angle_deg", [10.0, 30.0, 55.0, 80.0, 125.0])
def test_slanted_step_orientation_and_position(angle_deg):
    a = np.deg2rad(angle_deg)
    img = half_plane(a, 0.0 + np.cos(a) * 40.0 + np.sin(a) * 30.0)
    e = detect_edges(img, EDGES)
    n = np.array([np.cos(a), np.sin(a)])
    centre = (e.xy - [40.0, 30.0]) @ n  # signed distance from the true line
    away = np.all((e.xy > 5) & (e.xy < [75, 55]), axis=1)
    assert away.sum() > 20
    assert np.median(np.abs(centre[away])) < 0.15
    cos = np.abs(e.normal[away] @ n)
    assert np.rad2deg(np.median(np.arccos(np.clip(cos, -1, 1)))) < 2.0


def test_flat_and_faint_images_have_no_edges():
    assert len(detect_edges(np.full((40, 50, 3), 128, np.uint8), EDGES)) == 0
    faint = half_plane(0.3, 25.0, shape=(40, 50), dark=120, bright=124)
    assert len(detect_edges(faint, EDGES)) == 0
    rng = np.random.default_rng(0)
    noise = (128 + rng.normal(0.0, 1.0, (40, 50, 3))).round().astype(np.uint8)
    assert len(detect_edges(noise, EDGES)) == 0


def test_colour_edge_between_equal_brightness_colours():
    img = np.zeros((40, 50, 3), np.uint8)
    img[:, :25] = (200, 40, 40)
    img[:, 25:] = (40, 40, 200)
    e = detect_edges(img, EDGES)
    assert len(e) >= 30
    np.testing.assert_allclose(e.xy[:, 0], 24.5, atol=0.3)


def test_hysteresis_keeps_weak_chains_touching_strong_ones():
    mag = np.zeros((5, 12))
    maxima = np.zeros((5, 12), bool)
    maxima[2, 1:5] = True  # weak chain with one strong pixel
    mag[2, 1:5] = [0.03, 0.03, 0.06, 0.03]
    maxima[2, 7:11] = True  # weak chain alone
    mag[2, 7:11] = 0.03
    kept = hysteresis(maxima, mag, low=0.02, high=0.05)
    assert kept[2, 1:5].all()
    assert not kept[2, 7:11].any()


def test_config_validation():
    with pytest.raises(ValueError):
        replace(EDGES, low=0.1, high=0.05)
    with pytest.raises(ValueError):
        replace(EDGES, sigma=0.0)
