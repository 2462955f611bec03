"""Multi-view fusion on the facade plane: what the whole flight saw of each window (pure functions
over arrays).

A flight sees each window in many frames. Once the frames' boxes are clustered on the plane
(:func:`windowcount.mapping.merge.merge_windows`), every cluster can be projected back into
every frame: where at least ``view_fraction`` of it falls inside the image, the detector should
have found it. That gives each window

- ``detections``: frames with a box of it (first pass, plus re-detections: low-score peaks of the
  detector found where the window is expected and no box was);
- ``expected_views``: frames where it is in view (or was detected);
- ``visibility_support`` = detections / expected views: a window seen in 3 of 15 frames where it
  was in view is weaker than one seen in 3 of 3.

Windows cut by the image border are partial observations: a cut side says nothing of where the
window ends. A window only ever seen cut counts when its visible part is consistent with the
whole windows of its row (size) and at least ``partial_min_fraction`` of it was in view; its box
is completed to the row's window size. A cluster whose members move on the plane as the camera
climbs (slope of plane height against camera height) is not on this facade (parallax of a
neighbouring building, of something seen through an opening): it is rejected as ``off_plane``.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from windowcount.geometry import box_iou
from windowcount.mapping.grouped import group_medians
from windowcount.mapping.plane import in_image_fraction, quad_in_image_fraction

REASONS = ("low_support", "off_plane", "partial_too_small", "partial_inconsistent", "duplicate")


@dataclass
class FusionParams:
    """The acceptance rule (chosen on synthetic flights: ``benchmarks/counting_fusion.py``)."""

    min_support: float = 0.5  # detections / expected views
    min_detections: int = 2  # ... and at least this many frames (fewer when fewer views were expected)
    view_fraction: float = 0.5  # a window is expected in a frame when this share of it projects inside the image
    redetect_iou: float = 0.3  # a low-score peak re-detects a window when their plane boxes overlap this much
    partial_min_fraction: float = 0.45  # a window only seen cut counts when this share of it was in view (0.5 is the truth rule; measured shares run low)
    partial_size_tolerance: float = 0.35  # its uncut sizes within this fraction of its row's windows
    offplane_max_slope: float = 0.25  # |d(plane position) / d(camera position)| allowed on the facade
    offplane_min_span_m: float = 0.6  # the camera must move this much among a window's frames to judge
    low_support_below: float = 0.65  # an accepted window under this support is flagged low_support
    duplicate_iou: float = 0.3  # accepted windows overlapping this much, never in one frame together, are one

    def __post_init__(self) -> None:
        for name in ("min_support", "view_fraction", "redetect_iou", "partial_min_fraction", "low_support_below",
                     "duplicate_iou"):
            v = getattr(self, name)
            if not 0.0 <= v <= 1.0:
                raise ValueError(f"mapping.{name} must be in [0, 1], got {v}")
        if self.min_detections < 1:
            raise ValueError(f"mapping.min_detections must be >= 1, got {self.min_detections}")


@dataclass
class FusedWindows:
    """Per cluster (K): the (completed) box, its support, whether it is accepted and why not."""

    boxes: np.ndarray  # (K, 4) facade boxes; partial ones completed to their row's size
    accepted: np.ndarray  # (K,) bool
    reason: np.ndarray  # (K,) "" when accepted, else one of REASONS
    detections: np.ndarray  # (K,) frames with a box of the window (first pass + re-detections)
    expected_views: np.ndarray  # (K,) frames where it is in view or was detected
    visibility_support: np.ndarray  # (K,) detections / expected views
    partial: np.ndarray  # (K,) bool: only ever seen cut by the image border on some side
    unknown_sides: np.ndarray  # (K, 4) bool: left, bottom, right, top never seen
    visible_fraction: np.ndarray  # (K,) the largest share of the window seen (1 for whole ones)
    slope: np.ndarray  # (K,) plane drift per metre of camera motion (NaN: not measurable)
    redetected: np.ndarray  # (K,) frames added by re-detection
    duplicate_of: np.ndarray  # (K,) the window a piece belongs to (-1: none)
    peak_labels: np.ndarray  # (P,) the cluster each peak re-detected (-1: none)
    sources: list[dict] = field(default_factory=list)  # (K,) {source: frames}


def detection_matrix(labels: np.ndarray, frame: np.ndarray, k: int, n_frames: int) -> np.ndarray:
    """(K, F) bool: window k has a box in frame f."""
    out = np.zeros((k, n_frames), bool)
    ok = labels >= 0
    out[labels[ok], frame[ok]] = True
    return out


def redetect(peak_plane: np.ndarray, peak_frame: np.ndarray, peak_scores: np.ndarray, boxes: np.ndarray,
             wanted: np.ndarray, iou_threshold: float) -> np.ndarray:
    """(P,) the window each low-score peak re-detects, -1 for none: the window its plane box overlaps
    most (IoU >= ``iou_threshold``) among those ``wanted`` (K, F) in its frame (expected there,
    not detected); one peak per window and frame, the best overlap (then score)."""
    p = len(peak_plane)
    out = np.full(p, -1, np.int64)
    if p == 0 or len(boxes) == 0:
        return out
    ok = np.isfinite(peak_plane).all(1)
    iou = np.zeros((p, len(boxes)))
    iou[ok] = box_iou(peak_plane[ok], boxes)
    iou = np.where(wanted[:, peak_frame].T & (iou >= iou_threshold), iou, 0.0)
    best = iou.argmax(1)
    hit = iou[np.arange(p), best] > 0
    idx = np.flatnonzero(hit)
    if len(idx):  # one peak per (window, frame): sort by key then by -iou, -score; keep the first
        key = best[idx] * (int(peak_frame.max()) + 1) + peak_frame[idx]
        order = np.lexsort((-peak_scores[idx], -iou[idx, best[idx]], key))
        first = np.r_[True, key[order][1:] != key[order][:-1]]
        chosen = idx[order][first]
        out[chosen] = best[chosen]
    return out


def plane_slopes(plane: np.ndarray, cut: np.ndarray, camera_xy: np.ndarray, labels: np.ndarray, frame: np.ndarray,
                 k: int, min_span_m: float) -> np.ndarray:
    """(K, 2) how far a window's members move on the plane per metre the camera moves, X and Y:
    the least-squares slope of each side's position (left, right against camera X; bottom, top
    against camera height) over the members that saw that side uncut (a cut side is the image
    border and moves with the camera); per axis the one of its two sides of smaller magnitude,
    signed. NaN where no side has 3 members over a camera span of ``min_span_m``. A point on the facade
    stays put (slope ~ the depth error); one at distance D' maps with slope 1 - D / D'."""
    ok = labels >= 0
    lab, fr = labels[ok], frame[ok]
    per_side = np.full((k, 4), np.nan)
    for side, axis in ((0, 0), (2, 0), (1, 1), (3, 1)):  # four sums per side, vectorised over windows
        use = ~cut[ok, side]
        lb, c, y = lab[use], camera_xy[fr[use], axis], plane[ok][use, side]
        n = np.bincount(lb, minlength=k).astype(np.float64)
        sc, sy = np.bincount(lb, c, k), np.bincount(lb, y, k)
        scc, scy = np.bincount(lb, c * c, k), np.bincount(lb, c * y, k)
        lo, hi = np.full(k, np.inf), np.full(k, -np.inf)
        np.minimum.at(lo, lb, c)
        np.maximum.at(hi, lb, c)
        var = n * scc - sc * sc
        good = (n >= 3) & (hi - lo >= min_span_m) & (var > 1e-12)
        per_side[good, side] = (n * scy - sc * sy)[good] / var[good]
    return np.column_stack([_smaller(per_side[:, 0], per_side[:, 2]), _smaller(per_side[:, 1], per_side[:, 3])])


def _smaller(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Elementwise the value of smaller magnitude (NaN only where both are)."""
    return np.where(np.isnan(a) | (np.abs(b) < np.abs(a)), b, a)


