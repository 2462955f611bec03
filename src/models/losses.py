"""Heatmap and associative-embedding (identity tag) losses, vectorised over windows and pairs."""
from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

HEATMAP_LOSSES = ("l1", "mse", "focal")
PUSH_LOSSES = ("hinge", "exp")


def heatmap_loss(
    logits: torch.Tensor, target: torch.Tensor, kind: str = "l1", pos_threshold: float = 0.93, alpha: float = 2.0, beta: float = 4.0,
    neg_weight: torch.Tensor | None = None,
) -> torch.Tensor:
    """Loss between heatmap logits (B, C, H, W) and Gaussian targets in [0, 1].

    ``l1`` (Li et al.) and ``mse`` compare sigmoid probabilities, averaged over all cells.
    ``focal`` is CornerNet's penalty-reduced focal loss: cells with target >= ``pos_threshold``
    are positives; normalised by the number of positives.
    ``neg_weight`` (broadcastable to the logits): a per-cell weight on the negative cells (target
    below ``pos_threshold``), positives keep weight 1; the normalisation is unchanged (None: 1).
    """
    logits, target = logits.float(), target.float()
    pos = target >= pos_threshold
    if neg_weight is not None:
        neg_weight = torch.where(pos, torch.ones((), device=logits.device), neg_weight.to(logits.device, torch.float32))
    if kind in ("l1", "mse"):
        diff = torch.sigmoid(logits) - target
        err = diff.abs() if kind == "l1" else diff**2
        return err.mean() if neg_weight is None else (err * neg_weight).mean()
    if kind == "focal":
        p = torch.sigmoid(logits)
        log_p, log_1mp = F.logsigmoid(logits), F.logsigmoid(-logits)
        pos_term = (1 - p) ** alpha * log_p
        neg_term = (1 - target) ** beta * p**alpha * log_1mp
        if neg_weight is not None:
            neg_term = neg_term * neg_weight
        loss = -torch.where(pos, pos_term, neg_term).sum()
        return loss / pos.sum().clamp_min(1)
    raise ValueError(f"heatmap loss {kind!r}: expected one of {HEATMAP_LOSSES}")


