"""Drone-like training views of rectified facade images: pinhole geometry, visible-part labels,
photometric degradations. Pure functions of numpy arrays (the randomness comes in as arguments
or as a ``numpy.random.Generator``); :mod:`windowcount.datasets.augment` decides when to call them.

Geometry. The (rectified) facade image is the plane Z = 0 of the facade frame of
:mod:`windowcount.camera` (X right, Y up, metres): source pixel ``(u, v)`` is the point
``(X, Y) = (m u, -m v)`` for ``m`` metres per pixel. A pinhole camera ``K`` (focal ``f`` px,
principal point at the centre of the ``S`` x ``S`` output) with pose ``(R, C)`` (camera.py's
pitch / yaw / roll) sees it through ``H = K [r1 r2 t] A`` with ``r_i`` the columns of the
world-to-camera rotation, ``t = -R^T C`` and ``A = diag(m, -m, 1)``. ``H`` is left unnormalised so
that the third homogeneous component of ``H [u, v, 1]`` is the depth of the point (> 0 in front).
Coordinates are continuous, like the quads (pixel ``i`` covers ``[i, i + 1)``); cv2 warps pixel
indices, so the warp matrix is shifted by half a pixel on each side.
"""
from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, rotation_camera_to_world
from windowcount.geometry import polygon_area, quad_intersection_pairs

# Clipped corners land this far inside the right / bottom border: the codec bins x = S into the
# cell past the map (and drops it), so a corner exactly on the border would lose its target.
EDGE_EPS = 1e-3


# ----------------------------------------------------------------------------- geometry
def pixels_to_plane(metres_per_px: float) -> np.ndarray:
    """3x3 map from source pixels ``(u, v, 1)`` to facade metres ``(X, Y, 1)``, Y up."""
    m = float(metres_per_px)
    return np.diag([m, -m, 1.0])


def look_at_pose(target_xy: tuple[float, float], distance_m: float, pitch_deg: float, yaw_deg: float, roll_deg: float = 0.0) -> CameraPose:
    """Pose at perpendicular distance ``distance_m`` from the facade whose optical axis passes
    through the facade point ``target_xy`` (metres) with the given attitude."""
    axis = rotation_camera_to_world(pitch_deg, roll_deg, yaw_deg)[:, 2]  # optical axis in the world
    if axis[2] >= 0:
        raise ValueError(f"look_at_pose: pitch {pitch_deg} / yaw {yaw_deg} deg do not face the facade")
    along = distance_m / -axis[2]  # distance along the axis to the target
    c = np.array([target_xy[0], target_xy[1], 0.0]) - along * axis
    return CameraPose(float(c[0]), float(c[1]), float(c[2]), float(pitch_deg), float(roll_deg), float(yaw_deg))


def view_homography(intrinsics: CameraIntrinsics, pose: CameraPose, metres_per_px: float) -> np.ndarray:
    """Unnormalised 3x3 H: source pixels -> output pixels (third component = depth, metres)."""
    r_wc = pose.rotation.T
    ext = np.column_stack([r_wc[:, 0], r_wc[:, 1], -r_wc @ pose.centre])
    return intrinsics.K @ ext @ pixels_to_plane(metres_per_px)


