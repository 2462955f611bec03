"""Frames warped onto the facade plane into one mosaic, unique windows drawn (the paper's Fig. 8).

Pure over arrays: frames (RGB, one at a time), their poses and the unique windows in; an RGB
image out.
Each mosaic pixel is the weighted mean of the frames that see it, a frame's weight falling
towards its border (less perspective stretch, soft seams).
"""
from __future__ import annotations

from typing import Iterable

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography


def mosaic_transform(extent: np.ndarray, px_per_m: float) -> tuple[np.ndarray, tuple[int, int]]:
    """3x3 A with ``[X, Y, 1]^T ~ A [col, row, 1]^T`` for a mosaic of ``extent`` (x0, y0, x1, y1)
    metres, Y up (row 0 at the top), and its (width, height) in pixels."""
    x0, y0, x1, y1 = (float(v) for v in extent)
    w = max(1, int(np.ceil((x1 - x0) * px_per_m)))
    h = max(1, int(np.ceil((y1 - y0) * px_per_m)))
    a = np.array([[1.0 / px_per_m, 0.0, x0], [0.0, -1.0 / px_per_m, y1], [0.0, 0.0, 1.0]])
    return a, (w, h)


def to_mosaic_px(points_m: np.ndarray, extent: np.ndarray, px_per_m: float) -> np.ndarray:
    p = np.asarray(points_m, dtype=np.float64).reshape(-1, 2)
    return np.column_stack([(p[:, 0] - extent[0]) * px_per_m, (extent[3] - p[:, 1]) * px_per_m])


def build_panorama(
    frames: Iterable[np.ndarray | None],
    intrinsics: CameraIntrinsics,
    centres: np.ndarray,
    attitude: np.ndarray,
    extent: np.ndarray,
    px_per_m: float = 40.0,
    shifts: np.ndarray | None = None,
) -> np.ndarray:
    """RGB mosaic of ``frames`` (None entries are skipped) on the facade plane over ``extent``.

    ``frames`` is consumed one frame at a time (a generator that reads them keeps one in
    memory); each frame is added only over the mosaic pixels it reaches, so memory is the mosaic
    (its size capped by the caller) and one frame warped onto it, for any number of frames."""
    a, (w, h) = mosaic_transform(extent, px_per_m)
    acc = np.zeros((h, w, 3), np.float32)
    wsum = np.zeros((h, w), np.float32)
    iw, ih = intrinsics.width, intrinsics.height
    wy = 1.0 - np.abs(np.linspace(-1, 1, ih, dtype=np.float32))
    wx = 1.0 - np.abs(np.linspace(-1, 1, iw, dtype=np.float32))
    weight = np.outer(wy, wx) + 1e-3
    it = iter(frames)
    for k in range(len(centres)):
        img = next(it, None)  # one frame alive at a time (enumerate's tuple would hold the last one)
        if img is None:
            continue
        c = centres[k]
        pose = CameraPose(float(c[0]), float(c[1]), float(c[2]), *(float(v) for v in attitude[k]))
        hom = facade_to_image_homography(intrinsics, pose)
        if shifts is not None:  # the registration moved this frame's windows by (dx, dy)
            hom = hom @ np.array([[1.0, 0.0, -shifts[k, 0]], [0.0, 1.0, -shifts[k, 1]], [0.0, 0.0, 1.0]])
        m = hom @ a  # mosaic pixel -> image pixel
        if img.shape[:2] != (ih, iw):
            img = cv2.resize(img, (iw, ih), interpolation=cv2.INTER_AREA)
        # warped over the whole mosaic (a sub-rectangle's matrix rounds differently: other pixels)
        warped = cv2.warpPerspective(img, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0)
        wk = cv2.warpPerspective(weight, m, (w, h), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP, borderValue=0)
        del img
        rows, cols = np.flatnonzero(wk.any(axis=1)), np.flatnonzero(wk.any(axis=0))
        if not len(rows):  # off the mosaic
            continue
        # added where its weight is not 0 only: the same sums, no mosaic-sized float temporaries
        ys, xs = slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1)
        acc[ys, xs] += warped[ys, xs].astype(np.float32) * wk[ys, xs, None]
        wsum[ys, xs] += wk[ys, xs]
    np.divide(acc, np.maximum(wsum, 1e-6)[..., None], out=acc)  # in place: the mosaic is the big array
    acc[wsum <= 1e-6] = 0
    return np.clip(acc, 0, 255, out=acc).astype(np.uint8)


def draw_windows(
    mosaic: np.ndarray,
    windows_m: np.ndarray,
    storey_of: np.ndarray,
    extent: np.ndarray,
    px_per_m: float,
    text: str,
) -> np.ndarray:
    """Unique windows (x_left, y_bottom, x_right, y_top) as boxes coloured by storey, ``text`` on top."""
    img = mosaic.copy()
    palette = [(230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180), (70, 240, 240), (240, 50, 230)]
    th = max(1, int(round(px_per_m / 20)))
    for i, b in enumerate(np.asarray(windows_m).reshape(-1, 4)):
        p = to_mosaic_px(np.array([[b[0], b[3]], [b[2], b[1]]]), extent, px_per_m)
        col = palette[int(storey_of[i]) % len(palette)] if len(storey_of) else palette[0]
        cv2.rectangle(img, tuple(int(round(v)) for v in p[0]), tuple(int(round(v)) for v in p[1]), col, th)
    scale = max(0.6, img.shape[1] / 700)
    (tw, tht), _ = cv2.getTextSize(text, cv2.FONT_HERSHEY_SIMPLEX, scale, 2)
    cv2.rectangle(img, (0, 0), (tw + 16, tht + 20), (0, 0, 0), -1)
    cv2.putText(img, text, (8, tht + 10), cv2.FONT_HERSHEY_SIMPLEX, scale, (255, 255, 255), 2, cv2.LINE_AA)
    return img
