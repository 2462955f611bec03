"""One training step of the shipped architecture (model=lite0_fpn: EfficientNet-Lite0 + FPN neck +
corner-offset head) on the toy facades: the offset head is trained, not just built.

A loss called without the offsets still trains the heatmaps and tags, so every other test would
pass while a retrained shipped model silently loses its offset head (decoder=center reads it)."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from windowcount.pipelines.training import build
from tests.helpers.toy_data import compose_train

# scratch backbone (no ImageNet download / file needed); 2 toy images of 128 px, one step
FPN = ["model=lite0_fpn", "model.backbone.weights=null", "model.codec.input_long_side=128", "data.n=2", "data.height=128",
       "data.width=128", "datamodule.samples_per_epoch=2", "trainer.fast_dev_run=1", "logger=none", "callbacks=none"]




def test_a_training_step_of_lite0_fpn_trains_the_offset_head(tmp_path: Path, one_thread) -> None:
    torch.manual_seed(0)
    dm, model, trainer = build(compose_train(tmp_path, FPN))
    assert model.net.has_offsets and model.codec.decoder == "center"
    before = {k: v.detach().clone() for k, v in model.net.offset_head.state_dict().items() if v.is_floating_point()}
    trainer.fit(model, datamodule=dm)
    assert trainer.global_step == 1

    logged = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
    assert "train/offset" in logged, f"no offset loss logged: {sorted(logged)}"
    assert np.isfinite(logged["train/offset"]) and logged["train/offset"] > 0.0
    # the total is the weighted sum of the terms (offset weight 0.1 from model=lite0_fpn)
    w = model.criterion
    expected = (w.w_heat * logged["train/heatmap"] + w.w_pull * logged["train/pull"] + w.w_push * logged["train/push"]
                + w.w_offset * logged["train/offset"])
    assert w.w_offset == pytest.approx(0.1)
    assert logged["train/loss"] == pytest.approx(expected, rel=1e-4, abs=1e-6)

    # Adam moved the offset head's weights: it received a (non-zero) gradient
    after = model.net.offset_head.state_dict()
    moved = [k for k in before if not torch.equal(before[k], after[k].detach())]
    weights = [k for k in before if k.endswith("weight") and "running" not in k]
    assert set(weights) <= set(moved), f"offset head weights not updated: {sorted(set(weights) - set(moved))}"


def test_the_offset_loss_gradient_reaches_the_offset_head(tmp_path: Path, one_thread) -> None:
    """training_step's loss, backpropagated by hand: non-zero gradient on every offset-head
    parameter, and the offset term is what carries it (heatmap/tag heads get none from it)."""
    torch.manual_seed(0)
    dm, model, _ = build(compose_train(tmp_path, FPN))
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    assert batch["offset_mask"].any()  # the toy images have windows: offsets are supervised
    model.train()
    out = model(batch["image"])
    losses = model.criterion(out.heatmaps, out.tags, batch, out.offsets)
    assert "offset" in losses and float(losses["offset"].detach()) > 0
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # self.log outside a Trainer only warns
        loss = model.training_step(batch, 0)
    model.zero_grad(set_to_none=True)
    loss.backward()
    for name, p in model.net.offset_head.named_parameters():
        assert p.grad is not None and float(p.grad.abs().sum()) > 0, f"offset_head.{name}: no gradient"


class _HalfLabelled:
    """Toy facades whose odd items lose the windows of their right half and say so
    (``complete_labels=False``), like spb / LabelMeFacade."""

    def __init__(self, base) -> None:
        self.base = base

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int):
        s = self.base[i]
        if i % 2:
            keep = s.quads[:, :, 0].max(1) < s.image.shape[1] / 2
            s.quads, s.ignore, s.complete_labels = s.quads[keep], s.ignore[keep], False
        return s

    def sample_weights(self) -> np.ndarray:
        return np.ones(len(self))


SPARE = FPN + ["datamodule.weighted_sampling=false", "++model.loss.incomplete_negative_weight=0.0",
               "++model.loss.incomplete_confidence=0.0"]


def test_a_training_step_on_a_batch_mixing_complete_and_incomplete_items(tmp_path: Path, one_thread) -> None:
    torch.manual_seed(0)
    dm, model, trainer = build(compose_train(tmp_path, SPARE))
    assert model.criterion.w_incomplete == 0.0
    dm.datasets["train"] = _HalfLabelled(dm.make_dataset("train"))
    dm.setup("fit")  # keeps the wrapped train set, adds val
    batch = next(iter(dm.train_dataloader()))  # default collate, both items (no sampler)
    s = batch["heatmaps"].shape[-1]
    assert batch["complete"].dtype == torch.bool and sorted(batch["complete"].tolist()) == [False, True]
    assert batch["labelled_region"].shape == (2, s, s) and batch["labelled_region"].dtype == torch.bool
    peaks = (batch["heatmaps"] >= model.codec.positive_threshold).any(1)
    assert peaks.any() and batch["labelled_region"][peaks].all()  # every labelled corner / center lies in the region
    assert (~batch["labelled_region"]).any()  # the incomplete item has an unlabelled half at least

    trainer.fit(model, datamodule=dm)
    assert trainer.global_step == 1
    logged = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
    assert np.isfinite(logged["train/loss"]) and logged["train/heatmap"] > 0
    # confidence 0: every negative outside the incomplete item's region is spared, none of the complete one's
    assert 0.0 < logged["train/spared_negatives"] < 0.5
