"""Detection metrics: AP (all-point), precision / recall at the operating point, accuracy.

Definitions (every number of Tables I and II comes from here):

- ``ap``: area under the precision-recall curve with all-point interpolation (VOC 2010+): all
  detections of the evaluated images pooled and sorted by score, precision made monotone
  (each point takes the best precision at any higher recall), area summed over every recall
  step. Detections dropped on don't-care regions take no part.
- ``precision``, ``recall``, ``tp``, ``fp``: over the detections with ``score >= score_threshold``.
- ``accuracy``: fraction of (non-ignored) ground-truth windows matched by some detection of any
  score (the paper's detection accuracy, Table II); equal to the recall at the lowest score.
- Empty cases: with no ground truth (``n_gt == 0``), ``ap``, ``recall`` and ``accuracy`` are NaN
  (undefined). With ground truth but no detection, ``ap``, ``recall`` and ``accuracy`` are 0.
  ``precision`` with no detection above the threshold is 0 when there is ground truth (nothing
  was found) and NaN when there is none; with detections but no ground truth it is 0 (all FP).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from windowcount.eval.matching import MatchResult, match_dataset
from windowcount.structures import Detections, FacadeSample

__all__ = [
    "pr_curve",
    "average_precision",
    "average_precision_101",
    "summarize",
    "evaluate_detections",
    "match_samples",
    "summarize_groups",
]


def pr_curve(scores: np.ndarray, labels: np.ndarray, n_gt: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Precision, recall and score after each detection, in decreasing score.

    ``labels``: 1 TP, 0 FP, -1 ignored (removed). Ties keep their given order (stable sort), as
    pycocotools does.
    """
    scores = np.asarray(scores, dtype=np.float64).reshape(-1)
    labels = np.asarray(labels).reshape(-1)
    keep = labels >= 0
    scores, labels = scores[keep], labels[keep]
    order = np.argsort(-scores, kind="mergesort")
    tp = np.cumsum(labels[order] == 1)
    fp = np.cumsum(labels[order] == 0)
    precision = tp / np.maximum(tp + fp, 1)
    recall = tp / n_gt if n_gt > 0 else np.full(len(tp), np.nan)
    return precision, recall, scores[order]


def _envelope(precision: np.ndarray) -> np.ndarray:
    """Monotone (non-increasing in recall) precision: best precision at this or higher recall."""
    return np.maximum.accumulate(precision[::-1])[::-1] if len(precision) else precision


def _interpolated_ap(scores: np.ndarray, labels: np.ndarray, n_gt: int, recall_points: int | None) -> float:
    """AP from the monotone PR curve: its area (``recall_points=None``) or its mean over that
    many evenly spaced recalls; NaN when ``n_gt == 0``, 0 without any detection."""
    if n_gt == 0:
        return float("nan")
    precision, recall, _ = pr_curve(scores, labels, n_gt)
    if len(precision) == 0:
        return 0.0
    p = _envelope(precision)
    if recall_points is None:
        # Recall rises by 1 / n_gt at each true positive and nowhere else, so the area is the mean
        # of the monotone precision at the true positives over n_gt (exact for a perfect ranking).
        rises = np.diff(np.concatenate([[0.0], recall * n_gt])) > 0.5
        return float(np.sum(p[rises]) / n_gt)
    r_thr = np.linspace(0.0, 1.0, recall_points)
    idx = np.searchsorted(recall, r_thr, side="left")
    q = np.where(idx < len(p), p[np.minimum(idx, len(p) - 1)], 0.0)
    return float(q.mean())


def average_precision(scores: np.ndarray, labels: np.ndarray, n_gt: int) -> float:
    """All-point interpolated AP (area under the monotone PR curve); NaN when ``n_gt == 0``."""
    return _interpolated_ap(scores, labels, n_gt, None)


def best_f1(scores: np.ndarray, labels: np.ndarray, n_gt: int) -> tuple[float, float]:
    """The highest F1 over score thresholds and the threshold reaching it (a detection counts
    when its score >= threshold): the operating point to choose on a validation split.
    Among tied scores only the last of the tie is a threshold one can set. (NaN, NaN) without
    ground truth or detections."""
    precision, recall, thr = pr_curve(scores, labels, n_gt)
    if n_gt == 0 or len(precision) == 0:
        return float("nan"), float("nan")
    settable = np.r_[thr[1:] != thr[:-1], True]
    f1 = np.where(settable, 2 * precision * recall / np.maximum(precision + recall, 1e-12), -1.0)
    k = int(np.argmax(f1))
    return float(f1[k]), float(thr[k])


def average_precision_101(scores: np.ndarray, labels: np.ndarray, n_gt: int) -> float:
    """COCO's 101-point interpolated AP (recall 0, 0.01, ..., 1), for comparison with pycocotools.

    It samples the same monotone curve at 101 recall values instead of integrating it; for any
    curve the two differ by at most 0.01 (see docs/evaluation.md).
    """
    return _interpolated_ap(scores, labels, n_gt, 101)


