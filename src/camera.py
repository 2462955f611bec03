"""Pinhole camera in front of a facade plane: the one geometry both rendering and mapping use.

Frames (fixed for the whole project):
- Facade (world) frame, metres: X along the facade to the right as seen by the camera, Y up
  (height above the take-off ground), Z out of the facade towards the camera. The facade is
  the plane Z = 0; a camera at distance D from it sits at Z = D.
- Camera frame (OpenCV): x right, y down, z along the optical axis. Pixels ``(u, v)``.
- Attitude, degrees: with all angles zero the camera looks straight at the facade (optical axis
  along -Z, image x along +X, image y along -Y).
  ``pitch`` > 0 looks up; ``yaw`` > 0 turns the optical axis towards +X (to the right);
  ``roll`` > 0 turns the camera clockwise as seen from behind it (its right side down).
  The rotation is applied roll first (about the optical axis), then pitch (about the
  horizontal facade axis X), then yaw (about the vertical Y).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# world axes of the camera axes at zero attitude (columns: x_cam, y_cam, z_cam in world)
_BASE_CAM_TO_WORLD = np.array([[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, -1.0]])


@dataclass(frozen=True)
class CameraIntrinsics:
    """Pinhole intrinsics in pixels; the defaults are the DJI Tello's camera (:data:`TELLO_CAMERA`)."""

    width: int = 960
    height: int = 720
    fx: float = 920.0
    fy: float = 920.0
    cx: float | None = None  # None: image centre
    cy: float | None = None

    @property
    def principal_point(self) -> tuple[float, float]:
        cx = (self.width - 1) / 2.0 if self.cx is None else float(self.cx)
        cy = (self.height - 1) / 2.0 if self.cy is None else float(self.cy)
        return cx, cy

    @property
    def K(self) -> np.ndarray:
        cx, cy = self.principal_point
        return np.array([[self.fx, 0.0, cx], [0.0, self.fy, cy], [0.0, 0.0, 1.0]])

    @classmethod
    def from_dict(cls, d: dict) -> "CameraIntrinsics":
        allowed = {"width", "height", "fx", "fy", "cx", "cy"}
        unknown = set(d) - allowed
        if unknown:
            raise ValueError(f"camera: unknown keys {sorted(unknown)}; expected {sorted(allowed)}")
        return cls(**{k: d[k] for k in d})

    def to_dict(self) -> dict:
        cx, cy = self.principal_point
        return {"width": self.width, "height": self.height, "fx": self.fx, "fy": self.fy, "cx": cx, "cy": cy}


# The one default camera (flight readers, the synthetic generator, conf/synthetic.yaml): the Tello's
# 960x720 frames, f = 920 px, principal point at the image centre.
TELLO_CAMERA = CameraIntrinsics()


@dataclass(frozen=True)
class CameraPose:
    """Camera centre at (x, height, depth) in the facade frame, attitude in degrees."""

    x: float
    height: float
    depth: float
    pitch_deg: float = 0.0
    roll_deg: float = 0.0
    yaw_deg: float = 0.0

    @property
    def centre(self) -> np.ndarray:
        return np.array([self.x, self.height, self.depth], dtype=np.float64)

    @property
    def rotation(self) -> np.ndarray:
        return rotation_camera_to_world(self.pitch_deg, self.roll_deg, self.yaw_deg)


def rotation_camera_to_world(pitch_deg, roll_deg=0.0, yaw_deg=0.0) -> np.ndarray:
    """Camera-to-world rotation(s); angles may be arrays of shape S -> result S + (3, 3)."""
    p, r, y = (np.deg2rad(np.asarray(a, dtype=np.float64)) for a in (pitch_deg, roll_deg, yaw_deg))
    p, r, y = np.broadcast_arrays(p, r, y)
    zeros, ones = np.zeros_like(p), np.ones_like(p)

    def mat(rows):
        return np.stack([np.stack(row, axis=-1) for row in rows], axis=-2)

    cp, sp, cr, sr, cy, sy = np.cos(p), np.sin(p), np.cos(r), np.sin(r), np.cos(y), np.sin(y)
    # roll about the camera's own z axis (x_cam turns towards y_cam: right side down)
    roll_cam = mat([[cr, -sr, zeros], [sr, cr, zeros], [zeros, zeros, ones]])
    # pitch about world X: the optical axis (0, 0, -1) turns to (0, sin p, -cos p)
    pitch_w = mat([[ones, zeros, zeros], [zeros, cp, -sp], [zeros, sp, cp]])
    # yaw about world Y: the optical axis turns to (sin y, 0, -cos y)
    yaw_w = mat([[cy, zeros, -sy], [zeros, ones, zeros], [sy, zeros, cy]])
    return yaw_w @ pitch_w @ _BASE_CAM_TO_WORLD @ roll_cam


