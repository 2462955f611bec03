"""pycocotools on our records: the COCO-results form of detections (and the one writer of a
COCO results file, :func:`coco_results_text`), COCO AP50 (the cross-check of
our own AP) and the COCO summary (AP@[.5:.95], AP50, AP75, AR100).

pycocotools caps detections per image at ``maxDets`` (100 by default, fewer than the windows of
many facades); here the cap of the AP is lifted to ``max_dets`` (default 10,000) through
``params.maxDets`` (AR100 keeps COCO's 100). It compares boxes (``iouType="bbox"``: the quads'
axis-aligned hulls), treats ignored regions as ``iscrowd: 1`` and samples the PR curve at 101
recall points, so its AP50 agrees with ``average_precision`` of ``iou_type="box"`` matching
within 0.01 (docs/evaluation.md). Its per-image matching runs vectorised (:func:`_evaluate_img`,
the same results as pycocotools' Python loop, tested against it); the rest is pycocotools'.
"""
from __future__ import annotations

import contextlib
import io
import json
from typing import Sequence

import numpy as np

from windowcount.structures import Detections, FacadeSample, quads_to_boxes

CATEGORIES = [{"id": 1, "name": "window"}]
# COCO's ten IoU thresholds of AP@[.5:.95]
COCO_IOUS = np.linspace(0.5, 0.95, 10)


def _bbox_xywh(quads: np.ndarray) -> np.ndarray:
    b = quads_to_boxes(quads).astype(np.float64)
    return np.concatenate([b[:, :2], b[:, 2:] - b[:, :2]], axis=1)


def coco_results(
    predictions: Sequence[Detections],
    image_ids: Sequence[int] | None = None,
    decimals: int | None = None,
) -> list[dict]:
    """COCO results (``loadRes`` form) of per-image detections: ``image_id``, ``category_id``,
    ``bbox`` [x, y, w, h] (the quad's hull), ``score``, ``segmentation`` (the quad as one
    polygon) and ``source``. ``image_ids``: one per image (default 1, 2, ...); ``decimals``:
    round coordinates and scores for a file (None: exact)."""
    ids = list(range(1, len(predictions) + 1)) if image_ids is None else list(image_ids)
    if len(ids) != len(predictions):
        raise ValueError(f"{len(ids)} image ids for {len(predictions)} prediction sets")
    rnd = (lambda a: a) if decimals is None else (lambda a: np.round(a, int(decimals)))  # noqa: E731
    out = []
    for img_id, d in zip(ids, predictions):
        if not len(d):
            continue
        bbox = rnd(_bbox_xywh(d.quads)).tolist()
        seg = rnd(d.quads.astype(np.float64).reshape(-1, 8)).tolist()
        score = rnd(d.scores.astype(np.float64)).tolist()
        out += [{"image_id": int(img_id), "category_id": 1, "bbox": b, "score": s, "segmentation": [p], "source": str(src)}
                for b, s, p, src in zip(bbox, score, seg, d.sources.tolist())]
    return out


def coco_results_text(predictions: Sequence[Detections], image_ids: Sequence[int] | None = None,
                      decimals: int | None = 3) -> str:
    """The text of a COCO results file: the bare JSON list of :func:`coco_results`, one result a
    line, which ``COCO.loadRes(path)`` reads against a ground truth (or ``images`` list) holding
    the same image ids. Predict's ``predictions.json`` and evaluate's ``predictions_<model>.json``."""
    rows = [json.dumps(r) for r in coco_results(predictions, image_ids, decimals)]
    return "[\n" + ",\n".join(rows) + "\n]\n" if rows else "[]\n"


def coco_images(file_names: Sequence[str], image_shapes: Sequence[tuple[int, int]] | None = None) -> list[dict]:
    """COCO ``images`` entries, ids 1, 2, ... in order; ``image_shapes``: (height, width) per image, when known."""
    images = []
    for i, name in enumerate(file_names):
        im = {"id": i + 1, "file_name": str(name)}
        if image_shapes is not None:
            im["width"], im["height"] = int(image_shapes[i][1]), int(image_shapes[i][0])
        images.append(im)
    return images


def coco_ground_truth(ground_truths: Sequence[FacadeSample], image_shapes: Sequence[tuple[int, int]] | None = None) -> dict:
    """COCO ground truth of the samples (image ids 1, 2, ...): boxes of the quads, ignored
    windows as ``iscrowd: 1``. ``image_shapes``: (height, width) per image, when known."""
    images, anns = coco_images([g.path for g in ground_truths], image_shapes), []
    for i, g in enumerate(ground_truths):
        for b, ig in zip(_bbox_xywh(g.quads).tolist(), g.ignore.tolist()):
            anns.append({"id": len(anns) + 1, "image_id": i + 1, "category_id": 1, "bbox": b,
                         "area": b[2] * b[3], "iscrowd": int(bool(ig))})
    return {"images": images, "annotations": anns, "categories": CATEGORIES}