def summarize(match: MatchResult, iou_threshold: float = 0.5, score_threshold: float = 0.5,
              images: np.ndarray | None = None) -> dict:
    """Scalar metrics of a :class:`MatchResult` (optionally over a subset of its images)."""
    m = match if images is None else match.subset(images)
    t = m.threshold_index(iou_threshold)
    lab = m.det_label[t]
    n_gt = int(np.sum(~m.gt_ignore))
    above = m.det_score >= score_threshold
    tp = int(np.sum((lab == 1) & above))
    fp = int(np.sum((lab == 0) & above))
    if n_gt > 0:
        recall = tp / n_gt
        accuracy = float(np.sum(m.gt_matched[t])) / n_gt
        precision = tp / (tp + fp) if tp + fp > 0 else 0.0
    else:
        recall = accuracy = float("nan")
        precision = 0.0 if tp + fp > 0 else float("nan")
    f1, f1_thr = best_f1(m.det_score, lab, n_gt)
    return {
        "ap": average_precision(m.det_score, lab, n_gt),
        "best_f1": f1,
        "best_f1_threshold": f1_thr,
        "precision": float(precision),
        "recall": float(recall),
        "accuracy": float(accuracy),
        "tp": tp,
        "fp": fp,
        "n_gt": n_gt,
        "n_pred": int(len(m.det_score)),
        "n_pred_above": int(np.sum(above)),
        "n_ignored_pred": int(np.sum(lab == -1)),
        "n_images": int(m.n_images if images is None else len(np.unique(np.asarray(images)))),
        "iou_threshold": float(iou_threshold),
        "score_threshold": float(score_threshold),
    }


def match_samples(
    predictions: Sequence[Detections],
    ground_truths: Sequence[FacadeSample],
    iou_thresholds: Sequence[float] = (0.5,),
    iou_type: str = "quad",
) -> MatchResult:
    """:func:`match_dataset` over project structures (one Detections per FacadeSample)."""
    if len(predictions) != len(ground_truths):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truths)} ground-truth samples")
    return match_dataset(
        [p.quads for p in predictions],
        [p.scores for p in predictions],
        [g.quads for g in ground_truths],
        [g.ignore for g in ground_truths],
        iou_thresholds=iou_thresholds,
        iou_type=iou_type,
        pred_sources=[p.sources for p in predictions],
    )


def evaluate_detections(
    predictions: Sequence[Detections],
    ground_truths: Sequence[FacadeSample],
    iou_threshold: float = 0.5,
    score_threshold: float = 0.5,
    *,
    iou_type: str = "quad",
    iou_thresholds: Sequence[float] = (),
) -> dict:
    """Metrics of one prediction set per sample, pooled over all samples (flat dict of numbers).

    Keys: ``ap, precision, recall, accuracy, tp, fp, n_gt, n_pred, n_pred_above,
    n_ignored_pred, n_images, iou_threshold, score_threshold``; for each extra threshold ``t`` in
    ``iou_thresholds`` also ``ap@t`` (e.g. ``"ap@0.75"``). ``iou_type="box"`` compares the quads'
    axis-aligned boxes instead of the quads.
    """
    thr = [float(iou_threshold)] + [float(t) for t in iou_thresholds if not np.isclose(t, iou_threshold)]
    match = match_samples(predictions, ground_truths, thr, iou_type)
    out = summarize(match, iou_threshold, score_threshold)
    out["iou_type"] = iou_type
    for t in thr[1:]:
        n_gt = int(np.sum(~match.gt_ignore))
        out[f"ap@{t:g}"] = average_precision(match.det_score, match.det_label[match.threshold_index(t)], n_gt)
    return out


def summarize_groups(match: MatchResult, group_ids: Sequence[str], iou_threshold: float = 0.5,
                     score_threshold: float = 0.5) -> dict[str, dict]:
    """:func:`summarize` per group of images (e.g. ``FacadeSample.facade_id``), groups sorted by name.

    Detections and windows are pooled within a group (micro-average), as for the whole set.
    """
    groups = np.asarray([str(g) for g in group_ids])
    if len(groups) != match.n_images:
        raise ValueError(f"{len(groups)} group ids for {match.n_images} images")
    names, img_group = np.unique(groups, return_inverse=True)
    # One stable sort per array instead of a mask over everything per group.
    d_grp, g_grp = img_group[match.det_image], img_group[match.gt_image]
    d_ord, g_ord = np.argsort(d_grp, kind="stable"), np.argsort(g_grp, kind="stable")
    d_cut = np.searchsorted(d_grp[d_ord], np.arange(len(names) + 1))
    g_cut = np.searchsorted(g_grp[g_ord], np.arange(len(names) + 1))
    out = {}
    for k, name in enumerate(names):
        d, g = d_ord[d_cut[k]:d_cut[k + 1]], g_ord[g_cut[k]:g_cut[k + 1]]
        sub = MatchResult(match.iou_thresholds, int(np.sum(img_group == k)), match.det_image[d], match.det_score[d],
                          match.det_source[d], match.det_label[:, d], match.det_iou[:, d], match.gt_image[g],
                          match.gt_ignore[g], match.gt_matched[:, g])
        out[str(name)] = summarize(sub, iou_threshold, score_threshold)
    return out