def project_points(points: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) -> pixels (N, 2) and their depth along the optical axis (N,)."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    cam = (pts - pose.centre) @ pose.rotation  # rows: R^T (P - C)
    z = cam[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = (cam[:, :2] / z[:, None]) * [intrinsics.fx, intrinsics.fy] + intrinsics.principal_point
    return uv, z


def facade_to_image_homography(intrinsics: CameraIntrinsics, pose: CameraPose) -> np.ndarray:
    """3x3 H with ``[u, v, 1]^T ~ H [X, Y, 1]^T`` for points on the facade plane Z = 0."""
    r_wc = pose.rotation.T
    h = intrinsics.K @ np.column_stack([r_wc[:, 0], r_wc[:, 1], -r_wc @ pose.centre])
    return h / h[2, 2]


def image_to_facade(pixels: np.ndarray, intrinsics: CameraIntrinsics, pose: CameraPose) -> np.ndarray:
    """Pixels (N, 2) -> facade-plane points (N, 2) ``X, Y`` by exact ray-plane intersection.

    Rays that do not hit the facade in front of the camera give NaN.
    """
    uv = np.asarray(pixels, dtype=np.float64).reshape(-1, 2)
    cx, cy = intrinsics.principal_point
    rays_cam = np.column_stack([(uv[:, 0] - cx) / intrinsics.fx, (uv[:, 1] - cy) / intrinsics.fy, np.ones(len(uv))])
    rays = rays_cam @ pose.rotation.T  # world directions
    c = pose.centre
    with np.errstate(divide="ignore", invalid="ignore"):
        t = -c[2] / rays[:, 2]
    t = np.where(t > 0, t, np.nan)
    return c[:2] + t[:, None] * rays[:, :2]


# ----------------------------------------------------------------------------- lens distortion
DISTORTION_KEYS: tuple[str, str, str, str, str] = ("k1", "k2", "p1", "p2", "k3")  # OpenCV's order


def _no_distortion(distortion: np.ndarray | None) -> bool:
    return distortion is None or not np.any(np.asarray(distortion, dtype=np.float64))


def _through_lens(pixels: np.ndarray, distortion: np.ndarray | None, fn) -> np.ndarray:
    """``fn(finite pixels (n, 2), coefficients (k,)) -> (n, 2)`` over (..., 2) pixels; None or
    all-zero coefficients: the pixels as they are; non-finite pixels stay NaN."""
    uv = np.asarray(pixels, dtype=np.float64)
    if _no_distortion(distortion):
        return uv.copy()
    flat = uv.reshape(-1, 2)
    out = np.full_like(flat, np.nan)
    ok = np.isfinite(flat).all(axis=1)
    if ok.any():
        out[ok] = fn(np.ascontiguousarray(flat[ok]), np.asarray(distortion, dtype=np.float64).reshape(-1))
    return out.reshape(uv.shape)


def undistort_pixels(pixels: np.ndarray, intrinsics: CameraIntrinsics, distortion: np.ndarray | None) -> np.ndarray:
    """Pixels (..., 2) seen through a lens with OpenCV ``distortion`` (k1, k2, p1, p2[, k3]) ->
    where an ideal pinhole camera with the same ``intrinsics`` sees them (..., 2), still in
    pixels (``cv2.undistortPoints`` with ``P = K``). None or all zero: the pixels as they are.
    Non-finite pixels stay NaN. The coefficients act on normalised coordinates, so they hold
    for intrinsics scaled to another frame size too."""
    import cv2  # here: the rest of the camera model is numpy only

    def undistort(px: np.ndarray, d: np.ndarray) -> np.ndarray:
        # the default 5 fixed-point iterations leave ~5e-3 px at a wide lens's corners; iterating
        # to convergence costs nothing for a few boxes per frame
        crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-10)
        k = intrinsics.K
        return cv2.undistortPoints(px.reshape(-1, 1, 2), k, d, P=k, criteria=crit).reshape(-1, 2)

    return _through_lens(pixels, distortion, undistort)


def distort_pixels(pixels: np.ndarray, intrinsics: CameraIntrinsics, distortion: np.ndarray | None) -> np.ndarray:
    """The inverse of :func:`undistort_pixels`: ideal pinhole pixels (..., 2) -> where the lens
    puts them (..., 2). None or all zero: the pixels as they are; non-finite stay NaN."""
    import cv2

    def distort(px: np.ndarray, d: np.ndarray) -> np.ndarray:
        cx, cy = intrinsics.principal_point
        norm = np.column_stack([(px[:, 0] - cx) / intrinsics.fx, (px[:, 1] - cy) / intrinsics.fy, np.ones(len(px))])
        return cv2.projectPoints(norm.reshape(-1, 1, 3), np.zeros(3), np.zeros(3), intrinsics.K, d)[0].reshape(-1, 2)

    return _through_lens(pixels, distortion, distort)


def undistort_boxes(boxes: np.ndarray, intrinsics: CameraIntrinsics, distortion: np.ndarray | None) -> np.ndarray:
    """Image boxes (M, 4) ``x1, y1, x2, y2`` -> the boxes an ideal pinhole camera would see (M, 4).

    The four corners are undistorted; the new ``x1`` is the mean x of the two left corners, ``x2``
    of the right ones, ``y1`` / ``y2`` the mean y of the top / bottom ones (as the mapping turns a
    box into a facade box). Why not the hull: a box's corners come out of the lens model on a
    slightly skewed quad (barrel distortion pulls them towards the centre by different amounts),
    and the hull would grow every box by that skew, most at the image border where windows are
    seen cut; the mean is the straight edge through both corners, unbiased."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if _no_distortion(distortion):
        return b.copy()
    x1, y1, x2, y2 = b.T
    corners = np.stack([np.c_[x1, y1], np.c_[x2, y1], np.c_[x2, y2], np.c_[x1, y2]], axis=1)  # TL, TR, BR, BL
    c = undistort_pixels(corners, intrinsics, distortion)
    return np.column_stack([c[:, [0, 3], 0].mean(axis=1), c[:, [0, 1], 1].mean(axis=1),
                            c[:, [1, 2], 0].mean(axis=1), c[:, [2, 3], 1].mean(axis=1)])
