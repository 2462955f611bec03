"""Losses: the vectorised associative-embedding loss equals a plain per-window reference."""
from __future__ import annotations

import itertools

import pytest
import torch

from windowcount.models.losses import WindowLoss, ae_loss, heatmap_loss, offset_loss


def reference_ae(tags, index, mask, push, margin=12.0, sigma=1.0):
    b, c, h, w = tags.shape
    flat = tags.reshape(b, c, -1)
    pulls, pushes = [], []
    for i in range(b):
        means = []
        for m in range(index.shape[1]):
            vals = [flat[i, k, index[i, m, k]] for k in range(4) if mask[i, m, k]]
            if vals:
                mean = sum(vals) / len(vals)
                means.append(mean)
                pulls.append(sum((v - mean) ** 2 for v in vals) / len(vals))
        for a, bb in itertools.permutations(means, 2):
            d = abs(a - bb)
            pushes.append(max(0.0, margin - d) if push == "hinge" else torch.exp(-(d**2) / (2 * sigma**2)))
    pull = sum(pulls) / max(len(pulls), 1)
    push_v = sum(pushes) / max(len(pushes), 1)
    return torch.as_tensor(pull), torch.as_tensor(push_v)


@pytest.mark.parametrize("push", ["hinge", "exp"])
def test_ae_loss_matches_reference(push: str) -> None:
    g = torch.Generator().manual_seed(0)
    tags = torch.randn(2, 4, 8, 8, generator=g) * 5
    index = torch.randint(0, 64, (2, 6, 4), generator=g)
    mask = torch.rand(2, 6, 4, generator=g) > 0.3
    mask[1, 4:] = False  # padding rows
    pull, push_l = ae_loss(tags, index, mask, push)
    rp, rq = reference_ae(tags, index, mask, push)
    torch.testing.assert_close(pull, rp.float(), rtol=1e-5, atol=1e-5)
    torch.testing.assert_close(push_l, rq.float(), rtol=1e-5, atol=1e-5)


def test_ae_loss_zero_for_perfect_tags() -> None:
    tags = torch.zeros(1, 4, 4, 4)
    index = torch.tensor([[[0, 1, 2, 3], [8, 9, 10, 11]]])
    tags.reshape(1, 4, -1)[0, :, :4] = 0.0
    tags.reshape(1, 4, -1)[0, :, 8:12] = 20.0
    mask = torch.ones(1, 2, 4, dtype=torch.bool)
    pull, push = ae_loss(tags, index, mask, "hinge", margin=12)
    assert pull.item() == 0 and push.item() == 0
    pull, push = ae_loss(tags, index, mask, "exp")
    assert push.item() < 1e-6


def test_heatmap_losses_prefer_the_target() -> None:
    target = torch.zeros(1, 5, 16, 16)
    target[0, :, 8, 8] = 1.0
    good = torch.full_like(target, -8.0)
    good[0, :, 8, 8] = 8.0
    bad = torch.zeros_like(target)
    for kind in ("l1", "mse", "focal"):
        assert heatmap_loss(good, target, kind) < heatmap_loss(bad, target, kind)
    with pytest.raises(ValueError):
        heatmap_loss(good, target, "l2")


def test_offset_loss_is_l1_at_the_center_cells_only() -> None:
    off = torch.zeros(1, 8, 4, 4)
    off[0, :, 1, 2] = torch.arange(8.0)  # window 0's center cell: flat index 1 * 4 + 2 = 6
    off[0, :, 3, 3] = 100.0  # a cell no window uses: must not count
    index = torch.tensor([[6, 0]])
    target = torch.stack([torch.arange(8.0), torch.ones(8)])[None]
    assert offset_loss(off, index, target, torch.tensor([[True, False]])) == 0
    # window 1 (center cell 0, prediction 0, target 1): 8 coordinates x 1 each, averaged over 2 windows
    assert offset_loss(off, index, target, torch.tensor([[True, True]])) == pytest.approx(4.0)
    assert offset_loss(off, index, target, torch.tensor([[False, False]])) == 0


# ----------------------------------------------------------------------------- incomplete labels


def _batch(b: int = 2, h: int = 16, w: int = 16, seed: int = 0) -> tuple[torch.Tensor, torch.Tensor, dict[str, torch.Tensor]]:
    """Random logits / tags and a batch with one window per image at cells (3..6, 3..6)."""
    g = torch.Generator().manual_seed(seed)
    target = torch.zeros(b, 5, h, w)
    target[:, :, 4, 4] = 1.0
    target[:, :, 3:6, 3:6] = torch.maximum(target[:, :, 3:6, 3:6], torch.tensor(0.5))
    region = torch.zeros(b, h, w, dtype=torch.bool)
    region[:, 2:8, 2:8] = True
    index = torch.full((b, 4, 4), 4 * w + 4)
    mask = torch.zeros(b, 4, 4, dtype=torch.bool)
    mask[:, 0] = True
    batch = {"heatmaps": target, "tag_index": index, "tag_mask": mask, "labelled_region": region,
             "complete": torch.tensor([True] + [False] * (b - 1)), "offset_index": index[..., 0],
             "offset_target": torch.zeros(b, 4, 8), "offset_mask": mask[..., 0]}
    return torch.randn(b, 5, h, w, generator=g) * 2, torch.randn(b, 4, h, w, generator=g), batch


