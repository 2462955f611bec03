"""Exact resume: last.ckpt every epoch and on SIGTERM / Ctrl+C, written atomically; a bad
ckpt_path stops with a message naming the file."""
from __future__ import annotations

import errno
import os
import signal
import subprocess
import sys
from pathlib import Path

import lightning as L
import pytest
import torch

from tests.helpers.toy_data import TEST_CONF, compose_train
from windowcount.config import PROJECT_ROOT
from windowcount.pipelines.training import build, train

# A small toy run: 128 px inputs, a narrow head, no logger (the LR monitor needs one).
TINY = ["data.n=4", "datamodule.samples_per_epoch=4", "model.head.channels=8", "model.codec.input_long_side=128",
        "datamodule.augment.window_width=[12,30]", "datamodule.batch_size=1", "datamodule.eval_batch_size=1",
        "trainer.limit_val_batches=1", "logger=none", "callbacks.lr_monitor=null", "callbacks.progress_bar=null",
        "trainer.enable_progress_bar=false"]




def _load(path: Path) -> dict:
    return torch.load(path, map_location="cpu", weights_only=True)


class SignalAtStep(L.Callback):
    """Used inside the trained process: sends it ``signum`` as training batch ``step`` starts,
    the way `kill` or a cluster's time limit would."""

    def __init__(self, step: int, signum: int = int(signal.SIGTERM)) -> None:
        self.step, self.signum = step, signum

    def on_train_batch_start(self, trainer: L.Trainer, pl_module: L.LightningModule, batch: object, batch_idx: int) -> None:
        if trainer.global_step == self.step:
            os.kill(os.getpid(), self.signum)


def test_last_ckpt_follows_every_epoch_when_the_metric_stops_improving(tmp_path: Path, one_thread) -> None:
    # score_threshold 1: no detection passes, val/ap50 is 0 every epoch, so only epoch 0 is "best"
    common = TINY + ["trainer.limit_train_batches=2", "model.codec.score_threshold=1.0"]
    _, _, trainer = _fit(compose_train(tmp_path / "a", common + ["trainer.max_epochs=3"]))
    ckpts = tmp_path / "a" / "checkpoints"
    last = _load(ckpts / "last.ckpt")
    assert trainer.global_step == 6 and last["global_step"] == 6 and last["epoch"] == 2
    best = sorted(p.name for p in ckpts.glob("epoch*.ckpt"))
    assert best == ["epoch000-ap50_0.000.ckpt"]  # the best-by-val checkpoint works as before
    assert not [p for p in ckpts.iterdir() if p.name.startswith(".")]  # no temporary files left
    # resuming the finished run's last state adds exactly one epoch
    _, _, trainer2 = _fit(compose_train(tmp_path / "b", common + ["trainer.max_epochs=4", f"ckpt_path={ckpts / 'last.ckpt'}"]))
    assert trainer2.global_step == 8 and trainer2.current_epoch == 4


def test_sigterm_mid_epoch_saves_the_step_and_resume_finishes_the_run(tmp_path: Path, one_thread) -> None:
    """train.py gets SIGTERM during epoch 1 (4 batches an epoch): it stops after that batch with
    last.ckpt at global step 6 and a message; resuming reaches step 8 like an uninterrupted run."""
    run = tmp_path / "killed"
    common = TINY + ["trainer.limit_train_batches=4", "trainer.max_epochs=2"]
    cmd = [sys.executable, str(PROJECT_ROOT / "train.py"), "data=toy", f"hydra.searchpath=[file://{TEST_CONF}]",
           "model=shufflenet_small", "datamodule.num_workers=0", "trainer.accelerator=cpu", "trainer.num_sanity_val_steps=0",
           "trainer.enable_model_summary=false", *common, f"hydra.run.dir={run}",
           f"+callbacks.kill._target_={__name__}.SignalAtStep", "+callbacks.kill.step=5"]
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT), "NO_ALBUMENTATIONS_UPDATE": "1", "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode != 0, res.stderr[-3000:]  # a stopped run is no success (a scheduler requeues it)
    assert "Traceback" not in res.stderr and "ckpt_path=" in res.stderr, res.stderr[-3000:]
    last = run / "checkpoints" / "last.ckpt"
    ck = _load(last)
    assert ck["global_step"] == 6 and ck["epoch"] == 1, (ck["global_step"], ck["epoch"])

    _, _, trainer = _fit(compose_train(tmp_path / "resumed", common + [f"ckpt_path={last}"]))
    assert trainer.global_step == 8 and trainer.current_epoch == 2
    assert _load(tmp_path / "resumed" / "checkpoints" / "last.ckpt")["global_step"] == 8


