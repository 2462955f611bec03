"""Merging template candidates into the detected windows (IoU-based NMS, vectorised).

Input windows (the model's, or given ones) are never removed here: decoding owns their NMS and
they win every tie. A template candidate survives only if it overlaps no input window and no
better candidate already kept. Two overlap measures, both from one matrix product each:
IoU, and intersection over the candidate's own area (IoS), which catches a candidate that sits
half on a detected window (a low IoU, but clearly not a new window: windows do not overlap).
"""
from __future__ import annotations

import numpy as np

from windowcount.geometry import box_iou_ios
from windowcount.structures import Detections


def suppress_candidates(
    cand_boxes: np.ndarray,
    cand_scores: np.ndarray,
    fixed_boxes: np.ndarray,
    iou_threshold: float,
    max_overlap: float = 1.0,
) -> np.ndarray:
    """Greedy NMS of candidates against fixed boxes (always kept) and each other.

    Returns the kept candidate indices, best score first. A candidate is dropped if its IoU with
    a fixed box or a kept better candidate exceeds ``iou_threshold``, or if more than
    ``max_overlap`` of its own area lies on one of them (either direction between candidates, so
    that a small box inside a big one, e.g. from the scale search, is a duplicate too).
    """
    cand_boxes = np.asarray(cand_boxes, dtype=np.float64).reshape(-1, 4)
    scores = np.asarray(cand_scores, dtype=np.float64).reshape(-1)
    n = len(cand_boxes)
    if n == 0:
        return np.zeros(0, dtype=np.int64)
    fixed = np.asarray(fixed_boxes, dtype=np.float64).reshape(-1, 4)
    alive = np.ones(n, dtype=bool)
    if len(fixed):
        iou, ios = box_iou_ios(cand_boxes, fixed)
        alive &= ~((iou > iou_threshold) | (ios > max_overlap)).any(axis=1)
    order = np.argsort(-scores, kind="stable")
    order = order[alive[order]]
    if len(order) == 0:
        return np.zeros(0, dtype=np.int64)
    b = cand_boxes[order]
    iou, ios = box_iou_ios(b, b)
    dup = (iou > iou_threshold) | (ios > max_overlap) | (ios.T > max_overlap)
    suppressed = np.zeros(len(order), dtype=bool)
    keep = []
    for i in range(len(order)):  # walks candidates (not pixels or pairs); rows are precomputed
        if suppressed[i]:
            continue
        keep.append(i)
        suppressed |= dup[i]
    return order[np.asarray(keep, dtype=np.int64)]


def merge(model: Detections, template: Detections, iou: float = 0.3, max_overlap: float = 0.5) -> Detections:
    """Input windows (all kept, first, unchanged) + the template candidates that are new windows."""
    if len(template) == 0:
        return Detections(model.quads.copy(), model.scores.copy(), model.sources.copy())
    keep = suppress_candidates(template.boxes, template.scores, model.boxes, iou, max_overlap)
    return Detections.concat([model, template.select(keep)])
