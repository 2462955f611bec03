"""Template matching of detected windows along their own storey (paper, section III-A2).

Every detected window is cropped from the raw frame (with some wall around it), rotated by a few
small angles, and searched with ``cv2.matchTemplate`` (TM_CCOEFF_NORMED) only in the horizontal
strip of rows that window spans: windows of one storey share a height band, so searching the
whole frame would only cost time and add false matches. Local maxima of the score map above a
threshold become candidate windows with ``source="template"``. Duplicates (a template matches
itself and the windows already detected; several templates of one storey agree) are removed
later by :func:`windowcount.postproc.nms.merge`.
"""
from __future__ import annotations

import math
import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, replace
from typing import Any, Sequence

import cv2
import numpy as np

from windowcount.geometry import box_iou
from windowcount.structures import Detections, quads_to_boxes


@dataclass
class MatchStats:
    """Counts of one :func:`match_templates` call, so that skipped windows are never silent."""

    templates: int = 0  # windows used as a template
    skipped_small: int = 0  # clipped box below ``min_template_size`` pixels
    skipped_flat: int = 0  # no texture: TM_CCOEFF_NORMED is undefined on a constant patch
    skipped_invalid: int = 0  # non-finite or fully outside the frame
    candidates: int = 0  # peaks above threshold, before merging
    low_contrast: int = 0  # peaks dropped by min_contrast


def to_gray(image: np.ndarray) -> np.ndarray:
    """HxW, HxWx1, HxWx3 (RGB) or HxWx4 (RGBA) -> HxW, uint8 kept as uint8, anything else float32.

    Matching on one channel is ~3x cheaper than on three and loses little: windows differ from
    wall mostly in brightness and structure, not hue.
    """
    img = np.asarray(image)
    if img.ndim == 3 and img.shape[2] == 1:
        img = img[..., 0]
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]  # alpha carries no appearance
    if img.ndim == 3 and img.shape[2] == 3:
        if img.dtype != np.uint8:
            img = img.astype(np.float32)
        gray = cv2.cvtColor(np.ascontiguousarray(img), cv2.COLOR_RGB2GRAY)
    elif img.ndim == 2:
        gray = img
    else:
        raise ValueError(f"image must be HxW, HxWx1, HxWx3 or HxWx4, got shape {img.shape}")
    if gray.dtype != np.uint8:
        gray = gray.astype(np.float32)
    return np.ascontiguousarray(gray)


def _rotation(center: tuple[float, float], angle_deg: float) -> np.ndarray:
    """2x3 affine matrix of cv2 (positive angle = counter-clockwise on the displayed image)."""
    return cv2.getRotationMatrix2D((float(center[0]), float(center[1])), float(angle_deg), 1.0)


def make_templates(
    gray: np.ndarray,
    box: np.ndarray,
    padding: float,
    angles: Sequence[float],
) -> tuple[list[np.ndarray], np.ndarray]:
    """Crop ``box`` (x1, y1, x2, y2, already clipped to the frame) padded by ``padding`` x its size.

    Returns one template per angle (all of the same size, the padded box clipped to the frame)
    and the crop's rectangle ``(x0, y0, x1, y1)`` in integer frame pixels. Rotated versions are cut
    from a larger crop so that they have no empty corners; where that larger crop leaves the
    frame, the border is replicated.
    """
    h_img, w_img = gray.shape[:2]
    x1, y1, x2, y2 = (float(v) for v in box)
    pw, ph = padding * (x2 - x1), padding * (y2 - y1)
    x0 = int(max(0, math.floor(x1 - pw)))
    y0 = int(max(0, math.floor(y1 - ph)))
    xe = int(min(w_img, math.ceil(x2 + pw)))
    ye = int(min(h_img, math.ceil(y2 + ph)))
    rect = np.array([x0, y0, xe, ye], dtype=np.int64)
    tw, th = xe - x0, ye - y0
    templates = []
    max_angle = max((abs(float(a)) for a in angles), default=0.0)
    # Margin so that a rotated tw x th rectangle stays inside the larger crop.
    m = int(math.ceil(0.5 * (tw + th) * math.sin(math.radians(max_angle)))) + 1 if max_angle > 0 else 0
    if m:
        big = cv2.copyMakeBorder(
            gray[max(0, y0 - m) : ye + m, max(0, x0 - m) : xe + m],
            max(0, m - y0), max(0, ye + m - h_img), max(0, m - x0), max(0, xe + m - w_img),
            cv2.BORDER_REPLICATE,
        )
    for a in angles:
        if float(a) == 0.0 or not m:
            templates.append(np.ascontiguousarray(gray[y0:ye, x0:xe]))
            continue
        c = (m + (tw - 1) / 2.0, m + (th - 1) / 2.0)
        rot = _rotation(c, float(a))
        rot[:, 2] -= m  # shift so that the output's origin is the crop's top-left
        templates.append(cv2.warpAffine(big, rot, (tw, th), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE))
    return templates, rect