def incomplete_negative_weight(
    probs: torch.Tensor, target: torch.Tensor, complete: torch.Tensor, region: torch.Tensor,
    weight: float, confidence: float, pos_threshold: float,
) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-cell negative weights for images whose labels are incomplete.

    probs, target (B, C, H, W); complete (B,) bool; region (B, H, W) cells near a labelled window.
    A cell is spared (gets ``weight``, every other cell 1) where its image is incomplete, it lies
    outside the region, it is a negative and the predicted probability is at least ``confidence``:
    a confident detection of an unlabelled window is not punished as background. Returns the
    weights (B, C, H, W) and the spared mask."""
    b, c, h, w = probs.shape
    if complete.shape != (b,) or region.shape != (b, h, w):
        raise ValueError(f"loss batch: 'complete' must be ({b},) and 'labelled_region' ({b}, {h}, {w}) like the heatmaps, "
                         f"got {tuple(complete.shape)} and {tuple(region.shape)}")
    outside = ~complete.to(probs.device, torch.bool)[:, None, None, None] & ~region.to(probs.device, torch.bool)[:, None]
    spared = outside & (probs.detach() >= confidence) & (target < pos_threshold)
    ones = torch.ones((), device=probs.device)
    return torch.where(spared, ones * weight, ones), spared


def ae_loss(
    tags: torch.Tensor, index: torch.Tensor, mask: torch.Tensor, push: str = "hinge", margin: float = 12.0, sigma: float = 1.0
) -> tuple[torch.Tensor, torch.Tensor]:
    """Associative-embedding pull and push losses.

    tags (B, 4, H, W): one 1-D tag map per corner type. index (B, M, 4) flat map index of each
    window's corners, mask (B, M, 4) which of them are supervised. Pull: squared distance of each
    corner's tag to its window's mean tag, averaged per window then over windows. Push over
    pairs of windows of one image: ``hinge`` max(0, margin - |m_i - m_j|) (Li et al., margin 12)
    or ``exp`` exp(-(m_i - m_j)^2 / (2 sigma^2)) (Newell et al.), averaged over pairs.
    """
    b, c, h, w = tags.shape
    m = mask.float()
    vals = tags.float().reshape(b, c, h * w).gather(2, index.permute(0, 2, 1)).permute(0, 2, 1)  # (B, M, 4)
    n = m.sum(-1)  # corners per window
    valid = n > 0
    mean = (vals * m).sum(-1) / n.clamp_min(1)
    dev = ((vals - mean[..., None]) ** 2 * m).sum(-1) / n.clamp_min(1)
    pull = dev.sum() / valid.sum().clamp_min(1)
    diff = mean[:, :, None] - mean[:, None, :]  # (B, M, M)
    eye = torch.eye(mean.shape[1], dtype=torch.bool, device=tags.device)
    pairs = valid[:, :, None] & valid[:, None, :] & ~eye
    if push == "hinge":
        term = F.relu(margin - diff.abs())
    elif push == "exp":
        term = torch.exp(-(diff**2) / (2 * sigma**2))
    else:
        raise ValueError(f"push loss {push!r}: expected one of {PUSH_LOSSES}")
    push_loss = (term * pairs).sum() / pairs.sum().clamp_min(1)
    return pull, push_loss


def offset_loss(offsets: torch.Tensor, index: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """L1 loss of the corner offsets (B, 8, H, W) read at each window's center cell ``index``
    (B, M) against ``target`` (B, M, 8), summed over the 8 coordinates and averaged over the
    windows in ``mask`` (B, M) (CenterNet's size loss, per corner)."""
    b, c, h, w = offsets.shape
    pred = offsets.float().reshape(b, c, h * w).gather(2, index[:, None, :].expand(-1, c, -1)).permute(0, 2, 1)  # (B, M, 8)
    m = mask.float()
    return ((pred - target.float()).abs().sum(-1) * m).sum() / m.sum().clamp_min(1)


def distill_heatmap_loss(student_logits: torch.Tensor, teacher_prob: torch.Tensor, num_windows: torch.Tensor | float) -> torch.Tensor:
    """Squared error between the student's heatmap probabilities and a teacher's, summed over the
    map and divided by the batch's number of labelled windows (as the focal loss is by its
    positives, so the two weigh alike). The teacher's maps are dense soft targets: every peak it
    finds and how sure it is, also where the labels are missing or the window is cut."""
    if student_logits.shape != teacher_prob.shape:
        raise ValueError(f"distillation: student heatmaps {tuple(student_logits.shape)} and teacher heatmaps "
                         f"{tuple(teacher_prob.shape)} differ (both networks need stride 4 and 5 heatmaps)")
    err = torch.sigmoid(student_logits.float()) - teacher_prob.float()
    return (err * err).sum() / torch.clamp(torch.as_tensor(num_windows, dtype=err.dtype, device=err.device), min=1.0)


class WindowLoss(nn.Module):
    """Weighted sum of the heatmap loss, the tag pull/push losses and, with an offset head, the
    corner-offset loss (the ``model.loss`` config).

    With ``incomplete_negative_weight`` != 1 and a batch holding ``complete`` (B,) and
    ``labelled_region`` (B, H, W) (``TrainingSet``), confident negatives outside the labelled
    region of incomplete images get that weight (:func:`incomplete_negative_weight`), on the
    corner and center channels alike; the output then has ``spared_negatives``, the share of
    the batch's heatmap cells spared. Otherwise (the default 1, or a batch without those keys)
    the loss is exactly the plain one."""

    def __init__(
        self,
        heatmap: str = "l1",
        heatmap_weight: float = 1.0,
        pull_weight: float = 1.0,
        push_weight: float = 1.0,
        push: str = "hinge",
        push_margin: float = 12.0,
        push_sigma: float = 1.0,
        focal_alpha: float = 2.0,
        focal_beta: float = 4.0,
        pos_threshold: float = 0.93,
        offset_weight: float = 0.1,
        incomplete_negative_weight: float = 1.0,
        incomplete_confidence: float = 0.3,
    ) -> None:
        super().__init__()
        if heatmap not in HEATMAP_LOSSES:
            raise ValueError(f"heatmap loss {heatmap!r}: expected one of {HEATMAP_LOSSES}")
        if push not in PUSH_LOSSES:
            raise ValueError(f"push loss {push!r}: expected one of {PUSH_LOSSES}")
        self.kind, self.push = heatmap, push
        self.w_heat, self.w_pull, self.w_push = heatmap_weight, pull_weight, push_weight
        self.margin, self.sigma = push_margin, push_sigma
        self.alpha, self.beta, self.pos_threshold = focal_alpha, focal_beta, pos_threshold
        self.w_offset = offset_weight
        for key, v in (("incomplete_negative_weight", incomplete_negative_weight), ("incomplete_confidence", incomplete_confidence)):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 <= v <= 1:
                raise ValueError(f"model.loss.{key}: expected a number in [0, 1], got {v!r}")
        # for images with incomplete labels: the weight of confident negatives far from any label
        self.w_incomplete, self.incomplete_confidence = float(incomplete_negative_weight), float(incomplete_confidence)

    def forward(self, heat_logits: torch.Tensor, tags: torch.Tensor, batch: dict[str, torch.Tensor], offsets: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        # Windows are packed first in the targets: drop the all-empty tail before the M x M push.
        mask = batch["tag_mask"]
        m = int(mask.any(-1).sum(-1).max().item()) if mask.numel() else 0
        index, mask = batch["tag_index"][:, : max(m, 1)], mask[:, : max(m, 1)]
        target = batch["heatmaps"]
        neg_weight, extra = None, {}
        if self.w_incomplete != 1.0 and "complete" in batch and "labelled_region" in batch:
            with torch.no_grad():
                neg_weight, spared = incomplete_negative_weight(
                    torch.sigmoid(heat_logits.detach().float()), target.float(), batch["complete"], batch["labelled_region"],
                    self.w_incomplete, self.incomplete_confidence, self.pos_threshold)
            extra["spared_negatives"] = spared.float().mean()
        heat = heatmap_loss(heat_logits, target, self.kind, self.pos_threshold, self.alpha, self.beta, neg_weight)
        pull, push = ae_loss(tags, index, mask, self.push, self.margin, self.sigma)
        total = self.w_heat * heat + self.w_pull * pull + self.w_push * push
        out = {"heatmap": heat, "pull": pull, "push": push, **extra}
        if offsets is not None:
            om = batch["offset_mask"][:, : max(m, 1)]
            out["offset"] = offset_loss(offsets, batch["offset_index"][:, : max(m, 1)], batch["offset_target"][:, : max(m, 1)], om)
            total = total + self.w_offset * out["offset"]
        return {"loss": total, **out}
