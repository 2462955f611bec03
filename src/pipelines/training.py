"""The body of ``train.py``: build datamodule, model, callbacks, loggers, trainer from a config and fit."""
from __future__ import annotations

import logging
from typing import Any

import hydra
import lightning as L
from lightning.pytorch.callbacks import ModelCheckpoint
from lightning.pytorch.utilities.exceptions import SIGTERMException
from omegaconf import DictConfig, OmegaConf

from windowcount.config import register_resolvers
from windowcount.datasets.datamodule import FacadeDataModule
from windowcount.hardware import resolve_precision
from windowcount.pipelines.checkpointing import (
    LIGHTNING_CKPT_KEYWORDS,
    AtomicCheckpointIO,
    LastCheckpoint,
    check_resume_checkpoint,
    find_callback,
)

log = logging.getLogger(__name__)


def _instantiate_group(node: DictConfig | None) -> list[Any]:
    if not node:
        return []
    return [hydra.utils.instantiate(c) for c in node.values() if isinstance(c, DictConfig) and "_target_" in c]


def _network_name(config: dict) -> str:
    """``lite0_fpn (efficientnet_lite0 backbone)``: a model config's name and backbone, as said in errors."""
    backbone = (config.get("backbone") or {}).get("name") if isinstance(config.get("backbone"), dict) else None
    return f"{config.get('name') or 'unnamed'}" + (f" ({backbone} backbone)" if backbone else "")


def load_network_weights(model: L.LightningModule, path: str, strict: bool = True, into: str = "") -> None:
    """Initialise ``model.net`` from a checkpoint (.ckpt or .safetensors): fine-tuning from a
    pre-trained model, as the paper trains on zju first and then on zju + UAV images. Unlike
    ``ckpt_path`` (exact resume) the optimizer, schedule and counters start afresh.

    ``strict=False`` (``init_strict=false``) loads every tensor whose name and shape match and
    leaves the rest as built, e.g. a trained backbone under a new neck; the backbone must load
    completely, or it is an error."""
    from pathlib import Path

    from windowcount.models.checkpoint import read_model_file

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(f"init_from: {p} does not exist")
    source, state = read_model_file(p)
    both = f"its network is {_network_name(source)}, this run's {into or 'model'}"  # named both ways in every mismatch
    if not strict:
        own = model.net.state_dict()
        matching = {k: v for k, v in state.items() if k in own and own[k].shape == v.shape}
        left = sorted(k for k in own if k not in matching and k.startswith("backbone."))
        if left:
            raise ValueError(f"init_from {p}: the backbone does not match ({both}; e.g. {left[:5]}); init_strict=false "
                             "only skips non-backbone layers")
        model.net.load_state_dict(matching, strict=False)
        log.info("initialised %d of %d network tensors from %s (%d skipped there, %d new here)",
                 len(matching), len(own), p, len(state) - len(matching), len(own) - len(matching))
        return
    own = model.net.state_dict()
    missing = [k for k in own if k not in state]
    unexpected = [k for k in state if k not in own]
    shapes = [f"{k} {tuple(state[k].shape)} vs {tuple(own[k].shape)}" for k in state if k in own and state[k].shape != own[k].shape]
    if missing or unexpected or shapes:
        raise ValueError(f"init_from {p}: network mismatch ({both}; {len(shapes)} tensors of another shape, e.g. "
                         f"{shapes[:2]}; missing {missing[:5]}, unexpected {unexpected[:5]}); init_strict=false loads "
                         "what matches")
    model.net.load_state_dict(state, strict=True)
    log.info("initialised the network from %s", p)


def build(cfg: DictConfig) -> tuple[FacadeDataModule, L.LightningModule, L.Trainer]:
    register_resolvers()
    if cfg.get("seed") is not None:
        L.seed_everything(int(cfg.seed), workers=True)
    codec = OmegaConf.to_container(cfg.model.codec, resolve=True)
    dm_kwargs = OmegaConf.to_container(cfg.datamodule, resolve=True)
    datamodule = FacadeDataModule(data=cfg.data, codec=codec, **dm_kwargs)
    model = hydra.utils.instantiate(cfg.model)
    if cfg.get("require_init_from") and not cfg.get("init_from"):
        raise ValueError("this experiment fine-tunes a trained model: give init_from=PATH (.ckpt or .safetensors)")
    if cfg.get("init_from"):
        into = _network_name(OmegaConf.to_container(cfg.model, resolve=True)) if cfg.get("model") is not None else ""
        load_network_weights(model, cfg.init_from, bool(cfg.get("init_strict", True)), into=into)
    callbacks = _instantiate_group(cfg.get("callbacks"))
    loggers = _instantiate_group(cfg.get("logger"))
    extra: dict[str, Any] = {}
    if not cfg.trainer.get("plugins"):  # checkpoints written atomically beside their final name
        extra["plugins"] = [AtomicCheckpointIO()]
    # trainer.precision=auto: bf16 autocast only where the hardware has it (see windowcount.hardware)
    extra["precision"] = resolve_precision(cfg.trainer.get("precision", "32-true"), cfg.trainer.get("accelerator", "auto"))
    trainer = hydra.utils.instantiate(cfg.trainer, callbacks=callbacks, logger=loggers or False, **extra)
    return datamodule, model, trainer


def train(cfg: DictConfig) -> dict[str, float]:
    """Fit (resuming from ``cfg.ckpt_path`` when set); returns the final callback metrics.

    A bad ``ckpt_path`` and a run stopped by SIGTERM / Ctrl+C end with ``SystemExit("train: ...")``
    (a message naming the file, a non-zero exit status), not a traceback."""
    ckpt_path = cfg.get("ckpt_path")
    if ckpt_path and str(ckpt_path) not in LIGHTNING_CKPT_KEYWORDS:
        try:  # before building anything: a 0-byte or truncated file would fail deep in Lightning
            ckpt_path = str(check_resume_checkpoint(ckpt_path))
        except (FileNotFoundError, ValueError) as e:
            raise SystemExit(f"train: {e}") from None
    datamodule, model, trainer = build(cfg)
    log.info("model %s: %.2f M parameters", cfg.model.get("name"), sum(p.numel() for p in model.parameters()) / 1e6)
    try:
        trainer.fit(model, datamodule=datamodule, ckpt_path=ckpt_path)
    except SIGTERMException:  # Lightning's exit code would be 0, as if the run had finished
        raise SystemExit(f"train: {_stopped_message(trainer)}") from None
    except FloatingPointError as e:  # the loss went to NaN / inf (LitWindowModule.training_step): not exit 0
        raise SystemExit(f"train: {e}") from None
    metrics = {k: float(v) for k, v in trainer.callback_metrics.items()}
    ckpt = find_callback(trainer, ModelCheckpoint)
    if ckpt is not None and ckpt.best_model_path:
        log.info("best checkpoint: %s (%s=%s)", ckpt.best_model_path, ckpt.monitor, ckpt.best_model_score)
    return metrics


def _stopped_message(trainer: L.Trainer) -> str:
    where = f"stopped by a signal at epoch {trainer.current_epoch}, global step {trainer.global_step}"
    last = find_callback(trainer, LastCheckpoint)
    if last is None or last.saved_step is None:
        return f"{where}; no last.ckpt was written (callbacks.last_checkpoint is off or no step was done)"
    return f"{where}; {last.path} holds global step {last.saved_step}: resume with ckpt_path={last.path}"
