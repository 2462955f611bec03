"""COCO AP50 from pycocotools, the cross-check of our own AP.

pycocotools caps detections per image at ``maxDets`` (100 by default, fewer than the windows of
many facades); here the cap is lifted to ``max_dets`` (default 10,000) through
``params.maxDets``. It compares boxes (``iouType="bbox"``: the quads' axis-aligned hulls), treats
ignored regions as ``iscrowd: 1`` and samples the PR curve at 101 recall points, so it agrees
with ``average_precision`` of ``iou_type="box"`` matching within 0.01 (docs/evaluation.md).
"""
from __future__ import annotations

import contextlib
import io
from typing import Sequence

import numpy as np

from windowcount.structures import Detections, FacadeSample, quads_to_boxes


def coco_ap(
    predictions: Sequence[Detections],
    ground_truths: Sequence[FacadeSample],
    iou_threshold: float = 0.5,
    max_dets: int = 10_000,
) -> float:
    """pycocotools bbox AP at one IoU threshold (101-point); NaN without ground truth, 0 without detections."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    if len(predictions) != len(ground_truths):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truths)} ground-truth samples")
    images, anns, dets = [], [], []
    for i, (p, g) in enumerate(zip(predictions, ground_truths)):
        images.append({"id": i + 1})
        for b, ig in zip(quads_to_boxes(g.quads).astype(np.float64), g.ignore):
            w, h = float(b[2] - b[0]), float(b[3] - b[1])
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1, "bbox": [float(b[0]), float(b[1]), w, h],
                         "area": w * h, "iscrowd": int(bool(ig))})
        for b, s in zip(quads_to_boxes(p.quads).astype(np.float64), p.scores):
            dets.append({"image_id": i + 1, "category_id": 1, "score": float(s),
                         "bbox": [float(b[0]), float(b[1]), float(b[2] - b[0]), float(b[3] - b[1])]})
    n_gt = sum(int(np.sum(~g.ignore)) for g in ground_truths)
    if n_gt == 0:
        return float("nan")
    if not dets:
        return 0.0
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
        gt = COCO()
        gt.dataset = {"images": images, "annotations": anns, "categories": [{"id": 1, "name": "window"}]}
        gt.createIndex()
        dt = gt.loadRes(dets)
        ev = COCOeval(gt, dt, iouType="bbox")
        ev.params.maxDets = [1, 10, int(max_dets)]
        ev.params.iouThrs = np.array([float(iou_threshold)])
        ev.params.areaRng = [[0.0, 1e12]]
        ev.params.areaRngLbl = ["all"]
        ev.evaluate()
        ev.accumulate()
    prec = ev.eval["precision"][0, :, 0, 0, -1]  # (recall thresholds,) for IoU thr, class, area, maxDets
    if np.all(prec < 0):
        return float("nan")
    return float(np.mean(np.where(prec < 0, 0.0, prec)))
