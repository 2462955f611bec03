"""The counting stage over one flight: per-frame image boxes + poses -> unique windows, storeys,
facade measures (pure function over arrays; ``count.py`` does the I/O)."""
from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Mapping

import numpy as np

from windowcount.geometry import box_area
from windowcount.camera import CameraIntrinsics, distort_pixels, undistort_boxes
from windowcount.mapping.corrections import match_boxes
from windowcount.mapping.fusion import FusedWindows, FusionParams, fuse_windows
from windowcount.mapping.merge import MergeResult, join_cut_pieces, merge_windows, register_frames
from windowcount.mapping.parallax import ClusterDepths, ParallaxParams, cluster_depths, parallax_depths
from windowcount.mapping.plane import (METHODS, cut_sides, frame_footprints, map_boxes_paper,
                                       map_boxes_pinhole, plane_quads_in_frames)
from windowcount.mapping.verification import LatticeParams, door_like, fill_empty_cells, fit_lattice
from windowcount.mapping.storeys import Storeys, count_storeys, swept_extent, window_to_facade_ratio


@dataclass
class CountParams:
    """The counting stage's parameters: the keys of the ``mapping`` config group. These defaults
    are conf/mapping/pinhole.yaml's values (tests/mapping/test_defaults.py fails when they part)."""

    method: str = "pinhole"
    merge_iou: float = 0.15
    contain_threshold: float = 0.6
    min_frames: int = 1
    count_truncated_only: bool = False
    border_px: float = 1.5
    register: bool = False
    register_max_shift: float = 0.5
    storey_overlap: float = 0.3
    # multi-view fusion (windowcount.mapping.fusion); fusion=false reproduces the per-frame merge;
    # the fusion's own keys take their defaults from FusionParams, where they are written once
    fusion: bool = True
    redetection: bool = True
    min_support: float = FusionParams.min_support
    min_detections: int = FusionParams.min_detections
    view_fraction: float = FusionParams.view_fraction
    redetect_iou: float = FusionParams.redetect_iou
    partial_min_fraction: float = FusionParams.partial_min_fraction
    partial_size_tolerance: float = FusionParams.partial_size_tolerance
    offplane_max_slope: float = FusionParams.offplane_max_slope
    offplane_min_span_m: float = FusionParams.offplane_min_span_m
    low_support_below: float = FusionParams.low_support_below
    duplicate_iou: float = FusionParams.duplicate_iou
    piece_tolerance: float = 0.35  # cut pieces of one window: known edges within this x the typical window size
    # depth from parallax (windowcount.mapping.parallax): a window off the facade plane is not counted
    parallax: bool = True
    parallax_margin_m: float = ParallaxParams.margin_m
    parallax_z: float = ParallaxParams.z
    parallax_min_boxes: int = ParallaxParams.window_min_boxes  # a window's depth needs this many boxes ...
    parallax_min_span_m: float = ParallaxParams.window_min_span_m  # ... over this much climb
    # facade verification (windowcount.mapping.verification): lattice columns and doors
    verify: bool = True
    lattice_column_tolerance: float = LatticeParams.column_tolerance
    lattice_size_tolerance: float = LatticeParams.size_tolerance
    door_height_ratio: float = LatticeParams.door_height_ratio
    door_drop: float = LatticeParams.door_drop
    lattice_cell_min_support: float = LatticeParams.cell_min_support
    lattice_cell_min_detections: int = LatticeParams.cell_min_detections

    @property
    def lattice_params(self) -> LatticeParams:
        return LatticeParams(column_tolerance=self.lattice_column_tolerance, size_tolerance=self.lattice_size_tolerance,
                             door_height_ratio=self.door_height_ratio, door_drop=self.door_drop,
                             cell_min_support=self.lattice_cell_min_support,
                             cell_min_detections=self.lattice_cell_min_detections)

    @property
    def parallax_params(self) -> ParallaxParams:
        return ParallaxParams(margin_m=self.parallax_margin_m, z=self.parallax_z, window_min_boxes=self.parallax_min_boxes,
                              window_min_span_m=self.parallax_min_span_m)

    @property
    def fusion_params(self) -> FusionParams:
        return FusionParams(**{f.name: getattr(self, f.name) for f in fields(FusionParams)})

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"mapping.method must be one of {METHODS}, got {self.method!r}")
        if not 0.0 <= self.merge_iou < 1.0:
            raise ValueError(f"mapping.merge_iou must be in [0, 1), got {self.merge_iou}")
        self.fusion_params  # checks the fusion keys


