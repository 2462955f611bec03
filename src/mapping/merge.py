"""Windows of all frames on the facade plane -> unique windows (pure functions over arrays).

Boxes are ``(x_left, y_bottom, x_right, y_top)`` on the plane. ``register_frames`` removes the
small per-frame offsets that attitude errors and lateral drift leave (a frame's windows are
shifted onto those already mapped, within a bound smaller than the window spacing);
``merge_windows`` clusters boxes greedily (NMS that averages its cluster instead of dropping it).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from windowcount.geometry import box_area, box_iou
from windowcount.mapping.grouped import group_medians


@dataclass
class MergeResult:
    boxes: np.ndarray  # (K, 4) unique windows
    support: np.ndarray  # (K,) number of frames that saw each window
    scores: np.ndarray  # (K,) mean score of the members
    truncated_only: np.ndarray  # (K,) bool: seen only cut by the image border
    labels: np.ndarray  # (M,) unique-window index of every input box (-1: dropped)


def register_frames(
    boxes: np.ndarray,
    frame: np.ndarray,
    n_frames: int,
    max_shift: float = 0.5,
    min_iou: float = 0.3,
    truncated: np.ndarray | None = None,
) -> np.ndarray:
    """Per-frame (dx, dy) (F, 2) that align each frame's boxes with the boxes of the frames
    before it (already shifted). ``max_shift`` is a fraction of the median box width/height;
    a frame with no overlapping window keeps a zero shift. The mean shift is removed, so the
    flight as a whole stays where the telemetry put it."""
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    shifts = np.zeros((n_frames, 2))
    if len(boxes) < 2:
        return shifts
    trunc = np.zeros(len(boxes), bool) if truncated is None else np.asarray(truncated, bool)
    size = np.median(boxes[:, 2:] - boxes[:, :2], axis=0)
    bound = max_shift * size
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    done = np.zeros(len(boxes), bool)
    has_shift = np.zeros(n_frames, bool)  # frames without overlap keep a zero shift
    for f in range(n_frames):
        cur = np.flatnonzero((frame == f) & ~trunc)
        ref = np.flatnonzero(done & ~trunc)
        if len(cur) and len(ref):
            # candidate shifts: every pair's centre difference within the bound
            d = (centre[ref][None, :, :] + shifts[frame[ref]][None, :, :]) - centre[cur][:, None, :]
            ok = (np.abs(d) <= bound).all(-1)
            if ok.any():
                cand = d[ok]  # (C, 2)
                cb = boxes[cur][None, :, :] + np.tile(cand, 2)[:, None, :]  # (C, n_cur, 4)
                rb = boxes[ref] + np.tile(shifts[frame[ref]], 2)
                iou = box_iou(cb.reshape(-1, 4), rb).reshape(len(cand), len(cur), len(ref)).max(-1)
                votes = (iou >= min_iou).sum(-1) + iou.mean(-1) * 1e-3
                best = cand[np.argmax(votes)]
                # refine: median centre difference of the pairs that agree with the best shift
                near = ok & (np.abs(d - best).max(-1) <= 0.25 * bound.max())
                shifts[f] = np.median(d[near], axis=0) if near.any() else best
                has_shift[f] = True
        done |= frame == f
    if has_shift.any():
        shifts -= shifts.mean(axis=0)
    return shifts


def merge_windows(
    boxes: np.ndarray,
    frame: np.ndarray,
    scores: np.ndarray | None = None,
    truncated: np.ndarray | None = None,
    centrality: np.ndarray | None = None,
    iou_threshold: float = 0.15,
    contain_threshold: float = 0.6,
    min_frames: int = 1,
    count_truncated_only: bool = False,
) -> MergeResult:
    """Greedy clustering of facade boxes into unique windows.

    The best remaining box (whole before cut by the border, then higher score, then nearer the
    image centre) seeds a cluster; every unassigned box of another frame with IoU above
    ``iou_threshold`` joins it (a border-cut box also when more than ``contain_threshold`` of it
    lies inside the seed), at most one per frame (the best overlap). A cluster's box is the
    median of its whole members (the hull of its members when all are cut). Clusters seen in
    fewer than ``min_frames`` frames are dropped.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    m = len(boxes)
    scores = np.ones(m) if scores is None else np.asarray(scores, dtype=np.float64).reshape(-1)
    trunc = np.zeros(m, bool) if truncated is None else np.asarray(truncated, bool).reshape(-1)
    cen = np.zeros(m) if centrality is None else np.asarray(centrality, dtype=np.float64).reshape(-1)
    valid = np.isfinite(boxes).all(1) & (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    labels = np.full(m, -1, dtype=np.int64)
    if not valid.any():
        return MergeResult(np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0), np.zeros(0, bool), labels)
    order = np.lexsort((cen, -scores, trunc))  # primary: whole boxes first
    order = order[valid[order]]
    area = box_area(boxes)
    assigned = ~valid
    out_boxes, support, mean_score, trunc_only = [], [], [], []
    for i in order:
        if assigned[i]:
            continue
        # one row of overlaps per seed (seeds are few): O(windows x boxes), no M x M matrix
        wh = np.clip(np.minimum(boxes[:, 2:], boxes[i, 2:]) - np.maximum(boxes[:, :2], boxes[i, :2]), 0, None)
        inter = wh[:, 0] * wh[:, 1]
        iou = inter / np.maximum(area + area[i] - inter, 1e-12)
        ioa = inter / np.maximum(area, 1e-12)  # fraction of each box inside the seed
        cand = ~assigned & (frame != frame[i])
        strength = np.where(trunc, np.maximum(iou, np.where(ioa > contain_threshold, ioa, 0)), iou)
        cand &= (iou > iou_threshold) | (trunc & (ioa > contain_threshold))
        idx = np.flatnonzero(cand)
        if len(idx):  # one member per frame: the strongest overlap
            idx = idx[np.lexsort((-strength[idx], frame[idx]))]
            idx = idx[np.r_[True, frame[idx][1:] != frame[idx][:-1]]]
        members = np.r_[i, idx]
        assigned[members] = True
        whole = members[~trunc[members]]
        if len(whole):
            box = np.median(boxes[whole], axis=0)
        else:
            box = np.r_[boxes[members, :2].min(0), boxes[members, 2:].max(0)]
        k = len(out_boxes)
        labels[members] = k
        out_boxes.append(box)
        support.append(len(np.unique(frame[members])))
        mean_score.append(scores[members].mean())
        trunc_only.append(len(whole) == 0)
    res_boxes = np.asarray(out_boxes).reshape(-1, 4)
    support_a = np.asarray(support, dtype=np.int64)
    keep = support_a >= min_frames
    if not count_truncated_only:
        keep &= ~np.asarray(trunc_only, bool)
    remap = np.full(len(res_boxes), -1, dtype=np.int64)
    remap[keep] = np.arange(keep.sum())
    labels = np.where(labels >= 0, remap[np.maximum(labels, 0)], -1)
    return MergeResult(res_boxes[keep], support_a[keep], np.asarray(mean_score)[keep], np.asarray(trunc_only, bool)[keep], labels)


