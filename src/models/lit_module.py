"""LightningModule: trains the window network, validates by decoding and scoring AP50.

All constructor arguments are plain dicts / numbers (the model config with ``_convert_: all``),
so ``save_hyperparameters`` writes only primitives and a checkpoint loads with
``torch.load(weights_only=True)``.
"""
from __future__ import annotations

import logging
from typing import Any

import cv2
import lightning as L
import numpy as np
import torch

from windowcount.codec.window_codec import CodecConfig, decode
from windowcount.models.losses import WindowLoss, distill_heatmap_loss
from windowcount.models.network import NetOutput, WindowNet, predict_maps
from windowcount.structures import Detections, FacadeSample

from windowcount.eval.detection import evaluate_detections

log = logging.getLogger(__name__)


class WindowDetectorModule(L.LightningModule):
    def __init__(
        self,
        backbone: dict,
        head: dict,
        codec: dict | None = None,
        loss: dict | None = None,
        optim: dict | None = None,
        epochs: int = 120,
        channels_last: bool = True,
        val_flip_tta: bool = False,
        val_score_threshold: float = 0.5,
        log_images: int = 4,
        name: str = "custom",
        distill: dict | None = None,
        compile_training: bool = False,
    ) -> None:
        super().__init__()
        self.save_hyperparameters()
        self.codec = CodecConfig.from_dict(codec)
        self.net = WindowNet(backbone, head)
        self.codec.check_network(self.net.has_offsets)
        loss = dict(loss or {})
        loss.setdefault("pos_threshold", self.codec.positive_threshold)
        self.criterion = WindowLoss(**loss)
        self.optim_cfg = {"lr": 1e-3, "weight_decay": 0.0, "milestones": [90, 110], "gamma": 0.1,
                          "backbone_lr_scale": 1.0, **(optim or {})}
        scale = self.optim_cfg["backbone_lr_scale"]
        if not (isinstance(scale, (int, float)) and not isinstance(scale, bool) and 0.0 <= float(scale) <= 1.0):
            raise ValueError(f"model.optim.backbone_lr_scale {scale!r}: expected a number in [0, 1]")
        self.channels_last = channels_last
        if channels_last:
            self.net = self.net.to(memory_format=torch.channels_last)
        self.distill_cfg = _distill_config(distill)
        # the teacher stays out of the module's registry: not trained, not in the checkpoint's
        # state dict, not counted as the student's parameters
        object.__setattr__(self, "_teacher", load_teacher(self.distill_cfg["teacher"]) if self.distill_cfg else None)
        # model.compile_training: training steps run the network through torch.compile
        # (experiment=paper_source on 2 AVX2 cores: 1.1-1.2x, after 1-2 min of compiling; the
        # teacher and the data loader take the rest of the step). The compiled wrapper
        # shares self.net's parameters and stays out of the registry, so the state dict,
        # checkpoints and validation (other input sizes, eager) are those of self.net.
        self.compile_training = bool(compile_training)
        object.__setattr__(self, "_compiled_net", None)
        self._val_preds: list[Detections] = []
        self._val_gts: list[FacadeSample] = []
        self._val_images: list[tuple[np.ndarray, Detections, FacadeSample, np.ndarray]] = []

    # ------------------------------------------------------------------ forward
    def _prepare(self, images: torch.Tensor) -> torch.Tensor:
        x = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
        return x.contiguous(memory_format=torch.channels_last) if self.channels_last else x

    def forward(self, images: torch.Tensor) -> NetOutput:
        return self.net(self._prepare(images))

    @torch.no_grad()
    def predict_maps(self, images: torch.Tensor, flip_tta: bool = False) -> NetOutput:
        """Heatmap probabilities, tags and offsets (float32), merged with the flipped pass if ``flip_tta``."""
        return predict_maps(self.net, self._prepare(images), flip_tta)

    # ------------------------------------------------------------------ training
    def training_step(self, batch: dict[str, torch.Tensor], batch_idx: int) -> torch.Tensor:
        x = self._prepare(batch["image"])
        out = self._training_forward(x)
        losses = self.criterion(out.heatmaps, out.tags, batch, out.offsets)
        if self._teacher is not None:
            teacher = self._teacher.to(x.device)
            with torch.no_grad():
                t_prob = torch.sigmoid(teacher(x).heatmaps.float())
            losses["distill"] = distill_heatmap_loss(out.heatmaps, t_prob, batch["tag_mask"].any(-1).sum())
            losses["loss"] = losses["loss"] + self.distill_cfg["weight"] * losses["distill"]
        bs = batch["image"].shape[0]
        if not bool(torch.isfinite(losses["loss"].detach())):  # training on would only spread NaN through the weights
            lr = ", ".join(f"{g['lr']:g}" for g in self.optimizers().optimizer.param_groups) if self._trainer else "?"
            raise FloatingPointError(f"the loss is {float(losses['loss']):g} at epoch {self.current_epoch}, global step "
                                     f"{self.global_step} (batch {batch_idx}, learning rate {lr}): a learning rate too "
                                     "high for this model? lower model.optim.lr, or resume from an earlier "
                                     "checkpoint")
        self.log("train/loss", losses["loss"], prog_bar=True, batch_size=bs)
        # spared_negatives comes only with model.loss.incomplete_negative_weight != 1 (incomplete labels)
        for k in ("heatmap", "pull", "push", "offset", "spared_negatives", "distill"):
            if k in losses:
                self.log(f"train/{k}", losses[k], batch_size=bs)
        return losses["loss"]

    def _training_forward(self, x: torch.Tensor) -> NetOutput:
        if not self.compile_training:
            return self.net(x)
        if self._compiled_net is not None:
            return self._compiled_net(x)
        object.__setattr__(self, "_compiled_net", torch.compile(self.net))
        # the forward compiles on this first call, where a missing C++ compiler fails (the
        # backward compiles at the first backward, outside this guard); other errors propagate
        try:
            return self._compiled_net(x)
        except torch._dynamo.exc.TorchDynamoException as e:
            log.warning("model.compile_training: torch.compile failed (%s: %s); training without it",
                        type(e).__name__, str(e).splitlines()[0] if str(e) else "")
            object.__setattr__(self, "_compiled_net", None)
            self.compile_training = False
            return self.net(x)

    def configure_optimizers(self) -> dict[str, Any]:
        c = self.optim_cfg
        # a fine-tune may move the backbone more slowly than the neck and heads (keeps what the
        # source run learnt); the scheduler multiplies both groups' rates alike. At 1 it stays one
        # group, so runs saved before this option still resume.
        scale = float(c["backbone_lr_scale"])
        if scale == 1.0:
            groups: Any = self.parameters()
        else:
            backbone = list(self.net.backbone.parameters())
            ids = {id(p) for p in backbone}
            rest = [p for p in self.parameters() if id(p) not in ids]
            groups = [{"params": rest, "lr": c["lr"]}, {"params": backbone, "lr": c["lr"] * scale}]
        opt = torch.optim.Adam(groups, lr=c["lr"], weight_decay=c["weight_decay"])
        sched = torch.optim.lr_scheduler.MultiStepLR(opt, milestones=list(c["milestones"]), gamma=c["gamma"])
        return {"optimizer": opt, "lr_scheduler": {"scheduler": sched, "interval": "epoch"}}

    # ------------------------------------------------------------------ validation
    def on_validation_epoch_start(self) -> None:
        self._val_preds, self._val_gts, self._val_images = [], [], []

    def validation_step(self, batch: dict[str, Any], batch_idx: int) -> None:
        hm, tg, off = self.predict_maps(batch["image"], self.hparams.val_flip_tta)
        dets = decode(hm, tg, batch["letterbox"], self.codec, off)
        self._val_preds += dets
        self._val_gts += batch["annotation"]
        if len(self._val_images) < self.hparams.log_images:
            for img, det, gt, lb in zip(batch["image"], dets, batch["annotation"], batch["letterbox"]):
                if len(self._val_images) < self.hparams.log_images:
                    scale = np.array([lb.scale_x, lb.scale_y], np.float32)
                    self._val_images.append((img.permute(1, 2, 0).cpu().numpy(), det, gt, scale))

    def on_validation_epoch_end(self) -> None:
        if not self._val_gts:
            return
        m = score_detections(self._val_preds, self._val_gts, self.hparams.val_score_threshold)
        for key in ("ap50", "precision", "recall"):
            value = m[key] if np.isfinite(m[key]) else 0.0
            self.log(f"val/{key}", float(value), prog_bar=key == "ap50", sync_dist=True)
        self._log_images()

    def _log_images(self) -> None:
        tb = getattr(self.logger, "experiment", None)
        if tb is None or not hasattr(tb, "add_image") or self.trainer.sanity_checking:
            return
        for k, (img, det, gt, scale) in enumerate(self._val_images):
            tb.add_image(f"val/prediction_{k}", draw_truth_and_detections(img, det, gt, scale), self.global_step, dataformats="HWC")


