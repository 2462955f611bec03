"""Checkpoints for exact resume: ``last.ckpt`` after every training epoch and when the run is
stopped (SIGTERM, or a first Ctrl+C handled the same way), every file written atomically in its
own folder, and a clear error for a ``ckpt_path`` that cannot be resumed from.

Lightning's ``ModelCheckpoint(save_last=True)`` only rewrites ``last.ckpt`` when it also saves a
top-k checkpoint (with ``save_top_k: 1``: when the monitored metric improves), and its writer
moves a temporary file from the system temp folder, which is a copy, not an atomic rename, when
that folder sits on another filesystem. Hence ``LastCheckpoint`` and ``AtomicCheckpointIO``.
"""
from __future__ import annotations

import os
import signal
import threading
from pathlib import Path
from types import FrameType
from typing import Any

import lightning as L
import torch
from fsspec.implementations.local import LocalFileSystem
from lightning.fabric.utilities.cloud_io import get_filesystem
from lightning.pytorch.callbacks import Checkpoint
from lightning.pytorch.plugins.io import TorchCheckpointIO
from lightning.pytorch.trainer.states import TrainerFn
from lightning.pytorch.utilities.exceptions import SIGTERMException
from lightning.pytorch.utilities.rank_zero import rank_zero_info, rank_zero_warn

from windowcount.atomic_io import atomic_write_with


# ckpt_path values that Lightning resolves itself (no file to check)
LIGHTNING_CKPT_KEYWORDS = ("last", "best", "hpc", "registry")
# what a training checkpoint of trainer.save_checkpoint holds beyond the weights
_TRAINING_STATE_KEYS = ("state_dict", "loops", "optimizer_states", "global_step")


def _is_local(path: str | Path) -> bool:
    return isinstance(get_filesystem(str(path)), LocalFileSystem)


class AtomicCheckpointIO(TorchCheckpointIO):
    """Lightning's torch checkpoint I/O, but a local checkpoint is written to a temporary file
    beside it, synced, then renamed over it: the final name only ever holds a complete
    checkpoint (the previous one if the write fails). Loading is ``weights_only=True``."""

    def save_checkpoint(self, checkpoint: dict[str, Any], path: str | Path, storage_options: Any | None = None) -> None:
        if storage_options is not None or not _is_local(path):
            super().save_checkpoint(checkpoint, path, storage_options)  # remote stores: fsspec's own transaction
            return

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as f:
                torch.save(checkpoint, f)
                f.flush()
                os.fsync(f.fileno())  # the data is on disk before the rename makes it the checkpoint

        atomic_write_with(path, write)

    def load_checkpoint(self, path: str | Path, map_location: Any | None = lambda storage, loc: storage,
                        weights_only: bool | None = None) -> dict[str, Any]:
        # train.py's checkpoints hold only tensors and primitives: never unpickle anything else
        return super().load_checkpoint(path, map_location=map_location, weights_only=True)


