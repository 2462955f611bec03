"""Training augmentation for window quads: rescale + crop, then albumentations, then a label-aware flip.

Order: (1) rescale the image so its median window is a random 20-100 px wide, (2) crop (or pad) a
square ``output_size`` patch at a random place, (3) albumentations 2.0.8 on image + corners as
keypoints with ``remove_invisible=False`` (affine rotate/scale/shift, perspective warps that mimic
a drone's pitch, colour jitter, blur), (4) horizontal flip done here, because albumentations
flips keypoint coordinates but never swaps their labels: after a flip the old top-left corner is
the new top-right one, so the corners are re-indexed with ``HFLIP_CORNER_PERM``.
Corners that leave the crop are kept, flagged invisible.

Drone options (all off by default, so older recipes give the same crops, byte for byte):
``drone_p`` replaces (1)-(2) by a pinhole camera view of the facade plane
(:mod:`windowcount.datasets.drone_view`); ``cut_labels: visible`` relabels windows cut by the
border by their visible part, as the drone test frames are labelled (after every geometric
step, flip included); the ``*_p`` photometric degradations (motion / defocus blur, overcast
grading, low contrast, sensor noise, video compression, exposure) run last, on the image only.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import albumentations as A  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402

from windowcount.datasets import drone_view as dv  # noqa: E402
from windowcount.structures import HFLIP_CORNER_PERM  # noqa: E402

_RANGES = (
    "window_width", "scale", "perspective", "drone_distance_m", "drone_pitch_deg", "drone_yaw_deg", "drone_roll_deg",
    "drone_focal", "drone_window_m", "motion_blur_px", "defocus_px", "overcast_strength", "low_contrast",
    "noise_sigma", "jpeg_quality", "compress_downscale", "exposure_ev", "gamma",
)
_NEW_PROBS = ("drone_p", "motion_blur_p", "defocus_p", "overcast_p", "low_contrast_p", "noise_p", "compress_p", "exposure_p")
CUT_LABELS = ("full", "visible")


@dataclass
class AugmentConfig:
    output_size: int = 384
    window_width: tuple[float, float] = (12.0, 100.0)  # target median window width, px (log-uniform)
    max_upscale: float = 4.0
    rotate: float = 15.0
    scale: tuple[float, float] = (0.85, 1.15)
    shift: float = 0.1
    affine_p: float = 0.7
    perspective: tuple[float, float] = (0.02, 0.08)
    perspective_p: float = 0.4
    hflip_p: float = 0.5
    color_p: float = 0.8
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    hue: float = 0.05
    blur_p: float = 0.2
    # --- pinhole drone view instead of rescale + crop (drone_view.py); p = 0: never
    drone_p: float = 0.0
    drone_distance_m: tuple[float, float] = (5.0, 12.0)  # perpendicular camera-facade distance
    drone_pitch_deg: tuple[float, float] = (-30.0, 30.0)  # > 0 looks up (camera.py)
    drone_yaw_deg: tuple[float, float] = (-35.0, 35.0)  # > 0 turns right
    drone_roll_deg: tuple[float, float] = (-3.0, 3.0)
    drone_focal: tuple[float, float] = (0.8, 1.1)  # x output_size (Tello: 920 px at 960)
    drone_window_m: tuple[float, float] = (1.0, 1.5)  # physical width of the median window
    drone_min_cover: float = 0.5  # least fraction of the frame that must show the facade image
    drone_tries: int = 5  # views drawn before falling back to rescale + crop
    drone_affine: bool = False  # also run the affine / perspective ops above on drone views
    # --- labels of windows cut by the border: "full" (corners outside, flagged invisible) or "visible"
    cut_labels: str = "full"
    min_visible_fraction: float = 0.25  # "visible": drop windows with less of their area in the frame
    # --- photometric degradations, image only, applied last (each p = 0: off)
    motion_blur_p: float = 0.0
    motion_blur_px: tuple[float, float] = (5.0, 15.0)  # kernel length, random angle
    defocus_p: float = 0.0
    defocus_px: tuple[float, float] = (1.0, 3.0)  # disc radius
    overcast_p: float = 0.0
    overcast_strength: tuple[float, float] = (0.3, 1.0)
    low_contrast_p: float = 0.0
    low_contrast: tuple[float, float] = (0.5, 0.85)  # contrast kept
    noise_p: float = 0.0
    noise_sigma: tuple[float, float] = (2.0, 8.0)  # grey levels
    compress_p: float = 0.0
    jpeg_quality: tuple[float, float] = (15.0, 50.0)
    compress_downscale: tuple[float, float] = (0.5, 1.0)  # 0.5: 16x16 blocks
    exposure_p: float = 0.0
    exposure_ev: tuple[float, float] = (-0.8, 0.5)
    gamma: tuple[float, float] = (0.8, 1.25)

    def __post_init__(self) -> None:
        for k in _NEW_PROBS + ("drone_min_cover", "min_visible_fraction"):
            v = getattr(self, k)
            if not 0.0 <= float(v) <= 1.0:
                raise ValueError(f"augment.{k} = {v!r}: expected a number in [0, 1]")
        for k in _RANGES:
            v = getattr(self, k)
            if len(v) != 2 or not float(v[0]) <= float(v[1]):
                raise ValueError(f"augment.{k} = {list(v)!r}: expected [low, high] with low <= high")
        for k, lo, hi in (("drone_distance_m", 1e-6, np.inf), ("drone_focal", 1e-6, np.inf), ("drone_window_m", 1e-6, np.inf),
                          ("jpeg_quality", 1, 100), ("compress_downscale", 0.05, 1), ("gamma", 1e-6, np.inf)):
            v = getattr(self, k)
            if not (lo <= float(v[0]) and float(v[1]) <= hi):
                raise ValueError(f"augment.{k} = {list(v)!r}: expected values in [{lo:g}, {hi:g}]")
        if self.cut_labels not in CUT_LABELS:
            raise ValueError(f"augment.cut_labels = {self.cut_labels!r}: expected one of {list(CUT_LABELS)}")
        if int(self.drone_tries) < 1:
            raise ValueError(f"augment.drone_tries = {self.drone_tries!r}: expected an integer >= 1")

    @classmethod
    def from_dict(cls, d: dict | None) -> "AugmentConfig":
        d = dict(d or {})
        unknown = set(d) - set(cls.__dataclass_fields__)
        if unknown:
            raise ValueError(f"augment: unknown keys {sorted(unknown)}; expected some of {sorted(cls.__dataclass_fields__)}")
        for k in _RANGES:
            if k in d:
                try:
                    d[k] = tuple(float(v) for v in d[k])
                except (TypeError, ValueError):
                    raise ValueError(f"augment.{k} = {d[k]!r}: expected [low, high] numbers") from None
        return cls(**d)


def hflip(image: np.ndarray, quads: np.ndarray, visible: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Mirror an image and its quads, keeping CORNER_ORDER meaningful (x -> W - x, then swap
    left and right corners)."""
    w = image.shape[1]
    q = np.asarray(quads, np.float32).reshape(-1, 4, 2).copy()
    q[..., 0] = w - q[..., 0]
    perm = list(HFLIP_CORNER_PERM)
    return np.ascontiguousarray(image[:, ::-1]), q[:, perm], None if visible is None else np.asarray(visible)[:, perm]