@pytest.mark.parametrize("kind", ["focal", "l1", "mse"])
def test_weight_one_and_missing_keys_give_exactly_the_old_loss(kind: str) -> None:
    logits, tags, batch = _batch(3)
    old = WindowLoss(heatmap=kind)(logits, tags, {k: v for k, v in batch.items() if k not in ("complete", "labelled_region")})
    one = WindowLoss(heatmap=kind, incomplete_negative_weight=1.0, incomplete_confidence=0.0)(logits, tags, batch)
    assert set(one) == set(old)  # no spared_negatives logged at weight 1
    for k in old:
        assert torch.equal(one[k], old[k]), k
    # a zero weight on a batch without the new keys (old callers) is the old loss too
    lacking = WindowLoss(heatmap=kind, incomplete_negative_weight=0.0)(logits, tags, {k: v for k, v in batch.items() if k != "complete"})
    assert torch.equal(lacking["loss"], old["loss"]) and "spared_negatives" not in lacking
    # heatmap_loss itself: an all-ones weight is the unweighted loss
    w1 = torch.ones_like(logits)
    torch.testing.assert_close(heatmap_loss(logits, batch["heatmaps"], kind, neg_weight=w1), heatmap_loss(logits, batch["heatmaps"], kind), rtol=0, atol=0)


@pytest.mark.parametrize("kind", ["focal", "l1"])
def test_confident_prediction_far_from_labels_is_spared_only_on_incomplete_items(kind: str) -> None:
    b, h, w = 2, 16, 16
    _, tags, batch = _batch(b, h, w)
    base = torch.full((b, 5, h, w), -30.0)  # p ~ 1e-13: background cells cost ~0
    base[:, :, 4, 4] = 30.0  # the labelled window: predicted right

    def heat(logits: torch.Tensor, weight: float = 0.0, conf: float = 0.3, complete: list[bool] = [True, False]) -> float:
        bt = {**batch, "complete": torch.tensor(complete)}
        return float(WindowLoss(heatmap=kind, incomplete_negative_weight=weight, incomplete_confidence=conf)(logits, tags, bt)["heatmap"])

    def with_blob(item: int, y: int, x: int, logit: float = 3.0) -> torch.Tensor:
        lg = base.clone()
        lg[item, :, y, x] = logit  # a confident detection of an (unlabelled?) window, every channel
        return lg

    clean = heat(base)
    far_incomplete = with_blob(1, 12, 12)  # item 1 is incomplete, (12, 12) outside its region
    assert heat(far_incomplete) == pytest.approx(clean, abs=1e-7)  # spared: contributes nothing
    assert heat(far_incomplete, weight=1.0) > clean + 1e-3  # today's loss punishes it
    assert clean < heat(far_incomplete, weight=0.1) < heat(far_incomplete, weight=1.0)  # down-weighted
    assert heat(with_blob(0, 12, 12)) > clean + 1e-3  # the same on the complete item: punished
    assert heat(far_incomplete, complete=[True, True]) > clean + 1e-3
    assert heat(with_blob(1, 7, 7)) > clean + 1e-3  # near the labelled window (inside its region): punished
    doubtful = with_blob(1, 12, 12, logit=-0.5)  # p = 0.38
    assert heat(doubtful, conf=0.3) == pytest.approx(clean, abs=1e-7)  # at least the confidence: spared
    assert heat(doubtful, conf=0.5) > clean + 1e-4  # below it: punished as background
    out = WindowLoss(heatmap=kind, incomplete_negative_weight=0.0)(far_incomplete, tags, batch)
    assert float(out["spared_negatives"]) == pytest.approx(5 / (b * 5 * h * w))  # 5 channels x 1 cell


def test_spared_weights_keep_gradients_elsewhere() -> None:
    logits, tags, batch = _batch(2)
    logits = logits.clone().requires_grad_(True)
    tags = tags.clone().requires_grad_(True)
    out = WindowLoss(heatmap="focal", incomplete_negative_weight=0.0, incomplete_confidence=0.3)(logits, tags, batch)
    out["loss"].backward()
    g = logits.grad
    assert torch.isfinite(g).all() and g.abs().sum() > 0 and tags.grad.abs().sum() > 0
    p = torch.sigmoid(logits.detach())
    spared = (~batch["complete"])[:, None, None, None] & ~batch["labelled_region"][:, None] & (p >= 0.3) & (batch["heatmaps"] < 0.93)
    assert spared.any() and (g[spared] == 0).all()  # spared cells get no gradient with weight 0 ...
    assert (g[~spared & (batch["heatmaps"] < 0.93)].abs() > 0).any()  # ... the others still do
    assert (g[0].abs() > 0).any()  # the complete item is trained everywhere


def test_incomplete_options_are_checked() -> None:
    with pytest.raises(ValueError, match="incomplete_negative_weight"):
        WindowLoss(incomplete_negative_weight=-0.1)
    with pytest.raises(ValueError, match="incomplete_confidence"):
        WindowLoss(incomplete_confidence="high")
    logits, tags, batch = _batch(2)
    with pytest.raises(ValueError, match="labelled_region"):
        WindowLoss(incomplete_negative_weight=0.0)(logits, tags, {**batch, "labelled_region": batch["labelled_region"][:, :8]})
