"""Choosing the operating score threshold: the threshold of best F1 over a set of images.

One greedy matching at the lowest score serves every threshold: detections are matched in
decreasing score and never displaced (see :mod:`windowcount.eval.matching`), so the detections
kept by any threshold ``t`` are matched exactly as if they were matched alone. Sorting all
detections by score once, ``tp(t)`` and ``fp(t)`` are then cumulative sums, and P, R, F1 follow
for every settable threshold in one vectorised pass.

A detection counts when ``score >= threshold``; the thresholds one can set are the detections'
own scores (among tied scores only the lowest position of the tie, which keeps them all).
Detections dropped on don't-care regions (label -1) count neither way. Among thresholds of equal
F1 the highest is returned (fewest detections for the same F1).

Use a validation split only: the threshold is a model choice.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from windowcount.eval.detection import match_samples
from windowcount.eval.matching import MatchResult
from windowcount.structures import Detections, FacadeSample

__all__ = ["f1_curve", "best_f1_from_match", "prf_at_threshold", "best_f1_threshold"]


def f1_curve(scores: np.ndarray, labels: np.ndarray, n_gt: int) -> dict[str, np.ndarray]:
    """P, R, F1 at every settable threshold, highest threshold first.

    ``labels``: 1 TP, 0 FP, -1 ignored. Returns ``threshold, precision, recall, f1, tp, fp``
    arrays of equal length (empty when there is no scored detection). Recall and F1 are NaN
    without ground truth."""
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = np.asarray(labels).reshape(-1)
    if len(scores) != len(labels):
        raise ValueError(f"f1_curve: {len(scores)} scores but {len(labels)} labels")
    keep = labels >= 0
    s, lab = scores[keep], labels[keep]
    order = np.argsort(-s, kind="stable")
    s, lab = s[order], lab[order]
    tp = np.cumsum(lab == 1)
    fp = np.cumsum(lab == 0)
    # a threshold at a tied score keeps the whole tie: only a tie's last position is settable
    settable = np.r_[s[1:] != s[:-1], True] if len(s) else np.zeros(0, bool)
    s, tp, fp = s[settable], tp[settable], fp[settable]
    precision = tp / np.maximum(tp + fp, 1)
    if n_gt > 0:
        recall = tp / n_gt
        f1 = 2.0 * tp / (tp + fp + n_gt)  # = 2PR / (P + R), without the 0/0 at P = R = 0
    else:
        recall = np.full(len(tp), np.nan)
        f1 = np.full(len(tp), np.nan)
    return {"threshold": s, "precision": precision, "recall": recall, "f1": f1, "tp": tp, "fp": fp}


def _n_gt(match: MatchResult) -> int:
    return int(np.sum(~match.gt_ignore))


def best_f1_from_match(match: MatchResult, iou_threshold: float = 0.5) -> tuple[float, float, float, float]:
    """``(threshold, precision, recall, f1)`` of best F1 over the detections of ``match``.

    Without ground truth: all NaN. With ground truth but no (non-ignored) detection: threshold
    NaN, precision, recall and F1 0 (nothing was found)."""
    t = match.threshold_index(iou_threshold)
    n_gt = _n_gt(match)
    if n_gt == 0:
        return (float("nan"),) * 4
    c = f1_curve(match.det_score, match.det_label[t], n_gt)
    if len(c["f1"]) == 0:
        return float("nan"), 0.0, 0.0, 0.0
    k = int(np.argmax(c["f1"]))  # first maximum = highest threshold of that F1
    return float(c["threshold"][k]), float(c["precision"][k]), float(c["recall"][k]), float(c["f1"][k])


def prf_at_threshold(match: MatchResult, score_threshold: float, iou_threshold: float = 0.5) -> tuple[float, float, float]:
    """``(precision, recall, f1)`` of the detections with ``score >= score_threshold``.

    Precision with nothing above the threshold is 0 when there is ground truth; without ground
    truth recall and F1 are NaN (precision 0 with detections, NaN without), as in
    :func:`windowcount.eval.detection.summarize`."""
    t = match.threshold_index(iou_threshold)
    lab = match.det_label[t]
    above = match.det_score >= float(score_threshold)
    tp, fp = int(np.sum((lab == 1) & above)), int(np.sum((lab == 0) & above))
    n_gt = _n_gt(match)
    if n_gt == 0:
        return (0.0 if tp + fp else float("nan")), float("nan"), float("nan")
    precision = tp / (tp + fp) if tp + fp else 0.0
    return float(precision), tp / n_gt, 2.0 * tp / (tp + fp + n_gt)


def best_f1_threshold(
    preds: Sequence[Detections],
    gts: Sequence[FacadeSample],
    iou_threshold: float = 0.5,
    iou_type: str = "quad",
) -> tuple[float, float, float, float]:
    """The score threshold of best F1 over a set of images: ``(threshold, precision, recall, f1)``.

    ``preds``: one :class:`Detections` per image, decoded at a low score threshold (every
    detection is a candidate threshold); ``gts`` the images' annotations. Matching as
    :func:`windowcount.eval.detection.evaluate_detections` (greedy, IoU >= ``iou_threshold``,
    ``iou_type`` quad or box)."""
    match = match_samples(preds, gts, (float(iou_threshold),), iou_type)
    return best_f1_from_match(match, float(iou_threshold))
