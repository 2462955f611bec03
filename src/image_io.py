"""Image files: the extensions read everywhere, the size from the header alone, RGB decoding, and
the one PNG/JPEG writer (encoded in memory, then written atomically).

Every read goes through one gate (:func:`image_size`, :func:`decode_rgb`, :func:`read_rgb`): the
header must parse, its pixel count must be within :func:`max_image_pixels` (checked before any
pixel is decoded: a 400 KB PNG can claim 20000x20000 pixels, 1.2 GB decoded) and the file must
reach its format's end marker (JPEG EOI, PNG IEND): a file cut off in transfer decodes without
error into mostly grey pixels under labels that no longer match it.
"""
from __future__ import annotations

import io
import os
import re
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

from windowcount.atomic_io import atomic_write_bytes

IMAGE_EXTS: tuple[str, ...] = (".jpg", ".jpeg", ".png", ".bmp", ".tif", ".tiff", ".webp")

# The pixel limit: the environment variable wins over the module constant (tests and embedding
# code may set either). 100 Mpx: a 12k x 8k survey photo passes, decoding takes 300 MB.
MAX_IMAGE_PIXELS: int = 100_000_000
MAX_IMAGE_PIXELS_ENV = "WINDOWCOUNT_MAX_IMAGE_PIXELS"
# How far before the end of the file the end marker may sit (padding some writers append).
_END_MARKER_WINDOW = 4096


class UnreadableImage(OSError):
    """An image file that cannot be read; the message names the file and why."""


class ImageTooLarge(UnreadableImage):
    """The header's pixel count is over :func:`max_image_pixels`."""


class TruncatedImage(UnreadableImage):
    """The file ends before its format's end marker (cut off while copying or downloading)."""


def max_image_pixels() -> int:
    """The pixel limit in force: ``$WINDOWCOUNT_MAX_IMAGE_PIXELS`` if set, else ``MAX_IMAGE_PIXELS``."""
    raw = os.environ.get(MAX_IMAGE_PIXELS_ENV)
    if raw is None or not raw.strip():
        return int(MAX_IMAGE_PIXELS)
    try:
        value = int(raw.strip().replace("_", ""))
    except ValueError:
        value = 0
    if value <= 0:
        raise ValueError(f"{MAX_IMAGE_PIXELS_ENV}={raw!r}: expected a positive integer number of pixels")
    return value


# PIL's own decompression-bomb check (a warning above 89 Mpx, an error above 179 Mpx) is switched
# off while we open a file with PIL, so that one limit (ours, checked right after the header)
# holds everywhere and the error can name the size. The lock keeps two of our reads from racing
# on PIL's module-level setting; a forked child (DataLoader worker) gets a fresh lock and PIL's
# setting back, in case the fork came in the middle of a read.
_PIL_LOCK = threading.Lock()
_pil_saved: list[int | None] = []  # PIL's setting while it is switched off


@contextmanager
def _pil_without_bomb_check() -> Iterator[None]:
    with _PIL_LOCK:
        _pil_saved.append(Image.MAX_IMAGE_PIXELS)
        Image.MAX_IMAGE_PIXELS = None
        try:
            yield
        finally:
            Image.MAX_IMAGE_PIXELS = _pil_saved.pop()


def _after_fork_in_child() -> None:
    global _PIL_LOCK
    _PIL_LOCK = threading.Lock()
    if _pil_saved:
        Image.MAX_IMAGE_PIXELS = _pil_saved[0]
        _pil_saved.clear()


if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=_after_fork_in_child)


def _open_header(path: Path) -> tuple[int, int, str]:
    """(width, height, PIL format) from the header; UnreadableImage naming the file."""
    try:
        with _pil_without_bomb_check(), Image.open(path) as im:
            w, h = im.size
            fmt = str(im.format or "")
    except Exception as e:  # PIL raises several types for bad files
        raise UnreadableImage(f"{path}: unreadable image ({type(e).__name__}: {e})") from e
    return int(w), int(h), fmt


def _check_pixels(path: Path, w: int, h: int) -> None:
    limit = max_image_pixels()
    if w * h > limit:
        raise ImageTooLarge(
            f"{path}: {w}x{h} = {w * h} pixels, over the limit of {limit} pixels "
            f"(about {w * h * 3 / 1e9:.1f} GB decoded); raise it with {MAX_IMAGE_PIXELS_ENV}=N if the image is genuine"
        )


_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_END = b"IEND\xaeB`\x82"  # the IEND chunk's type and its (fixed) CRC
_JPEG_EOI = b"\xff\xd9"
# a marker after entropy-coded data: 0xFF then anything but stuffing (00), RSTn (D0-D7) or fill (FF)
_JPEG_MARKER = re.compile(rb"\xff[^\x00\xd0-\xd7\xff]")


