"""Per-frame image boxes -> boxes on the vertical facade plane (pure functions over arrays).

Facade boxes are ``(x_left, y_bottom, x_right, y_top)``: X along the facade, Y height above the
take-off ground (metres for ``pinhole``; ``paper`` leaves X in pixels). Frames are batched: a
flight's boxes are one (M, 4) array with an (M,) frame index into (F,) pose arrays.

Two mappings:

- ``pinhole`` (default): exact ray-plane intersection of each box corner, with the camera's full
  rotation (roll, pitch, yaw), principal point and mount pitch; the facade box takes the mean
  of the left/right corner X and of the top/bottom corner Y (the hull of a perspective
  trapezoid would inflate it).
- ``paper``: Algorithm 1 of Patel et al. as published: ``Y = (h/2 - y) D / f + y_c + H`` with the
  pitch correction ``y_c = -D tan(beta)`` in metres, ``beta`` the pitch relative to the first
  frame; ``X = x`` in pixels. Assumes the principal point at the image centre, negligible roll
  and yaw, a camera looking straight at the facade, and a vertical ascent (no lateral motion).
"""
from __future__ import annotations

import numpy as np

from windowcount.camera import CameraIntrinsics, rotation_camera_to_world
from windowcount.geometry import polygon_area, quad_intersection_pairs

PITCH_SOURCES = ("telemetry", "fixed", "image")
METHODS = ("pinhole", "paper")


def camera_attitude(
    logged_pitch: np.ndarray,
    logged_roll: np.ndarray,
    logged_yaw: np.ndarray,
    pitch_offset_deg: float,
    pitch_is_camera: bool,
    source: str = "fixed",
    image_estimate: np.ndarray | None = None,
) -> np.ndarray:
    """Camera (pitch, roll, yaw) per frame, degrees, (F, 3).

    - ``telemetry``: a camera log (gimbal / telemetry.csv) is used as is; an airframe log (Tello)
      gives ``mount + pitch`` and the logged roll (the camera is fixed to the airframe); yaw is
      taken relative to the first frame (the first frame faces the facade). ``method=paper``
      then uses the pitch relative to the first frame, as published.
    - ``fixed``: the mount pitch only (camera logs: the flight's median pitch), no roll or yaw.
    - ``image``: ``image_estimate`` (F, 3) from the frames (NaN where a frame gave none: those
      take the neighbouring frames' values, or ``fixed`` when no frame gave one).
    """
    p = np.asarray(logged_pitch, dtype=np.float64)
    r = np.asarray(logged_roll, dtype=np.float64)
    y = np.asarray(logged_yaw, dtype=np.float64)
    n = len(p)
    if source not in PITCH_SOURCES:
        raise ValueError(f"pitch_source must be one of {PITCH_SOURCES}, got {source!r}")
    fixed_pitch = float(np.nanmedian(p)) if pitch_is_camera and n else float(pitch_offset_deg)
    fixed = np.column_stack([np.full(n, fixed_pitch), np.zeros(n), np.zeros(n)])
    if source == "fixed":
        return fixed
    if source == "telemetry":
        yaw = y - y[0] if n else y
        yaw = (yaw + 180.0) % 360.0 - 180.0  # compass wrap
        if pitch_is_camera:
            return np.column_stack([p, r, yaw])
        return np.column_stack([pitch_offset_deg + p, r, yaw])
    if image_estimate is None:
        raise ValueError("pitch_source=image needs per-frame estimates from the images")
    est = np.asarray(image_estimate, dtype=np.float64).reshape(n, 3).copy()
    k = np.arange(n)
    for j in range(3):  # a frame without an estimate takes its neighbours' (attitude is smooth)
        ok = np.isfinite(est[:, j])
        if ok.any() and not ok.all():
            est[~ok, j] = np.interp(k[~ok], k[ok], est[ok, j])
    return np.where(np.isfinite(est), est, fixed)


def _corners(boxes: np.ndarray) -> np.ndarray:
    """(M, 4) image boxes -> (M, 4, 2) corners TL, TR, BR, BL."""
    x1, y1, x2, y2 = boxes.T
    return np.stack([np.stack([x1, y1], -1), np.stack([x2, y1], -1), np.stack([x2, y2], -1), np.stack([x1, y2], -1)], 1)


