"""The one reader and writer of per-image window CSVs (``count.py detections=FILE``, ``predict``).

Form written (header row, one window per row, boxes in the image's pixels)::

    image,x1,y1,x2,y2,score,source
    frame_001.png,10.000,20.000,40.000,60.000,0.91,model

Read: the header is optional, ``score`` (default 1) and ``source`` (default ``given``) too, and
corners may come in any order (``x1 > x2`` is swapped). Rows with non-finite boxes are dropped
with a warning naming their lines; a score outside [0, 1] (or NaN) is an error naming its
line. The earlier system's headerless form (one row per line of a flight's telemetry log,
groups of ``x1,y1,x2,y2`` padded with ``nan``) is recognised by a numeric first field; it
names no image, so only a flight can map it
(:func:`windowcount.flights.flight.read_detections`).
"""
from __future__ import annotations

import csv
import io
import warnings
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np

from windowcount.atomic_io import atomic_write_text
from windowcount.structures import Detections, boxes_to_quads
from windowcount.text_io import read_text

__all__ = [
    "HEADER",
    "FORM",
    "DetectionsCSVError",
    "DetectionsCSVWarning",
    "CsvBoxes",
    "read_lines",
    "is_legacy",
    "parse_plain",
    "parse_legacy",
    "to_detections",
    "check_for_frames",
    "read_detections_csv",
    "format_detections_csv",
    "write_detections_csv",
]

HEADER = ("image", "x1", "y1", "x2", "y2", "score", "source")
FORM = "image,x1,y1,x2,y2[,score[,source]]"
DEFAULT_SOURCE = "given"


class DetectionsCSVError(ValueError):
    """A detections CSV that cannot be read; the message names the file and line."""


class DetectionsCSVWarning(UserWarning):
    """Rows of a detections CSV were dropped (always named)."""


@dataclass(frozen=True)
class CsvBoxes:
    """The windows of a CSV before any name is matched to an image.

    ``images``: the image field of each window as written (stripped; empty in the legacy form).
    ``line``: the 1-based line each window came from. ``boxes``: (N, 4) float64, corners
    ordered. ``non_finite_lines``: lines dropped for a non-finite box (plain form only; the
    legacy form pads with ``nan`` on purpose).
    """

    path: Path
    legacy: bool
    images: list[str]
    line: np.ndarray
    boxes: np.ndarray
    scores: np.ndarray
    sources: np.ndarray
    n_lines: int
    non_finite_lines: list[int]


def read_lines(path: str | Path) -> list[str]:
    """The file's lines without line ends and without trailing blank lines."""
    path = Path(str(path)).expanduser()
    if not path.is_file():
        raise FileNotFoundError(f"detections file not found: {path}")
    # UTF-8 (a spreadsheet's BOM is no header), size-capped, errors naming the file and line
    text = read_text(path, expected=f"a detections CSV {FORM}", error=DetectionsCSVError)
    lines = [ln.rstrip("\r") for ln in text.split("\n")]
    while lines and not lines[-1].strip():
        lines.pop()
    return lines


def is_legacy(lines: Sequence[str]) -> bool:
    """The earlier system's headerless form: the first field of the first line is a number."""
    if not lines:
        return False
    try:
        float(lines[0].split(",")[0].strip())
    except ValueError:
        return False
    return True


