"""A simulated window detector on synthetic flights: the annotated windows' boxes with the errors
a real detector makes, for benchmarking the counting stage without a model.

    model = error_model({"miss_rate": 0.25, "jitter": 0.05, "false_per_frame": 0.2})
    det = simulate_detections(flight, model, np.random.default_rng(0))   # flight: RenderedFlight
    x = det.flat()   # boxes (M, 4), frame, scores, sources, kinds, window_ids, peaks (P, ...)

Errors (:class:`ErrorModel`), each from its own random stream so that two models differing in
one error draw the same other errors for the same seed:

- misses: each true box (window and frame) is dropped with ``miss_rate``; a dropped one still
  shows as a low-score peak candidate with ``weak_peak_rate`` (what a re-detection can use);
- jitter: every box edge moves by N(0, ``jitter`` x box width/height), except edges on the image
  border (a cut window's box runs to the border);
- false boxes: Poisson(``false_per_frame``) window-sized boxes a frame on plain wall (on the
  facade, clear of every window), and Poisson(``false_peak_per_frame``) low-score peaks anywhere;
- persistent false windows, seen in most frames where they are in view (``persistent_hit_rate``)
  at a true window's score, as a real detector's confident errors are: openings set back from the
  facade (``setback_openings`` per flight: a recessed balcony bay or a corridor opening,
  window-sized, ``setback_depth_m`` behind the wall, clear of the windows, in the flight's strip)
  and doorways (``doorways`` per flight: 0.9-1.3 m wide, 2.0-2.4 m and at least 1.25 x the
  facade's median window tall, on the facade plane, standing on the ground, clear of the windows);
- persistent misses: a share ``persistent_miss_rate`` of the facade windows is hard for the
  detector: each of their boxes is dropped with ``persistent_miss_frames`` on top of
  ``miss_rate`` (a weak peak left with ``weak_peak_rate``);
- a second facade plane (``second_plane``: probability per flight): a small grid of windows of a
  neighbouring building at ``second_plane_depth_factor`` x the facade distance, beside the
  camera's view, so it shows at one side of the frames; its windows are detected like true ones
  (same misses and jitter). It moves across the image at another speed than the facade (parallax)
  and is not in the flight's truth. Its windows are geometry only: the facade is not cut away
  where they show; one overlapping a facade window's box by more than ``NMS_IOU`` is not
  detected (the detector's non-maximum suppression keeps one of the two).

A perfect box is the annotated quad's axis-aligned box clipped to the image ``[-0.5, W - 0.5] x
[-0.5, H - 0.5]``, kept when wider and taller than ``MIN_BOX_PX`` (as
``benchmarks/counting_accuracy.py`` feeds the counting stage).
"""
from __future__ import annotations

import typing
from dataclasses import dataclass, field

import numpy as np

from windowcount.camera import CameraIntrinsics, CameraPose, image_to_facade, project_points
from windowcount.geometry import box_intersection, box_iou
from windowcount.synthetic.generator import RenderedFlight, _build

__all__ = ["ErrorModel", "KINDS", "MIN_BOX_PX", "NMS_IOU", "PersistentFalse", "SecondPlane", "SimulatedDetections", "error_levels",
           "error_model", "perfect_boxes", "persistent_false_windows", "second_plane_windows", "simulate_detections"]

KINDS = ("window", "false", "second_plane", "setback", "doorway")  # what a simulated box is (SimulatedDetections.kinds)
MIN_BOX_PX = 2.0  # thinner boxes (slivers at the image border) are not detected
NMS_IOU = 0.5  # a second-plane box overlapping a facade window's box this much is suppressed
FALSE_CANDIDATES = 256  # random places tried per frame for false boxes