def pixels_to_facade(
    pixels: np.ndarray,
    frame: np.ndarray,
    intrinsics: CameraIntrinsics,
    centres: np.ndarray,
    attitude: np.ndarray,
) -> np.ndarray:
    """Pixels (..., 2) of frames ``frame`` (...) -> facade points (..., 2) by ray-plane
    intersection. ``centres`` (F, 3): camera X, height, distance D; ``attitude`` (F, 3) degrees.
    Rays that miss the facade give NaN."""
    uv = np.asarray(pixels, dtype=np.float64)
    frame = np.asarray(frame, dtype=np.int64)
    rot = rotation_camera_to_world(attitude[:, 0], attitude[:, 1], attitude[:, 2])  # (F, 3, 3)
    cx, cy = intrinsics.principal_point
    rays_cam = np.stack([(uv[..., 0] - cx) / intrinsics.fx, (uv[..., 1] - cy) / intrinsics.fy, np.ones(uv.shape[:-1])], -1)
    rays = np.einsum("...ij,...j->...i", rot[frame], rays_cam)
    c = np.asarray(centres, dtype=np.float64)[frame]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[..., 2] / rays[..., 2]
    t = np.where(t > 0, t, np.nan)
    return c[..., :2] + t[..., None] * rays[..., :2]


def map_boxes_pinhole(
    boxes: np.ndarray,
    frame: np.ndarray,
    intrinsics: CameraIntrinsics,
    centres: np.ndarray,
    attitude: np.ndarray,
) -> np.ndarray:
    """(M, 4) image boxes of frames ``frame`` -> (M, 4) facade boxes (x_left, y_bottom, x_right, y_top), metres."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    if len(boxes) == 0:
        return np.zeros((0, 4))
    pts = pixels_to_facade(_corners(boxes), frame[:, None], intrinsics, centres, attitude)  # (M, 4, 2)
    x_left = 0.5 * (pts[:, 0, 0] + pts[:, 3, 0])
    x_right = 0.5 * (pts[:, 1, 0] + pts[:, 2, 0])
    y_top = 0.5 * (pts[:, 0, 1] + pts[:, 1, 1])
    y_bottom = 0.5 * (pts[:, 2, 1] + pts[:, 3, 1])
    return np.column_stack([x_left, y_bottom, x_right, y_top])


def map_boxes_paper(
    boxes: np.ndarray,
    frame: np.ndarray,
    image_height: int,
    focal_px: float,
    depth_m: float,
    height_m: np.ndarray,
    beta_deg: np.ndarray,
) -> np.ndarray:
    """Algorithm 1 (Patel et al.): ``Y = (h/2 - y) D/f + y_c + H``, ``y_c = -D tan(beta)``, ``X = x``.

    ``beta_deg`` (F,): pitch relative to the first frame in the paper's sense (positive lowers
    the image centre on the facade). Returns (x_left_px, y_bottom_m, x_right_px, y_top_m)."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    if len(boxes) == 0:
        return np.zeros((0, 4))
    big_h = np.asarray(height_m, dtype=np.float64)[frame]
    y_c = -depth_m * np.tan(np.deg2rad(np.asarray(beta_deg, dtype=np.float64)[frame]))
    scale = depth_m / focal_px

    def y_of(v: np.ndarray) -> np.ndarray:
        return (image_height / 2.0 - v) * scale + y_c + big_h

    return np.column_stack([boxes[:, 0], y_of(boxes[:, 3]), boxes[:, 2], y_of(boxes[:, 1])])


def frame_footprints(intrinsics: CameraIntrinsics, centres: np.ndarray, attitude: np.ndarray) -> np.ndarray:
    """(F, 4, 2) facade-plane corners of each frame's image (TL, TR, BR, BL); NaN where a
    corner ray misses the plane (camera looking away)."""
    w, h = intrinsics.width, intrinsics.height
    img = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])  # the image extent
    f = len(centres)
    return pixels_to_facade(np.broadcast_to(img, (f, 4, 2)), np.broadcast_to(np.arange(f)[:, None], (f, 4)),
                            intrinsics, centres, attitude)


def truncated_boxes(boxes: np.ndarray, width: int, height: int, margin_px: float = 1.5) -> np.ndarray:
    """(M,) True where an image box reaches within ``margin_px`` of the image extent
    ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (pixel centres at integers): the window may be cut off.
    The default catches boxes clipped at pixel 0 or W - 1 (or W); 0 suits exact boxes."""
    return cut_sides(boxes, width, height, margin_px).any(axis=1)  # any side cut


