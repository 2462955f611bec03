"""The pictures report.html shows beside count.json's numbers, from the frames (pure over arrays):
each counted window's best views (:func:`best_views`, :func:`window_crop`) and a small copy of
every frame (:func:`thumbnail`), so the page stays light and needs no frame from the flight folder.
"""
from __future__ import annotations

import cv2
import numpy as np

__all__ = ["best_views", "window_crop", "thumbnail", "jpeg_bytes", "CROP_SIDE", "THUMB_SIDE"]

CROP_SIDE = 200  # px, long side of a window's crop: its grille and frame show
THUMB_SIDE = 480  # px, long side of a frame on the page: boxes can be drawn on it by hand


def best_views(labels: np.ndarray, scores: np.ndarray, boxes: np.ndarray, frame_size: tuple[int, int],
               n_windows: int, per_window: int = 3, border_px: float = 2.0) -> list[np.ndarray]:
    """For each counted window 0..``n_windows``-1, the indices of its boxes (``labels`` (M,): the
    window of every box, -1 none) to show: whole boxes (not touching the border of the
    ``frame_size`` (width, height) frame) before cut ones, then by score, at most ``per_window``."""
    labels = np.asarray(labels, np.int64).reshape(-1)
    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    w, h = frame_size
    cut = (b[:, 0] <= border_px) | (b[:, 1] <= border_px) | (b[:, 2] >= w - border_px) | (b[:, 3] >= h - border_px)
    order = np.lexsort((-np.asarray(scores, np.float64).reshape(-1), cut, labels))  # by window, whole first, best score
    order = order[labels[order] >= 0]
    lab = labels[order]
    starts = np.searchsorted(lab, np.arange(n_windows))
    ends = np.searchsorted(lab, np.arange(n_windows), side="right")
    return [order[s:min(e, s + per_window)] for s, e in zip(starts, ends)]


def window_crop(image: np.ndarray, box: np.ndarray, max_side: int = CROP_SIDE, margin: float = 0.3) -> np.ndarray:
    """The window ``box`` (x1, y1, x2, y2 pixels) cut out of ``image`` with ``margin`` of its size
    around it (the wall shows it is a window), scaled to at most ``max_side``."""
    x1, y1, x2, y2 = (float(v) for v in box)
    mx, my = margin * (x2 - x1), margin * (y2 - y1)
    hgt, wid = image.shape[:2]
    a, b = int(np.clip(np.floor(x1 - mx), 0, wid - 1)), int(np.clip(np.floor(y1 - my), 0, hgt - 1))
    c, d = int(np.clip(np.ceil(x2 + mx), a + 1, wid)), int(np.clip(np.ceil(y2 + my), b + 1, hgt))
    return thumbnail(image[b:d, a:c], max_side)


def thumbnail(image: np.ndarray, max_side: int = THUMB_SIDE) -> np.ndarray:
    """``image`` scaled down (never up) to at most ``max_side`` on its long side."""
    hgt, wid = image.shape[:2]
    s = min(1.0, max_side / max(hgt, wid, 1))
    if s >= 1.0:
        return np.ascontiguousarray(image)
    return cv2.resize(image, (max(1, round(wid * s)), max(1, round(hgt * s))), interpolation=cv2.INTER_AREA)


def jpeg_bytes(rgb: np.ndarray, quality: int = 82) -> bytes:
    """``rgb`` (H, W, 3) uint8 as JPEG file bytes."""
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(np.ascontiguousarray(rgb), cv2.COLOR_RGB2BGR),
                           [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise ValueError(f"JPEG encoding failed for an image of shape {rgb.shape}")
    return buf.tobytes()