def rescale_and_crop(image: np.ndarray, quads: np.ndarray, size: int, rng: np.random.Generator, window_width: tuple[float, float], max_upscale: float) -> tuple[np.ndarray, np.ndarray]:
    """Scale so the median window width is log-uniform in ``window_width``, then a random
    ``size`` x ``size`` crop (zero padding where the image is smaller)."""
    h, w = image.shape[:2]
    med = dv.median_window_width(quads)
    if med > 0:
        target = float(np.exp(rng.uniform(np.log(window_width[0]), np.log(window_width[1]))))
        s = target / med
    else:  # no window: show the image at about the crop size
        s = size / max(h, w) * float(rng.uniform(0.8, 2.0))
    s = float(np.clip(s, 0.05, max_upscale))
    nw, nh = max(1, int(round(w * s))), max(1, int(round(h * s)))
    img = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR)
    q = quads * np.array([nw / w, nh / h], np.float32)
    # Crop origin: anywhere the crop stays inside (or, if smaller, the image anywhere in the crop).
    x0 = int(rng.integers(0, nw - size + 1)) if nw >= size else -int(rng.integers(0, size - nw + 1))
    y0 = int(rng.integers(0, nh - size + 1)) if nh >= size else -int(rng.integers(0, size - nh + 1))
    out = np.zeros((size, size, 3), np.uint8)
    sx0, sy0 = max(x0, 0), max(y0, 0)
    sx1, sy1 = min(x0 + size, nw), min(y0 + size, nh)
    out[sy0 - y0 : sy1 - y0, sx0 - x0 : sx1 - x0] = img[sy0:sy1, sx0:sx1]
    return out, q - np.array([x0, y0], np.float32)