def local_slopes(plane: np.ndarray, cut: np.ndarray, camera_xy: np.ndarray, labels: np.ndarray, frame: np.ndarray,
                 k: int, max_gap: int = 8, min_step_m: float = 0.5, min_pairs: int = 4) -> np.ndarray:
    """(K, 2) the median signed plane drift per metre of camera motion, X and Y, over pairs of a
    window's members a few frames apart (``max_gap``); NaN with fewer than ``min_pairs``.

    :func:`plane_slopes` fits one line through all members; a regular grid of windows on a
    farther plane slides through its own neighbours' places as the camera climbs, so one cluster
    holds several of them and the fit sees a sawtooth of slope ~0. Pairs close in time mostly
    belong to one of them: their median keeps the slope. Vectorised: members sorted by window and
    frame, then compared with the next ``max_gap`` ones."""
    ok = np.flatnonzero(labels >= 0)
    out = np.full((k, 2), np.nan)
    if len(ok) < 2:
        return out
    order = ok[np.lexsort((frame[ok], labels[ok]))]
    lab, fr = labels[order], frame[order]
    pl, ct, cam = plane[order], cut[order], camera_xy[frame[order]]
    pair_lab, pair_slope = [], []
    for g in range(1, max_gap + 1):  # a few shifts, each over every member at once
        i, j = np.arange(len(order) - g), np.arange(g, len(order))
        same = (lab[i] == lab[j]) & (fr[j] - fr[i] <= max_gap)
        for axis, sides in ((0, (0, 2)), (1, (1, 3))):
            d_cam = cam[j, axis] - cam[i, axis]
            move = same & (np.abs(d_cam) >= min_step_m)
            # the first side both views saw uncut (a cut side is the border, moving with the camera)
            s0, s1 = sides
            use0 = ~ct[i, s0] & ~ct[j, s0]
            use1 = ~ct[i, s1] & ~ct[j, s1]
            d_pos = np.where(use0, pl[j, s0] - pl[i, s0], np.where(use1, pl[j, s1] - pl[i, s1], np.nan))
            m = move & np.isfinite(d_pos)
            pair_lab.append(lab[i][m] * 2 + axis)
            with np.errstate(divide="ignore", invalid="ignore"):
                pair_slope.append(d_pos[m] / d_cam[m])  # signed: attitude noise scatters both ways, parallax one
    pl_lab = np.concatenate(pair_lab)
    sl = np.concatenate(pair_slope)
    if len(sl) == 0:
        return out
    med, count = group_medians(pl_lab, sl, 2 * k)
    return np.where(count >= min_pairs, med, np.nan).reshape(k, 2)


