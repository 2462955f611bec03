"""A facade of known windows and a simulated climb: per-frame boxes by exact projection."""
from __future__ import annotations

import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, project_points


def facade_windows(storeys: int = 4, per_storey: int = 3, storey_h: float = 3.2, width: float = 1.2,
                   height: float = 1.5, gap: float = 1.3, sill: float = 0.9, x0: float = -3.0) -> np.ndarray:
    """(N, 4) windows (x_left, y_bottom, x_right, y_top), metres."""
    out = []
    for s in range(storeys):
        for k in range(per_storey):
            xl = x0 + k * (width + gap)
            yb = s * storey_h + sill
            out.append([xl, yb, xl + width, yb + height])
    return np.asarray(out)


def project_boxes(windows: np.ndarray, intr: CameraIntrinsics, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """Image boxes (hull of the projected corners, cut at the image extent) of the windows that
    overlap the image; and which of them are whole in it."""
    xl, yb, xr, yt = windows.T
    corners = np.stack([np.stack([xl, yt], 1), np.stack([xr, yt], 1), np.stack([xr, yb], 1), np.stack([xl, yb], 1)], 1)
    pts = np.concatenate([corners.reshape(-1, 2), np.zeros((corners.size // 2, 1))], 1)
    uv, z = project_points(pts, intr, pose)
    uv = uv.reshape(-1, 4, 2)
    front = (z.reshape(-1, 4) > 0).all(1)
    lo, hi = uv.min(1), uv.max(1)
    ext_lo, ext_hi = np.array([-0.5, -0.5]), np.array([intr.width - 0.5, intr.height - 0.5])
    whole = front & (lo >= ext_lo).all(1) & (hi <= ext_hi).all(1)
    b = np.concatenate([np.maximum(lo, ext_lo), np.minimum(hi, ext_hi)], 1)
    visible = front & ((b[:, 2:] - b[:, :2]) > 2).all(1)
    return b[visible], whole[visible]


def simulate_flight(windows: np.ndarray, rng: np.random.Generator, intr: CameraIntrinsics = CameraIntrinsics(),
                    depth: float = 7.5, mount: float = -11.5, pitch_jitter: float = 3.0, h_noise: float = 0.05,
                    h_start: float = 1.0, h_end: float | None = None, step: float = 0.35):
    """True poses climbing along the facade, per-frame boxes, whole flags, and a noisy log
    (whole-degree camera pitch relative to the mount, heights +- h_noise)."""
    h_end = windows[:, 3].max() + 0.3 if h_end is None else h_end
    hs = np.arange(h_start, h_end, step)
    pitch = mount + rng.uniform(-pitch_jitter, pitch_jitter, len(hs))
    poses = [CameraPose(0.0, float(h), depth, float(p)) for h, p in zip(hs, pitch)]
    boxes, whole = zip(*(project_boxes(windows, intr, p) for p in poses))
    log_h = hs + rng.uniform(-h_noise, h_noise, len(hs))
    log_pitch = np.round(pitch - mount)
    return poses, list(boxes), list(whole), log_h, log_pitch


def seen_whole(windows: np.ndarray, intr: CameraIntrinsics, poses) -> np.ndarray:
    """(N,) windows whole in at least one frame (the count the stage must reproduce)."""
    out = np.zeros(len(windows), bool)
    for p in poses:
        xl, yb, xr, yt = windows.T
        c = np.stack([np.stack([xl, yt], 1), np.stack([xr, yt], 1), np.stack([xr, yb], 1), np.stack([xl, yb], 1)], 1)
        uv, z = project_points(np.concatenate([c.reshape(-1, 2), np.zeros((c.size // 2, 1))], 1), intr, p)
        uv = uv.reshape(-1, 4, 2)
        out |= (uv >= -0.5).all((1, 2)) & (uv[..., 0] <= intr.width - 0.5).all(1) & (uv[..., 1] <= intr.height - 0.5).all(1)
    return out


def seen_in_view(windows: np.ndarray, intr: CameraIntrinsics, poses, fraction: float = 0.5) -> np.ndarray:
    """(N,) windows of which at least ``fraction`` was inside the image in some frame (the
    synthetic generator's truth rule: half a window in view counts)."""
    out = np.zeros(len(windows), bool)
    xl, yb, xr, yt = windows.T
    c = np.stack([np.stack([xl, yt], 1), np.stack([xr, yt], 1), np.stack([xr, yb], 1), np.stack([xl, yb], 1)], 1)
    lo, hi = np.array([-0.5, -0.5]), np.array([intr.width - 0.5, intr.height - 0.5])
    for p in poses:
        uv, z = project_points(np.concatenate([c.reshape(-1, 2), np.zeros((c.size // 2, 1))], 1), intr, p)
        uv = uv.reshape(-1, 4, 2)
        b_lo, b_hi = uv.min(1), uv.max(1)
        inside = np.clip(np.minimum(b_hi, hi) - np.maximum(b_lo, lo), 0, None).prod(1)
        out |= (z.reshape(-1, 4) > 0).all(1) & (inside >= fraction * (b_hi - b_lo).prod(1))
    return out


def plane_boxes_in_frames(boxes: np.ndarray, intrinsics: CameraIntrinsics, centres: np.ndarray,
                          attitude: np.ndarray) -> np.ndarray:
    """(K, 4) facade boxes (or (F, K, 4)) -> (F, K, 4) image boxes ``x1, y1, x2, y2`` in every
    frame: the hull of each box's four projected corners (the tests' check of the fusion's views)."""
    from windowcount.mapping.plane import plane_quads_in_frames

    px = plane_quads_in_frames(boxes, intrinsics, centres, attitude)
    return np.concatenate([px.min(axis=2), px.max(axis=2)], axis=-1)
