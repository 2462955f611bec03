"""Rows (storeys) of windows: a sweep from the ground up over their vertical extents.

Boxes are ``(x1, y1, x2, y2)`` with ``y1 <= y2`` in a Y-up frame (the facade plane; a caller
with image boxes, Y down, mirrors them first), so row 0 is the lowest.
"""
from __future__ import annotations

from typing import NamedTuple

import numpy as np


class RowGroups(NamedTuple):
    labels: np.ndarray  # (N,) int64 row of every box, 0 = lowest
    bands: np.ndarray  # (R, 2) bottom, top of each row: the union of its boxes' vertical extents


def group_rows_by_overlap(boxes: np.ndarray, min_overlap: float) -> RowGroups:
    """Sweep a horizontal line up: boxes in order of their vertical centre; a box whose vertical
    extent overlaps the current row's band by at least ``min_overlap`` of the smaller of the two
    heights joins the row (and widens the band), any other box starts the next row."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    labels = np.zeros(len(b), np.int64)
    if len(b) == 0:
        return RowGroups(labels, np.zeros((0, 2)))
    order = np.argsort(0.5 * (b[:, 1] + b[:, 3]), kind="stable")
    # The band grows with every box it takes, so each decision depends on the previous ones: a
    # sequential O(N) pass (plain floats: numpy scalars would be slower here).
    bottoms, tops = b[order, 1].tolist(), b[order, 3].tolist()
    bands = [[bottoms[0], tops[0]]]
    row_of_sorted = [0] * len(b)
    for k in range(1, len(b)):
        lo, hi = bottoms[k], tops[k]
        blo, bhi = bands[-1]
        if min(hi, bhi) - max(lo, blo) >= min_overlap * min(hi - lo, bhi - blo):
            bands[-1] = [min(lo, blo), max(hi, bhi)]
        else:
            bands.append([lo, hi])
        row_of_sorted[k] = len(bands) - 1
    labels[order] = row_of_sorted
    return RowGroups(labels, np.asarray(bands, dtype=np.float64))