@dataclass
class FlightCount:
    windows: int
    storeys: int
    windows_per_storey: list[int]
    storey_heights_m: list[float]
    top_window_height_m: float | None
    window_to_facade_ratio: float | None
    facade_area_m2: float | None
    facade_extent: list[float]  # x0, y0, x1, y1 of the swept facade on the plane (metres)
    unique: np.ndarray  # (K, 4) unique windows on the plane, metres (x_left, y_bottom, x_right, y_top)
    support: np.ndarray  # (K,)
    storey_of: np.ndarray  # (K,)
    truncated_only: np.ndarray  # (K,)
    plane_boxes: np.ndarray  # (M, 4) every input box on the plane (after registration)
    frame_of: np.ndarray  # (M,)
    labels: np.ndarray  # (M,) unique window of every input box
    shifts: np.ndarray  # (F, 2) registration offsets added to each frame
    extra: dict = field(default_factory=dict)
    # multi-view fusion, per unique window (K,): see windowcount.mapping.fusion
    visibility_support: np.ndarray = field(default_factory=lambda: np.zeros(0))
    detections: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    expected_views: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    partial: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    visible_fraction: np.ndarray = field(default_factory=lambda: np.zeros(0))  # (K,) most of it any frame saw
    low_support: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))
    sources: list = field(default_factory=list)  # (K,) {source: boxes}
    storey_partial: list = field(default_factory=list)  # (S,) every window of the storey partial
    rejected: list = field(default_factory=list)  # clusters not counted: box, reason, support, ...
    peak_labels: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # (P,) unique window re-detected, -1
    # facade verification, per unique window (K,): see windowcount.mapping.parallax / verification
    best_score: np.ndarray = field(default_factory=lambda: np.zeros(0))  # the best score of its boxes
    depth_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # its distance from parallax (NaN: unmeasured)
    plane_offset_m: np.ndarray = field(default_factory=lambda: np.zeros(0))  # ... less the facade plane's (+: behind)
    lattice_column: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))  # -1: in no column
    off_lattice: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # in no column of a found lattice
    cell_filled: np.ndarray = field(default_factory=lambda: np.zeros(0, bool))  # counted in an empty lattice cell from weak support
    size_ratio: np.ndarray = field(default_factory=lambda: np.zeros(0))  # its size against the facade's median window (>= 1)
    facade_depth_m: float | None = None  # the facade plane's distance from parallax (None: not measured)


def paired_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of row i of ``a`` with row i of ``b`` (both (N, 4))."""
    wh = np.clip(np.minimum(a[:, 2:], b[:, 2:]) - np.maximum(a[:, :2], b[:, :2]), 0, None)
    inter = wh[:, 0] * wh[:, 1]
    return inter / np.maximum(box_area(a) + box_area(b) - inter, 1e-12)


def flatten(per_frame_boxes: list[np.ndarray], per_frame_scores: list[np.ndarray] | None = None):
    """Ragged per-frame (n_f, 4) boxes -> (M, 4) boxes, (M,) frame index, (M,) scores."""
    boxes = [np.asarray(b, dtype=np.float64).reshape(-1, 4) for b in per_frame_boxes]
    frame = np.concatenate([np.full(len(b), i, np.int64) for i, b in enumerate(boxes)]) if boxes else np.zeros(0, np.int64)
    flat = np.concatenate(boxes) if boxes else np.zeros((0, 4))
    if per_frame_scores is None:
        scores = np.ones(len(flat))
    else:
        scores = np.concatenate([np.asarray(s, dtype=np.float64).reshape(-1) for s in per_frame_scores]) if boxes else np.zeros(0)
    return flat, frame, scores


def _paper_beta(att: np.ndarray) -> np.ndarray:
    """The paper's beta: pitch relative to the first frame, positive lowering the view."""
    return -(att[:, 0] - att[0, 0]) if len(att) else np.zeros(0)


