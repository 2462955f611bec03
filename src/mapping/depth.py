"""Distance to the facade from the flight itself (``depth_m=auto``).

A facade point seen in frames a and b (heights h_a, h_b) satisfies ``Y = h + D g(u, v)``, where
``g`` is where the pixel's ray meets a plane at unit distance (exact with the camera's rotation;
``g ~ (cy - v) / f`` for a level camera, which gives the issue's ``D = f dh / dy``). So every
feature match gives ``D = (h_b - h_a) / (g_a - g_b)``; the flight's D is the median over frame
pairs of each pair's median, pairs with a small height change left out (pitch jitter dominates).
Matching works on image arrays (ORB + RANSAC homography: the dominant plane is the facade).
"""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from windowcount.camera import CameraIntrinsics
from windowcount.mapping.plane import pixels_to_facade


@dataclass
class DepthEstimate:
    depth_m: float | None
    pairs: int  # frame pairs that gave an estimate
    spread_m: float | None  # median absolute deviation of the pair estimates


# keypoints per frame (match_features' default): matching costs grow with its square; 1,000 (1,500 until
# issue 17) gives the same counts on the Bakul and 20 synthetic flights, depth within 2%
ORB_FEATURES = 1000


@dataclass(frozen=True)
class FrameFeatures:
    """One frame's ORB keypoints (K, 2) pixels and their descriptors (K, 32) uint8 (None: none
    found): what matching needs of a frame, ~50 KB instead of its pixels."""

    points: np.ndarray
    descriptors: np.ndarray | None

    def __len__(self) -> int:
        return len(self.points)


def orb_features(img: np.ndarray, n_features: int = ORB_FEATURES) -> FrameFeatures:
    """ORB keypoints and descriptors of an RGB/gray frame (computed once per frame, matched with
    every frame it is paired with by :func:`match_feature_sets`)."""
    gray = cv2.cvtColor(img, cv2.COLOR_RGB2GRAY) if img.ndim == 3 else img
    kps, desc = cv2.ORB_create(nfeatures=n_features).detectAndCompute(gray, None)  # a detector per call: thread-safe
    pts = np.float64([k.pt for k in kps]).reshape(-1, 2)
    return FrameFeatures(pts, desc)


def match_feature_sets(fa: FrameFeatures, fb: FrameFeatures, ratio: float = 0.75) -> tuple[np.ndarray, np.ndarray]:
    """Matched keypoints (K, 2), (K, 2) of two frames' features (Lowe's ratio test), kept when
    they fit one homography (RANSAC, 3 px): the facade plane's motion."""
    empty = (np.zeros((0, 2)), np.zeros((0, 2)))
    if fa.descriptors is None or fb.descriptors is None or len(fa) < 8 or len(fb) < 8:
        return empty
    knn = cv2.BFMatcher(cv2.NORM_HAMMING).knnMatch(fa.descriptors, fb.descriptors, k=2)
    good = [m[0] for m in knn if len(m) == 2 and m[0].distance < ratio * m[1].distance]
    if len(good) < 8:
        return empty
    pa = fa.points[[m.queryIdx for m in good]]
    pb = fb.points[[m.trainIdx for m in good]]
    _, mask = cv2.findHomography(pa, pb, cv2.RANSAC, 3.0)
    if mask is None:
        return empty
    keep = mask.ravel().astype(bool)
    return pa[keep], pb[keep]


def match_features(img_a: np.ndarray, img_b: np.ndarray, n_features: int = ORB_FEATURES,
                   ratio: float = 0.75) -> tuple[np.ndarray, np.ndarray]:
    """Matched keypoints (K, 2), (K, 2) of two RGB/gray frames, kept when they fit one
    homography (RANSAC, 3 px): the facade plane's motion."""
    return match_feature_sets(orb_features(img_a, n_features), orb_features(img_b, n_features), ratio)


def unit_plane_offsets(pixels: np.ndarray, intrinsics: CameraIntrinsics, attitude: np.ndarray) -> np.ndarray:
    """(K, 2) pixels of one camera with attitude (3,) -> (K, 2) ray hits on a plane at unit
    distance from a camera at the origin (the ``g`` of the module docstring, X and Y)."""
    pix = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    return pixels_to_facade(pix, np.zeros(len(pix), np.int64), intrinsics, np.array([[0.0, 0.0, 1.0]]),
                            np.asarray(attitude, dtype=np.float64).reshape(1, 3))


