"""Training augmentation for window quads: rescale + crop, then albumentations, then a label-aware flip.

Order: (1) rescale the image so its median window is a random 20-100 px wide, (2) crop (or pad) a
square ``output_size`` patch at a random place, (3) albumentations 2.0.8 on image + corners as
keypoints with ``remove_invisible=False`` (affine rotate/scale/shift, perspective warps that mimic
a drone's pitch, colour jitter, blur), (4) horizontal flip done here, because albumentations
flips keypoint coordinates but never swaps their labels: after a flip the old top-left corner is
the new top-right one, so the corners are re-indexed with ``HFLIP_CORNER_PERM``.
Corners that leave the crop are kept, flagged invisible.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import albumentations as A  # noqa: E402
import cv2  # noqa: E402
import numpy as np  # noqa: E402

from windowcount.structures import HFLIP_CORNER_PERM  # noqa: E402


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

    @classmethod
    def from_dict(cls, d: dict | None) -> "AugmentConfig":
        d = dict(d or {})
        for k in ("window_width", "scale", "perspective"):
            if k in d:
                d[k] = tuple(float(v) for v in d[k])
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
    if len(quads):
        widths = quads[..., 0].max(1) - quads[..., 0].min(1)
        med = float(np.median(widths[widths > 0])) if (widths > 0).any() else 0.0
    else:
        med = 0.0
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
            [
                A.Affine(
                    scale=c.scale, rotate=(-c.rotate, c.rotate), translate_percent=(-c.shift, c.shift),
                    border_mode=cv2.BORDER_CONSTANT, fill=0, p=c.affine_p,
                ),
                A.Perspective(scale=c.perspective, keep_size=True, border_mode=cv2.BORDER_CONSTANT, fill=0, p=c.perspective_p),
                A.ColorJitter(brightness=c.brightness, contrast=c.contrast, saturation=c.saturation, hue=c.hue, p=c.color_p),
                A.OneOf([A.GaussianBlur(blur_limit=(3, 5)), A.MotionBlur(blur_limit=(3, 7))], p=c.blur_p),
            ],
            keypoint_params=A.KeypointParams(format="xy", remove_invisible=False),
        )

    def __call__(self, image: np.ndarray, quads: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        c = self.cfg
        quads = np.asarray(quads, np.float32).reshape(-1, 4, 2)
        img, q = rescale_and_crop(image, quads, c.output_size, rng, c.window_width, c.max_upscale)
        self.pipeline.set_random_seed(int(rng.integers(0, 2**31 - 1)))
        res = self.pipeline(image=img, keypoints=q.reshape(-1, 2))
        img = res["image"]
        q = np.asarray(res["keypoints"], np.float32)[:, :2].reshape(-1, 4, 2)
        if rng.random() < c.hflip_p:
            img, q, _ = hflip(img, q)
        s = c.output_size
        visible = (q[..., 0] >= 0) & (q[..., 0] < s) & (q[..., 1] >= 0) & (q[..., 1] < s)
        keep = visible.any(1)
        return np.ascontiguousarray(img), q[keep], visible[keep]
