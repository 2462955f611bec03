"""Frames warped onto the facade plane into one mosaic, unique windows drawn (the paper's Fig. 8).

Pure over arrays: frames (RGB, one at a time), their poses and the unique windows in; an RGB
image out.
Each mosaic pixel is the weighted mean of the frames that see it, a frame's weight falling
towards its border (less perspective stretch, soft seams). Frames through a distorting lens are
undistorted first, so that they meet the pinhole mapping the windows were placed with.

The windows are drawn by how sure the count is of them: confident ones solid in their storey's
colour, partial ones (never seen whole) dashed, low-support ones (seen in too few frames) thin
with a cross; a legend with the three styles and ``W = .. S = ..`` sits in the corner that hides
the fewest windows.
"""
from __future__ import annotations

from typing import Iterable

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography

# RGB storey colours (the mosaic is RGB), cycled above 8 storeys
STOREY_PALETTE = ((230, 25, 75), (60, 180, 75), (255, 225, 25), (0, 130, 200), (245, 130, 48), (145, 30, 180),
                  (70, 240, 240), (240, 50, 230))
LEGEND_BG = (20, 20, 20)
LEGEND_FG = (255, 255, 255)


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
    distortion: np.ndarray | None = None,
) -> np.ndarray:
    """RGB mosaic of ``frames`` (None entries are skipped) on the facade plane over ``extent``.
    ``distortion``: the lens's OpenCV coefficients (None: a pinhole lens); each frame is
    undistorted (one remap, its map computed once) before it is warped onto the plane.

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
    undistort = None
    if distortion is not None and np.any(distortion):
        k = intrinsics.K
        undistort = cv2.initUndistortRectifyMap(k, np.asarray(distortion, np.float64).reshape(-1), None, k, (iw, ih),
                                                cv2.CV_32FC1)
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
        if undistort is not None:
            img = cv2.remap(img, undistort[0], undistort[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)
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


def _flags(values: np.ndarray | None, n: int) -> np.ndarray:
    """(n,) bool from per-window flags; None (a count without them) or the wrong length: all False."""
    if values is None:
        return np.zeros(n, bool)
    v = np.asarray(values, dtype=bool).reshape(-1)
    return v if len(v) == n else np.zeros(n, bool)


def _dashes(rects: np.ndarray, dash: float) -> list[np.ndarray]:
    """Dash segments (2, 2) int32 along the edges of ``rects`` (R, 4) ``x1, y1, x2, y2`` pixels,
    ``dash`` on, ``dash`` off, every edge starting and ending on a dash (the corners show)."""
    out = []
    for x1, y1, x2, y2 in np.asarray(rects, np.float64).reshape(-1, 4):
        for a, b in (((x1, y1), (x2, y1)), ((x2, y1), (x2, y2)), ((x2, y2), (x1, y2)), ((x1, y2), (x1, y1))):
            a, b = np.asarray(a), np.asarray(b)
            length = float(np.hypot(*(b - a)))
            n = max(1, int(round((length / dash + 1) / 2)))  # n dashes, n - 1 gaps of equal size
            step = length / max(2 * n - 1, 1)
            t0 = np.arange(n) * 2 * step / max(length, 1e-9)
            t1 = np.minimum(t0 + step / max(length, 1e-9), 1.0)
            seg = a + np.stack([t0, t1], 1)[..., None] * (b - a)  # (n, 2 ends, 2)
            out.extend(np.round(seg).astype(np.int32))
    return out


def _draw_style(img: np.ndarray, rects: np.ndarray, colour, th: int, dashed: bool, cross: bool, dash: float) -> None:
    """Rectangles ``rects`` (R, 4) int pixels in one style: solid or dashed outline, a cross or not."""
    if not len(rects):
        return
    if dashed:
        cv2.polylines(img, _dashes(rects, dash), False, colour, th, cv2.LINE_AA)
    else:
        polys = [np.array([[a, b], [c, b], [c, d], [a, d]], np.int32) for a, b, c, d in rects]
        cv2.polylines(img, polys, True, colour, th, cv2.LINE_AA)
    if cross:
        for a, b, c, d in rects:
            size = max(5, int(0.5 * min(c - a, d - b)))
            cv2.drawMarker(img, (int((a + c) // 2), int((b + d) // 2)), colour, cv2.MARKER_TILTED_CROSS, size, th,
                           cv2.LINE_AA)


def _text_panel(text: str, fs: float, th: int) -> np.ndarray:
    """``text`` alone on a legend panel (RGB)."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    (tw, lh), base = cv2.getTextSize(text, font, fs * 1.3, th + 1)
    pad = max(4, int(8 * fs))
    panel = np.zeros((lh + base + 2 * pad, tw + 2 * pad, 3), np.uint8)
    panel[:] = LEGEND_BG
    cv2.putText(panel, text, (pad, pad + lh), font, fs * 1.3, LEGEND_FG, th + 1, cv2.LINE_AA)
    return panel


