"""Storeys and facade measures from unique windows on the plane (pure functions over arrays).

Boxes are ``(x_left, y_bottom, x_right, y_top)``, Y up.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windowcount.geometry import box_area
from windowcount.rows import group_rows_by_overlap


@dataclass
class Storeys:
    labels: np.ndarray  # (K,) storey index of every window, 0 = lowest
    bands: np.ndarray  # (S, 2) bottom, top of each storey's window band
    windows_per_storey: list[int]
    heights_m: list[float]  # (S-1,) distance between consecutive storeys' median sill lines
    top_row_height_m: float | None  # median top edge of the highest storey's windows


def count_storeys(boxes: np.ndarray, min_overlap: float = 0.3) -> Storeys:
    """Storeys by :func:`windowcount.rows.group_rows_by_overlap`: windows whose vertical extents
    overlap the current band by at least ``min_overlap`` of the smaller height form one storey."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    if len(b) == 0:
        return Storeys(np.zeros(0, np.int64), np.zeros((0, 2)), [], [], None)
    labels, bands = group_rows_by_overlap(b, min_overlap)
    n = len(bands)
    per = np.bincount(labels, minlength=n)
    sills = np.array([np.median(b[labels == s, 1]) for s in range(n)])
    top = float(np.median(b[labels == n - 1, 3]))
    return Storeys(labels, bands, per.tolist(), np.diff(sills).tolist(), top)


def swept_extent(footprints: np.ndarray, ground_y: float = 0.0) -> tuple[float, np.ndarray]:
    """The swept facade: bounding box of the frames' footprints (F, 4, 2) on the plane, above
    ``ground_y``. Returns (area, extent [x0, y0, x1, y1])."""
    q = np.asarray(footprints, dtype=np.float64)
    q = q[np.isfinite(q).all(axis=(1, 2))]
    if len(q) == 0:
        return 0.0, np.full(4, np.nan)
    lo = q.reshape(-1, 2).min(0)
    hi = q.reshape(-1, 2).max(0)
    lo[1] = max(lo[1], ground_y)
    area = float(np.prod(np.clip(hi - lo, 0, None)))
    return area, np.r_[lo, hi]


def window_to_facade_ratio(windows: np.ndarray, facade_area_m2: float) -> float | None:
    """Total window area over the facade area (None when the facade area is unknown / zero)."""
    if not facade_area_m2 or facade_area_m2 <= 0:
        return None
    return float(box_area(np.asarray(windows).reshape(-1, 4)).sum() / facade_area_m2)
