"""The telemetry a DJI drone writes beside its video: ``DJI_0001.SRT``, one subtitle block per
video frame (pure parsing: text in, arrays out; :func:`read_srt` reads the file).

Both forms DJI writes are read::

    1
    00:00:00,000 --> 00:00:00,033
    <font size="28">FrameCnt: 1, DiffTime: 33ms
    2023-05-01 12:00:00.123
    [iso: 100] [shutter: 1/500.0] [fnum: 2.8] [ev: 0] [focal_len: 24.00] [latitude: 48.84]
    [longitude: 2.35] [rel_alt: 1.300 abs_alt: 520.123] [ct: 5500] </font>

and the older one, ``SrtCnt : 1``, ``[focal_len : 240]`` (tenths of a millimetre: an integer of
100 or more with no decimal point), ``[longtitude : 2.35]`` (sic), ``[altitude: 520.1]``. The
height is ``rel_alt`` (metres above take-off); a file with only an absolute altitude gives
heights above its first block, and says so. ``focal_len`` is the 35 mm equivalent focal length.
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from windowcount.flights.record import FlightError

__all__ = ["SrtTrack", "parse_srt", "read_srt", "focal_35mm_to_px"]

_TIME = re.compile(r"(\d+):(\d\d):(\d\d)[,.](\d{1,3})\s*-->\s*(\d+):(\d\d):(\d\d)[,.](\d{1,3})")
_PAIR = re.compile(r"([A-Za-z_]+)\s*:\s*([-+]?\d+(?:\.\d+)?)")
_DIAGONAL_35MM = 43.27  # mm, the diagonal of a 36 x 24 mm frame


@dataclass(frozen=True)
class SrtTrack:
    """Per subtitle block (one per video frame), in the file's order: ``frame`` (FrameCnt, from
    1), ``start_s`` / ``end_s``, ``height_m``, ``latitude`` / ``longitude`` (NaN where absent or
    0, 0), ``focal_35mm`` (mm, NaN where absent); ``notes``: what the reader assumed."""

    path: Path | None
    frame: np.ndarray
    start_s: np.ndarray
    end_s: np.ndarray
    height_m: np.ndarray
    latitude: np.ndarray
    longitude: np.ndarray
    focal_35mm: np.ndarray
    notes: list[str] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.frame)

    @property
    def gps(self) -> tuple[float, float] | None:
        """The median fix (latitude, longitude), None when no block has one."""
        ok = np.isfinite(self.latitude) & np.isfinite(self.longitude)
        return (float(np.median(self.latitude[ok])), float(np.median(self.longitude[ok]))) if ok.any() else None

    @property
    def focal_35mm_median(self) -> float | None:
        ok = np.isfinite(self.focal_35mm)
        return float(np.median(self.focal_35mm[ok])) if ok.any() else None


def focal_35mm_to_px(focal_35mm: float, width: int, height: int) -> float:
    """The focal length in pixels of a ``width`` x ``height`` frame from the 35 mm equivalent
    focal length (the diagonal rule: f35 / 43.27 mm = fx / the frame's diagonal in pixels)."""
    return float(focal_35mm) * math.hypot(width, height) / _DIAGONAL_35MM


def _seconds(h: str, m: str, s: str, ms: str) -> float:
    return int(h) * 3600 + int(m) * 60 + int(s) + int(ms.ljust(3, "0")) / 1000.0


def parse_srt(text: str, path: Path | None = None) -> SrtTrack:
    """The blocks of a DJI SRT file's ``text`` (see the module docstring); a file with no block
    that holds a time range and a height is a :class:`FlightError` naming ``path`` and the form."""
    where = path if path is not None else "SRT text"
    lines = text.lstrip("\ufeff").replace("\r\n", "\n").replace("\r", "\n").split("\n")
    blocks: list[tuple[int, list[str]]] = []  # (line number of the time range, the block's lines)
    for i, ln in enumerate(lines):
        if _TIME.search(ln):
            blocks.append((i + 1, [ln]))
        elif blocks and ln.strip():
            blocks[-1][1].append(ln)
    rows = []
    tenths = False
    for lineno, blk in blocks:
        t = _TIME.search(blk[0]).groups()
        body = " ".join(blk[1:])
        vals: dict[str, str] = {}
        for k, v in _PAIR.findall(re.sub(r"<[^>]*>", " ", body)):
            vals.setdefault(k.lower(), v)
        focal = vals.get("focal_len")
        if focal is not None and "." not in focal and float(focal) >= 100:
            tenths = True  # the older form: tenths of a millimetre
        rows.append((lineno, _seconds(*t[:4]), _seconds(*t[4:]), vals))
    notes: list[str] = []
    if not rows:
        raise FlightError(f"{where}: no subtitle block (a line 'HH:MM:SS,mmm --> HH:MM:SS,mmm' followed by "
                          "[rel_alt: ...] telemetry); expected a DJI .SRT file")

    def col(*keys: str) -> np.ndarray:
        return np.array([next((float(v[k]) for k in keys if k in v), math.nan) for _, _, _, v in rows], np.float64)

    frame = col("framecnt", "srtcnt")
    if np.isnan(frame).all():
        frame = np.arange(1, len(rows) + 1, dtype=np.float64)
    elif np.isnan(frame).any():
        bad = rows[int(np.flatnonzero(np.isnan(frame))[0])][0]
        raise FlightError(f"{where}:{bad}: a subtitle block without FrameCnt among blocks with one")
    height = col("rel_alt")
    if np.isnan(height).all():
        absolute = col("abs_alt", "altitude")
        if np.isnan(absolute).all():
            raise FlightError(f"{where}: no height in any block; expected [rel_alt: METRES ...] (or [altitude: ...]) "
                              "in each block, as DJI writes")
        height = absolute - absolute[np.isfinite(absolute)][0]
        notes.append(f"{where}: no rel_alt; heights are the absolute altitude less the first block's")
    if np.isnan(height).any():
        bad = rows[int(np.flatnonzero(np.isnan(height))[0])][0]
        raise FlightError(f"{where}:{bad}: a subtitle block without a height ([rel_alt: METRES]) among blocks with one")
    lat, lon = col("latitude"), col("longitude", "longtitude")
    none = (lat == 0) & (lon == 0)  # a receiver without a fix writes 0, 0
    lat[none], lon[none] = math.nan, math.nan
    focal = col("focal_len") / (10.0 if tenths else 1.0)
    if tenths:
        notes.append(f"{where}: focal_len in tenths of a millimetre (the older DJI form)")
    return SrtTrack(path, frame.astype(np.int64), np.array([r[1] for r in rows]), np.array([r[2] for r in rows]),
                    height, lat, lon, focal, notes)


def read_srt(path: str | Path) -> SrtTrack:
    """:func:`parse_srt` of the file ``path`` (UTF-8, or Latin-1 when it is not)."""
    path = Path(path)
    if not path.is_file():
        raise FlightError(f"{path}: no such telemetry file (a DJI .SRT beside the video, or telemetry=FILE)")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        text = data.decode("latin-1")
    return parse_srt(text, path)