def _legend(text: str, counts: tuple[int, int, int], n_storeys: int, fs: float, th: int, style_th: tuple[int, int]):
    """The legend panel (RGB): ``W = .. S = ..``, one sample per window style with its count,
    the storey colours."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    (_, lh), base = cv2.getTextSize("Wg", font, fs, th)
    row = lh + base + max(4, int(6 * fs))
    sw = 3 * row  # a style sample's width
    pad = max(4, int(8 * fs))
    labels = [f"confident ({counts[0]})", f"partial ({counts[1]})", f"low support ({counts[2]})"]
    chips = [str(s + 1) for s in range(min(n_storeys, len(STOREY_PALETTE)))]
    chip_w = [cv2.getTextSize(c, font, fs, th)[0][0] + pad for c in chips]
    big_th = th + 1
    widths = [cv2.getTextSize(text, font, fs * 1.3, big_th)[0][0]] + \
             [sw + pad + cv2.getTextSize(t, font, fs, th)[0][0] for t in labels] + \
             [cv2.getTextSize("storey", font, fs, th)[0][0] + pad + sum(chip_w) + (pad * 2 if n_storeys > len(chips) else 0)]
    w = 2 * pad + max(widths)
    h = 2 * pad + int(1.3 * row) + row * (len(labels) + 1)
    panel = np.zeros((h, w, 3), np.uint8)
    panel[:] = LEGEND_BG
    y = pad + int(1.3 * lh)
    cv2.putText(panel, text, (pad, y), font, fs * 1.3, LEGEND_FG, big_th, cv2.LINE_AA)
    y += int(0.3 * row)
    sample = STOREY_PALETTE[3]
    for k, label in enumerate(labels):
        top, bottom = y + base + 2, y + row - 2
        rect = np.array([[pad + 1, top, pad + sw - 2, bottom]])
        _draw_style(panel, rect, sample, style_th[k == 2], dashed=k == 1, cross=k == 2, dash=max(3.0, row / 3))
        cv2.putText(panel, label, (pad + sw + pad, y + row - base - 2), font, fs, LEGEND_FG, th, cv2.LINE_AA)
        y += row
    x = pad + cv2.getTextSize("storey", font, fs, th)[0][0] + pad
    cv2.putText(panel, "storey", (pad, y + row - base - 2), font, fs, LEGEND_FG, th, cv2.LINE_AA)
    for c, cw, colour in zip(chips, chip_w, STOREY_PALETTE):
        cv2.putText(panel, c, (x, y + row - base - 2), font, fs, colour, th + 1, cv2.LINE_AA)
        x += cw
    if n_storeys > len(chips):
        cv2.putText(panel, "..", (x, y + row - base - 2), font, fs, LEGEND_FG, th, cv2.LINE_AA)
    return panel


def _legend_corner(shape: tuple[int, int], size: tuple[int, int], rects: np.ndarray) -> tuple[int, int, bool]:
    """Top-left (x, y) of the corner (top-left first) where a ``size`` (w, h) legend hides the
    least window area, and whether it hides none."""
    h, w = shape
    pw, ph = min(size[0], w), min(size[1], h)
    spots = np.array([[0, 0], [w - pw, 0], [0, h - ph], [w - pw, h - ph]])
    if not len(rects):
        return 0, 0, True
    r = np.asarray(rects, np.float64)
    ox = np.clip(np.minimum(r[None, :, 2], spots[:, None, 0] + pw) - np.maximum(r[None, :, 0], spots[:, None, 0]), 0, None)
    oy = np.clip(np.minimum(r[None, :, 3], spots[:, None, 1] + ph) - np.maximum(r[None, :, 1], spots[:, None, 1]), 0, None)
    hidden = (ox * oy).sum(axis=1)
    best = int(np.argmin(hidden))  # argmin keeps the first of equals: top-left
    return int(spots[best, 0]), int(spots[best, 1]), bool(hidden[best] <= 0)


def _write_ids(img: np.ndarray, rects: np.ndarray, ids: np.ndarray, fs: float, th: int) -> None:
    """Each window's id, centred in its rectangle, white on a dark outline (legible on any wall)."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    for (a, b, c, d), i in zip(rects, ids):
        label = str(int(i))
        size = min(fs, max(0.3, 0.5 * (d - b) / 22.0))  # no bigger than half the window's height
        (tw, tht), _ = cv2.getTextSize(label, font, size, th)
        org = (int((a + c - tw) // 2), int((b + d + tht) // 2))
        cv2.putText(img, label, org, font, size, (0, 0, 0), th + 2, cv2.LINE_AA)
        cv2.putText(img, label, org, font, size, (255, 255, 255), th, cv2.LINE_AA)


def draw_windows(
    mosaic: np.ndarray,
    windows_m: np.ndarray,
    storey_of: np.ndarray,
    extent: np.ndarray,
    px_per_m: float,
    text: str,
    *,
    partial: np.ndarray | None = None,
    low_support: np.ndarray | None = None,
    ids: np.ndarray | None = None,
) -> np.ndarray:
    """Unique windows (K, 4) ``x_left, y_bottom, x_right, y_top`` drawn on a copy of the RGB
    ``mosaic`` in their storey's colour (``storey_of`` (K,)): solid when confident, dashed when
    ``partial`` (K,) bool, thin with a cross when ``low_support`` (K,) bool (None: none are);
    each window's id written in it (``ids`` (K,), count.json's; None: none written); a legend
    (``text``, the three styles with their counts, the storey colours, numbered from 1 at the
    lowest) in a corner that hides no window, else in a band added below the mosaic (a legend
    never covers a counted window), its text sized to the mosaic."""
    img = np.ascontiguousarray(mosaic).copy()
    h, w = img.shape[:2]
    if h == 0 or w == 0:
        return img
    boxes = np.asarray(windows_m, dtype=np.float64).reshape(-1, 4)
    k = len(boxes)
    part, low = _flags(partial, k), _flags(low_support, k)
    storey = np.asarray(storey_of, dtype=np.int64).reshape(-1)
    storey = storey if len(storey) == k else np.zeros(k, np.int64)
    p = to_mosaic_px(np.c_[boxes[:, [0, 3]], boxes[:, [2, 1]]].reshape(-1, 2), extent, px_per_m).reshape(-1, 4)
    ok = np.isfinite(p).all(axis=1)  # a window without a place is counted, not drawn
    rects = np.round(np.where(ok[:, None], p, 0)).astype(np.int64)
    th = max(2, int(round(px_per_m / 20)))
    thin = max(1, th // 2)
    dash = max(4.0, 3.0 * th)
    for s in np.unique(storey % len(STOREY_PALETTE)) if len(rects) else []:
        colour = STOREY_PALETTE[int(s)]
        mine = ok & (storey % len(STOREY_PALETTE) == s)
        for pa in (False, True):
            for lo in (False, True):
                sel = mine & (part == pa) & (low == lo)
                _draw_style(img, rects[sel], colour, thin if lo else th, dashed=pa, cross=lo, dash=dash)
    fs = float(np.clip(min(h, w) / 700.0, 0.4, 1.6))  # ~10 px letters at the smallest: readable at 100 %
    t = 1 if fs < 0.8 else 2
    if ids is not None and len(np.asarray(ids).reshape(-1)) == k:
        _write_ids(img, rects[ok], np.asarray(ids).reshape(-1)[ok], fs, t)
    n_storeys = int(storey.max()) + 1 if k else 0
    panel = _legend(text, (int(k - (part | low).sum()), int(part.sum()), int(low.sum())), n_storeys, fs, t,
                    (max(2, t + 1), 1))
    if panel.shape[0] > 0.6 * h or panel.shape[1] > w:  # a mosaic too small for it: the counts alone
        panel = _text_panel(text, fs, t)
    x, y, clear = _legend_corner((h, w), (panel.shape[1], panel.shape[0]), rects[ok])
    if not clear and panel.shape[1] <= w:  # every corner hides a window: the legend goes below the mosaic
        img = np.concatenate([img, np.zeros((panel.shape[0], w, 3), np.uint8) + np.uint8(LEGEND_BG)], axis=0)
        x, y, h = 0, h, h + panel.shape[0]
    ph, pw = min(panel.shape[0], h - y), min(panel.shape[1], w - x)
    region = img[y: y + ph, x: x + pw].astype(np.float32)
    # a dark panel over the mosaic (a little of it shows through), the legend drawn on it
    drawn = (panel[:ph, :pw] != LEGEND_BG).any(axis=2, keepdims=True)
    under = 0.3 * region + 0.7 * np.float32(LEGEND_BG)
    img[y: y + ph, x: x + pw] = np.where(drawn, panel[:ph, :pw], under).astype(np.uint8)
    return img