def join_cut_pieces(merged: MergeResult, plane: np.ndarray, frame: np.ndarray, scores: np.ndarray,
                    cut: np.ndarray, tolerance: float = 0.35) -> MergeResult:
    """Clusters that are pieces of one window seen only cut by the border, joined.

    A window cut by the image border leaves boxes whose cut side is the border: their plane boxes
    differ in extent, so the merge can leave them in several clusters (a sliver of a few pixels
    beside a half), each then judged too small. Two clusters are one window when every member of
    both is cut, the same sides were never seen uncut in either, their known edge on the cut axis
    lies within ``tolerance`` x the flight's typical whole window width (height) of each other,
    they overlap by half the shorter on the other axis, and no frame holds a box of both.
    ``cut`` (M, 4): the facade-box sides (left, bottom, right, top) the border cut."""
    labels = merged.labels
    k = len(merged.boxes)
    ok = labels >= 0
    cut = np.asarray(cut, bool).reshape(-1, 4)
    if k < 2 or not ok.any():
        return merged
    seen = np.zeros((k, 4))
    np.add.at(seen, labels[ok], (~cut[ok]).astype(np.float64))
    unknown = seen == 0
    whole = np.zeros(k, bool)
    whole[labels[ok & ~cut.any(1)]] = True
    piece = np.flatnonzero(~whole & unknown.any(1))
    if len(piece) < 2:
        return merged
    b = merged.boxes
    ref = b[whole] if whole.any() else b
    typ = np.median(ref[:, 2:] - ref[:, :2], axis=0)  # typical width, height
    # each piece's known edge per side: the median of the members that saw it uncut
    edge = np.full((k, 4), np.nan)
    for side in range(4):  # four sides, each vectorised over members
        use = ok & ~cut[:, side]
        edge[:, side] = group_medians(labels[use], plane[use, side], k)[0]
    p = piece
    u = unknown[p]
    same_sides = (u[:, None, :] == u[None, :, :]).all(-1)
    x_cut = u[:, [0, 2]].any(1)
    y_cut = u[:, [1, 3]].any(1)
    pb = b[p]

    def overlap(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        ov = np.minimum(hi[:, None], hi[None, :]) - np.maximum(lo[:, None], lo[None, :])
        return ov > 0.5 * np.minimum((hi - lo)[:, None], (hi - lo)[None, :])

    def near(sides: tuple[int, int], size: float) -> np.ndarray:  # known edges of the axis close
        e = edge[p][:, list(sides)]
        d = np.abs(e[:, None, :] - e[None, :, :])
        both = np.isfinite(d)
        return (both.any(-1)) & (np.where(both, d, 0.0) <= tolerance * size).all(-1)

    join = same_sides & (
        (x_cut[:, None] & ~y_cut[:, None] & overlap(pb[:, 1], pb[:, 3]) & near((0, 2), typ[0]))
        | (y_cut[:, None] & ~x_cut[:, None] & overlap(pb[:, 0], pb[:, 2]) & near((1, 3), typ[1]))
    )
    np.fill_diagonal(join, False)
    if not join.any():
        return merged
    frames_of = np.zeros((k, int(frame.max()) + 1), bool)
    frames_of[labels[ok], frame[ok]] = True
    root = np.arange(k)
    for i, j in zip(*np.nonzero(np.triu(join))):  # pairs among the pieces: few
        a, c = p[i], p[j]
        while root[a] != a:
            a = root[a]
        while root[c] != c:
            c = root[c]
        if a == c or (frames_of[a] & frames_of[c]).any():
            continue
        lo, hi = min(a, c), max(a, c)
        root[hi] = lo
        frames_of[lo] |= frames_of[hi]
    for i in range(k):  # flatten the tree
        r = i
        while root[r] != r:
            r = root[r]
        root[i] = r
    if (root == np.arange(k)).all():
        return merged
    keep, new = np.unique(root, return_inverse=True)
    n = len(keep)
    lab = np.where(ok, new[np.maximum(labels, 0)], -1)
    lo_xy = np.full((n, 2), np.inf)
    hi_xy = np.full((n, 2), -np.inf)
    np.minimum.at(lo_xy, new, b[:, :2])
    np.maximum.at(hi_xy, new, b[:, 2:])
    boxes = np.where((np.bincount(new, minlength=n) > 1)[:, None], np.c_[lo_xy, hi_xy], b[keep])
    support = frames_of[keep].sum(1).astype(np.int64)
    sc = np.bincount(lab[ok], np.asarray(scores, dtype=np.float64)[ok], n) / np.maximum(np.bincount(lab[ok], minlength=n), 1)
    trunc_only = np.bincount(new, ~merged.truncated_only, n) == 0  # every joined cluster seen only cut
    return MergeResult(boxes, support, sc, trunc_only, lab)