class TrainAugment:
    """Callable ``(image, quads, rng) -> (image SxSx3, quads (N, 4, 2), visible (N, 4))``."""

    def __init__(self, cfg: AugmentConfig | dict | None = None) -> None:
        self.cfg = cfg if isinstance(cfg, AugmentConfig) else AugmentConfig.from_dict(cfg)
        c = self.cfg
        self.pipeline = A.Compose(
            [*self._geometric(c), *self._photometric(c)],
            keypoint_params=A.KeypointParams(format="xy", remove_invisible=False),
        )
        # Drone views: the camera already rolls, shifts and tilts; the affine / perspective ops
        # would add black borders where labels cut by the frame are wrong (unless drone_affine).
        self.view_pipeline = A.Compose(self._photometric(c))

    @staticmethod
    def _geometric(c: AugmentConfig) -> list:
        return [
            A.Affine(
                scale=c.scale, rotate=(-c.rotate, c.rotate), translate_percent=(-c.shift, c.shift),
                border_mode=cv2.BORDER_CONSTANT, fill=0, p=c.affine_p,
            ),
            A.Perspective(scale=c.perspective, keep_size=True, border_mode=cv2.BORDER_CONSTANT, fill=0, p=c.perspective_p),
        ]

    @staticmethod
    def _photometric(c: AugmentConfig) -> list:
        return [
            A.ColorJitter(brightness=c.brightness, contrast=c.contrast, saturation=c.saturation, hue=c.hue, p=c.color_p),
            A.OneOf([A.GaussianBlur(blur_limit=(3, 5)), A.MotionBlur(blur_limit=(3, 7))], p=c.blur_p),
        ]

    def __call__(self, image: np.ndarray, quads: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.cfg
        quads = np.asarray(quads, np.float32).reshape(-1, 4, 2)
        view = None
        if c.drone_p > 0 and rng.random() < c.drone_p:  # no draw when off: the old stream is kept
            view = drone_crop(image, quads, c, rng)
        img, q = view if view is not None else rescale_and_crop(image, quads, c.output_size, rng, c.window_width, c.max_upscale)
        if view is None or c.drone_affine:
            self.pipeline.set_random_seed(int(rng.integers(0, 2**31 - 1)))
            res = self.pipeline(image=img, keypoints=q.reshape(-1, 2))
            img = res["image"]
            q = np.asarray(res["keypoints"], np.float32)[:, :2].reshape(-1, 4, 2)
        else:  # colour and blur only: the quads stay as the camera put them
            self.view_pipeline.set_random_seed(int(rng.integers(0, 2**31 - 1)))
            img = self.view_pipeline(image=img)["image"]
        if rng.random() < c.hflip_p:
            img, q, _ = hflip(img, q)
        s = c.output_size
        if c.cut_labels == "visible":
            q, _ = dv.clip_to_visible(q, s, c.min_visible_fraction)
        visible = (q[..., 0] >= 0) & (q[..., 0] < s) & (q[..., 1] >= 0) & (q[..., 1] < s)
        keep = visible.any(1)
        img = apply_photometric_degradations(np.ascontiguousarray(img), c, rng)
        return np.ascontiguousarray(img), q[keep], visible[keep]


def drone_crop(image: np.ndarray, quads: np.ndarray, cfg: AugmentConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray] | None:
    """A pinhole drone view of the facade image (S x S) and its quads, or None when none of
    ``drone_tries`` views sees enough of the facade (``drone_min_cover``), no horizon and, if the
    image has windows, at least one window centre."""
    c, s = cfg, cfg.output_size
    hw = image.shape[:2]
    for _ in range(int(c.drone_tries)):
        v = dv.sample_view(rng, hw, quads, s, distance_m=c.drone_distance_m, pitch_deg=c.drone_pitch_deg,
                           yaw_deg=c.drone_yaw_deg, roll_deg=c.drone_roll_deg, focal=c.drone_focal,
                           window_m=c.drone_window_m, window_width=c.window_width, max_upscale=c.max_upscale)
        if dv.view_coverage(v.homography, hw, s) < max(c.drone_min_cover, 1e-9):
            continue
        q, _ = dv.project_quads(v.homography, quads)
        centres = q.mean(1)
        if len(quads) and not ((centres >= 0) & (centres < s)).all(1).any():
            continue  # the view missed every window (sky above the roof, bare wall): draw again
        return dv.warp_view(image, v.homography, s, dv.fill_colour(rng)), q
    return None


def apply_photometric_degradations(image: np.ndarray, cfg: AugmentConfig, rng: np.random.Generator) -> np.ndarray:
    """The photometric degradations of ``cfg`` that fire, in camera order (exposure, grading,
    contrast, blur, sensor noise, then the encoder); draws nothing from ``rng`` when all are off."""
    c, img = cfg, image

    def fires(p: float) -> bool:
        return p > 0 and rng.random() < p

    def u(r: tuple[float, float]) -> float:
        return float(rng.uniform(r[0], r[1]))

    if fires(c.exposure_p):
        img = dv.exposure(img, u(c.exposure_ev), u(c.gamma))
    if fires(c.overcast_p):
        img = dv.overcast(img, u(c.overcast_strength))
    if fires(c.low_contrast_p):
        img = dv.low_contrast(img, u(c.low_contrast))
    if fires(c.motion_blur_p):
        img = dv.motion_blur(img, u(c.motion_blur_px), u((0.0, 180.0)))
    if fires(c.defocus_p):
        img = dv.defocus_blur(img, u(c.defocus_px))
    if fires(c.noise_p):
        img = dv.sensor_noise(img, rng, u(c.noise_sigma))
    if fires(c.compress_p):
        img = dv.compress(img, int(round(u(c.jpeg_quality))), u(c.compress_downscale))
    return img