@dataclass
class ErrorModel:
    """Detector errors; every rate is per true box, per frame or per flight as named."""

    miss_rate: float = 0.0  # share of true boxes dropped
    jitter: float = 0.0  # std of each box edge, as a fraction of the box width / height
    false_per_frame: float = 0.0  # expected false window-sized boxes on plain wall per frame
    weak_peak_rate: float = 0.0  # a dropped true box shows as a low-score peak with this probability
    false_peak_per_frame: float = 0.0  # expected low-score peaks at random places per frame
    second_plane: float = 0.0  # probability that the flight sees a second facade plane
    second_plane_depth_factor: float = 1.6  # its distance / the facade distance
    setback_openings: float = 0.0  # expected openings set back from the facade per flight (Poisson)
    setback_depth_m: tuple[float, float] = (0.8, 2.0)  # how far behind the wall (uniform)
    doorways: float = 0.0  # expected doorways on the ground floor per flight (Poisson)
    persistent_hit_rate: float = 0.85  # such a false window is detected in this share of its frames
    persistent_miss_rate: float = 0.0  # share of facade windows the detector finds hard ...
    persistent_miss_frames: float = 0.8  # ... each of their boxes dropped with this probability
    true_score: tuple[float, float] = (0.55, 0.95)  # uniform score ranges
    false_score: tuple[float, float] = (0.4, 0.75)
    peak_score: tuple[float, float] = (0.1, 0.4)

    def __post_init__(self) -> None:
        for k in ("miss_rate", "weak_peak_rate", "second_plane", "persistent_hit_rate", "persistent_miss_rate",
                  "persistent_miss_frames"):
            if not 0.0 <= getattr(self, k) <= 1.0:
                raise ValueError(f"detector errors: {k} must be in [0, 1], got {getattr(self, k)}")
        for k in ("jitter", "false_per_frame", "false_peak_per_frame", "setback_openings", "doorways"):
            if getattr(self, k) < 0.0:
                raise ValueError(f"detector errors: {k} must be >= 0, got {getattr(self, k)}")
        f = self.second_plane_depth_factor
        if not (f > 0.0 and f != 1.0):  # at 1 it would be the facade itself
            raise ValueError(f"detector errors: second_plane_depth_factor must be > 0 and not 1, got {f}")
        lo, hi = self.setback_depth_m
        if not 0.0 < lo <= hi:
            raise ValueError(f"detector errors: setback_depth_m must be [low, high] with 0 < low <= high, got {self.setback_depth_m}")
        for k in ("true_score", "false_score", "peak_score"):
            lo, hi = getattr(self, k)
            if not 0.0 <= lo <= hi <= 1.0:
                raise ValueError(f"detector errors: {k} must be [low, high] within [0, 1], got {getattr(self, k)}")


def error_model(d: typing.Mapping | None = None) -> ErrorModel:
    """ErrorModel from a plain mapping (a yaml level); unknown keys are an error naming them."""
    return _build(ErrorModel, d, "detector errors")


def error_levels(d: typing.Mapping[str, typing.Mapping | None]) -> dict[str, ErrorModel]:
    """Named error levels (``benchmarks/counting_errors.yaml``): name -> ErrorModel."""
    return {str(name): _build(ErrorModel, v, f"detector errors level {name!r}") for name, v in d.items()}


@dataclass
class SecondPlane:
    """The neighbouring facade: the plane Z = ``z_m`` of the facade frame (behind the facade when
    negative), windows ``[x_left, y_bottom, x_right, y_top]`` in metres on it."""

    z_m: float
    windows_m: np.ndarray  # (N, 4)
    side: int  # +1: right of the view, -1: left


