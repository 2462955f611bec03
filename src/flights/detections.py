"""Given detections of a flight (``count detections=FILE``): the one reader of such a CSV.

The file is parsed once (:mod:`windowcount.detections_csv`), checked against the flight's frames,
and keyed by its image names; in the earlier system's headerless form a row is a line of the
flight's telemetry log, so only a flight can map it.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np

from windowcount.detections_csv import (
    CsvBoxes, DetectionsCSVError, check_for_frames, is_legacy, parse_legacy, parse_plain, read_lines, to_detections,
)
from windowcount.flights.record import Flight, FlightError
from windowcount.flights.warnings_log import record_warning
from windowcount.structures import Detections

__all__ = ["read_detections"]


def _rows(keys: list[str], parsed: CsvBoxes, keep: np.ndarray) -> tuple[list[str], CsvBoxes]:
    """The windows of ``parsed`` (and their ``keys``) where ``keep`` (N,) bool."""
    kept = dataclasses.replace(parsed, images=[n for n, k in zip(parsed.images, keep) if k] if parsed.images else [],
                               line=parsed.line[keep], boxes=parsed.boxes[keep], scores=parsed.scores[keep],
                               sources=np.asarray(parsed.sources)[keep])
    return [k for k, ok in zip(keys, keep) if ok], kept


def _without_repeats(keys: list[str], parsed: CsvBoxes, path: Path, flight: Flight) -> tuple[list[str], CsvBoxes]:
    """Rows that repeat an earlier row exactly (same image, box and score: a concatenated or
    re-exported file) kept once, with a recorded warning; a window is never two of itself (every
    row given twice turned 8 windows into 13)."""
    if not len(parsed.boxes):
        return keys, parsed
    codes = np.unique(np.asarray(keys, dtype=object).astype(str), return_inverse=True)[1]
    rows = np.column_stack([codes, np.round(parsed.boxes, 3), np.round(parsed.scores.astype(np.float64), 4)])
    _, first = np.unique(rows, axis=0, return_index=True)
    keep = np.zeros(len(rows), bool)
    keep[first] = True
    if keep.all():
        return keys, parsed
    dup = np.flatnonzero(~keep)
    record_warning(flight.warnings, f"{path}: {len(dup)} rows repeat an earlier row exactly (same image, box and score; "
                                    f"lines {parsed.line[dup][:10].tolist()}): each window counted once (a file "
                                    "concatenated or exported twice?)")
    return _rows(keys, parsed, keep)


def _inside_the_frame(keys: list[str], parsed: CsvBoxes, path: Path, flight: Flight) -> tuple[list[str], CsvBoxes]:
    """Boxes wholly outside the flight's frames are dropped, and boxes mostly outside them noted
    (boxes of another image size?); both recorded warnings."""
    if not len(parsed.boxes):
        return keys, parsed
    w, h = float(flight.camera.width), float(flight.camera.height)
    b = parsed.boxes
    outside = (b[:, 2] <= 0) | (b[:, 3] <= 0) | (b[:, 0] >= w) | (b[:, 1] >= h)
    area = np.maximum((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), 1e-9)
    inside = (np.clip(b[:, 2], 0, w) - np.clip(b[:, 0], 0, w)) * (np.clip(b[:, 3], 0, h) - np.clip(b[:, 1], 0, h))
    beyond = ~outside & (inside < 0.5 * area)  # a detector's boxes stay in the frame: mostly outside is another size
    if beyond.any():
        record_warning(flight.warnings, f"{path}: {int(beyond.sum())} boxes reach beyond the {int(w)}x{int(h)} frames, "
                                        f"most of each outside (lines {parsed.line[beyond][:10].tolist()}): boxes of "
                                        "another image size? they are counted as given")
    if not outside.any():
        return keys, parsed
    record_warning(flight.warnings, f"{path}: {int(outside.sum())} boxes lie wholly outside the {int(w)}x{int(h)} frames "
                                    f"(lines {parsed.line[outside][:10].tolist()}); not counted")
    keep = ~outside
    return _rows(keys, parsed, keep)


def read_detections(path: str | Path, flight: Flight) -> dict[str, Detections]:
    """Per-frame windows from a CSV, keyed by image name (parsed by :mod:`windowcount.detections_csv`).

    Two formats: the earlier system's (no header, one row per line of the telemetry log, groups
    of ``x1,y1,x2,y2`` padded with ``nan``), or ``image,x1,y1,x2,y2[,score[,source]]`` (one window
    per row, optional header; image paths are matched by file name). Frames the file does not
    mention have no windows; every frame of ``flight`` is a key, in flight order.

    Raises FileNotFoundError (no such file), DetectionsCSVError (text not UTF-8 or too large; an
    empty file, one without a window, or one naming none of the flight's frames: it would count
    0 windows), FlightError (a malformed row or score, naming its line; an earlier-system file
    whose row count is not the telemetry log's). Recorded in ``flight.warnings`` (and emitted as
    FlightWarning), in this order: windows of images the flight lacks (how many, an example),
    rows with non-finite boxes dropped (their lines).
    """
    path = Path(str(path)).expanduser()
    lines = read_lines(path)
    legacy = is_legacy(lines)
    try:
        parsed = parse_legacy(lines, path) if legacy else parse_plain(lines, path)
    except DetectionsCSVError as e:
        raise FlightError(str(e)) from None
    notes = check_for_frames(parsed, flight.images)
    if legacy:
        # its rows are the telemetry log's lines: another flight's file would shift every window
        if len(lines) != len(flight.log_order):
            raise FlightError(f"{path}: {len(lines)} rows but the telemetry log {flight.telemetry_path} has "
                              f"{len(flight.log_order)} frames; the earlier system's CSV has one row per log line")
        keys = [flight.log_order[i - 1] for i in parsed.line]
    else:
        keys = [Path(n).name for n in parsed.images]
    for msg in notes:
        record_warning(flight.warnings, msg)
    keys, parsed = _without_repeats(keys, parsed, path, flight)
    keys, parsed = _inside_the_frame(keys, parsed, path, flight)
    if parsed.non_finite_lines:
        record_warning(flight.warnings, f"{path}: {len(parsed.non_finite_lines)} rows with non-finite boxes ignored "
                                        f"(lines {parsed.non_finite_lines[:10]})")
    return to_detections(keys, parsed, flight.images)