def drift_beyond_trend(signed: np.ndarray, boxes: np.ndarray, reliable: np.ndarray, tolerance: float,
                       max_gradient: float = 0.03) -> np.ndarray:
    """(K,) a window's drift (``signed`` (K, 2) slopes, X and Y) beyond the facade's at its height,
    the larger axis, absolute. Mapping errors make the facade itself drift, smoothly with height
    (heights off by a few percent high up a long climb, a depth error): the facade's drift is a
    line in the window's height, fitted to the ``reliable`` windows and refitted without those
    more than ``tolerance`` off it (a farther building's windows); a constant with fewer than 3,
    0 with none. Its gradient is capped at ``max_gradient`` per metre of height (errors grow
    slowly: 0.25 over the last 10 m of a 35 m rendered climb; a neighbour above the roof jumps). A neighbour's windows in a band of their own (above the facade's roof) are
    judged against the facade's line, not against each other. NaN where the window has no slope."""
    k = len(signed)
    if k == 0:
        return np.zeros(0)
    cy = 0.5 * (boxes[:, 1] + boxes[:, 3])
    rel = np.full((k, 2), np.nan)
    for axis in range(2):
        v = signed[:, axis]
        use = reliable & np.isfinite(v)
        line = np.zeros(2)  # slope, intercept of the facade's drift against height
        for _ in range(3):  # fit, drop the far-off windows, refit
            if use.sum() >= 3 and np.ptp(cy[use]) > 1e-6:
                grad = float(np.clip(np.polyfit(cy[use], v[use], 1)[0], -max_gradient, max_gradient))
                line = np.array([grad, float(np.median(v[use] - grad * cy[use]))])
            elif use.any():
                line = np.array([0.0, float(np.median(v[use]))])
            keep = use & (np.abs(v - np.polyval(line, cy)) <= tolerance)
            if keep.sum() == use.sum() or keep.sum() < 1:
                break
            use = keep
        rel[:, axis] = np.abs(v - np.polyval(line, cy))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmax(rel, axis=1)