def score_peaks(score: np.ndarray, threshold: float, window: tuple[int, int]) -> np.ndarray:
    """Local maxima of a score map above ``threshold``: (K, 2) integer ``(x, y)``, best first.

    Dilate-and-compare: a pixel is a peak if it equals the maximum of its ``window`` (w, h)
    neighbourhood. Plateaus give several equal peaks; the merge NMS removes those.
    """
    if score.size == 0:
        return np.zeros((0, 2), np.int64)
    above = score >= threshold
    if not above.any():  # most strips: no dilation needed to know there is no peak
        return np.zeros((0, 2), np.int64)
    kw, kh = max(1, int(window[0])) | 1, max(1, int(window[1])) | 1  # odd, so centred
    dil = cv2.dilate(score, cv2.getStructuringElement(cv2.MORPH_RECT, (kw, kh)))
    ys, xs = np.nonzero((score >= dil) & above)
    order = np.argsort(-score[ys, xs], kind="stable")
    return np.stack([xs[order], ys[order]], axis=1).astype(np.int64)


def subpixel_offsets(score: np.ndarray, xy: np.ndarray) -> np.ndarray:
    """(K, 2) sub-pixel offsets in [-0.5, 0.5] of integer peaks ``xy``: a parabola through each
    peak and its two neighbours, per axis (0 where a neighbour is outside the map)."""
    xy = np.asarray(xy, np.int64).reshape(-1, 2)
    off = np.zeros(xy.shape, np.float64)
    if len(xy) == 0:
        return off
    h, w = score.shape
    x, y = xy[:, 0], xy[:, 1]
    c = score[y, x].astype(np.float64)
    for axis, size in ((0, w), (1, h)):
        v = xy[:, axis]
        ok = (v > 0) & (v < size - 1)
        if not ok.any():
            continue
        # neighbours at clamped positions: the entries they are wrong for are masked out below
        lo_i, hi_i = np.maximum(v - 1, 0), np.minimum(v + 1, size - 1)
        lo = (score[y, lo_i] if axis == 0 else score[lo_i, x]).astype(np.float64)
        hi = (score[y, hi_i] if axis == 0 else score[hi_i, x]).astype(np.float64)
        den = lo - 2.0 * c + hi
        curved = den < -1e-12
        d = np.where(curved, 0.5 * (lo - hi) / np.where(curved, den, -1.0), 0.0)
        off[:, axis] = np.where(ok, np.clip(d, -0.5, 0.5), 0.0)
    return off


def _parabola(lo: float, c: float, hi: float) -> float:
    """:func:`subpixel_offsets`' offset for one peak and axis, in Python floats (the same IEEE
    double operations in the same order, so the same result, without numpy's per-call cost)."""
    den = lo - 2.0 * c + hi
    d = 0.5 * (lo - hi) / den if den < -1e-12 else 0.0
    return min(max(d, -0.5), 0.5)


def _subpixel_one(score: np.ndarray, x: int, y: int) -> tuple[float, float]:
    """:func:`subpixel_offsets` of the one integer peak ``(x, y)``."""
    h, w = score.shape
    c = float(score[y, x])
    dx = _parabola(float(score[y, x - 1]), c, float(score[y, x + 1])) if 0 < x < w - 1 else 0.0
    dy = _parabola(float(score[y - 1, x]), c, float(score[y + 1, x])) if 0 < y < h - 1 else 0.0
    return dx, dy