def _map(boxes: np.ndarray, frame: np.ndarray, method: str, intrinsics: CameraIntrinsics, centres: np.ndarray,
         att: np.ndarray, depth_m: float, heights_m: np.ndarray) -> np.ndarray:
    """Image boxes -> facade boxes (metres) by ``method``."""
    if method == "pinhole":
        return map_boxes_pinhole(boxes, frame, intrinsics, centres, att)
    plane = map_boxes_paper(boxes, frame, intrinsics.height, intrinsics.fy, depth_m, heights_m, _paper_beta(att))
    # X stays pixels in Algorithm 1; metres (D/f about the principal point) only for output
    plane[:, [0, 2]] = (plane[:, [0, 2]] - intrinsics.principal_point[0]) * depth_m / intrinsics.fx
    return plane


def _facade_boxes_to_images(boxes: np.ndarray, method: str, intrinsics: CameraIntrinsics, centres: np.ndarray,
                            att: np.ndarray, depth_m: float) -> np.ndarray:
    """(F, K, 4) facade boxes -> (F, K, 4, 2) their quads (TL, TR, BR, BL) in each frame's image:
    the inverse of :func:`_map`."""
    if method == "pinhole":
        return plane_quads_in_frames(boxes, intrinsics, centres, att)
    f = depth_m / intrinsics.fy
    y_c = -depth_m * np.tan(np.deg2rad(_paper_beta(att)))[:, None]
    big_h = centres[:, 1][:, None]
    x1 = boxes[..., 0] * intrinsics.fx / depth_m + intrinsics.principal_point[0]
    x2 = boxes[..., 2] * intrinsics.fx / depth_m + intrinsics.principal_point[0]
    y1 = intrinsics.height / 2.0 - (boxes[..., 3] - y_c - big_h) / f  # the facade top is the image's top
    y2 = intrinsics.height / 2.0 - (boxes[..., 1] - y_c - big_h) / f
    return np.stack([np.stack([x1, y1], -1), np.stack([x2, y1], -1), np.stack([x2, y2], -1), np.stack([x1, y2], -1)], -2)