def test_ctrl_c_stops_after_the_batch_with_last_ckpt(tmp_path: Path, one_thread) -> None:
    cfg = compose_train(tmp_path, TINY + ["trainer.limit_train_batches=3", "trainer.max_epochs=2",
                                          f"+callbacks.kill._target_={__name__}.SignalAtStep", "+callbacks.kill.step=4",
                                          f"+callbacks.kill.signum={int(signal.SIGINT)}"])
    before = signal.getsignal(signal.SIGINT)
    with pytest.raises(SystemExit, match="ckpt_path="):
        train(cfg)
    assert signal.getsignal(signal.SIGINT) is before  # restored after the run
    ck = _load(tmp_path / "checkpoints" / "last.ckpt")
    assert ck["global_step"] == 5 and ck["epoch"] == 1


def test_a_failed_checkpoint_write_leaves_the_previous_file(tmp_path: Path, monkeypatch) -> None:
    _, _, trainer = build(compose_train(tmp_path, TINY))
    io = trainer.strategy.checkpoint_io  # what trainer.save_checkpoint writes with
    final = tmp_path / "checkpoints" / "last.ckpt"
    io.save_checkpoint({"step": 1, "w": torch.zeros(4)}, final)

    # A temporary file on another filesystem: renames across folders fail (EXDEV), so a move
    # becomes a copy, and the copy dies (disk full). Renames within a folder still work.
    real_rename, real_replace = os.rename, os.replace

    def across_filesystems(real):
        def rename(src, dst, *args, **kwargs):
            if Path(src).resolve().parent != Path(dst).resolve().parent:
                raise OSError(errno.EXDEV, "Invalid cross-device link", str(src), None, str(dst))
            return real(src, dst, *args, **kwargs)
        return rename

    def disk_full(*args, **kwargs):
        raise OSError(errno.ENOSPC, "No space left on device")

    with monkeypatch.context() as m:
        m.setattr(os, "rename", across_filesystems(real_rename))
        m.setattr(os, "replace", across_filesystems(real_replace))
        m.setattr(os, "sendfile", disk_full)
        try:
            io.save_checkpoint({"step": 2, "w": torch.ones(4)}, final)
        except OSError:
            pass
    assert _load(final)["step"] in (1, 2)  # the old or the new checkpoint, complete

    # The write itself fails half-way: the previous checkpoint stays, no temporary file is left.
    real_save = torch.save

    def save_half(obj, f, *args, **kwargs):
        f.write(b"PK\x03\x04 half a checkpoint")
        raise OSError(errno.ENOSPC, "No space left on device")

    before = _load(final)["step"]
    with monkeypatch.context() as m:
        m.setattr(torch, "save", save_half)
        with pytest.raises(OSError):
            io.save_checkpoint({"step": 3, "w": torch.ones(4)}, final)
    assert torch.save is real_save and _load(final)["step"] == before
    assert sorted(p.name for p in final.parent.iterdir()) == ["last.ckpt"]