def apply_homography(h: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Points (..., 2) -> mapped points (..., 2) and their third homogeneous component (...)."""
    p = np.asarray(points, np.float64)
    w = p[..., 0] * h[2, 0] + p[..., 1] * h[2, 1] + h[2, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        x = (p[..., 0] * h[0, 0] + p[..., 1] * h[0, 1] + h[0, 2]) / w
        y = (p[..., 0] * h[1, 0] + p[..., 1] * h[1, 1] + h[1, 2]) / w
    return np.stack([x, y], -1), w


@dataclass(frozen=True)
class DroneView:
    """One sampled camera: intrinsics / pose in camera.py's terms, the source scale and ``H``."""

    intrinsics: CameraIntrinsics
    pose: CameraPose
    metres_per_px: float
    homography: np.ndarray  # source pixels -> output pixels, unnormalised


def make_view(size: int, focal_px: float, metres_per_px: float, target_px: tuple[float, float], distance_m: float,
              pitch_deg: float, yaw_deg: float, roll_deg: float = 0.0) -> DroneView:
    """The view of a camera at ``distance_m`` looking at source pixel ``target_px``."""
    intr = CameraIntrinsics(width=size, height=size, fx=focal_px, fy=focal_px, cx=size / 2.0, cy=size / 2.0)
    m = float(metres_per_px)
    pose = look_at_pose((target_px[0] * m, -target_px[1] * m), distance_m, pitch_deg, yaw_deg, roll_deg)
    return DroneView(intr, pose, m, view_homography(intr, pose, m))


def _uniform(rng: np.random.Generator, lo_hi: tuple[float, float]) -> float:
    return float(rng.uniform(lo_hi[0], lo_hi[1]))


def median_window_width(quads: np.ndarray) -> float:
    """Median horizontal extent of (N, 4, 2) quads (0 when there is none)."""
    if len(quads) == 0:
        return 0.0
    widths = quads[..., 0].max(1) - quads[..., 0].min(1)
    return float(np.median(widths[widths > 0])) if (widths > 0).any() else 0.0


def sample_view(rng: np.random.Generator, src_hw: tuple[int, int], quads: np.ndarray, size: int, *,
                distance_m: tuple[float, float], pitch_deg: tuple[float, float], yaw_deg: tuple[float, float],
                roll_deg: tuple[float, float], focal: tuple[float, float], window_m: tuple[float, float],
                window_width: tuple[float, float], max_upscale: float) -> DroneView:
    """A random drone camera for a facade image.

    The metric scale comes from a random physical window width; the window width it implies in
    the output (``f * window_m / distance``, frontal) is then clipped into ``window_width`` px (and
    to ``max_upscale`` x the source) by correcting the metric scale, so the network still sees the
    window sizes of its recipe. The camera looks at a random point of the windows' bounding box.
    """
    h, w = src_hw
    f = _uniform(rng, focal) * size
    dist = _uniform(rng, distance_m)
    med = median_window_width(quads)
    if med > 0:
        wanted = f * _uniform(rng, window_m) / dist
        wanted = min(float(np.clip(wanted, window_width[0], window_width[1])), max_upscale * med)
        m = wanted * dist / (f * med)
        lo = np.clip(quads.reshape(-1, 2).min(0), 0, [w, h])
        hi = np.clip(quads.reshape(-1, 2).max(0), 0, [w, h])
    else:  # no window to measure: a 10-30 m wide facade, the camera at most max_upscale x
        m = _uniform(rng, (10.0, 30.0)) / max(w, 1)
        m = min(m, max_upscale * dist / f)  # frontal output px per source px is f * m / dist
        lo, hi = np.zeros(2), np.array([w, h], np.float64)
    target = (float(rng.uniform(lo[0], hi[0])), float(rng.uniform(lo[1], hi[1])))
    return make_view(size, f, m, target, dist, _uniform(rng, pitch_deg), _uniform(rng, yaw_deg), _uniform(rng, roll_deg))


def view_coverage(h: np.ndarray, src_hw: tuple[int, int], size: int, n: int = 12) -> float:
    """Fraction of the output frame (an n x n grid, corners included) that shows the source image;
    0 when part of the frame looks past the facade's horizon (rays that miss the plane)."""
    t = np.linspace(0.0, float(size), n)
    grid = np.stack(np.meshgrid(t, t), -1).reshape(-1, 2)
    src, inv_depth = apply_homography(np.linalg.inv(h), grid)
    if not (inv_depth > 0).all():  # positive depth is linear over the frame: the corners decide
        return 0.0
    inside = (src[:, 0] >= 0) & (src[:, 0] < src_hw[1]) & (src[:, 1] >= 0) & (src[:, 1] < src_hw[0])
    return float(inside.mean())


def warp_view(image: np.ndarray, h: np.ndarray, size: int, fill: tuple[int, int, int]) -> np.ndarray:
    """Render the view ``h`` (source -> output, continuous pixels) into ``size`` x ``size``.

    Only the part of the source the frame sees is used, shrunk first (INTER_AREA) where the view
    minifies it on average, because warpPerspective samples without low-pass filtering.
    Assumes the frame sees no horizon (:func:`view_coverage` > 0).
    """
    ih, iw = image.shape[:2]
    frame = np.array([[0, 0], [size, 0], [size, size], [0, size]], np.float64)
    pre, _ = apply_homography(np.linalg.inv(h), frame)
    x0, y0 = np.floor(np.clip(pre.min(0) - 2, 0, [iw, ih])).astype(int)
    x1, y1 = np.ceil(np.clip(pre.max(0) + 2, 0, [iw, ih])).astype(int)
    if x1 - x0 < 1 or y1 - y0 < 1:
        return np.full((size, size, 3), fill, np.uint8)
    crop = image[y0:y1, x0:x1]
    minify = float(np.sqrt(polygon_area(pre[None])[0]) / size)  # source px per output px
    if minify > 1.0:
        nw, nh = max(1, int(round((x1 - x0) / minify))), max(1, int(round((y1 - y0) / minify)))
        crop = cv2.resize(crop, (nw, nh), interpolation=cv2.INTER_AREA)
    sx, sy = (x1 - x0) / crop.shape[1], (y1 - y0) / crop.shape[0]
    to_src = np.array([[sx, 0, x0], [0, sy, y0], [0, 0, 1.0]])  # crop pixels -> source pixels
    half = np.array([[1, 0, 0.5], [0, 1, 0.5], [0, 0, 1.0]])
    m = np.linalg.inv(half) @ h @ to_src @ half  # pixel indices -> pixel indices
    return cv2.warpPerspective(np.ascontiguousarray(crop), m / m[2, 2], (size, size), flags=cv2.INTER_LINEAR,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=tuple(int(c) for c in fill))


def fill_colour(rng: np.random.Generator) -> tuple[int, int, int]:
    """What a drone sees beside a facade: dark (shade, openings), grey (ground, concrete) or sky."""
    kind = rng.integers(0, 3)
    if kind == 0:
        return tuple(int(v) for v in rng.integers(10, 60) + rng.integers(-6, 7, 3))
    if kind == 1:
        return tuple(int(v) for v in rng.integers(80, 180) + rng.integers(-12, 13, 3))
    b = int(rng.integers(185, 246))  # overcast to clear sky: blue highest, red lowest (RGB)
    g = b - int(rng.integers(5, 30))
    return (g - int(rng.integers(5, 25)), g, b)


def project_quads(h: np.ndarray, quads: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Quads (N, 4, 2) through the view -> (M, 4, 2) float32 and the kept mask (N,): windows with
    a corner behind the camera are dropped (their projections are meaningless)."""
    q, depth = apply_homography(h, np.asarray(quads, np.float64).reshape(-1, 4, 2))
    keep = (depth > 1e-6).all(axis=1)
    return q[keep].astype(np.float32), keep


# ----------------------------------------------------------------------------- visible-part labels
def _slide(q: np.ndarray, a: int, b: int, axis: int, lo: float, hi: float) -> np.ndarray:
    """Move the ends of edge a-b that lie beyond [lo, hi] on ``axis`` along the edge onto the bound
    (only where the other end is within that side, else leave it for the final clamp)."""
    pa, pb = q[:, a].copy(), q[:, b].copy()
    for p, o, idx in ((pa, pb, a), (pb, pa, b)):
        for bound, out in ((lo, p[:, axis] < lo), (hi, p[:, axis] > hi)):
            denom = o[:, axis] - p[:, axis]
            ok = out & ((o[:, axis] >= lo) if bound == lo else (o[:, axis] <= hi)) & (denom != 0)
            t = np.where(ok, (bound - p[:, axis]) / np.where(denom != 0, denom, 1.0), 0.0)
            q[:, idx] = np.where(ok[:, None], p + t[:, None] * (o - p), q[:, idx])
    return q


def clip_to_visible(quads: np.ndarray, size: int, min_fraction: float = 0.25, min_px: float = 4.0) -> tuple[np.ndarray, np.ndarray]:
    """Relabel windows cut by the border of a ``size`` x ``size`` frame by their visible part.

    Corners beyond the left / right border slide along the top and bottom edges to x = 0 / x = S,
    then corners beyond the top / bottom border along the left and right edges to y = 0 / y = S;
    what is still outside is clamped (S means ``S - EDGE_EPS``). Windows whose visible area is
    under ``min_fraction`` of their area, or whose clipped quad is thinner than ``min_px``, are
    dropped. Returns the kept quads (M, 4, 2) float32, CORNER_ORDER kept, and the mask (N,).
    """
    q0 = np.asarray(quads, np.float64).reshape(-1, 4, 2)
    if len(q0) == 0:
        return q0.astype(np.float32), np.zeros(0, bool)
    hi = float(size) - EDGE_EPS
    q = q0.copy()
    for a, b in ((0, 1), (3, 2)):  # top and bottom edges: x bounds
        q = _slide(q, a, b, 0, 0.0, hi)
    for a, b in ((0, 3), (1, 2)):  # left and right edges: y bounds
        q = _slide(q, a, b, 1, 0.0, hi)
    q = np.clip(q, 0.0, hi)
    frame = np.broadcast_to(np.array([[0, 0], [size, 0], [size, size], [0, size]], np.float64), q0.shape)
    area = polygon_area(q0)
    seen = quad_intersection_pairs(q0, frame)
    frac = np.divide(seen, area, out=np.zeros_like(area), where=area > 0)
    width = 0.5 * (np.linalg.norm(q[:, 1] - q[:, 0], axis=1) + np.linalg.norm(q[:, 2] - q[:, 3], axis=1))
    height = 0.5 * (np.linalg.norm(q[:, 3] - q[:, 0], axis=1) + np.linalg.norm(q[:, 2] - q[:, 1], axis=1))
    keep = (frac >= min_fraction) & (np.minimum(width, height) >= min_px)
    return q[keep].astype(np.float32), keep


# ----------------------------------------------------------------------------- photometric
def _line_kernel(length: float, angle_deg: float) -> np.ndarray:
    k = int(np.ceil(length)) | 1
    ker = np.zeros((k, k), np.uint8)
    c, half = (k - 1) / 2.0, (length - 1) / 2.0
    dx, dy = half * np.cos(np.deg2rad(angle_deg)), half * np.sin(np.deg2rad(angle_deg))
    sh = 16  # fixed-point sub-pixel end points
    p0 = (int(round((c - dx) * sh)), int(round((c - dy) * sh)))
    p1 = (int(round((c + dx) * sh)), int(round((c + dy) * sh)))
    cv2.line(ker, p0, p1, 255, 1, cv2.LINE_AA, shift=4)
    ker = ker.astype(np.float32)
    return ker / max(float(ker.sum()), 1e-6)


def _filter_at(image: np.ndarray, kernel_at: Callable[[float], np.ndarray], size: float, half_from: float) -> np.ndarray:
    """Filter with ``kernel_at(size)``; from ``half_from`` px on, at half resolution with half the
    kernel (4-8x cheaper, and the down / up sampling blurs far less than the kernel itself)."""
    if size < half_from:
        return cv2.filter2D(image, -1, kernel_at(size), borderType=cv2.BORDER_REFLECT)
    h, w = image.shape[:2]
    small = cv2.resize(image, ((w + 1) // 2, (h + 1) // 2), interpolation=cv2.INTER_AREA)
    small = cv2.filter2D(small, -1, kernel_at(size / 2.0), borderType=cv2.BORDER_REFLECT)
    return cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)


def motion_blur(image: np.ndarray, length_px: float, angle_deg: float) -> np.ndarray:
    """Blur along a line of ``length_px`` at ``angle_deg`` (a drone drifting or turning)."""
    if length_px < 1.5:
        return image
    return _filter_at(image, lambda n: _line_kernel(n, angle_deg), float(length_px), 9.0)


def _disc_kernel(radius_px: float) -> np.ndarray:
    r = int(np.ceil(radius_px))
    ker = np.zeros((2 * r + 1, 2 * r + 1), np.uint8)
    cv2.circle(ker, (r * 16, r * 16), int(round(radius_px * 16)), 255, -1, cv2.LINE_AA, shift=4)
    ker = ker.astype(np.float32)
    return ker / ker.sum()


def defocus_blur(image: np.ndarray, radius_px: float) -> np.ndarray:
    """Blur by a uniform disc of ``radius_px`` (out-of-focus lens)."""
    if radius_px < 0.5:
        return image
    return _filter_at(image, _disc_kernel, float(radius_px), 2.5)


def overcast(image: np.ndarray, strength: float) -> np.ndarray:
    """Flat overcast grading of an RGB image: desaturate, lift shadows, compress highlights,
    a slight blue-grey tint; ``strength`` in [0, 1] (0: unchanged)."""
    s = float(np.clip(strength, 0.0, 1.0))
    if s == 0.0:
        return image
    # All affine in RGB, so one 3x4 matrix (cv2.transform saturates to uint8 itself):
    # desaturate towards luma, then out = lift + in * (top - lift) / 255, then tint.
    luma = np.array([0.299, 0.587, 0.114])
    keep = 1.0 - 0.7 * s
    desat = keep * np.eye(3) + (1.0 - keep) * luma[None, :]
    lift, top = 30.0 * s, 255.0 - 35.0 * s  # shadows up, highlights down
    tint = np.array([1.0 - 0.04 * s, 1.0, 1.0 + 0.05 * s])  # RGB: towards blue-grey
    m = np.column_stack([tint[:, None] * desat * ((top - lift) / 255.0), tint * lift])
    return cv2.transform(image, m.astype(np.float32))


def low_contrast(image: np.ndarray, factor: float) -> np.ndarray:
    """Pull every pixel towards the image's mean grey by ``1 - factor`` (factor 1: unchanged)."""
    f = image.astype(np.float32)
    mean = float(f.mean())
    return np.clip(mean + (f - mean) * float(factor) + 0.5, 0, 255).astype(np.uint8)


def sensor_noise(image: np.ndarray, rng: np.random.Generator, sigma: float, chroma: float = 0.3) -> np.ndarray:
    """Gaussian luminance noise of ``sigma`` grey levels plus blotchy chroma noise of
    ``chroma * sigma`` (drawn at a quarter resolution, as a small sensor's colour noise looks)."""
    h, w = image.shape[:2]
    noise = rng.standard_normal((h, w, 1), dtype=np.float32) * float(sigma)
    if chroma > 0:
        small = rng.standard_normal((max(1, h // 4), max(1, w // 4), 3), dtype=np.float32) * float(sigma * chroma)
        noise = noise + cv2.resize(small, (w, h), interpolation=cv2.INTER_LINEAR)
    return np.clip(image.astype(np.float32) + noise + 0.5, 0, 255).astype(np.uint8)


def compress(image: np.ndarray, quality: int, downscale: float = 1.0) -> np.ndarray:
    """Video-like compression: shrink by ``downscale``, JPEG at ``quality``, scale back (blocks of
    8 / downscale px: 8x8 at 1.0, 16x16 at 0.5, like H.264 macroblocks)."""
    h, w = image.shape[:2]
    small = image
    if downscale < 1.0:
        small = cv2.resize(image, (max(8, int(round(w * downscale))), max(8, int(round(h * downscale)))), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("compress: cv2.imencode failed")
    out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    if out.shape[:2] != (h, w):
        out = cv2.resize(out, (w, h), interpolation=cv2.INTER_LINEAR)
    return out


def exposure(image: np.ndarray, ev: float, gamma: float = 1.0) -> np.ndarray:
    """Exposure change of ``ev`` stops (gain 2**ev, clipped) then gamma (out = in ** gamma)."""
    x = np.arange(256, dtype=np.float64) / 255.0
    lut = np.clip(x * 2.0 ** float(ev), 0.0, 1.0) ** float(gamma)
    return cv2.LUT(image, np.clip(lut * 255.0 + 0.5, 0, 255).astype(np.uint8))