def partial_extents(boxes: np.ndarray, partial: np.ndarray, plane: np.ndarray, labels: np.ndarray,
                    cut: np.ndarray) -> np.ndarray:
    """The boxes of windows only ever seen cut, side by side: a side some member saw uncut is the
    median of those members' (the hull of jittery views would inflate it); a side every member
    saw cut is the outermost visible edge (the most of the window any frame saw)."""
    b = np.asarray(boxes, dtype=np.float64).copy()
    idx = np.flatnonzero(partial)
    if len(idx) == 0:
        return b
    mem = labels[None, :] == idx[:, None]  # (Kp, M): a small mask, Kp partial windows
    outer = (np.fmin, np.fmin, np.fmax, np.fmax)  # left, bottom: the lowest; right, top: the highest
    for side in range(4):  # four sides, each vectorised over windows
        v = plane[:, side][None, :]
        known = np.where(mem & ~cut[:, side][None, :], v, np.nan)
        any_known = np.isfinite(known).any(1)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            med = np.nanmedian(known, axis=1)
        far = outer[side].reduce(np.where(mem, v, np.nan), axis=1)
        b[idx, side] = np.where(any_known, med, far)
    return b


def _overlap(lo_a: np.ndarray, hi_a: np.ndarray, lo_b: np.ndarray, hi_b: np.ndarray, share: float) -> np.ndarray:
    """(A, B) bool: intervals overlapping by more than ``share`` of the shorter one."""
    ov = np.minimum(hi_a[:, None], hi_b[None, :]) - np.maximum(lo_a[:, None], lo_b[None, :])
    return ov > share * np.minimum((hi_a - lo_a)[:, None], (hi_b - lo_b)[None, :])


