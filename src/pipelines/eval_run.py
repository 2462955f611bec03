"""Running detectors (and post-processing) over a dataset and turning the result into metrics.

Pure functions over plain callables, so tests can pass a fake predictor:

- ``run_evaluation(predictors, postproc_fn, dataset)`` decodes each image once, runs every
  predictor (``image -> Detections``) and the post-processor (``(image, Detections) ->
  Detections``) on it, and keeps the annotations (image dropped) and the detections. The next
  images are decoded in a background thread and each image is post-processed in another while
  the detectors run on the next one (bounded: a few images in flight); the order of the calls,
  and so every number, is that of a plain loop.
- ``compute_metrics(result)`` gives the content of ``metrics.json``.

Which detections feed which number (per checkpoint):

- Table I (``ap``, ``precision``, ``recall``, ``ap50_coco``) and the COCO summary (``coco``:
  AP@[.5:.95], AP50, AP75, AR100 from pycocotools): the model's own detections, as ``predict``
  returns them (after its decoding threshold).
- Table II: ``accuracy_model`` = fraction of windows found by those detections (any score);
  ``accuracy_postproc`` = the same for the post-processed detections (model + template
  windows), the pipeline ``count.py`` runs. NaN (``null`` in JSON) without a post-processor.
"""
from __future__ import annotations

import logging
import math
import sys
import time
import warnings
from dataclasses import dataclass, field
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from windowcount.eval.coco_metrics import coco_summary
from windowcount.eval.detection import match_samples, summarize, summarize_groups
from windowcount.eval.matching import MatchResult
from windowcount.prefetch import prefetched
from windowcount.structures import Detections, FacadeSample

log = logging.getLogger(__name__)

PredictFn = Callable[[np.ndarray], Detections]
PostprocFn = Callable[[np.ndarray, Detections], Detections]
GROUP_KEYS = ("facade_id", "source", "path", "none", "auto")
METRIC_KEYS = ("ap", "ap50_coco", "precision", "recall", "accuracy_model", "accuracy_postproc")


@dataclass
class CheckpointRun:
    """Detections of one checkpoint on every image (``postproc`` is None without post-processing)."""

    name: str
    model: list[Detections] = field(default_factory=list)
    postproc: list[Detections] | None = None
    seconds: float = 0.0  # total predict (+ post-processing) time


@dataclass
class EvalResult:
    samples: list[FacadeSample]  # annotations only: images are dropped after use
    runs: dict[str, CheckpointRun]
    image_shapes: list[tuple[int, int]]


def _strip_image(s: FacadeSample) -> FacadeSample:
    return FacadeSample(np.zeros((0, 0, 3), np.uint8), s.quads, s.path, s.source, s.facade_id, s.ignore, s.complete_labels)


def _check_detections(d, what: str) -> Detections:
    if not isinstance(d, Detections):
        raise TypeError(f"{what} returned {type(d).__name__}, expected windowcount.structures.Detections")
    return d


def _timed(fn: Callable, *args) -> tuple[Any, float]:
    t0 = time.perf_counter()
    out = fn(*args)
    return out, time.perf_counter() - t0


def run_evaluation(
    predictors: Mapping[str, PredictFn],
    postproc_fn: PostprocFn | None,
    dataset,
    limit: int | None = None,
    progress: bool = True,
    prefetch: int = 2,
    overlap_postproc: bool = True,
) -> EvalResult:
    """Run every predictor (and the post-processor) on every image of ``dataset``.

    ``dataset``: anything with ``__len__`` and ``__getitem__(i) -> FacadeSample``. ``limit``:
    only the first N images (quick checks). ``prefetch``: images decoded ahead in a background
    thread (0: none). ``overlap_postproc``: post-process image i in a worker thread while the
    detectors run on image i + 1 (at most one image waits); the detectors are always called from
    this thread, in order, and the post-processor one image at a time, so results do not change.
    """
    n = len(dataset) if limit is None else min(int(limit), len(dataset))
    if not predictors:
        raise ValueError("run_evaluation: no predictor given")
    runs = {name: CheckpointRun(name, postproc=[] if postproc_fn is not None else None) for name in predictors}
    samples, shapes = [], []
    t_start, last_print = time.perf_counter(), 0.0
    skipped = []
    post_pool = None
    if postproc_fn is not None and overlap_postproc:
        from concurrent.futures import ThreadPoolExecutor

        post_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="evaluate-postproc")
    waiting: list[tuple[str, str, Any]] = []  # (checkpoint, image path, future) of the previous image

    def collect() -> None:
        for name, path, fut in waiting:
            d, dt = fut.result()
            runs[name].postproc.append(_check_detections(d, f"post-processing on {path}"))
            runs[name].seconds += dt
        waiting.clear()

    try:
        for i, s in enumerate(prefetched(dataset.__getitem__, range(n), int(prefetch), "evaluate-decode")):
            if not isinstance(s, FacadeSample):
                raise TypeError(f"dataset item {i} is {type(s).__name__}, expected FacadeSample")
            # loaders replace an unreadable image by the next readable one during training; here that
            # would score one image twice: skip it (and say so) instead
            expected = dataset.annotations(i).path if hasattr(dataset, "annotations") else s.path
            if s.path != expected:
                skipped.append(expected)
                continue
            current = []
            for name, fn in predictors.items():
                d, dt = _timed(fn, s.image)
                d = _check_detections(d, f"predictor {name!r} on {s.path}")
                runs[name].model.append(d)
                runs[name].seconds += dt
                if postproc_fn is None:
                    continue
                if post_pool is None:
                    p, dt = _timed(postproc_fn, s.image, d)
                    runs[name].postproc.append(_check_detections(p, f"post-processing on {s.path}"))
                    runs[name].seconds += dt
                else:
                    current.append((name, s.path, post_pool.submit(_timed, postproc_fn, s.image, d)))
            collect()  # the previous image's post-processing (done meanwhile): keeps the order, bounds memory
            waiting.extend(current)
            samples.append(_strip_image(s))
            shapes.append(tuple(s.image.shape[:2]))
            now = time.perf_counter()
            if progress and (now - last_print > 2.0 or i == n - 1):
                last_print = now
                print(f"\revaluate: {i + 1}/{n} images ({now - t_start:.0f} s)", end="\n" if i == n - 1 else "",
                      file=sys.stderr, flush=True)
        collect()
    finally:
        if post_pool is not None:
            post_pool.shutdown(wait=True, cancel_futures=True)
    if skipped:
        warnings.warn(f"evaluate: {len(skipped)} unreadable images skipped: {skipped[:5]}", stacklevel=2)
    return EvalResult(samples, runs, shapes)