def storey_groups(boxes: np.ndarray, min_overlap: float = 0.5) -> np.ndarray:
    """(N,) storey label per box: boxes whose row spans overlap by more than ``min_overlap`` of
    the shorter one are linked, labels are the connected components.

    A different rule from :func:`windowcount.rows.group_rows_by_overlap` (pairwise links and
    their chains, not a sweep against a growing band), so the two can disagree; the labels only
    split the template budget and their numbering carries no height order."""
    from scipy.sparse.csgraph import connected_components

    b = np.asarray(boxes, np.float64).reshape(-1, 4)
    if len(b) == 0:
        return np.zeros(0, np.int64)
    inter = np.minimum.outer(b[:, 3], b[:, 3]) - np.maximum.outer(b[:, 1], b[:, 1])
    h = b[:, 3] - b[:, 1]
    linked = inter > min_overlap * np.maximum(np.minimum.outer(h, h), 1e-9)
    return connected_components(linked, directed=False)[1].astype(np.int64)


def pick_templates(boxes: np.ndarray, scores: np.ndarray, per_storey: int) -> np.ndarray:
    """(N,) bool: the ``per_storey`` best-scoring windows of every storey (all if <= 0).

    Templates of one storey find the same windows; a few of them are enough, and the cost of
    matching grows with their number."""
    n = len(scores)
    if per_storey <= 0 or n == 0:
        return np.ones(n, dtype=bool)
    labels = storey_groups(boxes)
    order = np.lexsort((-np.asarray(scores, np.float64), labels))  # by storey, best first
    sorted_labels = labels[order]
    first = np.r_[0, np.flatnonzero(np.diff(sorted_labels)) + 1]
    rank = np.arange(n) - np.repeat(first, np.diff(np.r_[first, n]))
    pick = np.zeros(n, dtype=bool)
    pick[order[rank < per_storey]] = True
    return pick


def _match_all_angles(strip: np.ndarray, templates: list[np.ndarray]) -> tuple[np.ndarray, list[np.ndarray]]:
    """Max over angles of the TM_CCOEFF_NORMED maps, and the maps (see :func:`_best_angle`)."""
    maps = []
    for t in templates:
        m = cv2.matchTemplate(strip, t, cv2.TM_CCOEFF_NORMED)
        # Flat regions of the frame give NaN/inf in normalised correlation on some builds.
        if not np.isfinite(m).all():
            m = np.nan_to_num(m, nan=-1.0, posinf=-1.0, neginf=-1.0)
        maps.append(m)
    if len(maps) == 1:
        return maps[0], maps
    score = np.maximum(maps[0], maps[1])
    for m in maps[2:]:
        np.maximum(score, m, out=score)
    return score, maps


def _best_angle(maps: list[np.ndarray], xy: np.ndarray) -> np.ndarray:
    """(K,) index of the map that is highest at each integer ``(x, y)`` (the first one on ties):
    the argmax over angles, taken only where peaks are."""
    if len(maps) == 1 or len(xy) == 0:
        return np.zeros(len(xy), np.int64)
    return np.argmax(np.stack([m[xy[:, 1], xy[:, 0]] for m in maps]), axis=0).astype(np.int64)


def box_std(integrals: tuple[np.ndarray, np.ndarray], boxes: np.ndarray) -> np.ndarray:
    """Standard deviation of the gray values inside each (x1, y1, x2, y2) box, clipped to the
    image, from ``cv2.integral2`` sums: O(1) per box. Empty boxes give 0."""
    isum, isq = integrals
    h, w = isum.shape[0] - 1, isum.shape[1] - 1
    b = np.round(np.asarray(boxes, np.float64).reshape(-1, 4)).astype(np.int64)
    x1, x2 = np.clip(b[:, 0], 0, w), np.clip(b[:, 2], 0, w)
    y1, y2 = np.clip(b[:, 1], 0, h), np.clip(b[:, 3], 0, h)
    n = (x2 - x1) * (y2 - y1)

    def area(t: np.ndarray) -> np.ndarray:
        return t[y2, x2] - t[y1, x2] - t[y2, x1] + t[y1, x1]

    nn = np.maximum(n, 1)
    mean = area(isum) / nn
    var = np.maximum(area(isq) / nn - mean**2, 0.0)
    return np.where(n > 0, np.sqrt(var), 0.0)


