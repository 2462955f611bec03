"""Image files: the extensions read everywhere, the size from the header alone, RGB decoding."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

IMAGE_EXTS: tuple[str, ...] = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")


def image_size(path: str | Path) -> tuple[int, int]:
    """(height, width) from the file header only (no decoding); OSError when unreadable."""
    try:
        with Image.open(path) as im:
            w, h = im.size
    except Exception as e:  # PIL raises several types for bad files
        raise OSError(f"{path}: unreadable image ({type(e).__name__}: {e})") from e
    return int(h), int(w)


def read_rgb(path: str | Path) -> np.ndarray | None:
    """HxWx3 uint8 RGB, or None when the file cannot be decoded.

    EXIF orientation is ignored on purpose: annotations refer to the stored pixel grid, which is
    also what :func:`image_size` reports.
    """
    img = cv2.imread(str(path), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None:
        return None
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)