@dataclass
class SimulatedDetections:
    """Per frame (lists of length F): the detector's boxes (n_f, 4) image pixels ``x1, y1, x2, y2``,
    scores, sources ("model"), what each box is (``kinds``, one of KINDS) and which window
    (facade window id, second-plane window index, -1 for false boxes); the same for the low-score
    peak candidates (source "peak")."""

    boxes: list[np.ndarray]
    scores: list[np.ndarray]
    sources: list[np.ndarray]
    kinds: list[np.ndarray]
    window_ids: list[np.ndarray]
    peak_boxes: list[np.ndarray]
    peak_scores: list[np.ndarray]
    peak_sources: list[np.ndarray]
    peak_kinds: list[np.ndarray]
    peak_window_ids: list[np.ndarray]
    second_plane: SecondPlane | None = None
    persistent: PersistentFalse | None = None
    true_boxes: list[np.ndarray] = field(default_factory=list)  # the perfect boxes of the facade windows

    def flat(self) -> dict[str, typing.Any]:
        """Flat arrays for ``count_from_boxes``: boxes (M, 4), frame (M,), scores, sources, kinds,
        window_ids, and ``peaks`` = (boxes (P, 4), frame (P,), scores (P,)) with peak_kinds,
        peak_window_ids."""
        def cat(parts: list[np.ndarray], dtype, width: int = 0) -> np.ndarray:
            shape = (0, width) if width else (0,)
            return np.concatenate(parts).astype(dtype) if parts else np.zeros(shape, dtype)

        def frames(parts: list[np.ndarray]) -> np.ndarray:
            return cat([np.full(len(p), i, np.int64) for i, p in enumerate(parts)], np.int64)

        return {
            "boxes": cat(self.boxes, np.float64, 4), "frame": frames(self.boxes), "scores": cat(self.scores, np.float64),
            "sources": cat(self.sources, "<U8"), "kinds": cat(self.kinds, "<U12"), "window_ids": cat(self.window_ids, np.int64),
            "peaks": (cat(self.peak_boxes, np.float64, 4), frames(self.peak_boxes), cat(self.peak_scores, np.float64)),
            "peak_kinds": cat(self.peak_kinds, "<U12"), "peak_window_ids": cat(self.peak_window_ids, np.int64),
        }


# -- geometry ----------------------------------------------------------------------------------


def _clip(b: np.ndarray, intr: CameraIntrinsics) -> np.ndarray:
    b = b.copy()
    b[:, [0, 2]] = b[:, [0, 2]].clip(-0.5, intr.width - 0.5)
    b[:, [1, 3]] = b[:, [1, 3]].clip(-0.5, intr.height - 0.5)
    return b


def _big_enough(b: np.ndarray) -> np.ndarray:
    return (b[:, 2] - b[:, 0] > MIN_BOX_PX) & (b[:, 3] - b[:, 1] > MIN_BOX_PX)


def _quad_boxes(quads: np.ndarray) -> np.ndarray:
    """(N, 4, 2) image quads -> (N, 4) axis-aligned boxes."""
    q = np.asarray(quads, dtype=np.float64).reshape(-1, 4, 2)
    return np.concatenate([q.min(1), q.max(1)], 1)