@dataclass(frozen=True)
class MatchSettings:
    """The template search's settings, written once: ``conf/postproc/default.yaml`` gives the same
    values (``tests/postproc/test_defaults.py`` fails when they part), so a library caller and the
    CLI get the same results. Checked and normalised (floats, ints, tuples) on construction; the
    meaning of each key is in :func:`match_templates`."""

    angles: tuple[float, ...] = (-2.5, 0.0, 2.5)
    match_threshold: float = 0.65
    padding: float = 0.15
    min_template_size: int = 4
    strip_margin: float = 0.25
    scales: tuple[float, ...] = (1.0,)
    peak_window: float = 1.0
    match_side: int = 32
    max_candidates_per_template: int = 200
    known_iou: float | None = 0.5
    refine_side: int = 64
    templates_per_storey: int = 0
    min_contrast: float = 0.5  # docs/postproc.md: precision 0.74 against 0.71 at 0, recall equal
    workers: int = 1

    def __post_init__(self) -> None:
        if not -1.0 <= float(self.match_threshold) <= 1.0:
            raise ValueError(f"postproc.match_threshold must be in [-1, 1] (TM_CCOEFF_NORMED), got {self.match_threshold}")
        if float(self.min_contrast) < 0:
            raise ValueError(f"postproc.min_contrast must be >= 0, got {self.min_contrast}")
        if self.padding < 0 or self.strip_margin < 0:
            raise ValueError(f"postproc.padding and strip_margin must be >= 0, got {self.padding}, {self.strip_margin}")
        if any(float(v) <= 0 for v in self.scales):
            raise ValueError(f"postproc.scales must be > 0, got {list(self.scales)}")
        if int(self.workers) < 1:
            raise ValueError(f"postproc.workers must be >= 1 (threads matching templates at once), got {self.workers}")
        norm = {"angles": tuple(float(a) for a in self.angles), "scales": tuple(float(v) for v in self.scales),
                "known_iou": None if self.known_iou is None else float(self.known_iou)}
        norm.update({k: float(getattr(self, k)) for k in ("match_threshold", "padding", "strip_margin", "peak_window",
                                                           "min_contrast")})
        norm.update({k: int(getattr(self, k)) for k in ("min_template_size", "match_side", "max_candidates_per_template",
                                                         "refine_side", "templates_per_storey", "workers")})
        for k, v in norm.items():  # frozen: set once here
            object.__setattr__(self, k, v)