def _evaluate_img(self, imgId, catId, aRng, maxDet):  # noqa: N803  (pycocotools' names)
    """``COCOeval.evaluateImg`` with the greedy matching vectorised over IoU thresholds and ground
    truths (pycocotools loops over thresholds x detections x ground truths in Python, ~30 ms per
    facade). The same rule, so the same dict: per threshold, detections by decreasing score take
    the free ground truth of highest IoU (>= the threshold; the last of equal ones, as the loop's
    ``>=`` keeps it), a regular one if any, else an ignored one; crowd ground truths stay free."""
    p = self.params
    if p.useCats:
        gt = self._gts[imgId, catId]
        dt = self._dts[imgId, catId]
    else:
        gt = [_ for cId in p.catIds for _ in self._gts[imgId, cId]]
        dt = [_ for cId in p.catIds for _ in self._dts[imgId, cId]]
    if len(gt) == 0 and len(dt) == 0:
        return None
    for g in gt:
        g["_ignore"] = 1 if g["ignore"] or (g["area"] < aRng[0] or g["area"] > aRng[1]) else 0
    # sort dt highest score first, sort gt ignore last
    gtind = np.argsort([g["_ignore"] for g in gt], kind="mergesort")
    gt = [gt[i] for i in gtind]
    dtind = np.argsort([-d["score"] for d in dt], kind="mergesort")
    dt = [dt[i] for i in dtind[0:maxDet]]
    crowd = np.array([bool(int(o["iscrowd"])) for o in gt], dtype=bool)
    ious = self.ious[imgId, catId][:, gtind] if len(self.ious[imgId, catId]) > 0 else self.ious[imgId, catId]
    T, G, D = len(p.iouThrs), len(gt), len(dt)
    gtm = np.zeros((T, G))
    dtm = np.zeros((T, D))
    gtIg = np.array([g["_ignore"] for g in gt])
    dtIg = np.zeros((T, D))
    if not len(ious) == 0:
        thr = np.array([min([t, 1 - 1e-10]) for t in p.iouThrs])[:, None]  # the loop's starting iou
        regular = (gtIg == 0)[None, :]
        gt_ids = np.array([g["id"] for g in gt], dtype=np.float64)
        rows = np.arange(T)
        for dind, d in enumerate(dt):
            v = np.broadcast_to(ious[dind][None, :], (T, G))
            ok = ~((gtm > 0) & ~crowd[None, :]) & (v >= thr)  # free (or crowd) and good enough
            ok_reg = ok & regular
            # a regular match ends the search before the ignored ones; only without one do they count
            cand = np.where(ok_reg.any(axis=1)[:, None], ok_reg, ok)
            has = cand.any(axis=1)
            if not has.any():
                continue
            vals = np.where(cand, v, -np.inf)
            best = cand & (vals == vals.max(axis=1, keepdims=True))
            m = G - 1 - np.argmax(best[:, ::-1], axis=1)  # the last of equal ious
            t, m = rows[has], m[has]
            dtIg[t, dind] = gtIg[m]
            dtm[t, dind] = gt_ids[m]
            gtm[t, m] = d["id"]
    # set unmatched detections outside of area range to ignore
    a = np.array([d["area"] < aRng[0] or d["area"] > aRng[1] for d in dt]).reshape((1, len(dt)))
    dtIg = np.logical_or(dtIg, np.logical_and(dtm == 0, np.repeat(a, T, 0)))
    return {
        "image_id": imgId,
        "category_id": catId,
        "aRng": aRng,
        "maxDet": maxDet,
        "dtIds": [d["id"] for d in dt],
        "gtIds": [g["id"] for g in gt],
        "dtMatches": dtm,
        "gtMatches": gtm,
        "dtScores": [d["score"] for d in dt],
        "gtIgnore": gtIg,
        "dtIgnore": dtIg,
    }


_FAST_COCOEVAL = []


def _cocoeval_class():
    """``COCOeval`` with :func:`_evaluate_img` (made once; pycocotools is imported on first use)."""
    if not _FAST_COCOEVAL:
        from pycocotools.cocoeval import COCOeval

        _FAST_COCOEVAL.append(type("FastCOCOeval", (COCOeval,), {"evaluateImg": _evaluate_img}))
    return _FAST_COCOEVAL[0]