def perfect_boxes(flight: RenderedFlight) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Per frame: what a perfect detector returns, (n_f, 4) boxes, and their facade window ids."""
    boxes, ids = [], []
    for anns in flight.annotations:
        b = _clip(_quad_boxes([a["quad"] for a in anns]), flight.intrinsics)
        wid = np.array([a["window_id"] for a in anns], np.int64)
        ok = _big_enough(b)
        boxes.append(b[ok])
        ids.append(wid[ok])
    return boxes, ids


def _plane_boxes(windows_m: np.ndarray, z_m: float, intr: CameraIntrinsics, pose: CameraPose) -> np.ndarray:
    """Unclipped image boxes (N, 4) of boxes on the plane Z = z_m; NaN where a corner is behind
    the camera."""
    w = np.asarray(windows_m, dtype=np.float64).reshape(-1, 4)
    corners = np.stack([w[:, [0, 3]], w[:, [2, 3]], w[:, [2, 1]], w[:, [0, 1]]], axis=1).reshape(-1, 2)
    uv, z = project_points(np.column_stack([corners, np.full(len(corners), z_m)]), intr, pose)
    b = _quad_boxes(uv.reshape(-1, 4, 2))
    ahead = (z.reshape(-1, 4) > 1e-3).all(1)
    return np.where(ahead[:, None], b, np.nan)


def second_plane_windows(flight: RenderedFlight, model: ErrorModel, rng: np.random.Generator) -> SecondPlane:
    """A neighbour's window grid (2-3 columns x 2-4 storeys, at a random height along the climb)
    at ``second_plane_depth_factor`` x the flight's true mean distance, its first column starting
    30-45% of the image width off the view's centre on a random side (columns beyond the view's
    edge are simply not seen)."""
    intr, poses = flight.intrinsics, flight.plan.poses
    k = model.second_plane_depth_factor
    dist = float(flight.plan.depth_true_m)
    side = 1 if rng.random() < 0.5 else -1
    xc = float(np.mean([p.x for p in poses]))
    top = max(p.height for p in poses)
    ww, gap = rng.uniform(0.9, 1.4), rng.uniform(0.8, 1.6)
    wh, storey, sill = rng.uniform(1.2, 1.7), rng.uniform(2.8, 3.5), rng.uniform(0.8, 1.0)
    inner = xc + side * rng.uniform(0.3, 0.45) * intr.width * k * dist / intr.fx  # metres at its distance
    n_cols, n_rows = int(rng.integers(2, 4)), int(rng.integers(2, 5))
    base = rng.uniform(0.0, max(top - n_rows * storey, 0.0))  # somewhere along the climb: in some frames only
    x_in = inner + side * np.arange(n_cols) * (ww + gap)  # the side of each window nearer the view
    x_left = np.where(side > 0, x_in, x_in - ww)
    y_bottom = base + np.arange(n_rows) * storey + sill
    xl, yb = np.meshgrid(x_left, y_bottom)
    windows = np.column_stack([xl.ravel(), yb.ravel(), xl.ravel() + ww, yb.ravel() + wh])
    return SecondPlane(z_m=dist * (1.0 - k), windows_m=windows, side=side)


@dataclass
class PersistentFalse:
    """Persistent false windows of one flight: boxes ``[x_left, y_bottom, x_right, y_top]`` (metres,
    facade frame) on planes ``z_m`` (negative: behind the facade), what each is (``kinds``)."""

    boxes_m: np.ndarray  # (N, 4)
    z_m: np.ndarray  # (N,)
    kinds: np.ndarray  # (N,) "setback" | "doorway"


def _clear_places(size: np.ndarray, x_range: tuple[float, float], y_range: tuple[float, float], windows: np.ndarray,
                  n: int, rng: np.random.Generator, tries: int = 64) -> np.ndarray:
    """Up to ``n`` boxes of ``size`` (w, h) with their lower-left corner drawn in the ranges, clear of
    ``windows`` (a 0.3 m margin) and of one another."""
    w, h = float(size[0]), float(size[1])
    lo_x, hi_x = x_range[0], max(x_range[1] - w, x_range[0])
    lo_y, hi_y = y_range[0], max(y_range[1] - h, y_range[0])
    xy = np.column_stack([rng.uniform(lo_x, hi_x, tries), rng.uniform(lo_y, hi_y, tries)])
    cand = np.column_stack([xy, xy + [w, h]])
    pad = np.array([-0.3, -0.3, 0.3, 0.3])
    clear = ~(box_intersection(cand + pad, windows) > 0).any(1) if len(windows) else np.ones(tries, bool)
    chosen: list[np.ndarray] = []
    for b in cand[clear]:  # a few accepted boxes must not overlap one another
        if len(chosen) == n:
            break
        if not chosen or not (box_intersection((b + pad)[None], np.array(chosen)) > 0).any():
            chosen.append(b)
    return np.array(chosen).reshape(-1, 4)


def persistent_false_windows(flight: RenderedFlight, model: ErrorModel, rng: np.random.Generator) -> PersistentFalse:
    """Openings set back from the facade in the flight's strip (window-sized, the facade's median
    window) and doorways standing on the ground, each clear of the facade's windows."""
    lay, intr, poses = flight.facade.layout, flight.intrinsics, flight.plan.poses
    n_set, n_door = int(rng.poisson(model.setback_openings)), int(rng.poisson(model.doorways))
    depth = rng.uniform(*model.setback_depth_m, max(n_set, 1))
    door_size = np.array([rng.uniform(0.9, 1.3), rng.uniform(2.0, 2.4)])
    win = lay.windows_m
    size = np.median(win[:, 2:] - win[:, :2], axis=0) if len(win) else np.array([1.2, 1.5])
    door_size[1] = max(door_size[1], rng.uniform(1.25, 1.4) * size[1])  # a door is taller than the windows
    xc = float(np.mean([p.x for p in poses]))
    half = 0.45 * intr.width * float(flight.plan.depth_true_m) / intr.fx  # half the view's width on the facade
    x_range = (max(0.0, xc - half), min(lay.width_m, xc + half))
    heights = [p.height for p in poses]
    openings = _clear_places(size, x_range, (max(0.0, min(heights) - 1.0), min(lay.height_m, max(heights) + 1.0)), win, n_set, rng)
    doors = _clear_places(door_size, x_range, (0.0, 0.0), win, n_door, rng)
    boxes = np.concatenate([openings, doors])
    z = np.concatenate([-depth[:len(openings)], np.zeros(len(doors))])
    kinds = np.array(["setback"] * len(openings) + ["doorway"] * len(doors), "<U12")
    return PersistentFalse(boxes.reshape(-1, 4), z, kinds)


