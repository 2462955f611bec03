"""Rendering one UAV frame of a :class:`~windowcount.synthetic.facade.Facade` and its exact
window annotations.

Geometry is exact: the facade texture is warped into the image with the homography
``image <- facade metres <- texture pixels`` of :mod:`windowcount.camera`, the ground (plane
Y = 0 in front of the facade) with its own plane homography, so the projected window corners
are the ground truth. Degradations (exposure, motion blur, sensor noise, JPEG) change pixels
only, never geometry.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass

import cv2
import numpy as np

from windowcount.synthetic.facade import Facade
from windowcount.camera import CameraIntrinsics, CameraPose, facade_to_image_homography, project_points
from windowcount.geometry import polygon_area


@dataclass
class RenderConfig:
    degrade: bool = True  # False: the clean warp only (tests of pixel/annotation agreement)
    exposure_gain: tuple[float, float] = (0.75, 1.25)  # per flight
    exposure_jitter: float = 0.08  # per frame, relative
    gamma: tuple[float, float] = (0.85, 1.15)
    white_balance: float = 0.06  # per-flight channel gains 1 +- this
    lens_blur_sigma: tuple[float, float] = (0.0, 0.8)  # per flight (the Tello's soft lens)
    motion_blur_prob: float = 0.4
    motion_blur_px: tuple[int, int] = (3, 9)  # kernel length
    noise_sigma: tuple[float, float] = (1.5, 5.0)  # grey levels, per flight
    jpeg_prob: float = 0.7
    jpeg_quality: tuple[int, int] = (55, 92)
    interpolation: str = "linear"  # linear | nearest


def occluder_homography(facade: Facade, intr: CameraIntrinsics, pose: CameraPose) -> np.ndarray | None:
    """3x3 map occluder-layer pixel -> image pixel (the layer is the plane Z = occluder depth:
    the facade homography of a camera that much closer), or None without occluders."""
    if facade.occluder_rgba is None:
        return None
    near = dataclasses.replace(pose, depth=pose.depth - facade.layout.occluder_depth_m)
    c0, r0 = facade.occluder_origin
    shift = np.array([[1.0, 0, c0], [0, 1.0, r0], [0, 0, 1.0]])
    return facade_to_image_homography(intr, near) @ np.linalg.inv(facade.texture_from_facade) @ shift


def _occluder_roi(facade: Facade, intr: CameraIntrinsics, pose: CameraPose):
    """(homography layer -> ROI pixels, x0, y0, x1, y1) of the image box the occluder layer
    covers, or None when it is out of view (warping only there keeps frames cheap)."""
    m = occluder_homography(facade, intr, pose)
    if m is None:
        return None
    h, w = facade.occluder_rgba.shape[:2]
    c = np.array([[-0.5, -0.5, 1], [w - 0.5, -0.5, 1], [w - 0.5, h - 0.5, 1], [-0.5, h - 0.5, 1]]) @ m.T
    if np.any(c[:, 2] <= 0):  # the layer reaches behind the camera: use the whole frame
        x0, y0, x1, y1 = 0, 0, intr.width, intr.height
    else:
        uv = c[:, :2] / c[:, 2:]
        x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 1
        x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 2
        x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1, intr.width), min(y1, intr.height)
        if x1 <= x0 or y1 <= y0:
            return None
    shift = np.array([[1.0, 0, -x0], [0, 1.0, -y0], [0, 0, 1.0]])
    return shift @ m, x0, y0, x1, y1


def occluder_alpha(facade: Facade, intr: CameraIntrinsics, pose: CameraPose) -> np.ndarray | None:
    """(H, W) uint8 coverage of the image by trees/poles, or None when there are none in view."""
    roi = _occluder_roi(facade, intr, pose)
    if roi is None:
        return None
    m, x0, y0, x1, y1 = roi
    part = cv2.warpPerspective(np.ascontiguousarray(facade.occluder_rgba[..., 3]), m, (x1 - x0, y1 - y0),
                               flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    if not part.any():
        return None
    alpha = np.zeros((intr.height, intr.width), np.uint8)
    alpha[y0:y1, x0:x1] = part
    return alpha


def _ground_homography(intr: CameraIntrinsics, pose: CameraPose) -> np.ndarray:
    """3x3 H with ``[u, v, 1] ~ H [X, Z, 1]`` for ground points (X, 0, Z)."""
    r_wc = pose.rotation.T
    h = intr.K @ np.column_stack([r_wc[:, 0], r_wc[:, 2], -r_wc @ pose.centre])
    return h / h[2, 2]


class FrameRenderer:
    """Renders frames of one flight; holds the per-flight photometric state (noise field,
    base exposure) so that frame k can be rendered alone and identically (dataset access)."""

    def __init__(self, facade: Facade, intrinsics: CameraIntrinsics, cfg: RenderConfig, seed: int) -> None:
        self.facade, self.intr, self.cfg = facade, intrinsics, cfg
        rng = np.random.default_rng(seed)
        self.gain = float(rng.uniform(*cfg.exposure_gain))
        self.gamma = float(rng.uniform(*cfg.gamma))
        self.noise_sigma = float(rng.uniform(*cfg.noise_sigma))
        self.wb = 1.0 + rng.uniform(-cfg.white_balance, cfg.white_balance, 3)
        self.lens_sigma = float(rng.uniform(*cfg.lens_blur_sigma))
        self._noise_seed = int(rng.integers(2**63))
        self._noise: np.ndarray | None = None
        self._t_inv = np.linalg.inv(facade.texture_from_facade)
        self._g_inv = np.linalg.inv(facade.ground_texture_from_plane)
        self._interp = cv2.INTER_NEAREST if cfg.interpolation == "nearest" else cv2.INTER_LINEAR

    def _noise_field(self) -> np.ndarray:
        # one field per flight, cropped at a random offset per frame: per-frame Gaussian noise
        # over 2 M values would cost more than the whole warp
        if self._noise is None:
            h, w = self.intr.height, self.intr.width
            rng = np.random.default_rng(self._noise_seed)
            self._noise = np.clip(rng.normal(0, self.noise_sigma, (h + 64, w + 64, 3)), -127, 127).astype(np.int16)
        return self._noise

    def render_geometry(self, pose: CameraPose) -> np.ndarray:
        """The clean frame (RGB uint8): facade, sky above the texture, ground below the base."""
        intr, fac = self.intr, self.facade
        size = (intr.width, intr.height)
        h_f = facade_to_image_homography(intr, pose)
        img = cv2.warpPerspective(fac.texture, h_f @ self._t_inv, size, flags=self._interp,
                                  borderMode=cv2.BORDER_REPLICATE)
        # pixels whose ray meets the facade plane below Y = 0 see the ground first
        h_inv = np.linalg.inv(h_f)
        u = np.arange(intr.width, dtype=np.float64)
        corners_y = self._facade_y(h_inv, np.array([0, intr.width - 1, 0, intr.width - 1]),
                                   np.array([0, 0, intr.height - 1, intr.height - 1]))
        if np.nanmin(corners_y) < 0:
            v = np.arange(intr.height, dtype=np.float64)
            num = h_inv[1, 0] * u[None, :] + h_inv[1, 1] * v[:, None] + h_inv[1, 2]
            den = h_inv[2, 0] * u[None, :] + h_inv[2, 1] * v[:, None] + h_inv[2, 2]
            below = (num / den < 0) | (den <= 0)
            rows = np.flatnonzero(below.any(axis=1))
            r0 = int(rows[0])
            h_g = _ground_homography(intr, pose)
            shift = np.array([[1.0, 0, 0], [0, 1.0, -r0], [0, 0, 1.0]])  # render only rows r0..H-1
            ground = cv2.warpPerspective(fac.ground_texture, shift @ h_g @ self._g_inv, (intr.width, intr.height - r0),
                                         flags=self._interp, borderMode=cv2.BORDER_REPLICATE)
            m = below[r0:]
            img[r0:][m] = ground[m]
        roi = _occluder_roi(fac, intr, pose)
        if roi is not None:  # trees and poles in front of facade and ground
            m_occ, x0, y0, x1, y1 = roi
            layer = cv2.warpPerspective(fac.occluder_rgba, m_occ, (x1 - x0, y1 - y0), flags=self._interp,
                                        borderMode=cv2.BORDER_CONSTANT, borderValue=0)
            w = layer[..., 3:].astype(np.float32) * (1.0 / 255.0)
            part = img[y0:y1, x0:x1]
            img[y0:y1, x0:x1] = (part * (1.0 - w) + layer[..., :3] * w + 0.5).astype(np.uint8)
        return img

    @staticmethod
    def _facade_y(h_inv: np.ndarray, u: np.ndarray, v: np.ndarray) -> np.ndarray:
        p = h_inv @ np.vstack([u, v, np.ones_like(u)]).astype(np.float64)
        with np.errstate(divide="ignore", invalid="ignore"):
            y = p[1] / p[2]
        return np.where(p[2] > 0, y, -np.inf)

    def apply_camera_effects(self, img: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """The camera's photo effects on a clean frame: exposure, lens and motion blur, sensor noise,
        JPEG artefacts (pixels only; ``RenderConfig.degrade`` switches them on)."""
        cfg = self.cfg
        gain = self.gain * (1.0 + rng.uniform(-cfg.exposure_jitter, cfg.exposure_jitter))
        curve = 255.0 * (np.arange(256) / 255.0) ** self.gamma * gain
        lut = np.clip(curve[:, None] * self.wb[None, :], 0, 255).astype(np.uint8).reshape(256, 1, 3)
        img = cv2.LUT(img, lut)
        if self.lens_sigma > 0.3:
            img = cv2.GaussianBlur(img, (0, 0), self.lens_sigma)
        if rng.random() < cfg.motion_blur_prob:
            n = int(rng.integers(cfg.motion_blur_px[0], cfg.motion_blur_px[1] + 1)) | 1
            k = np.zeros((n, n), np.float32)
            ang = np.deg2rad(90.0 + rng.uniform(-35, 35))  # the drone mostly moves vertically
            c = (n - 1) / 2
            d = c * np.array([np.cos(ang), np.sin(ang)])
            cv2.line(k, (int(round(c - d[0])), int(round(c - d[1]))), (int(round(c + d[0])), int(round(c + d[1]))), 1.0, 1)
            img = cv2.filter2D(img, -1, k / k.sum(), borderType=cv2.BORDER_REFLECT)
        if self.noise_sigma > 0:
            nf = self._noise_field()
            oy, ox = int(rng.integers(0, 64)), int(rng.integers(0, 64))
            h, w = img.shape[:2]
            img = np.clip(img.astype(np.int16) + nf[oy:oy + h, ox:ox + w], 0, 255).astype(np.uint8)
        if rng.random() < cfg.jpeg_prob:
            q = int(rng.integers(cfg.jpeg_quality[0], cfg.jpeg_quality[1] + 1))
            ok, buf = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, q])
            if ok:
                img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
        return img

    def render(self, pose: CameraPose, seed: int) -> np.ndarray:
        img = self.render_geometry(pose)
        if self.cfg.degrade:
            img = self.apply_camera_effects(img, np.random.default_rng(seed))
        return img


def window_quads(facade: Facade, intr: CameraIntrinsics, pose: CameraPose) -> tuple[np.ndarray, np.ndarray]:
    """(N, 4, 2) image quads of every facade window, corners in CORNER_ORDER, and (N, 4) the
    corners' depths along the optical axis (<= 0: behind the camera, the pixels meaningless).

    Facade corners (x_left, y_top), (x_right, y_top), (x_right, y_bottom), (x_left, y_bottom)
    project to top-left, top-right, bottom-right, bottom-left for any attitude the flights use
    (|roll| < 45 deg, camera in front of the facade).
    """
    b = facade.windows_m
    corners = np.stack([b[:, [0, 3]], b[:, [2, 3]], b[:, [2, 1]], b[:, [0, 1]]], axis=1).reshape(-1, 2)
    uv, z = project_points(np.column_stack([corners, np.zeros(len(corners))]), intr, pose)
    return uv.reshape(-1, 4, 2), z.reshape(-1, 4)


def _quad_pixels(quad: np.ndarray, w: int, h: int) -> tuple[slice, slice, np.ndarray] | None:
    """Pixels of the image whose centre lies inside a convex quad in CORNER_ORDER:
    (rows, cols, mask over that window of the image), None when there are none."""
    x0, y0 = np.floor(quad.min(axis=0)).astype(int)
    x1, y1 = np.ceil(quad.max(axis=0)).astype(int)
    x0, y0, x1, y1 = max(x0, 0), max(y0, 0), min(x1 + 1, w), min(y1 + 1, h)
    if x1 <= x0 or y1 <= y0:
        return None
    ys, xs = np.mgrid[y0:y1, x0:x1]
    inside = np.ones(ys.shape, bool)
    for k in range(4):
        (ax, ay), (bx, by) = quad[k], quad[(k + 1) % 4]
        inside &= (bx - ax) * (ys - ay) - (by - ay) * (xs - ax) >= 0
    return slice(y0, y1), slice(x0, x1), inside


def frame_annotations(facade: Facade, intr: CameraIntrinsics, pose: CameraPose,
                      occluded_threshold: float = 0.05) -> list[dict]:
    """Every window whose quad overlaps the image: id, storey, quad, truncated/occluded flags.

    The image covers ``[-0.5, W - 0.5] x [-0.5, H - 0.5]`` (pixel centres at integers, as the
    principal point convention of CameraIntrinsics). ``truncated``: a corner lies outside it.
    ``in_frame_fraction``: the share of the quad's area inside the image.
    ``occluded_fraction``: the mean tree/pole coverage over the window's pixels in this frame
    (the occluders stand in front of the facade, so it changes from frame to frame);
    ``occluded``: it exceeds ``occluded_threshold``.
    """
    quads, depth = window_quads(facade, intr, pose)
    # a window far above/below a tilted camera can reach behind its image plane: not in view (a
    # 2 m window at 7 m spans ~16 deg, so one with a corner behind is far outside the image)
    ahead = np.all(depth > 1e-3, axis=1)
    quads = np.where(ahead[:, None, None], quads, 0.0)
    lo = np.array([-0.5, -0.5])
    hi = np.array([intr.width - 0.5, intr.height - 0.5])
    q_lo, q_hi = quads.min(axis=1), quads.max(axis=1)
    overlap = ahead & np.all(q_hi > lo, axis=1) & np.all(q_lo < hi, axis=1)
    inside = np.all((quads >= lo) & (quads <= hi), axis=(1, 2))
    rect = np.array([[lo[0], lo[1]], [hi[0], lo[1]], [hi[0], hi[1]], [lo[0], hi[1]]], np.float32)
    area = polygon_area(quads)
    alpha = occluder_alpha(facade, intr, pose)
    if alpha is not None:  # skip the per-pixel test for windows away from every occluder
        rows, cols = np.flatnonzero(alpha.any(axis=1)), np.flatnonzero(alpha.any(axis=0))
        a_lo, a_hi = np.array([cols[0], rows[0]]) - 1.0, np.array([cols[-1], rows[-1]]) + 1.0

        def alpha_box_hit(lo_, hi_) -> bool:
            return bool(np.all(hi_ >= a_lo) and np.all(lo_ <= a_hi))
    out = []
    lay = facade.layout
    for i in np.flatnonzero(overlap):
        if inside[i]:
            frac = 1.0
        else:
            inter, _ = cv2.intersectConvexConvex(quads[i].astype(np.float32), rect)
            frac = float(inter) / float(area[i]) if area[i] > 0 else 0.0
        if frac <= 0.0:
            continue
        occ = 0.0
        if alpha is not None:
            px = _quad_pixels(quads[i], intr.width, intr.height) if alpha_box_hit(q_lo[i], q_hi[i]) else None
            if px is not None and px[2].any():
                occ = float(alpha[px[0], px[1]][px[2]].mean()) / 255.0
        out.append({
            "window_id": int(i),
            "storey": int(lay.window_storey[i]),
            "quad": [[round(float(x), 3), round(float(y), 3)] for x, y in quads[i]],
            "truncated": bool(not inside[i]),
            "in_frame_fraction": round(min(frac, 1.0), 4),
            "occluded": bool(occ > occluded_threshold),
            "occluded_fraction": round(occ, 4),
        })
    return out