class LastCheckpoint(Checkpoint):
    """``dirpath/filename.ckpt`` holds the run's latest state: rewritten at the end of every
    training epoch (after validation and the best-checkpoint callback, whose state it carries),
    whatever the metric did, and when a SIGTERM stops the run mid-epoch (Lightning stops at the
    next batch boundary; the checkpoint then holds that global step).

    ``stop_on_sigint``: a first Ctrl+C is handled like SIGTERM (finish the batch, save, stop); a
    second one interrupts at once, without a new checkpoint (the state may be mid-step).
    A stop during validation writes no new checkpoint: Lightning would resume validation with only
    the batches not yet seen, so the epoch's score would cover part of the validation set."""

    def __init__(self, dirpath: str | Path, filename: str = "last", stop_on_sigint: bool = True) -> None:
        self.dirpath = Path(dirpath)
        self.filename = filename
        self.stop_on_sigint = stop_on_sigint
        self.saved_step: int | None = None  # global step of the last write by this run
        self._previous_sigint: Any = None

    @property
    def path(self) -> Path:
        return self.dirpath / f"{self.filename}.ckpt"

    def _may_save(self, trainer: L.Trainer) -> bool:
        # as ModelCheckpoint: nothing from fast_dev_run, the sanity check, or validate/test runs
        return not trainer.fast_dev_run and not trainer.sanity_checking and trainer.state.fn == TrainerFn.FITTING

    def _save(self, trainer: L.Trainer) -> None:
        # the full training state (not weights only); every rank joins, rank 0 writes through the CheckpointIO
        trainer.save_checkpoint(self.path, weights_only=False)
        self.saved_step = trainer.global_step

    # ------------------------------------------------------------------ hooks
    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self.stop_on_sigint and threading.current_thread() is threading.main_thread():
            self._previous_sigint = signal.getsignal(signal.SIGINT)
            signal.signal(signal.SIGINT, self._on_sigint)

    def on_train_epoch_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        if self._may_save(trainer):
            self._save(trainer)

    def on_exception(self, trainer: L.Trainer, pl_module: L.LightningModule, exception: BaseException) -> None:
        self._restore_sigint()
        if not isinstance(exception, SIGTERMException) or not self._may_save(trainer):
            return
        if trainer.validating:
            rank_zero_warn(f"stopped during validation: {self.path} is left as it was"
                           f" (global step {self.saved_step if self.saved_step is not None else 'of an earlier run'})")
            return
        if self.saved_step != trainer.global_step:  # not already written at this step (epoch end)
            self._save(trainer)

    def on_train_end(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        self._restore_sigint()

    def teardown(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        self._restore_sigint()

    # ------------------------------------------------------------------ Ctrl+C
    def _on_sigint(self, signum: int, frame: FrameType | None) -> None:
        self._restore_sigint()  # a second Ctrl+C interrupts at once
        sigterm = signal.getsignal(signal.SIGTERM)
        if not callable(sigterm):  # Lightning's SIGTERM handler is not installed: a plain Ctrl+C
            raise KeyboardInterrupt
        rank_zero_info("Ctrl+C: stopping after this batch and saving last.ckpt (press again to stop at once)")
        sigterm(signal.SIGTERM, frame)

    def _restore_sigint(self) -> None:
        if self._previous_sigint is not None and threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, self._previous_sigint)
        self._previous_sigint = None


def find_callback(trainer: L.Trainer, kind: type) -> Any | None:
    """The trainer's first callback of class ``kind``, or None."""
    return next((c for c in trainer.callbacks if isinstance(c, kind)), None)


def check_resume_checkpoint(path: str | Path) -> Path:
    """``path`` as a checkpoint to resume from (``ckpt_path``): FileNotFoundError / ValueError
    naming the file when it is missing, empty, truncated or unreadable, or holds only weights."""
    p = Path(path).expanduser()
    if not p.is_file():
        raise FileNotFoundError(f"ckpt_path {p}: file not found")
    if p.suffix == ".safetensors":
        raise ValueError(f"ckpt_path {p}: a shipped model (weights only) cannot resume a run;"
                         f" to fine-tune from it with a fresh optimizer use init_from={p}")
    size = p.stat().st_size
    if size == 0:
        raise ValueError(f"ckpt_path {p}: the file is empty (0 bytes), e.g. a checkpoint write that was cut off;"
                         " resume from another checkpoint of the run (checkpoints/last.ckpt or epoch*.ckpt)")
    try:
        # mmap: the tensors are not read into memory twice (fit loads the file again)
        ck = torch.load(p, map_location="cpu", weights_only=True, mmap=True)
    except Exception as e:  # torch raises RuntimeError, EOFError, UnpicklingError, ... depending on the damage
        raise ValueError(f"ckpt_path {p}: cannot be read as a checkpoint ({size} bytes; truncated or not a"
                         f" torch.save file?): {type(e).__name__}: {e}") from None
    missing = [k for k in _TRAINING_STATE_KEYS if not isinstance(ck, dict) or k not in ck]
    if missing:
        raise ValueError(f"ckpt_path {p}: not a training checkpoint of train.py (it has no {', '.join(missing)});"
                         f" to start from a model's weights with a fresh optimizer use init_from={p}")
    return p
