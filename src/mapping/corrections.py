"""A person's corrections of a count, on the facade plane (pure functions over arrays).

A corrected flight is counted again from its boxes, so its windows come out as new clusters;
these functions find, among them, the windows a person named in the earlier count: the ones to
leave out (:func:`match_boxes` against the removed windows' boxes) and the ones that are the
same window as before, which keep their earlier id (:func:`carry_ids`). Both pair windows one to
one by their overlap (IoU) on the plane, the best total first (Hungarian assignment), so two
neighbours never claim one earlier window.

Boxes are ``(x_left, y_bottom, x_right, y_top)`` metres on the plane, Y up.
"""
from __future__ import annotations

import numpy as np
from scipy.optimize import linear_sum_assignment

__all__ = ["plane_iou", "match_boxes", "carry_ids", "SAME_WINDOW_IOU"]

# two clusters of one window in two counts of the same boxes overlap far more than this; two
# neighbouring windows (a wall between them) far less
SAME_WINDOW_IOU = 0.3


def plane_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(A, B) IoU of boxes ``a`` (A, 4) and ``b`` (B, 4), Y up."""
    a = np.asarray(a, dtype=np.float64).reshape(-1, 4)
    b = np.asarray(b, dtype=np.float64).reshape(-1, 4)
    w = np.clip(np.minimum(a[:, None, 2], b[None, :, 2]) - np.maximum(a[:, None, 0], b[None, :, 0]), 0, None)
    h = np.clip(np.minimum(a[:, None, 3], b[None, :, 3]) - np.maximum(a[:, None, 1], b[None, :, 1]), 0, None)
    inter = w * h
    area_a = np.clip(a[:, 2] - a[:, 0], 0, None) * np.clip(a[:, 3] - a[:, 1], 0, None)
    area_b = np.clip(b[:, 2] - b[:, 0], 0, None) * np.clip(b[:, 3] - b[:, 1], 0, None)
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)


def match_boxes(boxes: np.ndarray, targets: np.ndarray, min_iou: float = SAME_WINDOW_IOU) -> np.ndarray:
    """(K,) index into ``targets`` (T, 4) of the target each box of ``boxes`` (K, 4) is, or -1:
    one to one, the assignment of the largest total IoU, pairs under ``min_iou`` left apart."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    out = np.full(len(boxes), -1, np.int64)
    if not len(boxes) or not len(np.asarray(targets).reshape(-1, 4)):
        return out
    iou = plane_iou(boxes, targets)
    # pairs under min_iou count as nothing: two of them must not outweigh one real match
    rows, cols = linear_sum_assignment(-np.where(iou >= min_iou, iou, 0.0))
    ok = iou[rows, cols] >= min_iou
    out[rows[ok]] = cols[ok]
    return out


def carry_ids(boxes: np.ndarray, old_boxes: np.ndarray, old_ids: np.ndarray,
              min_iou: float = SAME_WINDOW_IOU) -> np.ndarray:
    """(K,) ids of ``boxes`` (K, 4): the id ``old_ids`` (T,) of the earlier window each one is
    (:func:`match_boxes`), else a new id, counting on from the largest earlier id, in order."""
    old_ids = np.asarray(old_ids, dtype=np.int64).reshape(-1)
    match = match_boxes(boxes, old_boxes, min_iou)
    ids = np.where(match >= 0, old_ids[np.maximum(match, 0)] if len(old_ids) else -1, -1)
    new = ids < 0
    start = int(old_ids.max()) + 1 if len(old_ids) else 0
    ids[new] = start + np.arange(int(new.sum()))
    return ids
