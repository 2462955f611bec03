"""The counting stage over one flight: per-frame image boxes + poses -> unique windows, storeys,
facade measures (pure function over arrays; ``count.py`` does the I/O)."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from windowcount.geometry import box_area
from windowcount.camera import CameraIntrinsics
from windowcount.mapping.merge import MergeResult, merge_windows, register_frames
from windowcount.mapping.plane import METHODS, frame_footprints, map_boxes_paper, map_boxes_pinhole, truncated_boxes
from windowcount.mapping.storeys import Storeys, count_storeys, swept_extent, window_to_facade_ratio


@dataclass
class CountParams:
    method: str = "pinhole"
    merge_iou: float = 0.15
    contain_threshold: float = 0.6
    min_frames: int = 1
    count_truncated_only: bool = False
    border_px: float = 1.5
    register: bool = False
    register_max_shift: float = 0.5
    storey_overlap: float = 0.3

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"mapping.method must be one of {METHODS}, got {self.method!r}")
        if not 0.0 <= self.merge_iou < 1.0:
            raise ValueError(f"mapping.merge_iou must be in [0, 1), got {self.merge_iou}")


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


def count_flight(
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
) -> FlightCount:
    """Map, merge and count the windows of one flight.

    ``boxes`` (M, 4) image boxes of frames ``frame`` (M,); ``heights_m`` (F,), ``attitude`` (F, 3)
    camera pitch/roll/yaw in degrees; ``depth_m`` camera-to-facade distance. ``paper`` maps with
    Algorithm 1 (X in pixels, turned into metres with D/f for areas and the output).
    """
    boxes = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    frame = np.asarray(frame, dtype=np.int64).reshape(-1)
    h = np.asarray(heights_m, dtype=np.float64)
    att = np.asarray(attitude, dtype=np.float64).reshape(-1, 3)
    n_frames = len(h)
    xs = np.zeros(n_frames) if camera_x_m is None else np.asarray(camera_x_m, dtype=np.float64)
    centres = np.column_stack([xs, h, np.full(n_frames, float(depth_m))])
    cx, cy = intrinsics.principal_point
    if params.method == "pinhole":
        plane = map_boxes_pinhole(boxes, frame, intrinsics, centres, att)
    else:
        # the paper's beta: pitch relative to the first frame, positive lowering the view
        beta = -(att[:, 0] - att[0, 0]) if n_frames else np.zeros(0)
        plane = map_boxes_paper(boxes, frame, intrinsics.height, intrinsics.fy, depth_m, h, beta)
        # X stays pixels in Algorithm 1; metres (D/f about the principal point) only for output
        plane[:, [0, 2]] = (plane[:, [0, 2]] - cx) * depth_m / intrinsics.fx
    trunc = truncated_boxes(boxes, intrinsics.width, intrinsics.height, params.border_px)
    centre = 0.5 * (boxes[:, :2] + boxes[:, 2:])
    centrality = np.hypot((centre[:, 0] - cx) / intrinsics.width, (centre[:, 1] - cy) / intrinsics.height)
    shifts = np.zeros((n_frames, 2))
    if params.register and len(plane):
        shifts = register_frames(plane, frame, n_frames, params.register_max_shift, truncated=trunc)
        plane = plane + np.tile(shifts[frame], 2)
    merged: MergeResult = merge_windows(
        plane, frame, scores, trunc, centrality, params.merge_iou, params.contain_threshold,
        params.min_frames, params.count_truncated_only,
    )
    st: Storeys = count_storeys(merged.boxes, params.storey_overlap)
    if facade_size_m is not None:
        area = float(facade_size_m[0] * facade_size_m[1])
        extent = [float("nan")] * 4
    else:
        fp = frame_footprints(intrinsics, centres, att)
        fp = fp + shifts[:, None, :]
        area, ext = swept_extent(fp, 0.0)
        extent = [float(v) for v in ext]
    # agreement of the frames on the plane: mean IoU of whole member boxes with their window
    member = (merged.labels >= 0) & ~trunc
    consistency = float(paired_iou(plane[member], merged.boxes[merged.labels[member]]).mean()) if member.any() else 0.0
    return FlightCount(
        extra={"consistency": consistency},
        windows=len(merged.boxes),
        storeys=len(st.windows_per_storey),
        windows_per_storey=st.windows_per_storey,
        storey_heights_m=[float(v) for v in st.heights_m],
        top_window_height_m=st.top_row_height_m,
        window_to_facade_ratio=window_to_facade_ratio(merged.boxes, area),
        facade_area_m2=area,
        facade_extent=extent,
        unique=merged.boxes,
        support=merged.support,
        storey_of=st.labels,
        truncated_only=merged.truncated_only,
        plane_boxes=plane,
        frame_of=frame,
        labels=merged.labels,
        shifts=shifts,
    )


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