def group_ids(samples: Sequence[FacadeSample], group_by: str = "facade_id") -> list[str]:
    """Group name per sample: its ``facade_id`` (default), ``source``, ``path`` or one group ``all``.

    ``auto``: by facade when some facade has several images (buildings, flights), else by
    source (datasets such as cmp/spb where every image is its own facade would give one row
    per image)."""
    if group_by not in GROUP_KEYS:
        raise ValueError(f"group_by must be one of {GROUP_KEYS}, got {group_by!r}")
    if group_by == "auto":
        ids = [str(s.facade_id) for s in samples]
        return ids if len(set(ids)) < len(ids) else [str(s.source) for s in samples]
    if group_by == "none":
        return ["all"] * len(samples)
    return [str(getattr(s, group_by)) for s in samples]


@dataclass
class RunMetrics:
    """Everything computed for one checkpoint (matching kept for plots and worst images)."""

    all: dict
    per_building: dict[str, dict]
    detail: dict
    match_model: MatchResult
    match_postproc: MatchResult | None
    coco: dict = field(default_factory=dict)  # pycocotools summary of All: ap, ap50, ap75, ar100


def _metric_row(model_sum: dict, post_sum: dict | None, ap_coco: float) -> dict:
    return {
        "ap": model_sum["ap"],
        "ap50_coco": ap_coco,
        "precision": model_sum["precision"],
        "recall": model_sum["recall"],
        # Table II: share of ground-truth windows the system finds at its operating point
        # (recall at score_threshold), from the model alone and after post-processing
        "accuracy_model": model_sum["recall"],
        "accuracy_postproc": post_sum["recall"] if post_sum is not None else float("nan"),
    }


def _source_counts(match: MatchResult, t: int, score_threshold: float) -> dict:
    out = {}
    for src in sorted(set(match.det_source.tolist())):
        sel = match.det_source == src
        lab = match.det_label[t, sel]
        above = match.det_score[sel] >= score_threshold
        out[src] = {"n": int(sel.sum()), "tp_any_score": int(np.sum(lab == 1)), "fp_any_score": int(np.sum(lab == 0)),
                    "tp": int(np.sum((lab == 1) & above)), "fp": int(np.sum((lab == 0) & above))}
    return out


