"""Exact overlap of convex quads (windows) and of boxes, vectorised over pairs.

Quads are (N, 4, 2) arrays of ``(x, y)`` corners in any consistent cyclic order (the project's
CORNER_ORDER is clockwise on the image); orientation is detected per quad, so clockwise and
counter-clockwise quads both work. The intersection of two convex polygons is computed by
Sutherland-Hodgman clipping of one quad by the four edges of the other, for all pairs at once
with fixed-size vertex arrays: clipping a convex polygon of K vertex slots by one half-plane
yields at most K + 1 vertices, so the slots grow 4 -> 5 -> 6 -> 7 -> 8. Unused slots repeat the
last valid vertex; repeated vertices are zero-length edges, which neither the clipping nor the
shoelace area notices.

Windows seen by a pinhole camera are convex quads; a predicted quad may not be (corners grouped
in a crossing order, one corner pushed inside). :func:`convex_hull_quads` turns any 4 points
into their convex hull (a no-op on convex quads), and the IoU functions apply it first.
"""
from __future__ import annotations

import numpy as np

from windowcount.geometry import (_shoelace, box_area, box_intersection, box_iou, convex_hull_quads, polygon_area,
                                  quad_intersection_pairs)

__all__ = [
    "convex_hull_quads",
    "polygon_area",
    "quad_intersection_pairs",
    "quad_overlaps",
    "quad_iou",
    "box_iou",
    "box_overlaps",
]


def _overlap_from_inter(inter: np.ndarray, area_a: np.ndarray, area_b: np.ndarray, kind: str) -> np.ndarray:
    if kind == "iou":
        union = area_a + area_b - inter
        return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
    if kind == "iof":  # intersection over the area of the first argument (the detection)
        return np.where(area_a > 0, inter / np.maximum(area_a, 1e-12), 0.0)
    raise ValueError(f"overlap kind must be 'iou' or 'iof', got {kind!r}")


def quad_overlaps(a: np.ndarray, b: np.ndarray, kind: str = "iou") -> np.ndarray:
    """Pairwise overlap of (N, 4, 2) and (M, 4, 2) convex quads -> (N, M) float64.

    ``kind="iou"``: intersection over union. ``kind="iof"``: intersection over the area of
    ``a[i]`` (COCO's overlap with a crowd / don't-care region). Only pairs whose bounding boxes
    overlap are clipped; the others are 0.
    """
    a = convex_hull_quads(a)
    b = convex_hull_quads(b)
    res = np.zeros((len(a), len(b)), dtype=np.float64)
    if len(a) == 0 or len(b) == 0:
        return res
    ba = np.concatenate([a.min(1), a.max(1)], 1)
    bb = np.concatenate([b.min(1), b.max(1)], 1)
    lt = np.maximum(ba[:, None, :2], bb[None, :, :2])
    rb = np.minimum(ba[:, None, 2:], bb[None, :, 2:])
    ii, jj = np.nonzero(np.all(rb > lt, axis=-1))
    if len(ii):
        inter = quad_intersection_pairs(a[ii], b[jj])
        res[ii, jj] = _overlap_from_inter(inter, polygon_area(a)[ii], polygon_area(b)[jj], kind)
    return res


def quad_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise exact IoU of convex quads (N, 4, 2) x (M, 4, 2) -> (N, M)."""
    return quad_overlaps(a, b, "iou")


def box_overlaps(a: np.ndarray, b: np.ndarray, kind: str = "iou") -> np.ndarray:
    """Pairwise overlap of (N, 4) and (M, 4) boxes; ``kind`` as in :func:`quad_overlaps`."""
    if kind == "iou":
        return box_iou(a, b)
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    inter = box_intersection(a, b)
    return _overlap_from_inter(inter, box_area(a)[:, None], box_area(b)[None, :], kind)
