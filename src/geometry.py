"""Vectorised box and convex-polygon geometry shared by post-processing, evaluation and plane
mapping. Polygons: (N, K, 2) corners in a cyclic order; the quad clipping (Sutherland-Hodgman
with fixed-size vertex arrays, unused slots repeating the last vertex) is explained in
``windowcount.eval.iou``, its main user."""
from __future__ import annotations

import numpy as np


def box_area(boxes: np.ndarray) -> np.ndarray:
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    return np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)


def box_intersection(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise intersection areas of (N, 4) and (M, 4) boxes ``x1, y1, x2, y2`` -> (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    # per coordinate, as (N, M) outer ops: ~3x faster than one (N, M, 2) array, same numbers
    w = np.minimum.outer(a[:, 2], b[:, 2]) - np.maximum.outer(a[:, 0], b[:, 0])
    h = np.minimum.outer(a[:, 3], b[:, 3]) - np.maximum.outer(a[:, 1], b[:, 1])
    return np.maximum(w, 0.0) * np.maximum(h, 0.0)


def _ratio(num: np.ndarray, den: np.ndarray) -> np.ndarray:
    """num / den, 0 where den is not positive (an empty union or box)."""
    return np.where(den > 0, num / np.maximum(den, 1e-12), 0.0)


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise IoU of (N, 4) and (M, 4) boxes ``x1, y1, x2, y2`` -> (N, M)."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    inter = box_intersection(a, b)
    return _ratio(inter, box_area(a)[:, None] + box_area(b)[None, :] - inter)


def box_iou_ios(a: np.ndarray, b: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pairwise IoU and intersection over the ``a`` box's own area (IoS), (N, M) each, from one
    intersection matrix."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    inter = box_intersection(a, b)
    area_a, area_b = box_area(a)[:, None], box_area(b)[None, :]
    return _ratio(inter, area_a + area_b - inter), _ratio(inter, area_a)


def box_ios(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Pairwise intersection over the area of the ``a`` box: (N, 4), (M, 4) -> (N, M)."""
    return box_iou_ios(a, b)[1]


def nms(boxes: np.ndarray, scores: np.ndarray, iou_threshold: float, priority: np.ndarray | None = None) -> np.ndarray:
    """Greedy NMS; returns kept indices, best first.

    ``priority`` (optional, higher wins) orders candidates before the score does, e.g. to let
    model windows win ties over template windows. The IoU matrix is computed once; the greedy
    pass only walks the sorted candidates over rows of that matrix.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    n = len(boxes)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    keys = (-scores,) if priority is None else (-scores, -np.asarray(priority, dtype=np.float64))
    order = np.lexsort(keys)  # last key is primary
    iou = box_iou(boxes[order], boxes[order])
    suppressed = np.zeros(n, dtype=bool)
    keep = []
    for i in range(n):
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= iou[i] > iou_threshold
    return order[np.asarray(keep, dtype=np.int64)]


def _shoelace(poly: np.ndarray) -> np.ndarray:
    """Signed area of (..., K, 2) polygons (positive for counter-clockwise in a y-up frame,
    i.e. clockwise on an image with y down), in the polygons' own dtype."""
    x, y = poly[..., 0], poly[..., 1]
    return 0.5 * np.sum(x * np.roll(y, -1, axis=-1) - np.roll(x, -1, axis=-1) * y, axis=-1)


def signed_polygon_area(polys: np.ndarray) -> np.ndarray:
    """Signed shoelace area of (..., K, 2) polygons -> (...,) float64 (sign as :func:`_shoelace`):
    tells the corner order of a quad."""
    return _shoelace(np.asarray(polys, dtype=np.float64))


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