def match_templates(
    image: np.ndarray,
    detections: Detections,
    settings: MatchSettings | None = None,
    *,
    stats: MatchStats | None = None,
    **keys: Any,
) -> Detections:
    """Candidate windows found by matching every detected window along its own storey.

    image: HxW / HxWx1 / HxWx3 RGB / HxWx4 frame, the raw one (no drawings on it).
    settings: a :class:`MatchSettings` (default: its defaults, those of conf/postproc/default.yaml);
    ``keys``: any of its fields, replacing the settings' (``match_templates(img, det, match_side=0)``).
    angles: template rotations in degrees. padding: wall kept around a window, as a fraction of
    its width/height. min_template_size: windows whose clipped box is smaller (either side, px)
    are skipped. strip_margin: extra rows above and below the padded window searched, as a
    fraction of the window height (slack for a slightly tilted storey). scales: template scale
    factors (scale search, for windows whose size changes across the frame). peak_window: size of
    the local-maximum neighbourhood as a fraction of the template size. match_side: if > 0,
    templates whose shorter side exceeds it are matched on a strip downscaled so that it is
    ``match_side`` px, then re-located at full resolution, or (refine_side > 0) at the resolution
    where the template's shorter side is ``refine_side`` px (speed for large windows).
    known_iou: peaks whose window has an IoU above this with one of ``detections`` (the
    self-match, the windows already detected) are dropped before they are re-located, as they
    can only be duplicates; None keeps them all. templates_per_storey: if > 0, only that many
    windows of each storey (the best-scoring) are used as templates (speed for crowded frames).
    min_contrast: a candidate whose box has a gray-level standard deviation below this fraction
    of its source window's is dropped: normalised correlation ignores contrast, so a faint wall
    pattern (panel joints, a cornice shadow) can match a window's outline; 0 disables.
    workers: threads matching templates at once (1: in this thread); the result is the same.

    Returns the candidates (quads = the source window's quad rotated/scaled/moved to the match,
    scores = match score, source "template"). Candidates that overlap detections less than
    ``known_iou`` or each other are left to :func:`windowcount.postproc.nms.merge`.
    """
    cfg = settings if settings is not None else MatchSettings()
    if keys:
        cfg = replace(cfg, **keys)
    (match_threshold, padding, min_template_size, strip_margin, peak_window, match_side, max_candidates_per_template,
     known_iou, refine_side, templates_per_storey, min_contrast, workers) = (
        cfg.match_threshold, cfg.padding, cfg.min_template_size, cfg.strip_margin, cfg.peak_window, cfg.match_side,
        cfg.max_candidates_per_template, cfg.known_iou, cfg.refine_side, cfg.templates_per_storey, cfg.min_contrast,
        cfg.workers)
    stats = stats if stats is not None else MatchStats()
    if len(detections) == 0:
        return Detections()
    gray = to_gray(image)
    h_img, w_img = gray.shape
    angles = list(cfg.angles) or [0.0]
    scales = list(cfg.scales) or [1.0]
    quads = detections.quads.astype(np.float64)
    boxes = detections.boxes.astype(np.float64)
    finite = np.isfinite(boxes).all(axis=1)
    clipped = np.concatenate([np.clip(boxes[:, :2], 0, None), np.minimum(boxes[:, 2:], [w_img, h_img])], axis=1)
    wh = clipped[:, 2:] - clipped[:, :2]

    usable = finite & (wh > 0).all(axis=1)
    stats.skipped_invalid += int((~usable).sum())
    small = usable & (wh < min_template_size).any(axis=1)
    stats.skipped_small += int(small.sum())
    usable &= ~small
    chosen = np.zeros(len(detections), dtype=bool)
    chosen[usable] = pick_templates(clipped[usable], detections.scores[usable], templates_per_storey)
    known_boxes = boxes[finite]
    lock, cache = threading.Lock(), []

    def integrals() -> tuple[np.ndarray, np.ndarray]:
        """The frame's integral images, made on the first candidate (many frames have none)."""
        with lock:
            if not cache:
                cache.append(cv2.integral2(gray, sdepth=cv2.CV_64F))
            return cache[0]

    def one(i: int) -> tuple[bool, list[np.ndarray], list[np.ndarray], int]:
        """Window i as a template: (flat, candidate quads and scores per scale, low-contrast drops)."""
        base_templates, rect = make_templates(gray, clipped[i], padding, angles)
        if float(base_templates[0].std()) < 1e-3:
            return True, [], [], 0
        # Where the window's quad sits relative to the template's centre (rotation pivot).
        tw0, th0 = int(rect[2] - rect[0]), int(rect[3] - rect[1])
        tc = np.array([rect[0] + (tw0 - 1) / 2.0, rect[1] + (th0 - 1) / 2.0])
        rel = quads[i] - tc
        win_h = wh[i, 1]
        qs, ss, dropped = [], [], 0
        for s in scales:
            cq, cs = _match_one_scale(
                gray, base_templates, rect, rel, win_h, s, angles, match_threshold,
                strip_margin, peak_window, match_side, max_candidates_per_template,
                known_boxes, known_iou, refine_side,
            )
            if len(cs) and min_contrast > 0:
                cand_boxes = np.concatenate([cq.min(axis=1), cq.max(axis=1)], axis=1)
                ints = integrals()
                ok = box_std(ints, cand_boxes) >= min_contrast * box_std(ints, clipped[i])[0]
                dropped += int((~ok).sum())
                cq, cs = cq[ok], cs[ok]
            if len(cs):
                qs.append(cq)
                ss.append(cs)
        return False, qs, ss, dropped

    todo = [int(i) for i in np.flatnonzero(chosen)]
    # Templates are independent and OpenCV releases the GIL: with workers > 1 they run in a
    # thread pool; results are gathered in template order, so the output does not change.
    results = _pool(workers).map(one, todo) if workers > 1 and len(todo) > 1 else map(one, todo)
    out_quads: list[np.ndarray] = []
    out_scores: list[np.ndarray] = []
    for flat, qs, ss, dropped in results:
        if flat:
            stats.skipped_flat += 1
            continue
        stats.templates += 1
        stats.low_contrast += dropped
        out_quads += qs
        out_scores += ss
    if not out_quads:
        return Detections()
    q = np.concatenate(out_quads).astype(np.float32)
    sc = np.concatenate(out_scores).astype(np.float32)
    stats.candidates += len(sc)
    return Detections(q, sc, "template")


_POOLS: dict[int, ThreadPoolExecutor] = {}
_POOLS_LOCK = threading.Lock()
# a forked child (data loader workers) has none of the parent's threads: it makes its own pools
os.register_at_fork(after_in_child=_POOLS.clear)


