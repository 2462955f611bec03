"""The body of ``windowcount calibrate``: the detector on a labelled validation set, the score
threshold of best F1 per source and pooled, beside AP and P / R / F1 at the current operating
threshold; ``calibration.json`` and ``calibration.md`` in the run folder.

A threshold is a model choice: only validation splits (``allowed_splits``, default ``[val]``)
and only labelled data are accepted. The Bakul flights (``iiith_bakul_uav``) carry no window
labels and are refused by name. The detector comes from ``cfg.detector`` (a factory
``path -> object with predict(image, **predict)``), so tests pass a fake one.
"""
from __future__ import annotations

import json
import logging
import math
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windowcount.datasets.base import instantiate_dataset
from windowcount.eval.detection import average_precision, match_samples
from windowcount.eval.thresholds import best_f1_from_match, prf_at_threshold
from windowcount.structures import Detections, FacadeSample

log = logging.getLogger(__name__)

OUTPUT_FILES = ("calibration.json", "calibration.md")
UNLABELLED_DATA = ("iiith_bakul_uav",)  # folders of flights without window labels: never a threshold's data


def calibration_rows(preds: Sequence[Detections], samples: Sequence[FacadeSample], iou_threshold: float = 0.5,
                     score_threshold: float = 0.4, iou_type: str = "quad") -> dict[str, dict]:
    """Per source (sorted) and pooled (``all``): AP at ``iou_threshold``, the best-F1
    threshold with its P / R / F1, and P / R / F1 at ``score_threshold``. One matching serves
    every row (detections are pooled within a row, as evaluate's tables)."""
    match = match_samples(preds, samples, (float(iou_threshold),), iou_type)
    t = match.threshold_index(float(iou_threshold))
    sources = np.asarray([str(s.source) for s in samples])
    rows: dict[str, dict] = {}
    for name in [*sorted(set(sources.tolist())), "all"]:
        idx = np.arange(len(samples)) if name == "all" else np.nonzero(sources == name)[0]
        m = match.subset(idx)
        n_gt = int(np.sum(~m.gt_ignore))
        thr, p, r, f1 = best_f1_from_match(m, float(iou_threshold))
        po, ro, fo = prf_at_threshold(m, float(score_threshold), float(iou_threshold))
        rows[name] = {"n_images": int(len(idx)), "n_gt": n_gt, "n_pred": int(len(m.det_score)),
                      "ap": average_precision(m.det_score, m.det_label[t], n_gt),
                      "best_f1_threshold": thr, "best_precision": p, "best_recall": r, "best_f1": f1,
                      "precision": po, "recall": ro, "f1": fo}
    return rows


def _fmt(x: Any, digits: int = 3) -> str:
    return "n/a" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.{digits}f}"


def calibration_markdown(rows: Mapping[str, Mapping], iou_threshold: float, score_threshold: float) -> str:
    """The rows as one Markdown table."""
    ap = "AP50" if math.isclose(iou_threshold, 0.5) else f"AP@{iou_threshold:g}"
    op = f"{score_threshold:g}"
    head = ["source", "images", "windows", ap, "best-F1 thr", "P", "R", "F1", f"P@{op}", f"R@{op}", f"F1@{op}"]
    lines = ["| " + " | ".join(head) + " |", "|---|" + "---:|" * (len(head) - 1)]
    for name, r in rows.items():
        lines.append("| " + " | ".join([name, str(r["n_images"]), str(r["n_gt"]), _fmt(r["ap"]), _fmt(r["best_f1_threshold"], 2),
                                        _fmt(r["best_precision"]), _fmt(r["best_recall"]), _fmt(r["best_f1"]),
                                        _fmt(r["precision"]), _fmt(r["recall"]), _fmt(r["f1"])]) + " |")
    return "\n".join(lines) + "\n"


def _data_roots(data: Any) -> list[str]:
    """Every ``root`` in a data config (a combined one's parts too)."""
    if isinstance(data, Mapping):
        own = [str(data["root"])] if data.get("root") is not None else []
        return own + [r for k, v in data.items() if k != "root" for r in _data_roots(v)]
    return []