def count_from_boxes(
    boxes: np.ndarray,
    frame: np.ndarray,
    scores: np.ndarray,
    heights_m: np.ndarray,
    attitude: np.ndarray,
    intrinsics: CameraIntrinsics,
    depth_m: float,
    params: CountParams = CountParams(),
    facade_size_m: tuple[float, float] | None = None,
    camera_x_m: np.ndarray | None = None,
    *,
    sources: np.ndarray | None = None,
    peaks: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None,
    distortion: np.ndarray | None = None,
    removed_m: np.ndarray | None = None,
) -> FlightCount:
    """Map, merge and count the windows of one flight.

    ``boxes`` (M, 4) image boxes of frames ``frame`` (M,); ``heights_m`` (F,), ``attitude`` (F, 3)
    camera pitch/roll/yaw in degrees; ``depth_m`` camera-to-facade distance. ``paper`` maps with
    Algorithm 1 (X in pixels, turned into metres with D/f for areas and the output).
    ``sources`` (M,): where each box came from (model, template, given); ``peaks``: the
    detector's low-score candidates ``(boxes (P, 4), frame (P,), scores (P,))``, looked up where
    a fused window is expected but was not detected (``params.redetection``). ``distortion``: the
    lens's OpenCV coefficients (k1, k2, p1, p2, k3) when the boxes are as detected through it:
    the border test runs on them as given, the mapping on their undistorted corners, and the
    windows projected back into a frame are distorted again before the in-view test.
    ``removed_m`` (R, 4): plane boxes of windows a person said are not windows (a corrections
    file): the counted window each one is (``mapping.corrections.match_boxes``) is left out,
    reason ``removed``. A window with a box of source ``user`` (a person's) is always counted.
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    h = np.asarray(heights_m, dtype=np.float64)
    att = np.asarray(attitude, dtype=np.float64).reshape(-1, 3)
    n_frames = len(h)
    xs = np.zeros(n_frames) if camera_x_m is None else np.asarray(camera_x_m, dtype=np.float64)
    centres = np.column_stack([xs, h, np.full(n_frames, float(depth_m))])
    cx, cy = intrinsics.principal_point
    ideal = undistort_boxes(boxes, intrinsics, distortion)  # a copy of boxes without a lens model
    plane = _map(ideal, frame, params.method, intrinsics, centres, att, depth_m, h)
    sides = cut_sides(boxes, intrinsics.width, intrinsics.height, params.border_px)  # on the boxes as detected
    trunc = sides.any(1)  # truncated_boxes(boxes, ...), side by side
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    centrality = np.hypot((centre[:, 0] - cx) / intrinsics.width, (centre[:, 1] - cy) / intrinsics.height)
    shifts = np.zeros((n_frames, 2))
    if params.register and len(plane):
        shifts = register_frames(plane, frame, n_frames, params.register_max_shift, truncated=trunc)
        plane = plane + np.tile(shifts[frame], 2)
    src = np.full(len(boxes), "given", "<U8") if sources is None else np.asarray(sources).astype(str).reshape(-1)
    # every cluster, cut-only ones included: the old rule (min_frames, whole windows) is applied below
    merged: MergeResult = merge_windows(
        plane, frame, scores, trunc, centrality, params.merge_iou, params.contain_threshold, 1, True,
    )
    old_keep = (merged.support >= params.min_frames) & (params.count_truncated_only | ~merged.truncated_only)
    merged_windows = int(old_keep.sum())  # today's merge: the attitude is chosen by it
    if params.fusion:  # pieces of one cut window, left apart by the merge, judged as one
        merged = join_cut_pieces(merged, plane, frame, scores, sides, params.piece_tolerance)
    depth = ClusterDepths.none(len(merged.boxes))
    if params.fusion and params.parallax and len(plane):
        tracks = parallax_depths(plane, frame, sides, h, depth_m, params.parallax_params)
        depth = cluster_depths(tracks, plane, sides, h, frame, merged.labels, len(merged.boxes), src, depth_m,
                               params.parallax_params)

    def project(facade_boxes: np.ndarray) -> np.ndarray:  # (K, 4) -> (F, K, 4, 2) image quads in every frame
        fb = np.asarray(facade_boxes, dtype=np.float64)[None] - np.tile(shifts, 2)[:, None, :]
        return distort_pixels(_facade_boxes_to_images(fb, params.method, intrinsics, centres, att, depth_m), intrinsics, distortion)

    peak_plane = None
    if peaks is not None:
        pb, pf, ps = (np.asarray(a) for a in peaks)
        pb = pb.astype(np.float64).reshape(-1, 4)
        pf = pf.astype(np.int64).reshape(-1)
        pp = _map(undistort_boxes(pb, intrinsics, distortion), pf, params.method, intrinsics, centres, att, depth_m, h)
        peak_plane = (pp + np.tile(shifts[pf], 2) if len(pp) else pp, pf, ps.astype(np.float64).reshape(-1))
    fused: FusedWindows = fuse_windows(
        merged.boxes, merged.labels, plane, frame, sides,
        src, centres[:, :2], boxes, project, (intrinsics.width, intrinsics.height), params.fusion_params, peak_plane, params.fusion and params.redetection,
        extra_off_plane=depth.off_plane,
    )
    reason = fused.reason.copy()
    k_all = len(merged.boxes)
    info = {"lattice_column": np.full(k_all, -1, np.int64), "off_lattice": np.zeros(k_all, bool),
            "size_ratio": np.full(k_all, np.nan), "cell_filled": np.zeros(k_all, bool)}
    if params.fusion:
        keep = fused.accepted & (merged.support >= params.min_frames)
        if params.verify:
            keep, info = _verify(fused, keep, reason, src, merged.labels, params)
        keep = _corrected(fused, keep, reason, src, merged.labels, removed_m)
        unique_boxes = fused.boxes[keep]
    else:  # today's merge: whole windows (or every cluster with count_truncated_only), as merged
        keep = old_keep
        unique_boxes = merged.boxes[keep]
    remap = np.full(len(merged.boxes), -1, np.int64)
    remap[keep] = np.arange(keep.sum())
    if params.fusion:  # a piece's boxes belong to the window it duplicates
        piece = fused.duplicate_of >= 0
        remap[piece] = remap[fused.duplicate_of[piece]]
    labels = np.where(merged.labels >= 0, remap[np.maximum(merged.labels, 0)], -1)
    peak_labels = (np.where(fused.peak_labels >= 0, remap[np.maximum(fused.peak_labels, 0)], -1) if len(remap)
                   else np.full(len(fused.peak_labels), -1, np.int64))  # no window: no peak re-detects one
    best = np.full(k_all, np.nan)  # the best score of each cluster's boxes
    has = merged.labels >= 0
    if has.any():
        np.fmax.at(best, merged.labels[has], np.asarray(scores, dtype=np.float64)[has])

    def _depth_keys(j: int) -> dict:
        return ({"depth_m": round(float(depth.depth_m[j]), 3), "plane_offset_m": round(float(depth.offset_m[j]), 3)}
                if np.isfinite(depth.offset_m[j]) else {})

    rejected = [
        {"box_m": [round(float(v), 4) for v in fused.boxes[j]], "reason": str(reason[j]) or "not_counted",
         "detections": int(fused.detections[j]), "expected_views": int(fused.expected_views[j]),
         "visibility_support": round(float(fused.visibility_support[j]), 4), "partial": bool(fused.partial[j]),
         "visible_fraction": round(float(fused.visible_fraction[j]), 4),
         **({"slope": round(float(fused.slope[j]), 4)} if np.isfinite(fused.slope[j]) else {}),
         **({"best_score": round(float(best[j]), 4)} if np.isfinite(best[j]) else {}), **_depth_keys(j),
         **({"size_ratio": round(float(info["size_ratio"][j]), 3)} if np.isfinite(info["size_ratio"][j]) else {})}
        for j in np.flatnonzero(~keep)
    ]
    for i, r in enumerate(rejected):  # an id a person can name (count.json's fusion.rejected / off_plane)
        r["id"] = f"r{i}"
    st: Storeys = count_storeys(unique_boxes, params.storey_overlap)
    part = fused.partial[keep]
    storey_partial = [bool(part[st.labels == i].all()) for i in range(len(st.windows_per_storey))]
    if facade_size_m is not None:
        area = float(facade_size_m[0] * facade_size_m[1])
        extent = [float("nan")] * 4
    else:
        fp = frame_footprints(intrinsics, centres, att)
        fp = fp + shifts[:, None, :]
        area, ext = swept_extent(fp, 0.0)
        extent = [float(v) for v in ext]
    # agreement of the frames on the plane: mean IoU of whole member boxes with their window
    member = (labels >= 0) & ~trunc
    consistency = float(paired_iou(plane[member], unique_boxes[labels[member]]).mean()) if member.any() else 0.0
    return FlightCount(
        # merged_windows: today's merge count, whatever the fusion (the attitude is chosen by it)
        extra={"consistency": consistency, "merged_windows": merged_windows},
        windows=len(unique_boxes),
        storeys=len(st.windows_per_storey),
        windows_per_storey=st.windows_per_storey,
        storey_heights_m=[float(v) for v in st.heights_m],
        top_window_height_m=st.top_row_height_m,
        window_to_facade_ratio=window_to_facade_ratio(unique_boxes, area),
        facade_area_m2=area,
        facade_extent=extent,
        unique=unique_boxes,
        support=merged.support[keep],
        storey_of=st.labels,
        truncated_only=merged.truncated_only[keep],
        plane_boxes=plane,
        frame_of=frame,
        labels=labels,
        shifts=shifts,
        visibility_support=fused.visibility_support[keep],
        detections=fused.detections[keep],
        expected_views=fused.expected_views[keep],
        partial=fused.partial[keep],
        visible_fraction=fused.visible_fraction[keep],
        low_support=fused.visibility_support[keep] < params.low_support_below,
        sources=[fused.sources[j] for j in np.flatnonzero(keep)],
        storey_partial=storey_partial,
        rejected=rejected,
        peak_labels=peak_labels,
        best_score=best[keep],
        depth_m=depth.depth_m[keep],
        plane_offset_m=depth.offset_m[keep],
        lattice_column=info["lattice_column"][keep],
        off_lattice=info["off_lattice"][keep],
        cell_filled=info["cell_filled"][keep],
        size_ratio=info["size_ratio"][keep],
        facade_depth_m=depth.facade_depth_m,
    )


def _corrected(fused: FusedWindows, keep: np.ndarray, reason: np.ndarray, sources: np.ndarray, labels: np.ndarray,
               removed_m: np.ndarray | None) -> np.ndarray:
    """``keep`` with a person's word over the rules: a cluster holding a ``user`` box is counted
    (unless it is a piece of another window), the windows matching ``removed_m`` are not."""
    out = keep.copy()
    user = np.zeros(len(keep), bool)
    u = (labels >= 0) & (sources == "user")
    user[labels[u]] = True
    forced = user & ~out & (fused.duplicate_of < 0)
    out[forced] = True
    reason[forced] = ""
    if removed_m is not None and len(np.asarray(removed_m).reshape(-1, 4)):
        idx = np.flatnonzero(out & ~user)
        hit = idx[match_boxes(fused.boxes[idx], removed_m) >= 0]
        out[hit] = False
        reason[hit] = "removed"
    return out


def _verify(fused: FusedWindows, keep: np.ndarray, reason: np.ndarray, sources: np.ndarray, labels: np.ndarray,
            params: CountParams) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """The counted windows checked against the facade's lattice and for doors: ``keep`` (K,) less
    the doors and the weakly supported windows off the lattice and unlike the facade's (``reason``
    filled in), plus the candidates left out for low support that fill an empty cell of the
    lattice; a window with a box a person added (source ``user``) stays. Returns the new ``keep``
    and, per cluster (K,), its lattice column (-1: none or not placed), whether it is off the
    lattice, its size against the facade's median window (NaN where not placed) and whether it
    was counted in an empty cell."""
    idx = np.flatnonzero(keep)
    user = np.zeros(len(keep), bool)
    u = (labels >= 0) & (sources == "user")
    user[labels[u]] = True
    b = fused.boxes[idx]
    st = count_storeys(b, params.storey_overlap).labels if len(b) else np.zeros(0, np.int64)
    good = ~fused.partial[idx] & (fused.visibility_support[idx] >= params.low_support_below)
    lp = params.lattice_params
    lat = fit_lattice(b, st, good, lp)
    door = door_like(b, ~fused.partial[idx], good & ~lat.unlike, lp) & ~user[idx]
    # off every column and unlike the facade's windows: not counted when its support is weak too
    # (irregular storeys are off the lattice and unlike as well, but seen in frame after frame)
    weak = fused.visibility_support[idx] < params.low_support_below
    off = lat.found & lat.off_lattice & lat.unlike & weak & ~user[idx] & ~door
    reason[idx[door]] = "door"
    reason[idx[off]] = "off_lattice"
    out = keep.copy()
    out[idx[door | off]] = False
    k = len(keep)
    info = {"lattice_column": np.full(k, -1, np.int64), "off_lattice": np.zeros(k, bool), "size_ratio": np.full(k, np.nan),
            "cell_filled": np.zeros(k, bool)}
    info["lattice_column"][idx] = lat.column
    info["off_lattice"][idx] = lat.found & lat.off_lattice
    info["size_ratio"][idx] = lat.size_ratio
    # an empty cell of the lattice where a candidate left out for low support lies: counted, flagged
    storey_of = np.full(k, -1, np.int64)
    storey_of[idx] = st
    still = out.copy()
    cand = (reason == "low_support") & ~fused.partial & (fused.duplicate_of < 0)
    filled = fill_empty_cells(fused.boxes, still & (storey_of >= 0), storey_of, info["lattice_column"], lat, cand,
                              fused.visibility_support, fused.detections, lp)
    if filled.any():
        out |= filled
        reason[filled] = ""
        info["cell_filled"] = filled
        d = np.abs(0.5 * (fused.boxes[filled, 0] + fused.boxes[filled, 2])[:, None] - lat.column_x_m[None, :])
        info["lattice_column"][filled] = d.argmin(1)
    return out, info


def choose_attitude(results: Mapping[str, FlightCount]) -> str:
    """The attitude under which the frames agree best: fewest windows merged from the frames'
    boxes (wrong attitudes split windows; the fusion's count is not used, as it drops the split
    halves), then the highest mean IoU of the frames' boxes with their window."""
    return min(results, key=lambda c: (results[c].extra.get("merged_windows", results[c].windows),
                                       -results[c].extra["consistency"]))


def counting_errors(result: dict, truth: dict) -> dict:
    """Per-flight counting metrics of a ``count.json``-like dict against a ``truth.json``:
    signed window/storey count errors, exact matches, window-to-facade ratio error (against the
    truth's swept-strip ratio when it has one)."""
    w = int(result["windows"]) - int(truth["windows"])
    s = int(result["storeys"]) - int(truth["storeys"])
    t_ratio = truth.get("window_to_facade_ratio_strip", truth.get("window_to_facade_ratio"))
    r = result.get("window_to_facade_ratio")
    return {
        "window_error": w,
        "storey_error": s,
        "windows_exact": w == 0,
        "storeys_exact": s == 0,
        "exact": w == 0 and s == 0,
        "ratio_error": None if r is None or t_ratio is None else float(r) - float(t_ratio),
    }
