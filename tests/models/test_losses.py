"""Losses: the vectorised associative-embedding loss equals a plain per-window reference."""
from __future__ import annotations

import itertools

import pytest
import torch

from windowcount.models.losses import ae_loss, heatmap_loss, offset_loss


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