def _ordered(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.concatenate([np.minimum(b[:, :2], b[:, 2:]), np.maximum(b[:, :2], b[:, 2:])], axis=1)


def _empty(path: Path, legacy: bool, n_lines: int) -> CsvBoxes:
    return CsvBoxes(path, legacy, [], np.zeros(0, np.int64), np.zeros((0, 4)), np.zeros(0), np.zeros(0, "<U8"), n_lines, [])


def parse_plain(lines: Sequence[str], path: str | Path = "<detections>") -> CsvBoxes:
    """Rows ``image,x1,y1,x2,y2[,score[,source]]`` (optional header row starting with ``image``)."""
    path = Path(str(path))
    images, line_no, vals, scores, sources, non_finite = [], [], [], [], [], []
    for i, row in enumerate(csv.reader(lines), start=1):
        if not row or (i == 1 and row[0].strip().lower() == "image"):
            continue
        if len(row) not in (5, 6, 7):
            raise DetectionsCSVError(f"{path}:{i}: {len(row)} fields, expected {FORM}")
        try:
            box = [float(x) for x in row[1:5]]
            score = float(row[5]) if len(row) > 5 and row[5].strip() else 1.0
        except ValueError:
            raise DetectionsCSVError(f"{path}:{i}: non-numeric box {row[1:6]}; expected {FORM}") from None
        if not np.isfinite(box).all():
            non_finite.append(i)
            continue
        images.append(row[0].strip())
        line_no.append(i)
        vals.append(box)
        scores.append(score)
        sources.append(row[6].strip() if len(row) > 6 and row[6].strip() else DEFAULT_SOURCE)
    if not images:
        return replace(_empty(path, False, len(lines)), non_finite_lines=non_finite)
    sc = np.asarray(scores, np.float64)
    bad = np.flatnonzero(~((sc >= 0) & (sc <= 1)))  # NaN fails both comparisons
    if len(bad):  # a score of 5 or -3 is no confidence: the column is something else
        more = f" (and {len(bad) - 1} more rows)" if len(bad) > 1 else ""
        raise DetectionsCSVError(f"{path}:{line_no[bad[0]]}: score {sc[bad[0]]:g} is not in [0, 1]{more}; the score "
                                 f"is the detection's confidence, expected {FORM}")
    raw = np.asarray(vals, np.float64).reshape(-1, 4)
    flipped = np.flatnonzero((raw[:, 2] < raw[:, 0]) | (raw[:, 3] < raw[:, 1]))
    if len(raw) >= 3 and len(flipped) > len(raw) / 2:  # corners given the wrong way round are one row's slip, not most
        raise DetectionsCSVError(f"{path}: {len(flipped)} of {len(raw)} rows have x2 < x1 or y2 < y1 (e.g. line "
                                 f"{line_no[flipped[0]]}): boxes written as x, y, width, height? expected {FORM}")
    return CsvBoxes(path, False, images, np.asarray(line_no, np.int64), _ordered(vals), sc,
                    np.asarray(sources), len(lines), non_finite)


def parse_legacy(lines: Sequence[str], path: str | Path = "<detections>") -> CsvBoxes:
    """The earlier system's rows: groups of ``x1,y1,x2,y2`` padded with ``nan`` (dropped
    silently), one row per telemetry log line, blank rows meaning no window."""
    path = Path(str(path))
    parts, line_no = [], []
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            v = np.array([float(x) for x in line.split(",")], dtype=np.float64)
        except ValueError:
            raise DetectionsCSVError(f"{path}:{i}: not a list of numbers: {line[:80]!r}") from None
        if len(v) % 4:
            raise DetectionsCSVError(f"{path}:{i}: {len(v)} values, expected groups of x1,y1,x2,y2")
        v = v.reshape(-1, 4)
        v = v[np.isfinite(v).all(axis=1)]
        parts.append(v)
        line_no.append(np.full(len(v), i, np.int64))
    if not parts or not sum(len(p) for p in parts):
        return _empty(path, True, len(lines))
    boxes = np.concatenate(parts)
    return CsvBoxes(path, True, [""] * len(boxes), np.concatenate(line_no), _ordered(boxes), np.ones(len(boxes)),
                    np.full(len(boxes), DEFAULT_SOURCE), len(lines), [])


def to_detections(keys: Sequence[str], parsed: CsvBoxes, names: Sequence[str] | None = None) -> dict[str, Detections]:
    """Group the windows of ``parsed`` by ``keys`` (one per window). ``names``: the images to
    return, in that order (those without a window get empty Detections; keys not among them
    are left out); default every key, in order of first appearance."""
    keys = np.asarray(list(keys), dtype=object)
    if len(keys) != len(parsed.boxes):
        raise ValueError(f"{len(keys)} keys for {len(parsed.boxes)} windows")
    if names is None:
        names = list(dict.fromkeys(keys.tolist()))
    quads = boxes_to_quads(parsed.boxes)
    scores = parsed.scores.astype(np.float32)
    sources = np.asarray(parsed.sources)
    # one stable sort groups the windows by image, keeping file order inside each image
    order = np.argsort(keys, kind="stable") if len(keys) else np.zeros(0, np.int64)
    sk = keys[order]
    uniq, start = np.unique(sk, return_index=True) if len(sk) else (np.zeros(0, object), np.zeros(0, np.int64))
    stop = np.append(start[1:], len(sk))
    span = {str(k): order[a:b] for k, a, b in zip(uniq, start, stop)}
    out = {}
    for n in names:
        idx = span.get(n, np.zeros(0, np.int64))
        out[n] = Detections(quads[idx], scores[idx], sources[idx] if len(idx) else np.zeros(0, "<U8"))
    return out


def check_for_frames(parsed: CsvBoxes, frames: Sequence[str]) -> list[str]:
    """``parsed`` as the boxes of a flight with images ``frames``: an empty file, one without a
    window, or one naming none of the frames is an error (it would count W 0); windows of images
    the flight lacks are a warning (how many, an example). Plain names match by file name."""
    path = parsed.path
    if parsed.n_lines == 0:
        raise DetectionsCSVError(f"{path}: empty file; expected rows {FORM} (or the earlier system's one row "
                                 "of x1,y1,x2,y2 groups per telemetry log line)")
    if not len(parsed.boxes):
        if parsed.legacy:
            raise DetectionsCSVError(f"{path}: no window in any of its {parsed.n_lines} rows (all blank or nan)")
        dropped = f", {len(parsed.non_finite_lines)} rows with non-finite boxes" if parsed.non_finite_lines else ""
        raise DetectionsCSVError(f"{path}: no windows (header only{dropped}); expected rows {FORM}")
    if parsed.legacy:  # rows are log lines, not names: read_detections checks their count
        return []
    written = list(dict.fromkeys(parsed.images))  # first appearance order
    names = np.array([Path(n).name for n in written], dtype=object)
    unknown = ~np.isin(names, np.asarray(list(frames), dtype=object))
    if unknown.all():
        raise DetectionsCSVError(f"{path}: none of its {len(names)} images is a frame of the flight (e.g. {written[0]!r}; "
                                 f"the flight's first is {frames[0]!r}); expected the flight's image file names")
    if not unknown.any():
        return []
    bad = set(np.asarray(written, dtype=object)[unknown].tolist())
    n_win = sum(n in bad for n in parsed.images)
    example = written[int(np.flatnonzero(unknown)[0])]
    return [f"{path}: {int(unknown.sum())} of its {len(names)} images are not frames of the flight "
            f"(e.g. {example!r}); their {n_win} windows ignored"]


def read_detections_csv(path: str | Path) -> dict[str, Detections]:
    """Windows per image of a plain detections CSV, keyed by the ``image`` field as written,
    in order of first appearance (images without a row are not in the file)."""
    lines = read_lines(path)
    if is_legacy(lines):
        raise DetectionsCSVError(f"{path}:1: headerless rows of x1,y1,x2,y2 groups (the earlier system's form) name no "
                                 "image; read them with windowcount.flights.flight.read_detections(path, flight), "
                                 f"or write {','.join(HEADER)}")
    parsed = parse_plain(lines, path)
    if parsed.non_finite_lines:
        warnings.warn(f"{path}: {len(parsed.non_finite_lines)} rows with non-finite boxes ignored "
                      f"(lines {parsed.non_finite_lines[:10]})", DetectionsCSVWarning, stacklevel=2)
    return to_detections(parsed.images, parsed)


def format_detections_csv(dets: Mapping[str, Detections], decimals: int = 3) -> str:
    """The CSV text of ``{image: Detections}`` (boxes: the quads' axis-aligned hulls)."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(HEADER)
    for name, d in dets.items():
        if not len(d):
            continue
        b = np.char.mod(f"%.{int(decimals)}f", d.boxes.astype(np.float64))
        s = np.char.mod("%.6g", d.scores.astype(np.float64))
        w.writerows([name, *box, sc, str(src)] for box, sc, src in zip(b.tolist(), s.tolist(), d.sources.tolist()))
    return buf.getvalue()


def write_detections_csv(path: str | Path, dets: Mapping[str, Detections], decimals: int = 3) -> Path:
    """Write ``{image: Detections}`` atomically as ``image,x1,y1,x2,y2,score,source``."""
    path = Path(str(path))
    atomic_write_text(path, format_detections_csv(dets, decimals))
    return path
