"""The body of ``evaluate.py``: from a composed config to the written report.

Kept out of the entry point so it can be driven from tests (with a fake detector factory in
``cfg.detector``) and from other scripts.
"""
from __future__ import annotations

import json
import logging
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np
from omegaconf import DictConfig, ListConfig, OmegaConf

from windowcount.datasets.base import instantiate_dataset
from windowcount.structures import Detections, Detector

log = logging.getLogger(__name__)


def count_for_metrics(sequence: str | Path, output_root: str | Path | None = None, ckpt: str | None = None,
                      detections: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """``counting.count_fn`` (and the demo's count): one flight counted by count's pipeline
    (``windowcount.pipelines.counting_pipeline.count_flight_folder``), written to
    ``output_root/<name>`` (default ``DIR/count_eval``) and its line printed; its count.json document.

    ``detections``: None runs the detector (``ckpt``, default the shipped model);
    ``"ground_truth"`` uses the flight's annotated boxes (synthetic flights), which measures the
    mapping and counting stage alone; any other string is a file name inside the folder."""
    from windowcount.pipelines.counting_pipeline import count_flight_folder, count_line
    from windowcount.pipelines.ground_truth_boxes import gt_detections_csv

    seq = Path(sequence)
    out = Path(output_root) / seq.name if output_root else seq / "count_eval"
    boxes = None
    if detections == "ground_truth":
        boxes = gt_detections_csv(seq, out / "ground_truth_boxes.csv")
    elif detections:
        boxes = seq / detections
    report = count_flight_folder(seq, detections=boxes, ckpt=ckpt or None, output_dir=out, overrides=overrides)
    print(count_line(report, out))
    return report.to_json()


def resolve_checkpoints(ckpt: str | Path | Sequence[str | Path] | None, ckpts: Mapping[str, str | Path | None] | None,
                        default_ckpt: str | Path | None = None) -> dict[str, str]:
    """Name -> path of the checkpoints to evaluate, in order.

    ``ckpts`` (a mapping, e.g. ``{pretrained: A, trained: B}``) keeps its names; ``ckpt`` (a path
    or a list of paths) is named by file stem (``_2``, ``_3`` appended to repeats). Without
    either, ``default_ckpt`` when given. Missing files are an error naming them.
    """
    if isinstance(ckpts, (DictConfig, Mapping)):
        named = {str(k): str(v) for k, v in ckpts.items() if v is not None}
    elif ckpts is None:
        named = {}
    else:
        raise ValueError(f"ckpts must be a mapping name: path (ckpts.pretrained=A ckpts.trained=B), got {ckpts!r}")
    if ckpt is not None and named:
        raise ValueError("give either ckpt=PATH / ckpt=[A,B] or ckpts.NAME=PATH, not both")
    if not named:
        if ckpt is None:
            paths = [] if default_ckpt is None else [str(default_ckpt)]
        elif isinstance(ckpt, (list, tuple, ListConfig)):
            paths = [str(p) for p in ckpt]
        else:
            paths = [str(ckpt)]
        for p in paths:
            stem, name, k = Path(p).stem, Path(p).stem, 2
            while name in named:
                name, k = f"{stem}_{k}", k + 1
            named[name] = p
    missing = [f"{k}={v}" for k, v in named.items() if not Path(v).exists()]
    if missing:
        raise FileNotFoundError(f"checkpoint not found: {', '.join(missing)}")
    return named


def find_default_checkpoint(default_ckpt: str | Path | None, checkpoint_dir: str | Path | None,
                            default_model: str | None = None) -> str | None:
    """``default_ckpt`` (``default_ckpt: auto|PATH|null``) when neither ckpt nor ckpts is given:
    a path as it is (resolve_checkpoints checks it), ``auto`` the shipped model of
    ``checkpoint_dir`` that count and predict use too (``default_model``: ``paths.default_model``,
    None: the shipped name; None when the folder holds no model), null None."""
    if default_ckpt is None or str(default_ckpt) != "auto":
        return None if default_ckpt is None else str(default_ckpt)
    from windowcount.models.checkpoint import DEFAULT_MODEL_NAME, find_shipped_checkpoint

    found = find_shipped_checkpoint(checkpoint_dir, default_model or DEFAULT_MODEL_NAME)
    return None if found is None else str(found)


def _predictor(detector: Detector, predict_kwargs: Mapping[str, Any]) -> Callable[[np.ndarray], Detections]:
    return lambda image: detector.predict(image, **predict_kwargs)


def evaluate_from_config(cfg: DictConfig) -> dict:
    """Run the evaluation described by ``conf/evaluate.yaml``; returns the metrics.json object."""
    from hydra.utils import instantiate

    from windowcount.atomic_io import atomic_write_text
    from windowcount.eval.counting_metrics import evaluate_sequences
    from windowcount.pipelines.eval_report import OUTPUT_FILES, OUTPUT_PATTERNS, write_counting_tables, write_report
    from windowcount.pipelines.detector_loading import detector_factory, predict_options
    from windowcount.pipelines.eval_run import compute_metrics, json_safe, metrics_document, run_evaluation
    from windowcount.pipelines.output_folder import prepare_output_folder
    from windowcount.provenance import SCHEMA_VERSION, provenance

    if cfg.get("threads") and cfg.get("backend", "torch") == "torch":  # other backends take threads themselves
        import torch

        torch.set_num_threads(int(cfg.threads))
    out_dir = Path(str(cfg.output_dir))
    sequences = list(cfg.get("sequences") or [])
    # With sequences=[...] and no checkpoint named, only the counting is evaluated.
    default = None if sequences else find_default_checkpoint(cfg.get("default_ckpt"), cfg.paths.get("checkpoint_dir"),
                                                                  cfg.paths.get("default_model"))
    ckpts = resolve_checkpoints(cfg.get("ckpt"), cfg.get("ckpts"), default)
    if not ckpts and not sequences:
        raise ValueError(f"nothing to evaluate: no model in {cfg.paths.get('checkpoint_dir')}; give ckpt=PATH "
                         "(or ckpts.NAME=PATH), or sequences=[DIR,...]")
    if ckpts and cfg.get("data") is None:
        raise ValueError("give data=NAME (a config in conf/data/)")
    # before any work (flights counted, models loaded): a folder in the way is found now, and no
    # earlier run's tables, predictions or overlays pass for this run's
    prepare_output_folder("evaluate", out_dir, OUTPUT_FILES, OUTPUT_PATTERNS,
                          folders=["worst"] if ckpts and int(cfg.n_worst) > 0 else [], log=log)

    counting = None
    if sequences:
        if cfg.counting.get("count_fn") is None:
            raise ValueError("sequences=[...] needs counting.count_fn (a _partial_ callable DIR -> count dict)")
        count_fn = instantiate(cfg.counting.count_fn)
        counting = evaluate_sequences(sequences, count_fn, truth_name=str(cfg.counting.truth_name))

    config_doc = {
        "checkpoints": ckpts,
        "data": OmegaConf.to_container(cfg.data, resolve=True) if cfg.get("data") is not None else None,
        "postproc": OmegaConf.to_container(cfg.postproc, resolve=True) if cfg.get("postproc") is not None else None,
        "predict": OmegaConf.to_container(cfg.predict, resolve=True),
        "iou_threshold": float(cfg.iou_threshold),
        "score_threshold": float(cfg.score_threshold),
        "iou_type": str(cfg.iou_type),
        "group_by": str(cfg.group_by),
        "limit": cfg.get("limit"),
        "sequences": sequences,
    }
    # the full config and every evaluated model file (name, sha256) behind the numbers
    prov = provenance(config=cfg, models=dict(ckpts) or None)
    if not ckpts:
        doc = json_safe({"counting": counting, "config": config_doc, "schema_version": SCHEMA_VERSION, "provenance": prov})
        atomic_write_text(out_dir / "metrics.json", json.dumps(doc, indent=2) + "\n")
        write_counting_tables(out_dir, json_safe(counting))
        print(json.dumps(counting["all"], indent=2))
        return doc

    dataset = instantiate_dataset(cfg.data, "evaluate")
    factory = detector_factory(cfg)  # with the task's backend / threads
    predict_kwargs = predict_options(cfg.predict)
    predictors = {}
    for name, path in ckpts.items():
        predictors[name] = _predictor(factory(path), predict_kwargs)
    postproc_fn = instantiate(cfg.postproc) if cfg.get("postproc") is not None else None
    if postproc_fn is not None:
        # the post-processor works on the system's output at its operating point (as count.py
        # runs it); the low-score tail below it only feeds the AP of the model alone
        post, thr = postproc_fn, float(cfg.score_threshold)
        postproc_fn = lambda image, d: post(image, d.select(d.scores >= thr))  # noqa: E731
    result = run_evaluation(predictors, postproc_fn, dataset, limit=cfg.get("limit"), progress=bool(cfg.progress))
    config_doc["n_images"] = len(result.samples)
    metrics = compute_metrics(result, iou_threshold=float(cfg.iou_threshold), score_threshold=float(cfg.score_threshold),
                              iou_type=str(cfg.iou_type), group_by=str(cfg.group_by),
                              coco_per_building=bool(cfg.coco_per_building))
    tables = write_report(out_dir, result, metrics, config_doc, load_image=lambda i: dataset[i].image,
                          iou_threshold=float(cfg.iou_threshold), score_threshold=float(cfg.score_threshold),
                          iou_type=str(cfg.iou_type), n_worst=int(cfg.n_worst), counting=counting, provenance=prov)
    print(tables["table1.md"])
    print(tables["table2.md"])
    print(f"written to {out_dir}")
    doc = metrics_document(metrics, config_doc, prov)
    if counting is not None:
        doc["counting"] = json_safe(counting)
    return doc
