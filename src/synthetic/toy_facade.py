"""Toy facade images with uniform storeys, for the post-processing tests and benchmark (one
flat image in pixels, no camera or metres: the UAV flights are :mod:`windowcount.synthetic.facade`).

Textured wall, a darker cornice band between storeys, and per storey ``per_storey`` windows
(light frame, dark glass with a vertical gradient, a cross of muntins, a sill below). Each
window can be rotated on its own, which the tests use to check that rotated templates matter.
Pixel noise is added last, so no two windows are identical.
"""
from __future__ import annotations

import cv2
import numpy as np

_SHIFT = 4  # fixed-point bits for sub-pixel polygon drawing


def _rect_quad(cx: float, cy: float, w: float, h: float, angle_deg: float) -> np.ndarray:
    """(4, 2) quad of a w x h rectangle centred at (cx, cy), rotated like cv2 (CCW on screen)."""
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    local = np.array([[-w / 2, -h / 2], [w / 2, -h / 2], [w / 2, h / 2], [-w / 2, h / 2]])
    # Same convention as cv2.getRotationMatrix2D: x' = c*x + s*y, y' = -s*x + c*y.
    rot = np.stack([c * local[:, 0] + s * local[:, 1], -s * local[:, 0] + c * local[:, 1]], axis=1)
    return (rot + [cx, cy]).astype(np.float32)


def _fill(img: np.ndarray, quad: np.ndarray, color: tuple[int, int, int]) -> None:
    cv2.fillConvexPoly(img, np.round(quad * (1 << _SHIFT)).astype(np.int32), color, cv2.LINE_AA, _SHIFT)


def _draw_window(img: np.ndarray, cx: float, cy: float, w: float, h: float, angle: float) -> np.ndarray:
    outer = _rect_quad(cx, cy, w, h, angle)
    _fill(img, outer, (232, 228, 220))  # frame
    # Sill: a slab a bit wider than the window, just below it (outside the window's box).
    a = np.radians(angle)
    down = np.array([np.sin(a), np.cos(a)])  # the window's own "down" direction
    sill_c = np.array([cx, cy]) + down * (h / 2 + 4)
    _fill(img, _rect_quad(sill_c[0], sill_c[1], w * 1.15, 6, angle), (200, 195, 185))
    fw = max(2.0, 0.09 * w)  # frame width
    gw, gh = w - 2 * fw, h - 2 * fw
    # Glass: dark, lighter towards the top (sky reflection): a few bands.
    for k in range(4):
        band_h = gh / 4
        off = -gh / 2 + band_h * (k + 0.5)
        c = np.array([cx, cy]) + down * off
        v = 95 - 15 * k
        _fill(img, _rect_quad(c[0], c[1], gw, band_h + 0.6, angle), (v - 25, v - 10, v + 10))
    mw = max(2.0, 0.05 * w)  # muntins
    _fill(img, _rect_quad(cx, cy, mw, gh, angle), (225, 222, 215))
    c = np.array([cx, cy]) + down * (-0.15 * gh)
    _fill(img, _rect_quad(c[0], c[1], gw, mw, angle), (225, 222, 215))
    return outer


def synthetic_facade(
    width: int = 960,
    height: int = 720,
    storeys: int = 4,
    per_storey: int = 5,
    win_w: float = 70.0,
    win_h: float = 100.0,
    angles: float | np.ndarray = 0.0,
    sizes: float | np.ndarray = 1.0,
    present: np.ndarray | None = None,
    noise: float = 4.0,
    seed: int = 0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Returns (HxWx3 uint8 RGB image, (N, 4, 2) float32 window quads, (N,) storey index).

    Windows are listed storey by storey (top first), left to right. ``angles``: one rotation in
    degrees for all windows, or one per window (N,). ``sizes``: scale factor of the window size,
    one or per window. ``present``: (N,) bool, windows left out are plain wall (and not returned).
    """
    rng = np.random.default_rng(seed)
    n = storeys * per_storey
    ang = np.broadcast_to(np.asarray(angles, dtype=np.float64), (n,))
    size = np.broadcast_to(np.asarray(sizes, dtype=np.float64), (n,))
    drawn = np.ones(n, bool) if present is None else np.asarray(present, bool).reshape(n)
    tex = cv2.GaussianBlur(rng.normal(0, 1, (height, width)).astype(np.float32), (0, 0), 1.5)
    tex = tex / (tex.std() + 1e-6) * 10.0
    base = np.array([178, 150, 120], np.float32)  # warm plaster
    img = np.clip(base[None, None] + tex[..., None], 0, 255).astype(np.uint8)
    storey_h = height / storeys
    quads, storey_idx = [], []
    for s in range(storeys):
        y_band = int(round((s + 1) * storey_h)) - 6
        img[max(0, y_band) : y_band + 6] = (130, 110, 90)  # cornice between storeys
        cy = (s + 0.45) * storey_h
        for j in range(per_storey):
            k = s * per_storey + j
            if not drawn[k]:
                continue
            cx = (j + 0.5) * width / per_storey
            quads.append(_draw_window(img, cx, cy, win_w * size[k], win_h * size[k], float(ang[k])))
            storey_idx.append(s)
    if noise > 0:
        img = np.clip(img.astype(np.float32) + rng.normal(0, noise, img.shape), 0, 255).astype(np.uint8)
    return img, np.asarray(quads, np.float32).reshape(-1, 4, 2), np.asarray(storey_idx, np.int64)
