"""Reader for CMP-facade-format XML (also used by zju's TRAIN/XML).

The file is a sequence of ``<object>`` elements with no single root element::

    <object><points><x>R1</x><x>R2</x><y>C1</y><y>C2</y></points>
            <label>3</label><labelname>window</labelname><flag>1</flag></object>

Coordinates are normalised to [0, 1]. Trap: the two ``<x>`` values are the VERTICAL (row)
coordinates and the two ``<y>`` values the HORIZONTAL (column) ones (checked by drawing the
boxes on the CMP images). ``transposed=True`` (the default) reads them that way.
"""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np

from windowcount.text_io import read_text

EXPECTED_FORM = (
    "a sequence of <object><points><x>..</x><x>..</x><y>..</y><y>..</y></points>"
    "<labelname>NAME</labelname></object> with coordinates in [0, 1]"
)


class EmptyAnnotationFile(ValueError):
    """A 0-byte or blank annotation file (an interrupted copy, most likely; CMP files always hold
    at least the facade object)."""


def read_cmp_xml(
    path: str | Path, labels: tuple[str, ...] = ("window",), transposed: bool = True
) -> tuple[np.ndarray, list[int]]:
    """Boxes of the objects whose ``labelname`` is in ``labels``.

    Returns (N, 4) normalised boxes ``x1, y1, x2, y2`` in IMAGE axes (x = column) and the index
    of each box's ``<object>`` in the file (for error messages).
    """
    path = Path(path)
    text = read_text(path, expected=EXPECTED_FORM, max_bytes=None, error=ValueError)
    if not text.strip():  # a 0-byte file would otherwise read as an image without windows
        raise EmptyAnnotationFile(f"{path}: empty file; expected {EXPECTED_FORM}")
    try:
        # Wrap in one root element (the format has none); on the same line so positions hold.
        root = ET.fromstring("<cmp_root>" + text + "</cmp_root>")
    except ET.ParseError as e:
        line, col = e.position
        if line == 1:
            col -= len("<cmp_root>")
        raise ValueError(f"{path}: malformed XML at line {line}, column {col}: {e}; expected {EXPECTED_FORM}") from e
    wanted = {s.strip().lower() for s in labels}
    boxes: list[list[float]] = []
    entries: list[int] = []
    for k, obj in enumerate(root):
        if obj.tag != "object":
            raise ValueError(f"{path}: element {k} is <{obj.tag}>, expected <object>; file should be {EXPECTED_FORM}")
        name = obj.findtext("labelname")
        if name is None:
            raise ValueError(f"{path}: <object> {k} has no <labelname>; expected {EXPECTED_FORM}")
        if name.strip().lower() not in wanted:
            continue
        pts = obj.find("points")
        xs = [] if pts is None else pts.findall("x")
        ys = [] if pts is None else pts.findall("y")
        if len(xs) != 2 or len(ys) != 2:
            raise ValueError(
                f"{path}: <object> {k} ({name.strip()}): {len(xs)} <x> and {len(ys)} <y> values, "
                f"expected exactly 2 of each in <points>"
            )
        try:
            a = [float((e.text or "").strip()) for e in xs]
            b = [float((e.text or "").strip()) for e in ys]
        except ValueError as e:
            raise ValueError(f"{path}: <object> {k} ({name.strip()}): coordinate is not a number ({e})") from e
        cols, rows = (b, a) if transposed else (a, b)
        boxes.append([min(cols), min(rows), max(cols), max(rows)])
        entries.append(k)
    return np.asarray(boxes, np.float32).reshape(-1, 4), entries