# -- detection ---------------------------------------------------------------------------------


def _detect(boxes: np.ndarray, model: ErrorModel, rng: np.random.Generator, intr: CameraIntrinsics):
    """Misses, jitter and scores of true boxes (M, 4): (kept mask, boxes, scores, peak mask,
    peak scores); a box jittered below MIN_BOX_PX is neither kept nor a peak. Every draw is made
    whatever the rates, so the stream stays aligned across models."""
    m = len(boxes)
    missed = rng.random(m) < model.miss_rate
    noise = rng.normal(0.0, 1.0, (m, 4))
    score = rng.uniform(*model.true_score, m)
    weak = rng.random(m) < model.weak_peak_rate
    peak_score = rng.uniform(*model.peak_score, m)
    wh = boxes[:, 2:] - boxes[:, :2]
    # an edge on the image border stays there: a detector's box of a cut window runs to the border
    lo, hi = np.array([-0.5, -0.5]), np.array([intr.width - 0.5, intr.height - 0.5])
    free = np.concatenate([boxes[:, :2] > lo, boxes[:, 2:] < hi], 1)
    out = _clip(boxes + model.jitter * noise * np.tile(wh, 2) * free, intr)
    ok = _big_enough(out)
    return ~missed & ok, out, score, missed & weak & ok, peak_score


def _typical_size(whole: list[np.ndarray], flight: RenderedFlight) -> np.ndarray:
    """(F, 2) typical window width/height in each frame: the median of its whole windows' boxes,
    else of the flight's, else the facade's median window at the nominal distance."""
    every = np.concatenate(whole) if whole else np.zeros((0, 4))
    if len(every):
        fallback = np.median(every[:, 2:] - every[:, :2], axis=0)
    else:
        w, intr = flight.facade.layout.windows_m, flight.intrinsics
        fallback = np.median(w[:, 2:] - w[:, :2], axis=0) * [intr.fx, intr.fy] / flight.sequence["depth_m"]
    return np.array([np.median(b[:, 2:] - b[:, :2], axis=0) if len(b) else fallback for b in whole])


def _false_boxes(n: int, size: np.ndarray, windows: np.ndarray, intr: CameraIntrinsics, pose: CameraPose,
                 facade_wh: tuple[float, float], rng: np.random.Generator) -> np.ndarray:
    """Up to ``n`` boxes of ``size`` inside the image and on the facade, clear of the window boxes
    ``windows`` and of one another (fewer when no such place is found among the candidates)."""
    w, h = intr.width, intr.height
    bw, bh = min(size[0], w - 1.0), min(size[1], h - 1.0)
    xy = rng.random((FALSE_CANDIDATES, 2)) * [w - 1.0 - bw, h - 1.0 - bh] - 0.5
    cand = np.column_stack([xy, xy + [bw, bh]])
    if n == 0:
        return np.zeros((0, 4))
    pad = 0.02 * np.array([-bw, -bh, bw, bh])  # plain wall: clear of every window, by a hair
    clear = ~(box_intersection(cand + pad, windows) > 0).any(1) if len(windows) else np.ones(len(cand), bool)
    corners = cand[:, [0, 1, 2, 1, 2, 3, 0, 3]].reshape(-1, 2)
    fx = image_to_facade(corners, intr, pose).reshape(-1, 4, 2)
    on = np.isfinite(fx).all((1, 2)) & (fx[..., 0] >= 0).all(1) & (fx[..., 0] <= facade_wh[0]).all(1)
    on &= (fx[..., 1] >= 0).all(1) & (fx[..., 1] <= facade_wh[1]).all(1)
    chosen: list[np.ndarray] = []
    for b in cand[clear & on]:  # the few accepted boxes must not overlap one another
        if len(chosen) == n:
            break
        if not chosen or not (box_intersection(b[None], np.array(chosen)) > 0).any():
            chosen.append(b)
    return np.array(chosen).reshape(-1, 4)