def _pool(workers: int) -> ThreadPoolExecutor:
    """One long-lived pool per size: a frame's templates take milliseconds, a new pool per call
    would cost a good part of that."""
    with _POOLS_LOCK:
        if workers not in _POOLS:
            _POOLS[workers] = ThreadPoolExecutor(max_workers=workers, thread_name_prefix="template-match")
        return _POOLS[workers]


def _match_one_scale(
    gray: np.ndarray,
    base_templates: list[np.ndarray],
    rect: np.ndarray,
    rel: np.ndarray,
    win_h: float,
    scale: float,
    angles: list[float],
    threshold: float,
    strip_margin: float,
    peak_window: float,
    match_side: int,
    max_candidates: int,
    known_boxes: np.ndarray,
    known_iou: float | None,
    refine_side: int,
) -> tuple[np.ndarray, np.ndarray]:
    h_img, w_img = gray.shape
    tw0, th0 = int(rect[2] - rect[0]), int(rect[3] - rect[1])
    tw, th = max(1, round(tw0 * scale)), max(1, round(th0 * scale))
    if tw > w_img or th > h_img:
        return np.zeros((0, 4, 2)), np.zeros(0)
    templates = base_templates if (tw, th) == (tw0, th0) else [
        cv2.resize(t, (tw, th), interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR) for t in base_templates
    ]
    # Strip: the rows of the (scaled) padded window around its own centre, plus slack.
    cy = (rect[1] + rect[3]) / 2.0
    margin = strip_margin * win_h * scale
    sy0 = int(max(0, math.floor(cy - th / 2.0 - margin)))
    sy1 = int(min(h_img, math.ceil(cy + th / 2.0 + margin)))
    if sy1 - sy0 < th:  # strip cut by the frame: grow it inwards to at least the template height
        sy0, sy1 = (0, th) if sy0 == 0 else (h_img - th, h_img)
    strip = gray[sy0:sy1]

    def place(xy: np.ndarray, ang_idx: np.ndarray) -> np.ndarray:
        """Candidate quads: the source quad rotated by the matching angle, scaled, moved to ``xy``
        (the template's top-left in strip pixels)."""
        centers = np.stack([xy[:, 0] + (tw - 1) / 2.0, xy[:, 1] + sy0 + (th - 1) / 2.0], axis=1)
        th_rad = -np.radians(np.asarray(angles)[ang_idx])  # cv2 angle is counter-clockwise, y down
        c, s_ = np.cos(th_rad), np.sin(th_rad)
        rx = (rel[None, :, 0] * c[:, None] - rel[None, :, 1] * s_[:, None]) * scale
        ry = (rel[None, :, 0] * s_[:, None] + rel[None, :, 1] * c[:, None]) * scale
        return np.stack([rx + centers[:, None, 0], ry + centers[:, None, 1]], axis=2)

    def unknown(quads: np.ndarray) -> np.ndarray:
        if known_iou is None or len(quads) == 0 or len(known_boxes) == 0:
            return np.ones(len(quads), dtype=bool)
        return ~(box_iou(quads_to_boxes(quads), known_boxes) > known_iou).any(axis=1)

    empty = np.zeros((0, 4, 2)), np.zeros(0)
    f = 1.0
    if match_side > 0 and min(tw, th) > match_side:
        f = match_side / float(min(tw, th))
    if f < 1.0:
        coarse = _Level.build(strip, templates, f)
        if coarse.strip.shape[0] < coarse.templates[0].shape[0] or coarse.strip.shape[1] < coarse.templates[0].shape[1]:
            return empty
        score, maps = _match_all_angles(coarse.strip, coarse.templates)
        ctw, cth = coarse.templates[0].shape[1], coarse.templates[0].shape[0]
        # Lower threshold at the coarse level: downscaling changes scores a little both ways.
        peaks = score_peaks(score, threshold * 0.9, (peak_window * ctw, peak_window * cth))[:max_candidates]
        if len(peaks) == 0:
            return empty
        ang_idx = _best_angle(maps, peaks)
        xy = coarse.to_full(peaks + subpixel_offsets(score, peaks))
        new = unknown(place(xy, ang_idx))  # re-locating known windows would be wasted time
        xy, ang_idx = xy[new], ang_idx[new]
        if len(xy) == 0:  # nothing left to re-locate: the finer level is not even built
            return empty
        # Re-locate at a finer level: full resolution, or where the template's shorter side is
        # ``refine_side`` px (a 1/4 px error there is still well under a pixel of a big window).
        g = 1.0 if refine_side <= 0 else max(f, min(1.0, refine_side / float(min(tw, th))))
        fine = _Level.build(strip, templates, g)
        r = int(math.ceil(fine.sx / coarse.sx)) + 1
        fxy, sc, ang_idx = _refine(fine, fine.from_full(xy), ang_idx, r)
        keep = sc >= threshold
        xy, sc, ang_idx = fine.to_full(fxy[keep]), sc[keep], ang_idx[keep]
    else:
        score, maps = _match_all_angles(strip, templates)
        peaks = score_peaks(score, threshold, (peak_window * tw, peak_window * th))[:max_candidates]
        if len(peaks) == 0:
            return empty
        xy = peaks.astype(np.float64) + subpixel_offsets(score, peaks)
        sc = score[peaks[:, 1], peaks[:, 0]].astype(np.float64)
        ang_idx = _best_angle(maps, peaks)
    if len(sc) == 0:
        return empty
    out = place(xy, ang_idx)
    new = unknown(out)
    return out[new], sc[new]


