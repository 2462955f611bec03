"""Image files: the extensions read everywhere, the size from the header alone, RGB decoding, and
the one PNG/JPEG writer (encoded in memory, then written atomically)."""
from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from windowcount.atomic_io import atomic_write_bytes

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


_JPEG_SUFFIXES = (".jpg", ".jpeg")


def write_image_atomic(path: str | Path, image: np.ndarray, *, order: str, jpeg_quality: int = 92,
                       png_compression: int | None = None) -> Path:
    """Encode ``image`` (HxWx3 uint8 in channel ``order`` "rgb" or "bgr", or HxW grey) as PNG or
    JPEG, chosen by ``path``'s suffix, then write it atomically. Returns ``path``.

    ValueError for another suffix or order; OSError naming ``path`` when encoding fails (OpenCV
    reports that by a False flag or by an exception, depending on the input)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".png", *_JPEG_SUFFIXES):
        raise ValueError(f"{path}: cannot write an image with suffix {path.suffix!r} (expected .png, .jpg or .jpeg)")
    if order not in ("rgb", "bgr"):
        raise ValueError(f"{path}: channel order must be 'rgb' or 'bgr', got {order!r}")
    if suffix in _JPEG_SUFFIXES:
        params = [cv2.IMWRITE_JPEG_QUALITY, int(jpeg_quality)]
    else:
        params = [] if png_compression is None else [cv2.IMWRITE_PNG_COMPRESSION, int(png_compression)]
    try:
        img = np.asarray(image)
        if order == "rgb" and img.ndim == 3 and img.shape[2] == 3:
            img = cv2.cvtColor(img, cv2.COLOR_RGB2BGR)
        ok, buf = cv2.imencode(suffix, img, params)
    except cv2.error as e:
        raise OSError(f"{path}: {suffix[1:].upper()} encoding failed ({getattr(e, 'err', None) or e})") from e
    if not ok:
        raise OSError(f"{path}: {suffix[1:].upper()} encoding failed")
    return atomic_write_bytes(path, buf.tobytes())
