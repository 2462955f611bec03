"""Camera attitude to the facade from one frame (``pitch_source=image``; beyond the paper).

Vertical facade edges (pipes, window jambs, building corners) meet at the vertical vanishing
point, which depends on the camera's pitch and roll only; horizontal facade lines (sills,
ledges) meet at the horizontal one, which adds the yaw. Both are fitted by a robust
(truncated, length-weighted) angular residual over a grid, then a finer grid: the segments are
plain (N, 4) arrays ``x1, y1, x2, y2``; only ``line_segments`` touches pixels.
"""
from __future__ import annotations

from functools import lru_cache

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, rotation_camera_to_world


# LSD runs on frames downscaled to this long side: half the cost of 960 px (the default until issue
# 17) with the same counts on the three Bakul and 20 synthetic flights (README "Speed")
LINE_MAX_SIDE = 640


def line_segments(image: np.ndarray, min_length_px: float = 40.0, max_side: int = LINE_MAX_SIDE) -> np.ndarray:
    """(N, 4) line segments of an RGB/gray frame (LSD at most ``max_side`` px), in the frame's pixels;
    ``min_length_px`` is in the frame's pixels too."""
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
    return np.sqrt(_residuals_sq(seg, vps))


def _residuals_sq(seg: np.ndarray, vps: np.ndarray) -> np.ndarray:
    """Square of :func:`_residuals`, from (C, N) planes only (no (C, N, 2) temporaries, no root):
    the cross product of the unit segment direction with the midpoint->VP direction, over the
    latter's squared length."""
    mid = 0.5 * (seg[:, :2] + seg[:, 2:])
    d = seg[:, 2:] - seg[:, :2]
    d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9)
    vz = vps[:, 2:3]
    tx = vps[:, 0:1] - mid[None, :, 0] * vz  # midpoint -> VP (C, N), x and y
    ty = vps[:, 1:2] - mid[None, :, 1] * vz
    cross = d[None, :, 0] * ty - d[None, :, 1] * tx
    return cross * cross / np.maximum(tx * tx + ty * ty, 1e-24)


def _vp(intr: CameraIntrinsics, pitch: np.ndarray, roll: np.ndarray, yaw: np.ndarray, axis: int) -> np.ndarray:
    rot = rotation_camera_to_world(pitch, roll, yaw)  # (C, 3, 3) camera->world
    d = rot[..., axis, :]  # world axis in camera coordinates = row of R
    return d @ intr.K.T


@lru_cache(maxsize=8)
def _coarse_vertical_vps(k: tuple[float, ...], pitch_range: tuple[float, float], roll_range: tuple[float, float]
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The first grid's (pitch, roll) and vertical VPs: the same for every frame of a camera,
    computed once (``k``: the intrinsic matrix, flattened, as the cache key)."""
    pg, rg = np.meshgrid(np.arange(*pitch_range, 0.5), np.arange(roll_range[0], roll_range[1] + 1e-9, 0.5), indexing="ij")
    pg, rg = pg.ravel(), rg.ravel()
    vps = rotation_camera_to_world(pg, rg, np.zeros(pg.size))[..., 1, :] @ np.asarray(k, np.float64).reshape(3, 3).T
    for a in (pg, rg, vps):
        a.setflags(write=False)
    return pg, rg, vps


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

    thr2 = thr * thr

    def cost(res_sq: np.ndarray, w: np.ndarray) -> np.ndarray:  # truncated, length-weighted, on squared residuals
        return np.minimum(res_sq, thr2) @ w

    sv, wv = seg[vert], length[vert]
    best_p, best_r = 0.0, 0.0
    for level in range(3):
        if level:
            step_p, step_r = 0.5 / 4**level, 0.5 / 4**level
            pg, rg = np.meshgrid(best_p + np.arange(-4, 5) * step_p, best_r + np.arange(-4, 5) * step_r, indexing="ij")
            pg, rg = pg.ravel(), rg.ravel()
            vps = _vp(intrinsics, pg, rg, np.zeros(pg.size), 1)
        else:
            pg, rg, vps = _coarse_vertical_vps(tuple(intrinsics.K.ravel().tolist()), tuple(pitch_range), tuple(roll_range))
        k = _best(cost(_residuals_sq(sv, vps), wv))
        best_p, best_r = float(pg[k]), float(rg[k])
    inliers = (_residuals_sq(sv, _vp(intrinsics, np.array([best_p]), np.array([best_r]), np.zeros(1), 1))[0] < thr2).sum()
    if inliers < min_segments:
        return nan3
    yaw = np.nan
    if horiz.sum() >= min_segments:
        sh, wh = seg[horiz], length[horiz]
        yg = np.arange(yaw_range[0], yaw_range[1] + 1e-9, 0.5)
        for level in range(3):
            if level:
                yg = yaw + np.arange(-4, 5) * 0.5 / 4**level
            c = cost(_residuals_sq(sh, _vp(intrinsics, np.full(yg.size, best_p), np.full(yg.size, best_r), yg, 0)), wh)
            yaw = float(yg[_best(c)])
        res = _residuals_sq(sh, _vp(intrinsics, np.array([best_p]), np.array([best_r]), np.array([yaw]), 0))[0]
        if (res < thr2).sum() < min_segments:
            yaw = np.nan
    return best_p, best_r, yaw