@dataclass
class _Level:
    """A strip and its templates resized together; maps template top-left positions to full res.

    Scales are taken from the resized template's integer size, and the strip is resized by the
    same factors, so that both are sampled alike; positions map through template centres, which
    cv2.resize keeps aligned ((u + 0.5) * s - 0.5).
    """

    strip: np.ndarray
    templates: list[np.ndarray]
    sx: float
    sy: float
    half_full: np.ndarray  # (tw - 1) / 2, (th - 1) / 2 at full resolution
    half: np.ndarray  # the same at this level

    @classmethod
    def build(cls, strip: np.ndarray, templates: list[np.ndarray], g: float) -> "_Level":
        th, tw = templates[0].shape
        half_full = np.array([(tw - 1) / 2.0, (th - 1) / 2.0])
        if g >= 1.0:
            return cls(strip, templates, 1.0, 1.0, half_full, half_full)
        tw_g, th_g = max(1, round(tw * g)), max(1, round(th * g))
        gx, gy = tw_g / tw, th_g / th
        sh, sw = strip.shape
        small = cv2.resize(strip, (max(1, round(sw * gx)), max(1, round(sh * gy))), interpolation=cv2.INTER_AREA)
        temps = [cv2.resize(t, (tw_g, th_g), interpolation=cv2.INTER_AREA) for t in templates]
        return cls(small, temps, small.shape[1] / sw, small.shape[0] / sh, half_full,
                   np.array([(tw_g - 1) / 2.0, (th_g - 1) / 2.0]))

    def to_full(self, xy: np.ndarray) -> np.ndarray:
        s = np.array([self.sx, self.sy])
        return (xy + self.half + 0.5) / s - 0.5 - self.half_full

    def from_full(self, xy: np.ndarray) -> np.ndarray:
        s = np.array([self.sx, self.sy])
        return (xy + self.half_full + 0.5) * s - 0.5 - self.half


def _refine(
    level: _Level, init_xy: np.ndarray, ang_idx: np.ndarray, r: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Best match within ``r`` px of each initial top-left position (level pixels), sub-pixel."""
    strip = level.strip
    th, tw = level.templates[0].shape
    sh, sw = strip.shape
    xy, sc, ai = [], [], []
    for (px, py), a in zip(init_xy, ang_idx):  # one small matchTemplate per peak, not per pixel
        x0 = min(max(0, int(round(px)) - r), max(0, sw - tw))
        y0 = min(max(0, int(round(py)) - r), max(0, sh - th))
        roi = strip[y0 : min(sh, y0 + th + 2 * r), x0 : min(sw, x0 + tw + 2 * r)]
        if roi.shape[0] < th or roi.shape[1] < tw:
            continue
        m = np.nan_to_num(cv2.matchTemplate(roi, level.templates[int(a)], cv2.TM_CCOEFF_NORMED), nan=-1.0)
        _, v, _, loc = cv2.minMaxLoc(m)
        dx, dy = _subpixel_one(m, loc[0], loc[1])
        xy.append((x0 + loc[0] + dx, y0 + loc[1] + dy))
        sc.append(v)
        ai.append(int(a))
    if not xy:
        return np.zeros((0, 2)), np.zeros(0), np.zeros(0, np.int64)
    return np.asarray(xy, np.float64), np.asarray(sc, np.float64), np.asarray(ai, np.int64)