def _distill_config(distill: dict | None) -> dict | None:
    """``model.distill``: null / no teacher -> None; else ``teacher`` (a model file) and ``weight`` (> 0)."""
    if not distill or not distill.get("teacher"):
        return None
    unknown = set(distill) - {"teacher", "weight"}
    if unknown:
        raise ValueError(f"model.distill: unknown keys {sorted(unknown)} (expected teacher, weight)")
    weight = distill.get("weight", 1.0)
    if isinstance(weight, bool) or not isinstance(weight, (int, float)) or not weight > 0:
        raise ValueError(f"model.distill.weight: expected a number > 0, got {weight!r}")
    return {"teacher": str(distill["teacher"]), "weight": float(weight)}


def load_teacher(path: str) -> WindowNet:
    """A trained model file (``.safetensors`` + yaml, or a ``.ckpt``) as a frozen network in eval
    mode: the teacher of ``model.distill``."""
    from windowcount.models.checkpoint import load_network

    _, net = load_network(path)
    for p in net.parameters():
        p.requires_grad_(False)
    return net


def score_detections(preds: list[Detections], gts: list[FacadeSample], score_threshold: float = 0.5) -> dict[str, float]:
    """AP50, precision and recall through ``windowcount.eval.detection.evaluate_detections``."""
    m = evaluate_detections(preds, gts, iou_threshold=0.5, score_threshold=score_threshold)
    return {"ap50": float(m["ap"]), "precision": float(m["precision"]), "recall": float(m["recall"])}


def draw_truth_and_detections(image: np.ndarray, det: Detections, gt: FacadeSample, scale: np.ndarray) -> np.ndarray:
    """Letterboxed input image with ground truth (blue) and detections (green), for TensorBoard."""
    out = np.ascontiguousarray(image.copy())
    for quads, colour in ((gt.quads, (0, 0, 255)), (det.quads, (0, 255, 0))):
        if len(quads):
            pts = np.round(quads * scale).astype(np.int32)
            cv2.polylines(out, list(pts), True, colour, 1)
    return out