def _tail_has_end_marker(path: Path) -> str | None:
    """Cheap check (reads only the end of the file): the format's end marker near the end.
    Returns the format name when it is missing, None when present or the format has none we check."""
    with open(path, "rb") as f:
        head = f.read(8)
        size = f.seek(0, io.SEEK_END)
        f.seek(max(0, size - _END_MARKER_WINDOW))
        tail = f.read()
    if head.startswith(b"\xff\xd8"):
        return None if _JPEG_EOI in tail else "JPEG"
    if head.startswith(_PNG_SIGNATURE):
        return None if _PNG_END in tail else "PNG"
    return None


def _jpeg_complete(data: bytes) -> bool:
    """Walk the JPEG's segments to its EOI marker; False when the data ends before it."""
    n, pos = len(data), 2
    while pos < n:
        if data[pos] != 0xFF:  # stray bytes between segments (decoders skip them): find the next marker
            m = _JPEG_MARKER.search(data, pos)
            if m is None:
                return False
            pos = m.start()
        while pos < n and data[pos] == 0xFF:  # fill bytes
            pos += 1
        if pos >= n:
            return False
        marker = data[pos]
        pos += 1
        if marker == 0xD9:
            return True
        if 0xD0 <= marker <= 0xD7 or marker == 0x01:  # standalone markers
            continue
        if pos + 2 > n:
            return False
        pos += struct.unpack(">H", data[pos:pos + 2])[0]
        if pos > n:
            return False
        if marker == 0xDA:  # start of scan: entropy-coded data runs to the next real marker
            m = _JPEG_MARKER.search(data, pos)
            if m is None:
                return False
            pos = m.start()
    return False


def _png_complete(data: bytes) -> bool:
    """Walk the PNG's chunks to IEND; False when a chunk runs past the end of the data."""
    n, pos = len(data), len(_PNG_SIGNATURE)
    while pos + 8 <= n:
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        pos += 12 + length
        if pos > n:
            return False
        if kind == b"IEND":
            return True
    return False


def _check_complete(path: Path, data: bytes, fmt: str) -> None:
    """TruncatedImage when the bytes stop before the format's end (JPEG, PNG: by their structure;
    other formats: PIL decodes them fully, and raises on missing data)."""
    if data.startswith(b"\xff\xd8"):
        ok, name = _jpeg_complete(data), "JPEG"
    elif data.startswith(_PNG_SIGNATURE):
        ok, name = _png_complete(data), "PNG"
    else:
        try:
            with _pil_without_bomb_check(), Image.open(io.BytesIO(data)) as im:
                im.load()  # size already checked against our limit
        except Exception as e:  # PIL: OSError "image file is truncated", SyntaxError, ...
            raise TruncatedImage(f"{path}: truncated or corrupt {fmt or 'image'} file ({type(e).__name__}: {e})") from e
        return
    if not ok:
        raise TruncatedImage(f"{path}: truncated {name} file (its data ends before the {name} end marker; "
                             f"{len(data)} bytes); re-copy or re-download it")


def image_size(path: str | Path) -> tuple[int, int]:
    """(height, width) from the file header only (no decoding), after the pixel limit and a check
    that the file reaches its end marker (reads its last few KB). OSError (an
    :class:`UnreadableImage`) naming the file otherwise."""
    path = Path(path)
    w, h, _ = _open_header(path)
    _check_pixels(path, w, h)
    try:
        missing = _tail_has_end_marker(path)
    except OSError as e:
        raise UnreadableImage(f"{path}: unreadable image ({e})") from e
    if missing:
        raise TruncatedImage(f"{path}: truncated {missing} file (no {missing} end marker at its end); "
                             f"re-copy or re-download it")
    return h, w


def decode_rgb(path: str | Path) -> np.ndarray:
    """HxWx3 uint8 RGB; :class:`UnreadableImage` (an OSError) naming the file and the reason
    (over the pixel limit, truncated, not decodable) otherwise.

    EXIF orientation is ignored on purpose: annotations refer to the stored pixel grid, which is
    also what :func:`image_size` reports.
    """
    path = Path(path)
    w, h, fmt = _open_header(path)
    _check_pixels(path, w, h)  # before a byte of pixel data is decoded
    try:
        data = path.read_bytes()
    except OSError as e:
        raise UnreadableImage(f"{path}: unreadable image ({e})") from e
    _check_complete(path, data, fmt)
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR | cv2.IMREAD_IGNORE_ORIENTATION)
    if img is None:
        raise UnreadableImage(f"{path}: image cannot be decoded")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


def read_rgb(path: str | Path) -> np.ndarray | None:
    """:func:`decode_rgb`, or None when the file cannot be read for any reason (use
    :func:`decode_rgb` to report why)."""
    try:
        return decode_rgb(path)
    except OSError:
        return None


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