def check_calibration_data(data: Mapping, allowed_splits: Sequence[str]) -> None:
    """A validation split of labelled data, or a clear error naming the key."""
    split = str(data.get("split"))
    allowed = [str(s) for s in allowed_splits]
    if split not in allowed:
        raise ValueError(f"calibrate: data.split={split}: a threshold is a model choice, chosen on a validation split "
                         f"(data.split={allowed[0] if allowed else 'val'}; allowed_splits={allowed})")
    for root in _data_roots(data):
        if any(marker in Path(root).parts for marker in UNLABELLED_DATA):
            raise ValueError(f"calibrate: data root {root} is a flight without window labels ({', '.join(UNLABELLED_DATA)}); "
                             "a threshold needs labelled windows (data=cmp|spb|rectified data.split=val)")


def calibrate_from_config(cfg: DictConfig) -> dict:
    """Run the calibration described by ``conf/calibrate.yaml``; returns the calibration.json object."""
    from windowcount.atomic_io import atomic_write_text
    from windowcount.pipelines.eval_run import json_safe, run_evaluation
    from windowcount.pipelines.evaluation import find_default_checkpoint, resolve_checkpoints
    from windowcount.pipelines.output_folder import prepare_output_folder
    from windowcount.provenance import SCHEMA_VERSION, provenance

    if cfg.get("threads") and cfg.get("backend", "torch") == "torch":  # other backends take threads themselves
        import torch

        torch.set_num_threads(int(cfg.threads))
    if cfg.get("data") is None:
        raise ValueError("calibrate: give data=NAME (a labelled config in conf/data/) and data.split=val")
    if isinstance(cfg.get("ckpt"), (list, tuple)) or OmegaConf.is_list(cfg.get("ckpt")):
        raise ValueError("calibrate: ckpt=PATH takes one model file (one threshold per model)")
    data_doc = OmegaConf.to_container(cfg.data, resolve=True)
    check_calibration_data(data_doc, list(cfg.get("allowed_splits") or ["val"]))
    default = find_default_checkpoint(cfg.get("default_ckpt"), cfg.paths.get("checkpoint_dir"), cfg.paths.get("default_model"))
    ckpts = resolve_checkpoints(cfg.get("ckpt"), None, default)
    if not ckpts:
        raise ValueError(f"calibrate: no model in {cfg.paths.get('checkpoint_dir')}; give ckpt=PATH")
    (name, path), = ckpts.items()
    out_dir = Path(str(cfg.output_dir))
    prepare_output_folder("calibrate", out_dir, OUTPUT_FILES, log=log)  # before any work

    iou, op, iou_type = float(cfg.iou_threshold), float(cfg.score_threshold), str(cfg.iou_type)
    decode_floor = cfg.predict.get("score_threshold")
    if decode_floor is not None and op < float(decode_floor):  # windows under the floor were never decoded
        raise ValueError(f"calibrate: score_threshold {op} is below predict.score_threshold {decode_floor}: "
                         "P / R there would miss the windows scoring in between; lower predict.score_threshold")
    dataset = instantiate_dataset(cfg.data, "calibrate")
    from windowcount.pipelines.detector_loading import detector_factory, predict_options

    detector = detector_factory(cfg)(path)  # with the task's backend, threads and device

    predict_kwargs = predict_options(cfg.predict)
    result = run_evaluation({name: lambda image: detector.predict(image, **predict_kwargs)}, None, dataset,
                            limit=cfg.get("limit"), progress=bool(cfg.progress))
    samples = result.samples
    if sum(int(np.sum(~s.ignore)) for s in samples) == 0:
        raise ValueError(f"calibrate: {data_doc.get('_target_')} ({len(samples)} images) has no labelled window; "
                         "a threshold needs labelled windows")
    rows = calibration_rows(result.runs[name].model, samples, iou, op, iou_type)
    table = calibration_markdown(rows, iou, op)
    doc = json_safe({
        "rows": rows,
        "recommended_threshold": rows["all"]["best_f1_threshold"],
        "operating_threshold": op,
        "seconds_per_image": result.runs[name].seconds / max(len(samples), 1),
        "config": {"checkpoint": {name: path}, "data": data_doc, "predict": OmegaConf.to_container(cfg.predict, resolve=True), "iou_threshold": iou,
                   "score_threshold": op, "iou_type": iou_type, "limit": cfg.get("limit"), "n_images": len(samples)},
        "schema_version": SCHEMA_VERSION,
        "provenance": provenance(config=cfg, models={name: path}),
    })
    atomic_write_text(out_dir / "calibration.md", table)
    atomic_write_text(out_dir / "calibration.json", json.dumps(doc, indent=2) + "\n")  # last: the run's record
    print(table)
    print(f"written to {out_dir}")
    return doc
