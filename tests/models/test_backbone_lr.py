"""``model.optim.backbone_lr_scale``: a fine-tune moves the backbone at a fraction of the heads' rate."""
from __future__ import annotations

from pathlib import Path

import pytest
import torch
from hydra.errors import InstantiationException

from windowcount.pipelines.training import build
from tests.helpers.toy_data import compose_train

SMALL = ["model=shufflenet_small", "model.codec.input_long_side=128", "data.n=2", "data.height=128", "data.width=128",
         "datamodule.samples_per_epoch=2", "logger=none", "callbacks=none"]


def _optimizer(tmp_path: Path, scale: float) -> tuple[torch.nn.Module, torch.optim.Optimizer]:
    _, model, _ = build(compose_train(tmp_path, SMALL + ["model.optim.lr=0.01", f"model.optim.backbone_lr_scale={scale}"]))
    return model, model.configure_optimizers()["optimizer"]


def test_the_backbone_group_gets_the_scaled_rate(tmp_path: Path) -> None:
    model, opt = _optimizer(tmp_path, 0.25)
    rest, backbone = opt.param_groups
    assert rest["lr"] == pytest.approx(0.01) and backbone["lr"] == pytest.approx(0.0025)
    ids = {id(p) for p in model.net.backbone.parameters()}
    assert {id(p) for p in backbone["params"]} == ids
    assert not ids & {id(p) for p in rest["params"]}
    # every parameter is in exactly one group
    assert len(rest["params"]) + len(backbone["params"]) == len(list(model.parameters()))


def test_scale_zero_keeps_the_backbone_and_trains_the_heads(tmp_path: Path, one_thread) -> None:
    torch.manual_seed(0)
    dm, model, trainer = build(compose_train(tmp_path, SMALL + ["model.optim.backbone_lr_scale=0", "trainer.fast_dev_run=1"]))
    before = {k: v.detach().clone() for k, v in model.net.state_dict().items() if v.is_floating_point()}
    trainer.fit(model, datamodule=dm)
    after = model.net.state_dict()
    moved = {k for k in before if not torch.equal(before[k], after[k])}
    backbone_weights = {k for k in before if k.startswith("backbone.") and k.endswith("weight") and "running" not in k}
    head_weights = {k for k in before if not k.startswith("backbone.") and k.endswith("weight") and "running" not in k}
    assert backbone_weights and not backbone_weights & moved
    assert head_weights & moved


def test_at_one_it_is_a_single_group_as_before(tmp_path: Path) -> None:
    # runs saved before the option existed hold one parameter group: they must still resume
    _, opt = _optimizer(tmp_path, 1.0)
    assert len(opt.param_groups) == 1


@pytest.mark.parametrize("bad", [-0.1, 1.5, "true"])
def test_a_bad_scale_is_refused(tmp_path: Path, bad: object) -> None:
    # hydra wraps the module's ValueError in its InstantiationException, message kept
    with pytest.raises((ValueError, InstantiationException), match="backbone_lr_scale.*expected a number in"):
        _optimizer(tmp_path, bad)  # type: ignore[arg-type]