def test_a_bad_ckpt_path_names_the_file(tmp_path: Path) -> None:
    empty = tmp_path / "empty.ckpt"
    empty.write_bytes(b"")
    with pytest.raises(SystemExit, match=r"empty\.ckpt.*0 bytes"):
        train(compose_train(tmp_path / "a", TINY + [f"ckpt_path={empty}"]))

    good = tmp_path / "good.ckpt"
    torch.save({"state_dict": {"w": torch.zeros(1000)}, "loops": {}, "optimizer_states": [], "global_step": 1}, good)
    cut = tmp_path / "cut.ckpt"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(SystemExit, match=r"cut\.ckpt.*(truncated|cannot be read)"):
        train(compose_train(tmp_path / "b", TINY + [f"ckpt_path={cut}"]))

    weights = tmp_path / "weights.ckpt"  # a model file, not a training state: points to init_from
    torch.save({"state_dict": {"w": torch.zeros(2)}}, weights)
    with pytest.raises(SystemExit, match=r"weights\.ckpt.*init_from"):
        train(compose_train(tmp_path / "c", TINY + [f"ckpt_path={weights}"]))
    shipped = tmp_path / "model.safetensors"
    shipped.write_bytes(b"{}")
    with pytest.raises(SystemExit, match=r"model\.safetensors.*init_from"):
        train(compose_train(tmp_path / "e", TINY + [f"ckpt_path={shipped}"]))
    with pytest.raises(SystemExit, match=r"missing\.ckpt"):
        train(compose_train(tmp_path / "d", TINY + [f"ckpt_path={tmp_path / 'missing.ckpt'}"]))


def _fit(cfg):
    dm, model, trainer = build(cfg)
    trainer.fit(model, datamodule=dm, ckpt_path=cfg.get("ckpt_path"))
    return dm, model, trainer


# ----------------------------------------------------------------------------- optimizer and schedule
_PROBED: dict[str, dict] = {}  # tag -> the optimizer / scheduler state a run started training with


class ProbeTrainingState(L.Callback):
    """Records, as training starts (after Lightning restored ``ckpt_path``), the optimizer's and
    the LR scheduler's state under ``tag`` in ``_PROBED``."""

    def __init__(self, tag: str) -> None:
        self.tag = tag

    def on_train_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        import copy

        _PROBED[self.tag] = {"optimizer": copy.deepcopy(trainer.optimizers[0].state_dict()),
                             "scheduler": copy.deepcopy(trainer.lr_scheduler_configs[0].scheduler.state_dict()),
                             "epoch": trainer.current_epoch, "step": trainer.global_step}


class SameDataEachEpoch(L.Callback):
    """Seeds the RNGs the training data is drawn with by the epoch (``seed + epoch``), just before
    that epoch's batches are drawn, so that a resumed epoch sees the batches the uninterrupted
    run saw (train.py does not restore the data order, by design: docs/detector.md). The first
    epoch of a run draws its first batches when fit starts (before ``on_train_epoch_start``), so it
    is seeded in ``setup``, by ``first_epoch`` (the epoch the run starts at)."""

    def __init__(self, seed: int = 1234, first_epoch: int = 0) -> None:
        self.seed, self.first_epoch, self._started = seed, first_epoch, False

    def setup(self, trainer: L.Trainer, pl_module: L.LightningModule, stage: str) -> None:
        L.seed_everything(self.seed + self.first_epoch, workers=True, verbose=False)

    def on_train_epoch_start(self, trainer: L.Trainer, pl_module: L.LightningModule) -> None:
        assert self._started or trainer.current_epoch == self.first_epoch
        if self._started:  # the loader's iterator for this epoch is made after this hook
            L.seed_everything(self.seed + trainer.current_epoch, workers=True, verbose=False)
        self._started = True


def _assert_same_optimizer_state(got: dict, want: dict, atol: float = 0.0) -> None:
    assert got["param_groups"] == want["param_groups"]  # lr, betas, initial_lr, params ...
    assert sorted(got["state"]) == sorted(want["state"]) and len(want["state"]) > 0
    for k, st in want["state"].items():
        assert sorted(got["state"][k]) == sorted(st) == ["exp_avg", "exp_avg_sq", "step"], k
        for name, v in st.items():
            torch.testing.assert_close(got["state"][k][name], v, atol=atol, rtol=0 if atol == 0 else 1e-5,
                                       msg=lambda m: f"param {k} {name}: {m}")