def simulate_detections(flight: RenderedFlight, model: ErrorModel, rng: np.random.Generator) -> SimulatedDetections:
    """The detections of ``flight`` (a geometry-only ``make_flight(..., images=False)`` is enough)
    by a detector with the errors of ``model``; deterministic for a seeded ``rng``."""
    intr, poses = flight.intrinsics, flight.plan.poses
    n_frames = len(flight.annotations)
    # one stream per error: a model that differs in one error draws the same others
    r_true, r_false, r_peak, r_second = rng.spawn(4)
    r_persist, r_hard = rng.spawn(2)  # spawned after the first four: their streams stay as they were
    perfect, ids = perfect_boxes(flight)
    lay = flight.facade.layout
    # all facade windows touching the image (slivers included): the false boxes keep clear of them
    every = [_quad_boxes([a["quad"] for a in anns]) for anns in flight.annotations]
    whole = [_clip(_quad_boxes([a["quad"] for a in anns if not a["truncated"]]), intr) for anns in flight.annotations]
    size = _typical_size(whole, flight)

    counts = [len(b) for b in perfect]
    flat = np.concatenate(perfect) if perfect else np.zeros((0, 4))
    kept, jit, score, weak, pscore = _detect(flat, model, r_true, intr)
    all_ids0 = np.concatenate(ids) if ids else np.zeros(0, np.int64)
    n_win = len(lay.windows_m)
    hard = r_hard.random(max(n_win, int(all_ids0.max()) + 1 if len(all_ids0) else 0)) < model.persistent_miss_rate
    dropped = (hard[all_ids0] if len(all_ids0) else np.zeros(0, bool)) & (r_hard.random(len(all_ids0)) < model.persistent_miss_frames)
    weak_hard = r_hard.random(len(all_ids0)) < model.weak_peak_rate
    weak = weak | (kept & dropped & weak_hard)
    kept = kept & ~dropped
    split = np.cumsum(counts)[:-1]
    all_ids = np.concatenate(ids) if ids else np.zeros(0, np.int64)
    kept_f, jit_f, score_f, weak_f, pscore_f, ids_f = (np.split(a, split) for a in (kept, jit, score, weak, pscore, all_ids))

    # the second plane: whether the flight has one is drawn even when the probability is 0 or 1
    has_second = r_second.random() < model.second_plane
    plane = second_plane_windows(flight, model, r_second) if has_second else None
    sec = [np.zeros((0, 4))] * n_frames
    sec_id = [np.zeros(0, np.int64)] * n_frames
    if plane is not None:
        sec, sec_id = [], []
        for f, pose in enumerate(poses):
            b = _plane_boxes(plane.windows_m, plane.z_m, intr, pose)
            valid = np.isfinite(b).all(1)
            c = _clip(np.where(valid[:, None], b, 0.0), intr)
            ok = valid & _big_enough(c) & ~(box_iou(c, _clip(every[f], intr)) > NMS_IOU).any(1)
            sec.append(c[ok])
            sec_id.append(np.flatnonzero(ok))
    s_counts = [len(b) for b in sec]
    s_kept, s_jit, s_score, s_weak, s_pscore = _detect(np.concatenate(sec), model, r_second, intr)
    s_split = np.cumsum(s_counts)[:-1]
    s_parts = [np.split(a, s_split) for a in (s_kept, s_jit, s_score, s_weak, s_pscore, np.concatenate(sec_id))]

    pers = persistent_false_windows(flight, model, r_persist)
    p_boxes = [np.zeros((0, 4))] * n_frames
    p_kinds = [np.zeros(0, "<U12")] * n_frames
    p_scores = [np.zeros(0)] * n_frames
    if len(pers.boxes_m):
        p_boxes, p_kinds, p_scores = [], [], []
        for f, pose in enumerate(poses):
            b = np.concatenate([_plane_boxes(pers.boxes_m[i:i + 1], float(pers.z_m[i]), intr, pose) for i in range(len(pers.z_m))])
            valid = np.isfinite(b).all(1)
            c = _clip(np.where(valid[:, None], b, 0.0), intr)
            area = np.maximum((b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1]), 1e-9)
            inside = np.where(valid, (c[:, 2] - c[:, 0]) * (c[:, 3] - c[:, 1]) / area, 0.0)
            hit = r_persist.random(len(b)) < model.persistent_hit_rate
            noise = r_persist.normal(0.0, 1.0, (len(b), 4))
            sc = r_persist.uniform(*model.true_score, len(b))
            wh = c[:, 2:] - c[:, :2]
            lo_, hi_ = np.array([-0.5, -0.5]), np.array([intr.width - 0.5, intr.height - 0.5])
            free = np.concatenate([c[:, :2] > lo_, c[:, 2:] < hi_], 1)
            c = _clip(c + model.jitter * noise * np.tile(wh, 2) * free, intr)
            ok = valid & hit & (inside >= 0.5) & _big_enough(c) & ~(box_iou(c, _clip(every[f], intr)) > NMS_IOU).any(1)
            p_boxes.append(c[ok])
            p_kinds.append(pers.kinds[ok])
            p_scores.append(sc[ok])
    n_false = r_false.poisson(model.false_per_frame, n_frames)
    n_fpeak = r_peak.poisson(model.false_peak_per_frame, n_frames)
    stacked = np.array(["window", "second_plane", "false"])  # the order boxes are stacked in a frame
    out: dict[str, list[np.ndarray]] = {k: [] for k in ("b", "s", "k", "i", "pb", "ps", "pk", "pi")}
    for f in range(n_frames):
        false_b = _false_boxes(int(n_false[f]), size[f], every[f], intr, poses[f], (lay.width_m, lay.height_m), r_false)
        false_s = r_false.uniform(*model.false_score, len(false_b))
        xy = r_peak.random((int(n_fpeak[f]), 2)) * [intr.width - 1.0 - size[f][0], intr.height - 1.0 - size[f][1]] - 0.5
        fpeak_b = _clip(np.column_stack([xy, xy + size[f]]), intr)
        fpeak_s = r_peak.uniform(*model.peak_score, len(fpeak_b))
        sk, sj, ss, sw, sp, si = (p[f] for p in s_parts)
        k, j = kept_f[f], jit_f[f]
        out["b"].append(np.concatenate([j[k], sj[sk], false_b, p_boxes[f]]))
        out["s"].append(np.concatenate([score_f[f][k], ss[sk], false_s, p_scores[f]]))
        out["k"].append(np.concatenate([np.repeat(stacked, [k.sum(), sk.sum(), len(false_b)]), p_kinds[f]]))
        out["i"].append(np.concatenate([ids_f[f][k], si[sk], np.full(len(false_b) + len(p_boxes[f]), -1)]).astype(np.int64))
        w = weak_f[f]
        out["pb"].append(np.concatenate([j[w], sj[sw], fpeak_b]))
        out["ps"].append(np.concatenate([pscore_f[f][w], sp[sw], fpeak_s]))
        out["pk"].append(np.repeat(stacked, [w.sum(), sw.sum(), len(fpeak_b)]))
        out["pi"].append(np.concatenate([ids_f[f][w], si[sw], np.full(len(fpeak_b), -1)]).astype(np.int64))
    return SimulatedDetections(
        boxes=out["b"], scores=out["s"], sources=[np.full(len(b), "model", "<U8") for b in out["b"]],
        kinds=out["k"], window_ids=out["i"],
        peak_boxes=out["pb"], peak_scores=out["ps"], peak_sources=[np.full(len(b), "peak", "<U8") for b in out["pb"]],
        peak_kinds=out["pk"], peak_window_ids=out["pi"], second_plane=plane, persistent=pers, true_boxes=perfect,
    )
