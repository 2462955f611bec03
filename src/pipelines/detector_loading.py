"""The application layer's one way to the detector of a task: the model file (``ckpt=PATH``, else
the shipped model in ``paths.checkpoint_dir``) and the ``detector:`` factory applied to it."""
from __future__ import annotations

import functools
import inspect
from pathlib import Path
from typing import Any, Callable

import hydra
from omegaconf import DictConfig, OmegaConf

from windowcount.models.checkpoint import DEFAULT_MODEL_NAME, resolve_checkpoint
from windowcount.structures import Detector

TASK_KEYS = ("backend", "threads", "device")  # top-level task keys handed to a detector factory that takes them


def takes_keyword(fn: Callable[..., Any], name: str) -> bool:
    """Whether ``fn`` accepts keyword ``name`` (a detector or factory need not take every key)."""
    try:
        params = inspect.signature(fn).parameters
    except (TypeError, ValueError):  # a builtin without a signature
        return False
    return name in params or any(p.kind is inspect.Parameter.VAR_KEYWORD for p in params.values())


def predict_options(predict: Any) -> dict[str, Any]:
    """A task's ``predict:`` node as the detector's keyword arguments. Keys left null are left out:
    null means the detector's own default, so a detector need not take every key (a fake, or one
    written before a key such as ``tta_scales`` existed)."""
    node = OmegaConf.to_container(predict, resolve=True) if isinstance(predict, DictConfig) else predict
    return {k: v for k, v in dict(node or {}).items() if v is not None}


def detector_factory(cfg: DictConfig) -> Callable[[str], Detector]:
    """``cfg.detector`` (a ``_partial_`` factory PATH -> detector), with the task's top-level
    ``backend`` (torch | onnxruntime | openvino), ``threads`` and ``device`` bound when the factory takes them
    and the ``detector:`` node does not set them itself (another factory, e.g. a test's, is left
    as it is)."""
    factory = hydra.utils.instantiate(cfg.detector)
    node = cfg.detector or {}
    extra = {k: cfg.get(k) for k in TASK_KEYS if cfg.get(k) is not None and k not in node and takes_keyword(factory, k)}
    return functools.partial(factory, **extra) if extra else factory


def load_detector(cfg: DictConfig, task: str, *, alternative: str | None = None) -> tuple[Detector, Path]:
    """``cfg.detector`` (:func:`detector_factory`) on ``cfg.ckpt`` or the shipped model, and the
    model file. Stops with ``SystemExit("TASK: ...")`` naming the file or folder;
    ``alternative`` (e.g. count's ``detections=FILE``) is offered instead of a model."""
    instead = f" or {alternative}" if alternative else ""
    try:
        ckpt = resolve_checkpoint(cfg.get("ckpt"), cfg.paths.checkpoint_dir, hint=f"pass ckpt=PATH{instead}",
                                  default_model=cfg.paths.get("default_model", DEFAULT_MODEL_NAME))
    except FileNotFoundError as e:
        raise SystemExit(f"{task}: {e}") from None
    try:
        detector = detector_factory(cfg)(str(ckpt))
    except Exception as e:  # the detector module or the model file is not usable
        tail = f"; pass {alternative}" if alternative else ""
        raise SystemExit(f"{task}: the detector could not be loaded from {ckpt} ({type(e).__name__}: {e}){tail}") from e
    return detector, ckpt