def facade_to_pixels(
    points: np.ndarray,
    frame: np.ndarray,
    intrinsics: CameraIntrinsics,
    centres: np.ndarray,
    attitude: np.ndarray,
) -> np.ndarray:
    """Facade points (..., 2) seen from frames ``frame`` (...) -> pixels (..., 2): the inverse of
    :func:`pixels_to_facade`. Points behind the camera give NaN."""
    pts = np.asarray(points, dtype=np.float64)
    frame = np.asarray(frame, dtype=np.int64)
    rot = rotation_camera_to_world(attitude[:, 0], attitude[:, 1], attitude[:, 2])  # (F, 3, 3)
    c = np.asarray(centres, dtype=np.float64)[frame]
    d = np.concatenate([pts - c[..., :2], -c[..., 2:3]], axis=-1)  # the facade is the plane Z = 0
    cam = np.einsum("...ji,...j->...i", rot[frame], d)  # R^T (P - C)
    with np.errstate(divide="ignore", invalid="ignore"):
        z = np.where(cam[..., 2] > 1e-9, cam[..., 2], np.nan)
        u = cam[..., 0] / z * intrinsics.fx + intrinsics.principal_point[0]
        v = cam[..., 1] / z * intrinsics.fy + intrinsics.principal_point[1]
    return np.stack([u, v], -1)


def plane_quads_in_frames(
    boxes: np.ndarray, intrinsics: CameraIntrinsics, centres: np.ndarray, attitude: np.ndarray
) -> np.ndarray:
    """(K, 4) facade boxes (or (F, K, 4): one set per frame) -> (F, K, 4, 2) their corners TL, TR,
    BR, BL projected into every frame (NaN where a corner is behind the camera)."""
    f = len(centres)
    b = np.asarray(boxes, dtype=np.float64)
    b = np.broadcast_to(b.reshape(-1, 4), (f, b.reshape(-1, 4).shape[0], 4)) if b.ndim < 3 else b
    k = b.shape[1]
    corners = np.stack([b[..., [0, 3]], b[..., [2, 3]], b[..., [2, 1]], b[..., [0, 1]]], 2)  # TL, TR, BR, BL (F, K, 4, 2)
    frame = np.broadcast_to(np.arange(f)[:, None, None], (f, k, 4))
    return facade_to_pixels(corners, frame, intrinsics, centres, attitude)


def in_image_fraction(image_boxes: np.ndarray, width: int, height: int) -> np.ndarray:
    """(..., 4) image boxes -> (...) share of each box's area inside the image extent
    ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (0 for NaN or empty boxes)."""
    b = np.asarray(image_boxes, dtype=np.float64)
    lo = np.array([-0.5, -0.5])
    hi = np.array([width - 0.5, height - 0.5])
    wh = b[..., 2:] - b[..., :2]
    inside = np.clip(np.minimum(b[..., 2:], hi) - np.maximum(b[..., :2], lo), 0, None)
    with np.errstate(divide="ignore", invalid="ignore"):
        frac = inside.prod(-1) / wh.prod(-1)
    return np.where(np.isfinite(frac) & (wh > 0).all(-1), np.clip(frac, 0.0, 1.0), 0.0)


def cut_sides(boxes: np.ndarray, width: int, height: int, margin_px: float = 1.5) -> np.ndarray:
    """(M, 4) image boxes -> (M, 4) bool: which side of the window *on the facade plane*
    (left, bottom, right, top, the order of facade boxes) the image border cut (image y runs
    down, so the image's top edge is the facade box's top). See :func:`truncated_boxes`."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    lo, hx, hy = -0.5 + margin_px, width - 0.5 - margin_px, height - 0.5 - margin_px
    return np.column_stack([b[:, 0] <= lo, b[:, 3] >= hy, b[:, 2] >= hx, b[:, 1] <= lo])


def quad_in_image_fraction(quads: np.ndarray, width: int, height: int) -> np.ndarray:
    """(N, 4, 2) image quads -> (N,) share of each quad's area inside the image extent
    ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (exact polygon clipping; 0 for NaN or empty quads).
    This is the synthetic truth's ``in_frame_fraction``: a box hull's share differs from it
    on a tilted camera's trapezoids."""
    q = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2)
    ok = np.isfinite(q).all((1, 2))
    out = np.zeros(len(q))
    if not ok.any():
        return out
    rect = np.array([[-0.5, -0.5], [width - 0.5, -0.5], [width - 0.5, height - 0.5], [-0.5, height - 0.5]])
    inside = quad_intersection_pairs(q[ok], np.broadcast_to(rect, (int(ok.sum()), 4, 2)))
    full = polygon_area(q[ok])
    with np.errstate(divide="ignore", invalid="ignore"):
        out[ok] = np.where(full > 0, np.clip(inside / full, 0, 1), 0.0)
    return out