def depth_from_matches(
    matches: list[tuple[int, int, np.ndarray, np.ndarray]],
    heights_m: np.ndarray,
    attitude: np.ndarray,
    intrinsics: CameraIntrinsics,
    min_dh_m: float = 0.4,
    min_matches: int = 10,
    depth_range: tuple[float, float] = (0.5, 200.0),
) -> DepthEstimate:
    """Robust D from feature matches ``(a, b, pts_a, pts_b)`` between frames a and b."""
    h = np.asarray(heights_m, dtype=np.float64)
    est = []
    for a, b, pa, pb in matches:
        dh = h[b] - h[a]
        if abs(dh) < min_dh_m or len(pa) < min_matches:
            continue
        ga = unit_plane_offsets(pa, intrinsics, attitude[a])[:, 1]
        gb = unit_plane_offsets(pb, intrinsics, attitude[b])[:, 1]
        dg = ga - gb
        ok = np.isfinite(dg) & (np.abs(dg) > 1e-6)
        if ok.sum() < min_matches:
            continue
        d = np.median(dh / dg[ok])
        if depth_range[0] <= d <= depth_range[1]:
            est.append(d)
    if not est:
        return DepthEstimate(None, 0, None)
    est = np.asarray(est)
    med = float(np.median(est))
    return DepthEstimate(med, len(est), float(np.median(np.abs(est - med))))


def pair_indices(heights_m: np.ndarray, min_dh_m: float = 0.4, max_dh_m: float = 2.0, max_gap: int = 4) -> list[tuple[int, int]]:
    """Frame pairs worth matching: up to ``max_gap`` frames apart with a height change in
    [min_dh_m, max_dh_m] (far enough for the shift to beat pitch jitter, close enough to overlap)."""
    h = np.asarray(heights_m, dtype=np.float64)
    out = []
    for a in range(len(h)):
        for b in range(a + 1, min(a + 1 + max_gap, len(h))):
            if min_dh_m <= abs(h[b] - h[a]) <= max_dh_m:
                out.append((a, b))
    return out


def visual_height_steps(
    matches: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]],
    n_frames: int,
    attitude: np.ndarray,
    intrinsics: CameraIntrinsics,
    depth_m: float,
    min_matches: int = 10,
) -> tuple[np.ndarray, np.ndarray]:
    """Camera motion between consecutive frames seen in the images: ``D * median(g_k - g_k+1)``
    over the feature matches of (k, k+1), for X (sideways drift) and Y (climb). Returns (F-1, 2)
    steps and (F-1,) validity."""
    steps = np.zeros((max(n_frames - 1, 0), 2))
    ok = np.zeros(max(n_frames - 1, 0), bool)
    for k in range(n_frames - 1):
        pa, pb = matches.get((k, k + 1), (np.zeros((0, 2)), np.zeros((0, 2))))
        if len(pa) < min_matches:
            continue
        dg = unit_plane_offsets(pa, intrinsics, attitude[k]) - unit_plane_offsets(pb, intrinsics, attitude[k + 1])
        dg = dg[np.isfinite(dg).all(1)]
        if len(dg) >= min_matches:
            steps[k] = depth_m * np.median(dg, axis=0)
            ok[k] = True
    return steps, ok


def refine_heights(
    logged_m: np.ndarray,
    reliable: np.ndarray,
    steps_m: np.ndarray,
    steps_ok: np.ndarray,
    sigma_reliable_m: float = 0.05,
    sigma_unreliable_m: float = 1.0,
    sigma_step_m: float = 0.05,
) -> np.ndarray:
    """Heights that agree with the image climb between frames and with the logged heights,
    weighted by trust (least squares). ``reliable`` (F,): the logged height is trusted (the
    Tello's ToF ground sensor in range); above its range the Tello falls back to the barometer,
    whose drift the image steps correct. Pairs without a step keep the logged difference."""
    h = np.asarray(logged_m, dtype=np.float64)
    n = len(h)
    if n < 2:
        return h.copy()
    steps = np.where(steps_ok, steps_m, np.diff(h))
    sig_s = np.where(steps_ok, sigma_step_m, sigma_unreliable_m)
    sig_h = np.where(np.asarray(reliable, bool), sigma_reliable_m, sigma_unreliable_m)
    # rows: one per frame (logged height), one per consecutive pair (step)
    a = np.zeros((2 * n - 1, n))
    a[np.arange(n), np.arange(n)] = 1.0 / sig_h
    r = n + np.arange(n - 1)
    a[r, np.arange(1, n)] = 1.0 / sig_s
    a[r, np.arange(n - 1)] = -1.0 / sig_s
    b = np.r_[h / sig_h, steps / sig_s]
    return np.linalg.lstsq(a, b, rcond=None)[0]


def step_scale(
    steps_y_m: np.ndarray, steps_ok: np.ndarray, logged_m: np.ndarray, reliable: np.ndarray,
    min_climb_m: float = 1.0, bounds: tuple[float, float] = (0.7, 1.4),
) -> float:
    """Factor that makes the image climb agree with the trusted logged climb (the image steps
    scale with the assumed distance D, which may be off by a few percent; integrated over a
    tall flight that would drift). 1.0 when the trusted climb is under ``min_climb_m``."""
    h = np.asarray(logged_m, dtype=np.float64)
    rel = np.asarray(steps_ok, bool) & np.asarray(reliable, bool)[:-1] & np.asarray(reliable, bool)[1:]
    logged = float(np.diff(h)[rel].sum())
    seen = float(np.asarray(steps_y_m, dtype=np.float64)[rel].sum())
    if rel.sum() < 3 or abs(logged) < min_climb_m or abs(seen) < 1e-6:
        return 1.0
    return float(np.clip(logged / seen, *bounds))
