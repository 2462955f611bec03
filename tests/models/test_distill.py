"""Heatmap distillation (``model.distill``): the student learns a trained model's heatmaps beside
the labels. The teacher is frozen, out of the checkpoint, and its term is in the total loss."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from windowcount.models.checkpoint import export
from windowcount.models.losses import distill_heatmap_loss
from windowcount.models.lit_module import _distill_config
from windowcount.pipelines.training import build
from tests.helpers.toy_data import compose_train

SMALL = ["model=shufflenet_small", "model.codec.input_long_side=128", "data.n=2", "data.height=128", "data.width=128",
         "datamodule.samples_per_epoch=2", "logger=none", "callbacks=none"]


def test_distill_loss_is_the_squared_error_per_window():
    t = torch.tensor([[[[0.0, 0.5], [1.0, 0.25]]]])
    logits = torch.logit(t.clamp(1e-6, 1 - 1e-6))
    assert float(distill_heatmap_loss(logits, t, 3)) == pytest.approx(0.0, abs=1e-9)
    zero = torch.zeros_like(t)  # sigmoid 0.5 everywhere: errors 0.5, 0, -0.5, 0.25
    assert float(distill_heatmap_loss(zero, t, 2)) == pytest.approx((0.25 + 0 + 0.25 + 0.0625) / 2)
    assert float(distill_heatmap_loss(zero, t, 0)) == pytest.approx(0.5625)  # no windows: divided by 1
    with pytest.raises(ValueError, match="differ"):
        distill_heatmap_loss(zero, torch.zeros(1, 1, 2, 3), 1)


def test_distill_config_is_checked():
    assert _distill_config(None) is None and _distill_config({"teacher": None, "weight": 1.0}) is None
    assert _distill_config({"teacher": "t.safetensors"}) == {"teacher": "t.safetensors", "weight": 1.0}
    with pytest.raises(ValueError, match="weight"):
        _distill_config({"teacher": "t.safetensors", "weight": 0})
    with pytest.raises(ValueError, match="unknown keys"):
        _distill_config({"teacher": "t.safetensors", "temperature": 2})


def _teacher_file(tmp_path: Path) -> Path:
    """A shufflenet_small model file to distil from (random weights: the mechanism, not its skill)."""
    torch.manual_seed(1)
    _, model, trainer = build(compose_train(tmp_path / "teacher_run", SMALL + ["trainer.fast_dev_run=1"]))
    ckpt = tmp_path / "teacher.ckpt"
    trainer.strategy.connect(model)
    trainer.save_checkpoint(ckpt)
    return export(ckpt, tmp_path / "teacher.safetensors")


def test_a_distilled_training_step_adds_the_teacher_term(tmp_path: Path, one_thread) -> None:
    teacher = _teacher_file(tmp_path)
    torch.manual_seed(0)
    dm, model, trainer = build(compose_train(tmp_path, SMALL + ["trainer.fast_dev_run=1", f"model.distill.teacher={teacher}",
                                                                "model.distill.weight=2.0"]))
    t_before = {k: v.clone() for k, v in model._teacher.state_dict().items()}
    assert not any(k.startswith("_teacher") for k in model.state_dict())  # not saved with the student
    assert not model._teacher.training and not any(p.requires_grad for p in model._teacher.parameters())
    trainer.fit(model, datamodule=dm)
    logged = {k: float(v) for k, v in trainer.callback_metrics.items() if k.startswith("train/")}
    assert "train/distill" in logged and np.isfinite(logged["train/distill"]) and logged["train/distill"] > 0
    w = model.criterion
    expected = (w.w_heat * logged["train/heatmap"] + w.w_pull * logged["train/pull"] + w.w_push * logged["train/push"]
                + 2.0 * logged["train/distill"])
    assert logged["train/loss"] == pytest.approx(expected, rel=1e-4, abs=1e-6)
    assert all(torch.equal(t_before[k], v) for k, v in model._teacher.state_dict().items())  # frozen (BN stats too)


def test_the_teacher_term_pulls_the_student_towards_the_teacher(tmp_path: Path, one_thread) -> None:
    """The distillation term alone, a few Adam steps: the student's heatmaps approach the teacher's."""
    teacher = _teacher_file(tmp_path)
    torch.manual_seed(0)
    dm, model, _ = build(compose_train(tmp_path, SMALL + [f"model.distill.teacher={teacher}"]))
    dm.setup("fit")
    batch = next(iter(dm.train_dataloader()))
    x = model._prepare(batch["image"])
    with torch.no_grad():
        target = torch.sigmoid(model._teacher(x).heatmaps)
    opt = torch.optim.Adam(model.net.parameters(), lr=1e-3)
    model.train()
    losses = []
    for _ in range(8):
        loss = distill_heatmap_loss(model.net(x).heatmaps, target, 1.0)
        opt.zero_grad()
        loss.backward()
        opt.step()
        losses.append(float(loss.detach()))
    assert losses[-1] < 0.5 * losses[0], losses