def complete_partial(boxes: np.ndarray, unknown: np.ndarray, full: np.ndarray, tolerance: float
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Partial windows (rows of ``unknown`` (K, 4) with a True) against a reference among the
    ``full`` (K,) windows: of those that share its known extent (the same column for a window
    whose height is unknown, the same row for one whose width is unknown; all of them when none
    does), the one whose known sizes are nearest its own (facades mix window sizes).

    Returns the completed boxes (K, 4) (an unknown side moved out to the reference's size), the
    visible fraction (K,) on the plane (1 for full windows) and ``consistent`` (K,): the known
    sizes within ``tolerance`` of the reference's, the visible ones not larger."""
    b = np.asarray(boxes, dtype=np.float64).copy()
    k = len(b)
    frac = np.ones(k)
    consistent = np.ones(k, bool)
    part = unknown.any(1)
    fb = b[full]
    if not part.any() or len(fb) == 0:
        return b, np.where(part, 0.0, 1.0), ~part
    pb = b[part]
    u = unknown[part]
    fw, fh = fb[:, 2] - fb[:, 0], fb[:, 3] - fb[:, 1]
    vw, vh = pb[:, 2] - pb[:, 0], pb[:, 3] - pb[:, 1]
    w_unknown, h_unknown = u[:, 0] | u[:, 2], u[:, 1] | u[:, 3]
    column = _overlap(pb[:, 0], pb[:, 2], fb[:, 0], fb[:, 2], 0.3)
    row = _overlap(pb[:, 1], pb[:, 3], fb[:, 1], fb[:, 3], 0.3)
    near = np.where((h_unknown & ~w_unknown)[:, None], column, np.where((w_unknown & ~h_unknown)[:, None], row, column | row))
    near |= ~near.any(1, keepdims=True)  # nothing shares its extent: every full window
    # size mismatch on the known dimensions (0 where both are unknown); the closest reference
    dw = np.where(w_unknown[:, None], np.maximum(vw[:, None] / fw[None, :] - 1, 0), np.abs(vw[:, None] / fw[None, :] - 1))
    dh = np.where(h_unknown[:, None], np.maximum(vh[:, None] / fh[None, :] - 1, 0), np.abs(vh[:, None] / fh[None, :] - 1))
    cost = np.where(near, np.maximum(dw, dh), np.inf)
    ref = cost.argmin(1)
    w_typ, h_typ = fw[ref], fh[ref]
    consistent[part] = cost[np.arange(len(pb)), ref] <= tolerance
    frac[part] = np.where(w_unknown, np.clip(vw / w_typ, 0, 1), 1.0) * np.where(h_unknown, np.clip(vh / h_typ, 0, 1), 1.0)
    # an unknown side moves out to the reference's size (both unknown: grow about the centre)
    gw, gh = np.maximum(w_typ - vw, 0), np.maximum(h_typ - vh, 0)
    both_w, both_h = u[:, 0] & u[:, 2], u[:, 1] & u[:, 3]
    pb[:, 0] -= np.where(both_w, gw / 2, np.where(u[:, 0], gw, 0))
    pb[:, 2] += np.where(both_w, gw / 2, np.where(u[:, 2], gw, 0))
    pb[:, 1] -= np.where(both_h, gh / 2, np.where(u[:, 1], gh, 0))
    pb[:, 3] += np.where(both_h, gh / 2, np.where(u[:, 3], gh, 0))
    b[part] = pb
    return b, frac, consistent


def duplicate_of(boxes: np.ndarray, accepted: np.ndarray, rank: np.ndarray, det: np.ndarray,
                 iou_threshold: float) -> np.ndarray:
    """(K,) for each accepted window another accepted one it duplicates (-1: none): two windows
    whose (completed) boxes overlap by IoU > ``iou_threshold`` and were never detected in the same
    frame are one window seen in pieces (a cut window's views that the merge did not join); the
    one of higher ``rank`` keeps the name. Greedy, like NMS, over the few accepted windows."""
    k = len(boxes)
    out = np.full(k, -1, np.int64)
    idx = np.flatnonzero(accepted)
    if len(idx) < 2:
        return out
    iou = box_iou(boxes[idx], boxes[idx])
    together = (det[idx].astype(np.int64) @ det[idx].T.astype(np.int64)) > 0  # seen side by side in a frame
    same = (iou > iou_threshold) & ~together
    np.fill_diagonal(same, False)
    order = np.argsort(-rank[idx], kind="stable")
    alive = np.ones(len(idx), bool)
    for i in order:  # accepted windows: tens
        if not alive[i]:
            continue
        hit = same[i] & alive
        hit[i] = False
        out[idx[hit]] = idx[i]
        alive[hit] = False
    return out


def fuse_windows(
    cluster_boxes: np.ndarray,
    labels: np.ndarray,
    plane: np.ndarray,
    frame: np.ndarray,
    cut: np.ndarray,
    sources: np.ndarray,
    camera_xy: np.ndarray,
    image_boxes: np.ndarray,
    project: Callable[[np.ndarray], np.ndarray],
    image_size: tuple[int, int],
    params: FusionParams = FusionParams(),
    peaks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    redetection: bool = True,
    extra_off_plane: np.ndarray | None = None,
) -> FusedWindows:
    """Support, partial completion, off-plane test and acceptance of the clusters of one flight.

    ``cluster_boxes`` (K, 4) and ``labels`` (M,) from the merge of the frames' plane boxes
    ``plane`` (M, 4) of frames ``frame`` (M,) (their image boxes ``image_boxes`` (M, 4)); ``cut``
    (M, 4) the facade-box sides the image border cut (:func:`windowcount.mapping.plane.cut_sides`);
    ``sources`` (M,) where each box came from; ``camera_xy`` (F, 2) camera X and height;
    ``project(boxes (K, 4)) -> (F, K, 4, 2)`` facade boxes into every frame's image as quads
    (TL, TR, BR, BL), of ``image_size`` (width, height); ``peaks``: the detector's low-score
    candidates ``(plane boxes (P, 4), frame (P,), scores (P,))``; ``extra_off_plane`` (K,): clusters
    another test (depth from parallax, :mod:`windowcount.mapping.parallax`) put off the plane.
    """
    boxes0 = np.asarray(cluster_boxes, dtype=np.float64).reshape(-1, 4)
    labels = np.asarray(labels, dtype=np.int64)
    frame = np.asarray(frame, dtype=np.int64)
    cut = np.asarray(cut, bool).reshape(-1, 4)
    k, n_frames = len(boxes0), len(camera_xy)
    pk_plane, pk_frame, pk_scores = peaks if peaks is not None else (np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0))
    pk_plane = np.asarray(pk_plane, dtype=np.float64).reshape(-1, 4)
    pk_frame = np.asarray(pk_frame, dtype=np.int64).reshape(-1)
    pk_scores = np.asarray(pk_scores, dtype=np.float64).reshape(-1)
    if k == 0:
        z = np.zeros(0)
        return FusedWindows(boxes0, np.zeros(0, bool), np.zeros(0, "<U20"), z.astype(np.int64), z.astype(np.int64), z,
                            np.zeros(0, bool), np.zeros((0, 4), bool), z, z, z.astype(np.int64), z.astype(np.int64),
                            np.full(len(pk_plane), -1, np.int64), [])

    # sides never seen: no member of the window has that side uncut
    ok = labels >= 0
    seen = np.zeros((k, 4))
    np.add.at(seen, labels[ok], (~cut[ok]).astype(np.float64))
    unknown = seen == 0
    partial = unknown.any(1)
    whole_seen = np.zeros(k, bool)
    whole_seen[labels[ok & ~cut.any(1)]] = True
    # no view whole (partial, or each side seen in some cut view): side by side, not the merge's hull
    boxes0 = partial_extents(boxes0, ~whole_seen, plane, labels, cut)

    det = detection_matrix(labels, frame, k, n_frames)
    width, height = image_size

    def hulls(quads: np.ndarray) -> np.ndarray:  # (..., 4, 2) -> (..., 4) image boxes
        return np.concatenate([quads.min(-2), quads.max(-2)], -1)

    def view_fractions(b: np.ndarray) -> np.ndarray:  # (K, 4) -> (K, F) share inside each image
        return in_image_fraction(hulls(project(b)), width, height).T

    vis0 = view_fractions(boxes0) >= params.view_fraction  # (K, F)
    full_support = det.sum(1) / np.maximum((vis0 | det).sum(1), 1)

    fit = plane_slopes(plane, cut, camera_xy, labels, frame, k, params.offplane_min_span_m)
    local = local_slopes(plane, cut, camera_xy, labels, frame, k)
    signed = np.where(np.isfinite(local), local, fit)  # pairs close in time first (mixed clusters)
    reliable = (det.sum(1) >= 5) & (full_support >= params.min_support) & np.isfinite(signed).any(1)
    slope = drift_beyond_trend(signed, boxes0, reliable, params.offplane_max_slope)
    off_plane = np.isfinite(slope) & (slope > params.offplane_max_slope)
    if extra_off_plane is not None:
        if len(extra_off_plane) != k:
            raise ValueError(f"fuse_windows: extra_off_plane has {len(extra_off_plane)} entries for {k} clusters")
        off_plane = off_plane | np.asarray(extra_off_plane, bool)

    # whole windows first: their sizes are the reference the partial ones are checked against
    full_ok = ~partial & ~off_plane & (full_support >= params.min_support)
    boxes, vis_frac, consistent = complete_partial(boxes0, unknown, full_ok, params.partial_size_tolerance)
    if not full_ok.any():  # nothing to compare a cut window with: its visible part as it is
        boxes, vis_frac, consistent = boxes0.copy(), np.ones(k), np.ones(k, bool)
    if partial.any():
        quads = project(boxes)  # (F, K, 4, 2)
        vis = in_image_fraction(hulls(quads), width, height).T >= params.view_fraction
        # the most of a cut window any frame saw (the truth's rule): in each member's frame, the
        # completed window's quad moved onto the member's uncut edges (attitude noise shifts a
        # frame's projection; the edges it saw are exact), its area's share inside the image
        mem = np.flatnonzero(ok & partial[np.maximum(labels, 0)])
        q = quads[frame[mem], labels[mem]]  # (Mp, 4, 2)
        hb, ib, c = hulls(q), np.asarray(image_boxes, dtype=np.float64)[mem], cut[mem]
        dx = np.where(~c[:, 0], ib[:, 0] - hb[:, 0], np.where(~c[:, 2], ib[:, 2] - hb[:, 2], 0.0))
        dy = np.where(~c[:, 3], ib[:, 1] - hb[:, 1], np.where(~c[:, 1], ib[:, 3] - hb[:, 3], 0.0))
        share = quad_in_image_fraction(q + np.stack([dx, dy], -1)[:, None, :], width, height)
        best = np.zeros(k)
        np.maximum.at(best, labels[mem], np.nan_to_num(share))
        vis_frac = np.where(partial, best, 1.0)
    else:
        vis = vis0

    peak_labels = np.full(len(pk_plane), -1, np.int64)
    red = np.zeros_like(det)
    if redetection and len(pk_plane):
        peak_labels = redetect(pk_plane, pk_frame, pk_scores, boxes, vis & ~det, params.redetect_iou)
        hit = peak_labels >= 0
        red[peak_labels[hit], pk_frame[hit]] = True
    found = det | red
    detections = found.sum(1)
    expected = (vis | found).sum(1)
    support = detections / np.maximum(expected, 1)

    enough = (support >= params.min_support) & (detections >= np.minimum(params.min_detections, expected))
    reason = np.full(k, "", "<U20")
    reason[~enough] = "low_support"
    reason[partial & ~consistent] = "partial_inconsistent"
    reason[partial & consistent & (vis_frac < params.partial_min_fraction - 1e-9)] = "partial_too_small"
    reason[off_plane] = "off_plane"
    # pieces of one window (cut views the merge did not join): one window, the pieces' frames joined
    rank = (~partial).astype(np.float64) * 1e6 + detections + support
    dup = duplicate_of(boxes, reason == "", rank, found, params.duplicate_iou)
    if (dup >= 0).any():
        pieces = np.flatnonzero(dup >= 0)
        np.logical_or.at(found, dup[pieces], found[pieces])
        detections = found.sum(1)
        expected = (vis | found).sum(1)
        support = detections / np.maximum(expected, 1)
        reason[pieces] = "duplicate"

    # per window {source: boxes}: one unique over (window, source) pairs
    src = np.asarray(sources).astype(str).reshape(-1)
    names, code = np.unique(src[ok], return_inverse=True) if ok.any() else (np.zeros(0, str), np.zeros(0, np.int64))
    tally = np.zeros((k, len(names)), np.int64)
    np.add.at(tally, (labels[ok], code), 1)
    srcs = [{str(n): int(c) for n, c in zip(names, row) if c} for row in tally]
    for j in np.flatnonzero(red.any(1)):
        srcs[j]["redetect"] = int(red[j].sum())
    return FusedWindows(
        boxes=boxes, accepted=reason == "", reason=reason, detections=detections.astype(np.int64),
        expected_views=expected.astype(np.int64), visibility_support=support, partial=partial, unknown_sides=unknown,
        visible_fraction=vis_frac, slope=slope, redetected=red.sum(1).astype(np.int64), duplicate_of=dup,
        peak_labels=np.where(peak_labels >= 0, np.where(dup[np.maximum(peak_labels, 0)] >= 0, dup[np.maximum(peak_labels, 0)], peak_labels), -1),
        sources=srcs,
    )
