"""model.compile_training: the training forward through torch.compile, the eager net's parameters,
state dict and validation kept; a compiler failure falls back to eager training with a warning."""
from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest
import torch

from windowcount.pipelines.training import build
from tests.helpers.toy_data import compose_train

SMALL = ["model=shufflenet_small", "model.codec.input_long_side=128", "data.n=2", "data.height=128", "data.width=128",
         "datamodule.samples_per_epoch=2", "trainer.fast_dev_run=1", "logger=none", "callbacks=none"]


@pytest.mark.slow
def test_compiled_training_steps_train_the_eager_network(tmp_path: Path, one_thread) -> None:
    torch.manual_seed(0)
    dm, model, trainer = build(compose_train(tmp_path, SMALL + ["model.compile_training=true"]))
    before = {k: v.detach().clone() for k, v in model.net.state_dict().items() if v.is_floating_point()}
    trainer.fit(model, datamodule=dm)
    assert trainer.global_step == 1 and model.compile_training, "the compiled forward fell back to eager"
    assert model._compiled_net is not None and np.isfinite(float(trainer.callback_metrics["train/loss"]))
    # the checkpoint's tensors are the eager net's (no torch.compile wrapper names), and they moved
    keys = list(model.state_dict())
    assert not any("_orig_mod" in k for k in keys) and all(not k.startswith("_compiled") for k in keys)
    after = model.net.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before if k.endswith("weight"))
    assert model._compiled_net._orig_mod is model.net  # one set of parameters: the optimiser's


class _FakeCompilerError(torch._dynamo.exc.TorchDynamoException):
    pass


def _compile_raising(error: Exception):
    def fake_compile(net, *a, **k):
        def call(*args, **kwargs):
            raise error
        return call
    return fake_compile


def test_a_compiler_failure_trains_eagerly_and_says_so(tmp_path: Path, one_thread, monkeypatch, caplog) -> None:
    monkeypatch.setattr(torch, "compile", _compile_raising(_FakeCompilerError("no working C++ compiler found\nmore detail")))
    dm, model, trainer = build(compose_train(tmp_path, SMALL + ["model.compile_training=true"]))
    with caplog.at_level(logging.WARNING, logger="windowcount.models.lit_module"):
        trainer.fit(model, datamodule=dm)
    assert trainer.global_step == 1 and np.isfinite(float(trainer.callback_metrics["train/loss"]))
    assert not model.compile_training and model._compiled_net is None  # the broken wrapper is dropped
    msgs = [r.getMessage() for r in caplog.records if "compile_training" in r.getMessage()]
    assert len(msgs) == 1 and "no working C++ compiler" in msgs[0] and "more detail" not in msgs[0]


def test_an_error_that_is_not_the_compiler_s_is_not_hidden(tmp_path: Path, one_thread, monkeypatch) -> None:
    monkeypatch.setattr(torch, "compile", _compile_raising(ValueError("a bug in the network")))
    dm, model, trainer = build(compose_train(tmp_path, SMALL + ["model.compile_training=true"]))
    with pytest.raises(ValueError, match="a bug in the network"):
        trainer.fit(model, datamodule=dm)


def test_off_by_default_never_compiles(tmp_path: Path, one_thread, monkeypatch) -> None:
    def refuse(*a, **k):
        raise AssertionError("torch.compile called with model.compile_training false")

    monkeypatch.setattr(torch, "compile", refuse)
    dm, model, trainer = build(compose_train(tmp_path, SMALL))
    assert model.compile_training is False
    trainer.fit(model, datamodule=dm)
    assert trainer.global_step == 1 and model._compiled_net is None
