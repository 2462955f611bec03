"""Plain data shared by every stage: the dataset sample and a set of detected windows.

Corner order (fixed for the whole project, datasets, targets, heatmap channels, decoding):
``CORNER_ORDER = (top_left, top_right, bottom_right, bottom_left)``, i.e. clockwise on the image
(x to the right, y down). A window is a quad, an array of shape (4, 2) of ``(x, y)`` pixels;
N windows are an (N, 4, 2) float32 array. Boxes ``(x1, y1, x2, y2)`` are always derived from
quads (their axis-aligned hull), never stored beside them.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

CORNER_ORDER: tuple[str, str, str, str] = ("top_left", "top_right", "bottom_right", "bottom_left")
# Index permutation that maps the corner order of a horizontally flipped quad back to CORNER_ORDER
# (after x -> W - x, the old top-left is the new top-right, ...).
HFLIP_CORNER_PERM: tuple[int, int, int, int] = (1, 0, 3, 2)


def quads_to_boxes(quads: np.ndarray) -> np.ndarray:
    """(N, 4, 2) quads -> (N, 4) boxes ``x1, y1, x2, y2`` (axis-aligned hull)."""
    quads = np.asarray(quads, dtype=np.float32).reshape(-1, 4, 2)
    return np.concatenate([quads.min(axis=1), quads.max(axis=1)], axis=1)


def boxes_to_quads(boxes: np.ndarray) -> np.ndarray:
    """(N, 4) boxes ``x1, y1, x2, y2`` -> (N, 4, 2) quads in CORNER_ORDER."""
    b = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
    x1, y1, x2, y2 = b[:, 0], b[:, 1], b[:, 2], b[:, 3]
    return np.stack(
        [np.stack([x1, y1], 1), np.stack([x2, y1], 1), np.stack([x2, y2], 1), np.stack([x1, y2], 1)],
        axis=1,
    )


def order_corners(quads: np.ndarray) -> np.ndarray:
    """Reorder the corners of (N, 4, 2) quads of any order into CORNER_ORDER.

    Corners are sorted by angle around the quad's centroid (clockwise on the image, y down),
    then rotated so that the first corner is the one with the smallest ``x + y`` (top-left).
    Valid for convex quads, which windows seen by a pinhole camera are.
    """
    q = np.asarray(quads, dtype=np.float32).reshape(-1, 4, 2)
    if len(q) == 0:
        return q.copy()
    c = q.mean(axis=1, keepdims=True)
    ang = np.arctan2(q[..., 1] - c[..., 1], q[..., 0] - c[..., 0])  # y down: increasing = clockwise
    idx = np.argsort(ang, axis=1)
    q = np.take_along_axis(q, idx[..., None], axis=1)
    start = np.argmin(q[..., 0] + q[..., 1], axis=1)
    roll = (np.arange(4)[None, :] + start[:, None]) % 4
    return np.take_along_axis(q, roll[..., None], axis=1)


@dataclass
class FacadeSample:
    """One annotated image, the record every dataset yields.

    image: HxWx3 uint8 RGB. quads: (N, 4, 2) float32 pixels in CORNER_ORDER.
    ignore: (N,) bool, True for don't-care regions (COCO ``iscrowd``), neither ground truth to
    find nor a false positive. facade_id: the building / facade group (Table I is per building).
    complete_labels: False when the dataset leaves windows unlabelled (spb, LabelMeFacade), so
    an unlabelled place is not proof of background (the training loss may spare it).
    """

    image: np.ndarray
    quads: np.ndarray
    path: str
    source: str
    facade_id: str
    ignore: np.ndarray | None = None
    complete_labels: bool = True

    def __post_init__(self) -> None:
        self.quads = np.asarray(self.quads, dtype=np.float32).reshape(-1, 4, 2)
        if self.ignore is None:
            self.ignore = np.zeros(len(self.quads), dtype=bool)
        else:
            self.ignore = np.asarray(self.ignore, dtype=bool).reshape(-1)
        if len(self.ignore) != len(self.quads):
            raise ValueError(f"{self.path}: {len(self.quads)} quads but {len(self.ignore)} ignore flags")
        if not isinstance(self.complete_labels, (bool, np.bool_)):
            raise ValueError(f"{self.path}: complete_labels must be True or False, got {self.complete_labels!r}")
        self.complete_labels = bool(self.complete_labels)

    @property
    def boxes(self) -> np.ndarray:
        return quads_to_boxes(self.quads)

    def __len__(self) -> int:
        return len(self.quads)


@dataclass
class Detections:
    """Windows found in one image: quads (N, 4, 2) in CORNER_ORDER, scores (N,), sources (N,).

    ``sources`` says where each window came from: ``"model"`` (the network), ``"template"``
    (post-processing template matching), ``"given"`` (external detections, e.g. a CSV).
    """

    quads: np.ndarray = field(default_factory=lambda: np.zeros((0, 4, 2), np.float32))
    scores: np.ndarray = field(default_factory=lambda: np.zeros((0,), np.float32))
    sources: np.ndarray = field(default_factory=lambda: np.zeros((0,), dtype="<U8"))

    def __post_init__(self) -> None:
        self.quads = np.asarray(self.quads, dtype=np.float32).reshape(-1, 4, 2)
        self.scores = np.asarray(self.scores, dtype=np.float32).reshape(-1)
        src = np.asarray(self.sources)
        if src.ndim == 0:  # one source name for every window
            src = np.full(len(self.quads), str(src), dtype="<U8")
        self.sources = src.astype("<U8").reshape(-1)
        if not (len(self.quads) == len(self.scores) == len(self.sources)):
            raise ValueError(
                f"Detections: {len(self.quads)} quads, {len(self.scores)} scores, {len(self.sources)} sources"
            )

    @classmethod
    def from_boxes(cls, boxes: np.ndarray, scores: np.ndarray | None = None, source: str = "given") -> "Detections":
        boxes = np.asarray(boxes, dtype=np.float32).reshape(-1, 4)
        if scores is None:
            scores = np.ones(len(boxes), np.float32)
        return cls(boxes_to_quads(boxes), scores, source)

    @classmethod
    def concat(cls, parts: list["Detections"]) -> "Detections":
        parts = [p for p in parts if len(p)]
        if not parts:
            return cls()
        return cls(
            np.concatenate([p.quads for p in parts]),
            np.concatenate([p.scores for p in parts]),
            np.concatenate([p.sources for p in parts]),
        )

    @property
    def boxes(self) -> np.ndarray:
        return quads_to_boxes(self.quads)

    def select(self, index: np.ndarray) -> "Detections":
        """Subset by boolean mask or integer index array."""
        return Detections(self.quads[index], self.scores[index], self.sources[index])

    def __len__(self) -> int:
        return len(self.quads)


class Detector(Protocol):
    """What the pipelines (count, predict, evaluate) run on images: windows in one HxWx3 uint8 RGB
    image, in its pixels. ``windowcount.models.detector.WindowDetector`` is one; tests pass fakes.
    ``kwargs`` are the task's ``predict:`` config keys (``long_side``, ``flip_tta``, ...).

    Optional (looked up where used): ``predict_batch(images, **kwargs) -> list[Detections]``, one
    network pass over a batch (predict uses it when present), and ``common_long_side(images,
    window_px, flip_tta) -> int`` (count's ``predict.window_px``)."""

    def predict(self, image: np.ndarray, **kwargs: Any) -> Detections: ...