def test_resume_restores_the_optimizer_and_schedule_and_continues_like_one_run(tmp_path: Path, one_thread) -> None:
    """train(ckpt_path=last.ckpt) restores Adam's moments and step counts and the LR schedule as
    saved (not a fresh Adam / schedule), and 1 epoch + 1 resumed epoch ends with the weights of 2
    epochs straight. The schedule decays at epoch 1 (milestones [1]) so that it matters."""
    common = TINY + ["trainer.limit_train_batches=2", "model.optim.milestones=[1]", "model.optim.gamma=0.1",
                     f"+callbacks.same_data._target_={__name__}.SameDataEachEpoch"]

    def probe(tag: str) -> list[str]:
        return [f"+callbacks.probe._target_={__name__}.ProbeTrainingState", f"+callbacks.probe.tag={tag}"]

    train(compose_train(tmp_path / "first", common + ["trainer.max_epochs=1"] + probe("first")))
    last = tmp_path / "first" / "checkpoints" / "last.ckpt"
    saved = _load(last)
    assert saved["global_step"] == 2 and saved["epoch"] == 0
    train(compose_train(tmp_path / "resumed", common + ["trainer.max_epochs=2", f"ckpt_path={last}",
                                                        "+callbacks.same_data.first_epoch=1"] + probe("resumed")))
    train(compose_train(tmp_path / "straight", common + ["trainer.max_epochs=2"] + probe("straight")))

    # what the resumed run started its 2nd epoch with is what last.ckpt holds
    got = _PROBED["resumed"]
    assert (got["epoch"], got["step"]) == (1, 2)
    fresh = _PROBED["first"]["optimizer"]  # a fresh Adam: no moments yet
    assert fresh["state"] == {} and fresh["param_groups"][0]["lr"] == pytest.approx(1e-3)
    _assert_same_optimizer_state(got["optimizer"], saved["optimizer_states"][0])
    assert all(int(s["step"]) == 2 for s in got["optimizer"]["state"].values())
    assert got["optimizer"]["param_groups"][0]["lr"] == pytest.approx(1e-4)  # decayed at the milestone
    assert got["scheduler"] == saved["lr_schedulers"][0]
    assert got["scheduler"]["last_epoch"] == 1 and got["scheduler"]["_last_lr"] == [pytest.approx(1e-4)]
    assert _PROBED["first"]["scheduler"]["last_epoch"] == 0

    # 1 + 1 epochs end where 2 epochs straight end: weights, Adam's state, the schedule
    a = _load(tmp_path / "resumed" / "checkpoints" / "last.ckpt")
    b = _load(tmp_path / "straight" / "checkpoints" / "last.ckpt")
    assert (a["global_step"], a["epoch"]) == (b["global_step"], b["epoch"]) == (4, 1)
    assert sorted(a["state_dict"]) == sorted(b["state_dict"])
    moved = 0
    for k, v in b["state_dict"].items():
        torch.testing.assert_close(a["state_dict"][k], v, atol=1e-7, rtol=1e-5, msg=lambda m: f"{k}: {m}")
        moved += k in saved["state_dict"] and v.is_floating_point() and not torch.equal(v, saved["state_dict"][k])
    assert moved > 0  # the 2nd epoch changed the weights
    _assert_same_optimizer_state(a["optimizer_states"][0], b["optimizer_states"][0], atol=1e-7)
    assert a["lr_schedulers"] == b["lr_schedulers"] and b["lr_schedulers"][0]["last_epoch"] == 2


def test_a_loss_driven_to_nan_stops_with_the_step_not_exit_0(tmp_path: Path, one_thread) -> None:
    """A learning rate that drives the loss to NaN ends with an error naming the step (issue 33)."""
    cfg = compose_train(tmp_path, [*TINY, "trainer.max_epochs=3", "model.optim.lr=1e12"])
    with pytest.raises(SystemExit, match=r"^train: the loss is (nan|inf) at epoch \d+, global step \d+ \(batch \d+, "
                                         r"learning rate .*\): a learning rate too high"):
        train(cfg)


def test_init_from_another_network_names_both(tmp_path: Path) -> None:
    from windowcount.config import CHECKPOINT_DIR

    cfg = compose_train(tmp_path, [*TINY, f"+init_from={CHECKPOINT_DIR / 'paper_shufflenet.safetensors'}"])
    with pytest.raises(ValueError, match=r"init_from .*paper_shufflenet.safetensors: network mismatch \(its network is paper \(shufflenet_v2 backbone\), "
                                         r"this run's \S+ .*tensors of another shape"):
        build(cfg)
