"""Letterbox: an original image resized (aspect kept) and padded right/bottom to the network input."""
from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np


@dataclass  # not frozen: Lightning's batch transfer rebuilds dataclasses field by field
class Letterbox:
    """Resize (per-axis scale) + right/bottom padding from an original image to network input."""

    orig_h: int
    orig_w: int
    scale_x: float
    scale_y: float
    in_h: int  # resized content size
    in_w: int
    pad_h: int  # padded network input size
    pad_w: int

    def to_input(self, quads: np.ndarray) -> np.ndarray:
        return np.asarray(quads, np.float32) * np.array([self.scale_x, self.scale_y], np.float32)

    def to_original(self, quads: np.ndarray) -> np.ndarray:
        return np.asarray(quads, np.float32) / np.array([self.scale_x, self.scale_y], np.float32)


def make_letterbox(h: int, w: int, long_side: int, pad_multiple: int = 32) -> Letterbox:
    if h <= 0 or w <= 0:
        raise ValueError(f"image of size {h}x{w}: expected a non-empty image")
    s = long_side / max(h, w)
    in_w, in_h = max(1, int(round(w * s))), max(1, int(round(h * s)))
    pad_w = -(-in_w // pad_multiple) * pad_multiple
    pad_h = -(-in_h // pad_multiple) * pad_multiple
    return Letterbox(h, w, in_w / w, in_h / h, in_h, in_w, pad_h, pad_w)


def apply_letterbox(image: np.ndarray, lb: Letterbox) -> np.ndarray:
    """HxWx3 uint8 -> (pad_h, pad_w, 3) uint8, resized then zero-padded right and bottom."""
    interp = cv2.INTER_AREA if lb.scale_x < 1 else cv2.INTER_LINEAR
    resized = cv2.resize(image, (lb.in_w, lb.in_h), interpolation=interp)
    out = np.zeros((lb.pad_h, lb.pad_w, 3), np.uint8)
    out[: lb.in_h, : lb.in_w] = resized
    return out


def to_rgb3(image: np.ndarray) -> np.ndarray:
    """Grayscale (HxW or HxWx1) and RGBA images -> HxWx3 uint8 RGB."""
    img = np.asarray(image)
    if img.ndim == 2:
        img = img[..., None]
    if img.ndim != 3 or img.shape[2] not in (1, 3, 4):
        raise ValueError(f"image of shape {img.shape}: expected HxW, HxWx1, HxWx3 or HxWx4")
    if img.shape[2] == 1:
        img = np.repeat(img, 3, axis=2)
    elif img.shape[2] == 4:
        img = img[..., :3]
    if img.dtype != np.uint8:
        raise ValueError(f"image dtype {img.dtype}: expected uint8")
    return np.ascontiguousarray(img)