def _cocoeval(predictions: Sequence[Detections], ground_truths: Sequence[FacadeSample], iou_thrs: np.ndarray,
              max_dets: int, fast: bool = True):
    """The accumulated ``COCOeval`` (maxDets 1, 100, ``max_dets``; one area range); None
    without detections. ``fast``: :func:`_evaluate_img` (same numbers) instead of pycocotools' loop."""
    from pycocotools.coco import COCO
    from pycocotools.cocoeval import COCOeval

    if len(predictions) != len(ground_truths):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truths)} ground-truth samples")
    dets = coco_results(predictions)
    if not dets:
        return None
    with contextlib.redirect_stdout(io.StringIO()):  # pycocotools prints progress
        gt = COCO()
        gt.dataset = coco_ground_truth(ground_truths)
        gt.createIndex()
        dt = gt.loadRes(dets)
        ev = (_cocoeval_class() if fast else COCOeval)(gt, dt, iouType="bbox")
        ev.params.maxDets = [1, min(100, int(max_dets)), int(max_dets)]
        ev.params.iouThrs = np.asarray(iou_thrs, dtype=np.float64)
        ev.params.areaRng = [[0.0, 1e12]]
        ev.params.areaRngLbl = ["all"]
        ev.evaluate()
        ev.accumulate()
    return ev


def _n_gt(ground_truths: Sequence[FacadeSample]) -> int:
    return sum(int(np.sum(~g.ignore)) for g in ground_truths)


def _mean_valid(a: np.ndarray) -> float:
    v = a[a > -1]  # -1: no ground truth for that entry (pycocotools' convention)
    return float(v.mean()) if v.size else float("nan")


def coco_ap(
    predictions: Sequence[Detections],
    ground_truths: Sequence[FacadeSample],
    iou_threshold: float = 0.5,
    max_dets: int = 10_000,
) -> float:
    """pycocotools bbox AP at one IoU threshold (101-point); NaN without ground truth, 0 without detections."""
    if len(predictions) != len(ground_truths):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truths)} ground-truth samples")
    if _n_gt(ground_truths) == 0:
        return float("nan")
    ev = _cocoeval(predictions, ground_truths, np.array([float(iou_threshold)]), max_dets)
    if ev is None:
        return 0.0
    return _mean_valid(ev.eval["precision"][0, :, 0, 0, -1])  # (recall points,) at the threshold, class, area, cap


def coco_summary(
    predictions: Sequence[Detections],
    ground_truths: Sequence[FacadeSample],
    iou_threshold: float | None = None,
    max_dets: int = 10_000,
) -> dict[str, float]:
    """pycocotools bbox summary: ``ap`` (AP@[.5:.95]), ``ap50``, ``ap75`` (AP capped at
    ``max_dets`` detections per image) and ``ar100`` (AR@[.5:.95] at 100 per image, COCO's;
    ``max_dets`` when lower).
    With ``iou_threshold`` also ``ap_iou``, the AP at that threshold (:func:`coco_ap`'s number,
    from the same run). NaN without ground truth, 0 without detections."""
    keys = ["ap", "ap50", "ap75", "ar100"] + (["ap_iou"] if iou_threshold is not None else [])
    if len(predictions) != len(ground_truths):
        raise ValueError(f"{len(predictions)} prediction sets for {len(ground_truths)} ground-truth samples")
    if _n_gt(ground_truths) == 0:
        return {k: float("nan") for k in keys}
    thrs = COCO_IOUS
    if iou_threshold is not None and not np.isclose(COCO_IOUS, float(iou_threshold)).any():
        thrs = np.sort(np.append(COCO_IOUS, float(iou_threshold)))
    ev = _cocoeval(predictions, ground_truths, thrs, max_dets)
    if ev is None:
        return {k: 0.0 for k in keys}
    std = np.isclose(thrs[:, None], COCO_IOUS[None, :]).any(axis=1)  # the ten COCO thresholds
    prec = ev.eval["precision"][:, :, 0, 0, -1]  # (thresholds, recall points)
    rec = ev.eval["recall"][:, 0, 0, 1]  # (thresholds,) at 100 detections per image

    def at(t: float) -> np.ndarray:
        return prec[int(np.argmin(np.abs(thrs - t)))]

    out = {"ap": _mean_valid(prec[std]), "ap50": _mean_valid(at(0.5)), "ap75": _mean_valid(at(0.75)),
           "ar100": _mean_valid(rec[std])}
    if iou_threshold is not None:
        out["ap_iou"] = _mean_valid(at(float(iou_threshold)))
    return out
