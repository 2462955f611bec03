"""Greedy matching of detections to ground truth, for a whole dataset at once.

Rules (the same as COCO's ``evaluateImg`` with ``iscrowd`` regions):

- Within an image, detections are taken in decreasing score (stable order for ties). Each takes
  the unmatched, non-ignored ground-truth window with the highest IoU, if that IoU is
  ``>= threshold``: a true positive. Each ground-truth window is matched at most once.
- A detection that finds no such window is tested against the don't-care (ignored) regions of
  the image, by the fraction of the *detection* inside the region (intersection over the
  detection's area, COCO's crowd overlap), ``>= threshold``: it is then dropped (neither TP nor
  FP). A don't-care region can absorb any number of detections and is never a miss.
- Every other detection is a false positive.

Because higher-scored detections are matched first and never displaced, the matching of the
detections above any score threshold is the same as matching those detections alone, so one
matching serves the PR curve, the operating point and the detection accuracy.

Vectorised: overlaps are computed only for pairs whose boxes overlap, in one batched call; the
greedy pass loops over the detection *rank* (0 .. max detections per image) and treats every
image of a chunk at once.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from windowcount.eval.iou import convex_hull_quads, polygon_area, quad_intersection_pairs

IOU_TYPES = ("quad", "box")
_PAD_BUDGET = 4_000_000  # elements of one padded (images, detections, windows) overlap block


@dataclass
class MatchResult:
    """Per-detection and per-window outcome of matching, flattened over images.

    Detections are stored image by image, each image's in decreasing score. ``det_label[t, i]``
    is 1 (true positive), 0 (false positive) or -1 (dropped on a don't-care region) at IoU
    threshold ``iou_thresholds[t]``; ``gt_matched[t, j]`` says whether ground-truth window j was
    found (always False for ignored regions).
    """

    iou_thresholds: np.ndarray  # (T,)
    n_images: int
    det_image: np.ndarray  # (D,) int
    det_score: np.ndarray  # (D,) float
    det_source: np.ndarray  # (D,) str
    det_label: np.ndarray  # (T, D) int8
    det_iou: np.ndarray  # (T, D) float: IoU with the matched window (0 when unmatched)
    gt_image: np.ndarray  # (G,) int
    gt_ignore: np.ndarray  # (G,) bool
    gt_matched: np.ndarray  # (T, G) bool

    def threshold_index(self, iou_threshold: float) -> int:
        hits = np.nonzero(np.isclose(self.iou_thresholds, iou_threshold))[0]
        if len(hits) == 0:
            raise KeyError(f"IoU threshold {iou_threshold} not evaluated (have {self.iou_thresholds.tolist()})")
        return int(hits[0])

    def subset(self, images: np.ndarray) -> "MatchResult":
        """The result restricted to the given image indices (indices are kept, not renumbered)."""
        keep = np.zeros(self.n_images, dtype=bool)
        keep[np.asarray(images, dtype=np.int64)] = True
        d, g = keep[self.det_image], keep[self.gt_image]
        return MatchResult(
            self.iou_thresholds, self.n_images, self.det_image[d], self.det_score[d], self.det_source[d],
            self.det_label[:, d], self.det_iou[:, d], self.gt_image[g], self.gt_ignore[g], self.gt_matched[:, g],
        )


def _as_quads(q: np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(q, dtype=np.float64)
    if q.size == 0:
        return np.zeros((0, 4, 2), np.float64)
    if q.ndim != 3 or q.shape[1:] != (4, 2):
        raise ValueError(f"{what}: expected quads of shape (N, 4, 2), got {q.shape}")
    return q


def _candidate_pairs(boxes_d: np.ndarray, boxes_g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Local (det, gt) index pairs whose boxes overlap with positive area."""
    if len(boxes_d) == 0 or len(boxes_g) == 0:
        e = np.zeros(0, np.int64)
        return e, e
    lt = np.maximum(boxes_d[:, None, :2], boxes_g[None, :, :2])
    rb = np.minimum(boxes_d[:, None, 2:], boxes_g[None, :, 2:])
    return np.nonzero(np.all(rb > lt, axis=-1))


def _chunks(n_det: np.ndarray, n_gt: np.ndarray) -> list[np.ndarray]:
    """Group images (sorted by detection count) so that each padded block stays small."""
    order = np.argsort(n_det, kind="stable")
    chunks, cur, cur_d, cur_g = [], [], 0, 0
    for i in order:
        d, g = max(int(n_det[i]), 1), max(int(n_gt[i]), 1)
        nd, ng = max(cur_d, d), max(cur_g, g)
        if cur and (len(cur) + 1) * nd * ng > _PAD_BUDGET:
            chunks.append(np.asarray(cur))
            cur, nd, ng = [], d, g
        cur.append(i)
        cur_d, cur_g = nd, ng
    if cur:
        chunks.append(np.asarray(cur))
    return chunks


def match_dataset(
    pred_quads: Sequence[np.ndarray],
    pred_scores: Sequence[np.ndarray],
    gt_quads: Sequence[np.ndarray],
    gt_ignore: Sequence[np.ndarray],
    iou_thresholds: Sequence[float] = (0.5,),
    iou_type: str = "quad",
    pred_sources: Sequence[np.ndarray] | None = None,
) -> MatchResult:
    """Match the detections of every image to its ground truth (see the module doc for rules).

    All inputs are per-image lists of equal length: quads (N, 4, 2), scores (N,), ground truth
    quads (M, 4, 2) and ignore flags (M,). ``iou_type`` is ``"quad"`` (exact polygon IoU) or
    ``"box"`` (IoU of the quads' axis-aligned boxes, what pycocotools' ``bbox`` mode computes).
    """
    if iou_type not in IOU_TYPES:
        raise ValueError(f"iou_type must be one of {IOU_TYPES}, got {iou_type!r}")
    n_img = len(gt_quads)
    if not (len(pred_quads) == len(pred_scores) == len(gt_ignore) == n_img):
        raise ValueError(
            f"match_dataset: {len(pred_quads)} prediction sets, {len(pred_scores)} score sets, "
            f"{n_img} ground truths, {len(gt_ignore)} ignore sets; one of each per image expected"
        )
    thr = np.asarray(list(iou_thresholds), dtype=np.float64).reshape(-1)
    if len(thr) == 0:
        raise ValueError("match_dataset: at least one IoU threshold is needed")

    # Flatten: detections sorted by score within each image.
    dq, ds, dsrc, di, gq, gi, gimg = [], [], [], [], [], [], []
    for i in range(n_img):
        q = _as_quads(pred_quads[i], f"predictions of image {i}")
        s = np.asarray(pred_scores[i], dtype=np.float64).reshape(-1)
        if len(s) != len(q):
            raise ValueError(f"predictions of image {i}: {len(q)} quads but {len(s)} scores")
        src = (np.full(len(q), "model", dtype="<U8") if pred_sources is None
               else np.asarray(pred_sources[i]).astype("<U8").reshape(-1))
        if len(src) != len(q):
            raise ValueError(f"predictions of image {i}: {len(q)} quads but {len(src)} sources")
        order = np.argsort(-s, kind="stable")
        dq.append(q[order]); ds.append(s[order]); dsrc.append(src[order]); di.append(np.full(len(q), i))
        g = _as_quads(gt_quads[i], f"ground truth of image {i}")
        ig = np.asarray(gt_ignore[i], dtype=bool).reshape(-1)
        if len(ig) != len(g):
            raise ValueError(f"ground truth of image {i}: {len(g)} quads but {len(ig)} ignore flags")
        gq.append(g); gi.append(ig); gimg.append(np.full(len(g), i))
    cat = lambda parts, shape, dt: np.concatenate(parts).astype(dt) if parts else np.zeros(shape, dt)  # noqa: E731
    det_q, det_s = cat(dq, (0, 4, 2), np.float64), cat(ds, (0,), np.float64)
    det_src, det_img = cat(dsrc, (0,), "<U8"), cat(di, (0,), np.int64)
    gt_q, gt_ig, gt_img = cat(gq, (0, 4, 2), np.float64), cat(gi, (0,), bool), cat(gimg, (0,), np.int64)
    n_det = np.bincount(det_img, minlength=n_img)
    n_gt = np.bincount(gt_img, minlength=n_img)
    det_off = np.concatenate([[0], np.cumsum(n_det)[:-1]]).astype(np.int64)
    gt_off = np.concatenate([[0], np.cumsum(n_gt)[:-1]]).astype(np.int64)

    # Candidate pairs (boxes overlap), global indices.
    det_b = np.concatenate([det_q.min(1), det_q.max(1)], 1)
    gt_b = np.concatenate([gt_q.min(1), gt_q.max(1)], 1)
    pd_parts, pg_parts = [], []
    for i in np.nonzero((n_det > 0) & (n_gt > 0))[0]:
        a, b = det_off[i], gt_off[i]
        k, g = _candidate_pairs(det_b[a : a + n_det[i]], gt_b[b : b + n_gt[i]])
        pd_parts.append(k + a); pg_parts.append(g + b)
    pair_d = np.concatenate(pd_parts) if pd_parts else np.zeros(0, np.int64)
    pair_g = np.concatenate(pg_parts) if pg_parts else np.zeros(0, np.int64)

    # Overlap per pair: IoU for windows, intersection over detection area for don't-care regions.
    if iou_type == "quad":
        # Convex hulls: a crossing or concave predicted quad is scored by the region it spans.
        det_q, gt_q = convex_hull_quads(det_q), convex_hull_quads(gt_q)
        inter = quad_intersection_pairs(det_q[pair_d], gt_q[pair_g])
        area_d, area_g = polygon_area(det_q), polygon_area(gt_q)
    else:
        lt = np.maximum(det_b[pair_d, :2], gt_b[pair_g, :2])
        rb = np.minimum(det_b[pair_d, 2:], gt_b[pair_g, 2:])
        wh = np.clip(rb - lt, 0, None)
        inter = wh[:, 0] * wh[:, 1]
        area_d = np.prod(det_b[:, 2:] - det_b[:, :2], axis=1)
        area_g = np.prod(gt_b[:, 2:] - gt_b[:, :2], axis=1)
    ad, ag = area_d[pair_d], area_g[pair_g]
    union = ad + ag - inter
    iou = np.where(union > 0, inter / np.maximum(union, 1e-12), 0.0)
    iof = np.where(ad > 0, inter / np.maximum(ad, 1e-12), 0.0)
    overlap = np.where(gt_ig[pair_g], iof, iou)

    T, D, G = len(thr), len(det_s), len(gt_ig)
    det_label = np.zeros((T, D), np.int8)
    det_iou = np.zeros((T, D), np.float64)
    gt_matched = np.zeros((T, G), bool)
    pair_img = det_img[pair_d]
    for chunk in _chunks(n_det, n_gt):
        if n_det[chunk].max(initial=0) == 0:
            continue
        _match_chunk(chunk, thr, n_det, n_gt, det_off, gt_off, gt_ig, pair_img, pair_d, pair_g, overlap,
                     det_label, det_iou, gt_matched)
    return MatchResult(thr, n_img, det_img, det_s, det_src, det_label, det_iou, gt_img, gt_ig, gt_matched)


def _match_chunk(chunk, thr, n_det, n_gt, det_off, gt_off, gt_ig, pair_img, pair_d, pair_g, overlap,
                 det_label, det_iou, gt_matched) -> None:
    """Greedy matching of one chunk of images, all images in parallel, one detection rank at a time."""
    n_i, dmax, gmax = len(chunk), int(n_det[chunk].max()), max(int(n_gt[chunk].max(initial=0)), 1)
    pos = np.full(len(n_det), -1, np.int64)
    pos[chunk] = np.arange(n_i)
    sel = pos[pair_img] >= 0
    rows = pos[pair_img[sel]]
    k = pair_d[sel] - det_off[chunk][rows]
    g = pair_g[sel] - gt_off[chunk][rows]
    ov = np.zeros((n_i, dmax, gmax), np.float64)
    ov[rows, k, g] = overlap[sel]
    slots_g = np.arange(gmax)[None, :]
    gt_valid = slots_g < n_gt[chunk][:, None]
    gidx = np.clip(gt_off[chunk][:, None] + slots_g, 0, max(len(gt_ig) - 1, 0))
    ign = np.where(gt_valid, gt_ig[gidx] if len(gt_ig) else False, False)
    det_valid = np.arange(dmax)[None, :] < n_det[chunk][:, None]
    ar = np.arange(n_i)
    for t, th in enumerate(thr):
        matched = np.zeros((n_i, gmax), bool)
        lab = np.zeros((n_i, dmax), np.int8)
        miou = np.zeros((n_i, dmax), np.float64)
        for r in range(dmax):
            o = ov[:, r, :]
            cand = np.where(gt_valid & ~ign & ~matched, o, -1.0)
            best = np.argmax(cand, axis=1)
            bv = cand[ar, best]
            hit = det_valid[:, r] & (bv >= th)
            matched[ar[hit], best[hit]] = True
            lab[hit, r] = 1
            miou[hit, r] = bv[hit]
            ci = np.where(gt_valid & ign, o, -1.0).max(axis=1)
            lab[det_valid[:, r] & ~hit & (ci >= th), r] = -1
        ri, ki = np.nonzero(det_valid)
        didx = det_off[chunk][ri] + ki
        det_label[t, didx] = lab[ri, ki]
        det_iou[t, didx] = miou[ri, ki]
        rg, kg = np.nonzero(gt_valid)
        gt_matched[t, gt_off[chunk][rg] + kg] = matched[rg, kg]
