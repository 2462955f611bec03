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

from windowcount.geometry import box_area, box_intersection, box_iou

__all__ = [
    "convex_hull_quads",
    "polygon_area",
    "quad_intersection_pairs",
    "quad_overlaps",
    "quad_iou",
    "box_iou",
    "box_overlaps",
]


def _shoelace(poly: np.ndarray) -> np.ndarray:
    """Signed area of (..., K, 2) polygons (positive for counter-clockwise in a y-up frame)."""
    x, y = poly[..., 0], poly[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def polygon_area(polys: np.ndarray) -> np.ndarray:
    """Unsigned area of (N, K, 2) simple polygons -> (N,) float64."""
    p = np.asarray(polys, dtype=np.float64)
    if p.ndim == 2:
        p = p[None]
    return np.abs(_shoelace(p))


def convex_hull_quads(quads: np.ndarray) -> np.ndarray:
    """Convex hull of each (4, 2) point set, as a quad (a triangle hull repeats a corner).

    Corners are sorted by angle around their centroid (a simple, star-shaped polygon), then a
    reflex corner - there can be at most one - is replaced by its predecessor.
    """
    q = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2)
    if len(q) == 0:
        return q.copy()
    c = q.mean(axis=1, keepdims=True)
    ang = np.arctan2(q[..., 1] - c[..., 1], q[..., 0] - c[..., 0])
    q = np.take_along_axis(q, np.argsort(ang, axis=1)[..., None], axis=1)
    orient = np.sign(_shoelace(q))[:, None]
    e_in = q - np.roll(q, 1, axis=1)
    e_out = np.roll(q, -1, axis=1) - q
    turn = e_in[..., 0] * e_out[..., 1] - e_in[..., 1] * e_out[..., 0]
    reflex = turn * orient < 0
    return np.where(reflex[..., None], np.roll(q, 1, axis=1), q)


def _clip_half_plane(subject: np.ndarray, a: np.ndarray, b: np.ndarray, orient: np.ndarray) -> np.ndarray:
    """Clip (P, K, 2) convex polygons by the half-planes left/right of the directed edges a->b.

    ``orient`` (P,) is the sign of the clip polygon's signed area: its interior is where
    ``orient * cross(b - a, p - a) >= 0``. Returns (P, K + 1, 2) polygons (padded by repetition).
    """
    p, k = subject.shape[:2]
    e = b - a  # (P, 2)
    rel = subject - a[:, None, :]
    d = orient[:, None] * (e[:, None, 0] * rel[..., 1] - e[:, None, 1] * rel[..., 0])  # (P, K)
    inside = d >= 0
    prev = np.roll(subject, 1, axis=1)
    d_prev = np.roll(d, 1, axis=1)
    in_prev = np.roll(inside, 1, axis=1)
    crosses = inside != in_prev
    denom = np.where(crosses, d_prev - d, 1.0)
    t = np.where(crosses, d_prev / denom, 0.0)
    inter = prev + t[..., None] * (subject - prev)
    # For each edge prev->cur, candidates in order: the crossing point, then cur if inside.
    cand = np.stack([inter, subject], axis=2).reshape(p, 2 * k, 2)
    valid = np.stack([crosses, inside], axis=2).reshape(p, 2 * k)
    order = np.argsort(~valid, axis=1, kind="stable")[:, : k + 1]
    out = np.take_along_axis(cand, order[..., None], axis=1)
    n = np.minimum(valid.sum(axis=1), k + 1)
    # Pad the unused slots with the last valid vertex (or zeros when nothing is left).
    slot = np.arange(k + 1)[None, :]
    last = np.take_along_axis(out, np.maximum(n - 1, 0)[:, None, None].repeat(2, axis=2), axis=1)  # (P,1,2)
    out = np.where((slot < n[:, None])[..., None], out, last)
    out[n == 0] = 0.0
    return out


def quad_intersection_pairs(a: np.ndarray, b: np.ndarray, chunk: int = 200_000) -> np.ndarray:
    """Intersection areas of paired convex quads ``a[i]`` and ``b[i]``: (P, 4, 2) x2 -> (P,)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4, 2)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4, 2)
    if len(a) != len(b):
        raise ValueError(f"quad_intersection_pairs: {len(a)} and {len(b)} quads; pairs must match")
    out = np.empty(len(a), dtype=np.float64)
    for s in range(0, len(a), chunk):  # bounds memory: each pair holds a few (8, 2) arrays
        sa, sb = a[s : s + chunk], b[s : s + chunk]
        orient = np.sign(_shoelace(sb))
        poly = sa
        for j in range(4):
            poly = _clip_half_plane(poly, sb[:, j], sb[:, (j + 1) % 4], orient)
        area = np.abs(_shoelace(poly))
        out[s : s + chunk] = np.where(orient != 0, area, 0.0)
    return out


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
