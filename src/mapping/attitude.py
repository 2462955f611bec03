"""Camera attitude to the facade from one frame (``pitch_source=image``; beyond the paper).

Vertical facade edges (pipes, window jambs, building corners) meet at the vertical vanishing
point, which depends on the camera's pitch and roll only; horizontal facade lines (sills,
ledges) meet at the horizontal one, which adds the yaw. Both are fitted by a robust
(truncated, length-weighted) angular residual over a grid, then a finer grid: the segments are
plain (N, 4) arrays ``x1, y1, x2, y2``; only ``line_segments`` touches pixels.
"""
from __future__ import annotations

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, rotation_camera_to_world


def line_segments(image: np.ndarray, min_length_px: float = 40.0, max_side: int = 960) -> np.ndarray:
    """(N, 4) line segments of an RGB/gray frame (LSD), in the frame's pixels."""
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY) if image.ndim == 3 else image
    scale = min(1.0, max_side / max(gray.shape))
    if scale < 1.0:
        gray = cv2.resize(gray, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
    lines = cv2.createLineSegmentDetector().detect(gray)[0]
    if lines is None:
        return np.zeros((0, 4))
    seg = lines.reshape(-1, 4).astype(np.float64) / scale
    length = np.hypot(seg[:, 2] - seg[:, 0], seg[:, 3] - seg[:, 1])
    return seg[length >= min_length_px]


def _residuals(seg: np.ndarray, vps: np.ndarray) -> np.ndarray:
    """sin of the angle between each segment and the line from its midpoint to each VP.
    seg (N, 4), vps (C, 3) homogeneous pixels -> (C, N)."""
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    d = seg[:, 2:] - seg[:, :2]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    t = vps[:, None, :2] - mid[None] * vps[:, None, 2:3]  # direction midpoint -> VP (C, N, 2)
    t = t / np.maximum(np.linalg.norm(t, axis=-1, keepdims=True), 1e-12)
    return np.abs(d[None, :, 0] * t[..., 1] - d[None, :, 1] * t[..., 0])


def _vp(intr: CameraIntrinsics, pitch: np.ndarray, roll: np.ndarray, yaw: np.ndarray, axis: int) -> np.ndarray:
    rot = rotation_camera_to_world(pitch, roll, yaw)  # (C, 3, 3) camera->world
    d = rot[..., axis, :]  # world axis in camera coordinates = row of R
    return d @ intr.K.T


def _best(cost: np.ndarray) -> int:
    return int(np.argmin(cost))


def estimate_attitude(
    segments: np.ndarray,
    intrinsics: CameraIntrinsics,
    pitch_range: tuple[float, float] = (-45.0, 30.0),
    roll_range: tuple[float, float] = (-8.0, 8.0),
    yaw_range: tuple[float, float] = (-30.0, 30.0),
    inlier_deg: float = 1.5,
    min_segments: int = 6,
) -> tuple[float, float, float]:
    """(pitch, roll, yaw) degrees of a camera from its line segments; NaN for what the segments
    cannot support (too few near-vertical / near-horizontal ones)."""
    seg = np.asarray(segments, dtype=np.float64).reshape(-1, 4)
    d = seg[:, 2:] - seg[:, :2]
    length = np.hypot(d[:, 0], d[:, 1])
    ang = np.degrees(np.arctan2(np.abs(d[:, 1]), np.abs(d[:, 0])))  # 0 horizontal, 90 vertical
    vert, horiz = ang > 65.0, ang < 25.0
    thr = np.sin(np.deg2rad(inlier_deg))
    nan3 = (np.nan, np.nan, np.nan)
    if vert.sum() < min_segments:
        return nan3

    def cost(res: np.ndarray, w: np.ndarray) -> np.ndarray:
        return (np.minimum(res, thr) ** 2 * w).sum(-1)

    sv, wv = seg[vert], length[vert]
    best_p, best_r = 0.0, 0.0
    grids = [(np.arange(*pitch_range, 0.5), np.arange(roll_range[0], roll_range[1] + 1e-9, 0.5))]
    for level in range(3):
        if level:
            step_p, step_r = 0.5 / 4**level, 0.5 / 4**level
            grids = [(best_p + np.arange(-4, 5) * step_p, best_r + np.arange(-4, 5) * step_r)]
        pg, rg = np.meshgrid(*grids[0], indexing="ij")
        c = cost(_residuals(sv, _vp(intrinsics, pg.ravel(), rg.ravel(), np.zeros(pg.size), 1)), wv)
        k = _best(c)
        best_p, best_r = float(pg.ravel()[k]), float(rg.ravel()[k])
    inliers = (_residuals(sv, _vp(intrinsics, np.array([best_p]), np.array([best_r]), np.zeros(1), 1))[0] < thr).sum()
    if inliers < min_segments:
        return nan3
    yaw = np.nan
    if horiz.sum() >= min_segments:
        sh, wh = seg[horiz], length[horiz]
        yg = np.arange(yaw_range[0], yaw_range[1] + 1e-9, 0.5)
        for level in range(3):
            if level:
                yg = yaw + np.arange(-4, 5) * 0.5 / 4**level
            c = cost(_residuals(sh, _vp(intrinsics, np.full(yg.size, best_p), np.full(yg.size, best_r), yg, 0)), wh)
            yaw = float(yg[_best(c)])
        res = _residuals(sh, _vp(intrinsics, np.array([best_p]), np.array([best_r]), np.array([yaw]), 0))[0]
        if (res < thr).sum() < min_segments:
            yaw = np.nan
    return best_p, best_r, yaw
