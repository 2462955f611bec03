"""The application layer's one way to the detector of a task: the model file (``ckpt=PATH``, else
the shipped model in ``paths.checkpoint_dir``) and the ``detector:`` factory applied to it."""
from __future__ import annotations

from pathlib import Path

import hydra
from omegaconf import DictConfig

from windowcount.models.checkpoint import resolve_checkpoint
from windowcount.structures import Detector


def load_detector(cfg: DictConfig, task: str, *, alternative: str | None = None) -> tuple[Detector, Path]:
    """``cfg.detector`` (a ``_partial_`` factory PATH -> detector) on ``cfg.ckpt`` or the shipped
    model, and the model file. Stops with ``SystemExit("TASK: ...")`` naming the file or folder;
    ``alternative`` (e.g. count's ``detections=FILE``) is offered instead of a model."""
    instead = f" or {alternative}" if alternative else ""
    try:
        ckpt = resolve_checkpoint(cfg.get("ckpt"), cfg.paths.checkpoint_dir, hint=f"pass ckpt=PATH{instead}")
    except FileNotFoundError as e:
        raise SystemExit(f"{task}: {e}") from None
    try:
        detector = hydra.utils.instantiate(cfg.detector)(str(ckpt))
    except Exception as e:  # the detector module or the model file is not usable
        tail = f"; pass {alternative}" if alternative else ""
        raise SystemExit(f"{task}: the detector could not be loaded from {ckpt} ({type(e).__name__}: {e}){tail}") from e
    return detector, ckpt
