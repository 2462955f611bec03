"""Template matching on real CMP facades: half the windows of every storey are deleted."""
from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import cv2
import numpy as np

from windowcount.geometry import box_iou
from windowcount.postproc.post_processor import PostProcessor
from windowcount.structures import Detections

# Regular upright facades (4-11 storeys, 31-74 windows); see the per-image numbers in docs/postproc.md.
STEMS = ("cmp_b0001", "cmp_b0042", "cmp_b0200")


def _load(base: Path, stem: str) -> tuple[np.ndarray, np.ndarray]:
    """RGB image and (N, 4) window boxes in pixels. In CMP XML <x> are rows, <y> columns."""
    bgr = cv2.imread(str(base / f"{stem}.jpg"), cv2.IMREAD_COLOR)
    assert bgr is not None, f"cannot read {base / stem}.jpg"
    h, w = bgr.shape[:2]
    root = ET.fromstring("<r>" + (base / f"{stem}.xml").read_text() + "</r>")
    boxes = []
    for obj in root.iter("object"):
        if obj.findtext("labelname", "").strip() != "window":
            continue
        rows = [float(e.text) * h for e in obj.find("points").findall("x")]
        cols = [float(e.text) * w for e in obj.find("points").findall("y")]
        boxes.append([min(cols), min(rows), max(cols), max(rows)])
    return np.ascontiguousarray(bgr[..., ::-1]), np.asarray(boxes, np.float32)


def _storeys(boxes: np.ndarray) -> np.ndarray:
    """Storey label per box: sorted by centre row, a new storey after a gap > half a window."""
    cy = (boxes[:, 1] + boxes[:, 3]) / 2
    gap = 0.5 * np.median(boxes[:, 3] - boxes[:, 1])
    order = np.argsort(cy)
    labels = np.empty(len(boxes), np.int64)
    labels[order] = np.concatenate([[0], np.cumsum(np.diff(cy[order]) > gap)])
    return labels


def test_half_of_every_storey_is_recovered_on_real_facades(shared_data):
    base = shared_data / "cmp_facade" / "base"
    pp = PostProcessor()
    deleted_total = recovered_total = template_total = correct_total = 0
    for stem in STEMS:
        img, gt = _load(base, stem)
        storey = _storeys(gt)
        keep = np.zeros(len(gt), bool)
        for s in np.unique(storey):
            idx = np.flatnonzero(storey == s)
            keep[idx[np.argsort(gt[idx, 0])][::2]] = True  # every other window, left to right
        det = Detections.from_boxes(gt[keep], np.full(keep.sum(), 0.9), "model")
        out = pp(img, det)
        new = out.select(out.sources == "template")
        assert len(out) == keep.sum() + len(new)  # input windows all kept
        iou_pairs = box_iou(new.boxes, out.boxes)
        iou_pairs[np.arange(len(new)), keep.sum() + np.arange(len(new))] = 0.0
        assert (iou_pairs <= 0.3).all(), f"{stem}: a template window duplicates another window"
        recovered = (box_iou(gt[~keep], new.boxes).max(axis=1) >= 0.5).sum() if len(new) else 0
        correct = (box_iou(new.boxes, gt).max(axis=1) >= 0.5).sum() if len(new) else 0
        assert recovered >= 0.6 * (~keep).sum(), f"{stem}: {recovered} of {(~keep).sum()} recovered"
        deleted_total += (~keep).sum()
        recovered_total += recovered
        template_total += len(new)
        correct_total += correct
    # Measured with the defaults: 65 of 75 recovered, 65 of 67 template windows correct (0.97).
    assert recovered_total >= 0.75 * deleted_total
    assert correct_total >= 0.85 * template_total