def compute_run_metrics(
    samples: Sequence[FacadeSample],
    run: CheckpointRun,
    iou_threshold: float = 0.5,
    score_threshold: float = 0.5,
    iou_type: str = "quad",
    group_by: str = "facade_id",
    coco_per_building: bool = True,
) -> RunMetrics:
    groups = group_ids(samples, group_by)
    garr = np.asarray(groups)
    mm = match_samples(run.model, samples, (iou_threshold,), iou_type)
    mp = match_samples(run.postproc, samples, (iou_threshold,), iou_type) if run.postproc is not None else None
    s_model = summarize(mm, iou_threshold, score_threshold)
    s_post = summarize(mp, iou_threshold, score_threshold) if mp is not None else None
    g_model = summarize_groups(mm, groups, iou_threshold, score_threshold)
    g_post = summarize_groups(mp, groups, iou_threshold, score_threshold) if mp is not None else None
    # one pycocotools run gives the summary and AP at iou_threshold (ap50_coco, as before)
    coco_all = coco_summary(run.model, samples, iou_threshold)
    coco_whole = dict(coco_all)  # before ap_iou leaves it: a group of every image reuses it
    all_row = _metric_row(s_model, s_post, coco_all.pop("ap_iou"))
    per, coco_per = {}, {}
    for g in g_model:
        idx = np.nonzero(garr == g)[0]
        if coco_per_building and len(idx) == len(samples):
            # one group holding every image, in order (cmp, spb by source): the same pycocotools run
            coco_per[g] = dict(coco_whole)
        elif coco_per_building:
            coco_per[g] = coco_summary([run.model[i] for i in idx], [samples[i] for i in idx], iou_threshold)
        else:
            coco_per[g] = {k: float("nan") for k in ("ap", "ap50", "ap75", "ar100", "ap_iou")}
        per[g] = _metric_row(g_model[g], g_post[g] if g_post is not None else None, coco_per[g].pop("ap_iou"))
    detail = {
        "model": s_model,
        "postproc": s_post,
        "per_building_model": g_model,
        "per_building_postproc": g_post,
        "sources_model": _source_counts(mm, 0, score_threshold),
        "sources_postproc": _source_counts(mp, 0, score_threshold) if mp is not None else None,
        "seconds_per_image": run.seconds / max(len(samples), 1),
        "coco_per_building": coco_per,
    }
    return RunMetrics(all_row, per, detail, mm, mp, coco_all)


def compute_metrics(result: EvalResult, **options: Any) -> dict[str, RunMetrics]:
    """:func:`compute_run_metrics` for every checkpoint of ``result``, in order (``options``: its
    keyword arguments, ``iou_threshold`` ... ``coco_per_building``)."""
    return {name: compute_run_metrics(result.samples, run, **options) for name, run in result.runs.items()}


def metrics_document(metrics: Mapping[str, RunMetrics], config: Mapping, provenance: Mapping | None = None) -> dict:
    """The ``metrics.json`` object.

    One checkpoint: ``{"all": {...}, "per_building": {...}, "coco": {...}, "config": {...}}``
    (the issue's form, plus the pycocotools summary ``coco``: ap, ap50, ap75, ar100).
    Several: the same top-level ``all``/``per_building``/``coco`` for the last checkpoint
    (``trained``), plus ``{"checkpoints": {name: {"all": ..., "per_building": ..., "coco": ...}}}``,
    names in the order given (``pretrained``, ``trained`` for ``ckpts.*``). Always
    ``schema_version`` and ``provenance`` (default: the package and ``config``, no model).
    NaN values are written as ``null``.
    """
    from windowcount.provenance import SCHEMA_VERSION, provenance as make_provenance

    if len(metrics) == 1:
        (m,) = metrics.values()
        doc = {"all": m.all, "per_building": m.per_building, "coco": m.coco, "config": dict(config)}
    else:
        last = list(metrics.values())[-1]  # top-level keys keep the form: the last ("trained") one
        doc = {"all": last.all, "per_building": last.per_building, "coco": last.coco,
               "checkpoints": {k: {"all": m.all, "per_building": m.per_building, "coco": m.coco} for k, m in metrics.items()},
               "config": dict(config)}
    doc["schema_version"] = SCHEMA_VERSION
    doc["provenance"] = dict(provenance) if provenance is not None else make_provenance(config=dict(config))
    return json_safe(doc)


def json_safe(x: Any) -> Any:
    """Replace NaN/inf by None and numpy scalars by Python numbers, recursively."""
    if isinstance(x, Mapping):
        return {str(k): json_safe(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [json_safe(v) for v in x]
    if isinstance(x, np.ndarray):
        return [json_safe(v) for v in x.tolist()]
    if isinstance(x, (bool, np.bool_)):
        return bool(x)
    if isinstance(x, (int, np.integer)):
        return int(x)
    if isinstance(x, (float, np.floating)):
        return None if not math.isfinite(float(x)) else float(x)
    return x


def per_image_errors(match: MatchResult, score_threshold: float) -> np.ndarray:
    """Misses + false positives per image at the operating score (for picking the worst images)."""
    t = 0
    above = match.det_score >= score_threshold
    fp = np.bincount(match.det_image[(match.det_label[t] == 0) & above], minlength=match.n_images)
    tp = np.bincount(match.det_image[(match.det_label[t] == 1) & above], minlength=match.n_images)
    n_gt = np.bincount(match.gt_image[~match.gt_ignore], minlength=match.n_images)
    return (n_gt - tp) + fp


def worst_images(match: MatchResult, score_threshold: float, n: int) -> list[int]:
    """Indices of the ``n`` images with the most errors (ties: lower index first); error-free ones excluded."""
    err = per_image_errors(match, score_threshold)
    order = np.argsort(-err, kind="stable")
    return [int(i) for i in order[:n] if err[i] > 0]
