"""train.py: config composition, fast_dev_run, resume from last.ckpt, a learning test, CPU DDP."""
from __future__ import annotations

import importlib
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf

import windowcount  # noqa: F401
from windowcount.config import CONFIG_DIR, PROJECT_ROOT
from windowcount.models.detector import WindowDetector
from windowcount.models.checkpoint import export
from windowcount.pipelines.training import build, train
from tests.helpers.toy_data import TEST_CONF, ToyFacadeDataset, compose_train

MODELS = sorted(p.stem for p in (CONFIG_DIR / "model").glob("*.yaml"))
DATA = sorted(p.stem for p in (CONFIG_DIR / "data").glob("*.yaml"))


def _loader_exists(data_name: str) -> bool:
    # compose (not a plain yaml load) so configs built on another one's defaults count too
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"data={data_name}"])
    target = cfg.data.get("_target_")
    if not target:
        return False
    module = target.rsplit(".", 1)[0]
    return importlib.util.find_spec(module) is not None


@pytest.mark.parametrize("data", DATA)
@pytest.mark.parametrize("model", MODELS)
def test_every_data_and_model_config_composes(data: str, model: str, tmp_path: Path) -> None:
    assert _loader_exists(data), f"data={data}: its _target_ module does not exist"
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"data={data}", f"model={model}", f"output_dir={tmp_path}"])
    OmegaConf.resolve(cfg)
    assert cfg.trainer.max_epochs == cfg.model.epochs
    assert cfg.model.codec.stride == 4 and cfg.datamodule.augment.output_size == cfg.model.codec.input_long_side
    assert cfg.data.split == "train"
    assert "backbone" in cfg.model and "weights" in cfg.model.backbone  # model.backbone.weights=PATH


def test_experiment_trainer_and_search_configs_compose(tmp_path: Path) -> None:
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        for exp in sorted(p.stem for p in (CONFIG_DIR / "experiment").glob("*.yaml")):
            cfg = compose("train", overrides=[f"experiment={exp}", f"output_dir={tmp_path}"])
            assert cfg.task_name
        for tr in sorted(p.stem for p in (CONFIG_DIR / "trainer").glob("*.yaml")):
            cfg = compose("train", overrides=[f"trainer={tr}", f"output_dir={tmp_path}"])
            assert cfg.trainer._target_ == "lightning.pytorch.Trainer"
        cfg = compose("train", overrides=["hparams_search=optuna", f"output_dir={tmp_path}"], return_hydra_config=True)
        assert cfg.hydra.sweeper.direction == "maximize" and cfg.optimized_metric == "val/ap50"
        cfg = compose("train", overrides=["model=paper"])
        assert cfg.model.optim.milestones == [90, 110] and cfg.model.epochs == 120 and cfg.model.optim.lr == 1e-3


@pytest.mark.parametrize("precision", ["32-true", "bf16-mixed"])
def test_fast_dev_run(tmp_path: Path, one_thread, precision: str) -> None:
    cfg = compose_train(tmp_path, ["trainer.fast_dev_run=true", "logger=none", "callbacks=none", f"trainer.precision={precision}"])
    metrics = train(cfg)
    assert np.isfinite(metrics["train/loss"])
    assert {"val/ap50", "val/precision", "val/recall"} <= set(metrics)


def test_resume_from_last_ckpt_continues_the_step_count(tmp_path: Path, one_thread) -> None:
    common = ["trainer.limit_train_batches=2", "trainer.limit_val_batches=1", "data.n=4", "datamodule.samples_per_epoch=4"]
    cfg = compose_train(tmp_path, common + ["trainer.max_epochs=1"])
    _, _, trainer = _fit(cfg)
    last = tmp_path / "checkpoints" / "last.ckpt"
    assert last.is_file() and trainer.global_step == 2
    assert (tmp_path / "tensorboard").is_dir()
    ck = torch.load(last, map_location="cpu", weights_only=True)  # plain hparams: safe loading works
    assert ck["global_step"] == 2 and ck["epoch"] == 0
    cfg2 = compose_train(tmp_path, common + ["trainer.max_epochs=2", f"ckpt_path={last}"])
    _, _, trainer2 = _fit(cfg2)
    assert trainer2.global_step == 4 and trainer2.current_epoch == 2

    # The same checkpoint drives the inference API, in both its forms.
    det = WindowDetector.from_checkpoint(last)
    img = ToyFacadeDataset(n=1)[0].image
    d1 = det.predict(img)
    assert set(d1.sources) <= {"model"}
    assert isinstance(det.predict(img, flip_tta=True, long_side=128).scores, np.ndarray)
    with pytest.raises(ValueError, match="either long_side or scale"):
        det.predict(img, long_side=128, scale=0.5)
    # decoding keys can be overridden at load time; the model's others stay
    det_c = WindowDetector.from_checkpoint(last, codec={"score_threshold": 0.9, "nms_iou": None})
    assert det_c.codec.score_threshold == 0.9 and det_c.codec.nms_iou is None
    assert det_c.codec.input_long_side == det.codec.input_long_side
    with pytest.raises(ValueError, match="offset head"):  # this model has no offsets
        WindowDetector.from_checkpoint(last, codec={"decoder": "center"})
    shipped = export(last, tmp_path / "ship" / "model")
    assert shipped.with_suffix(".yaml").is_file() and shipped.stat().st_size < last.stat().st_size
    det2 = WindowDetector.from_checkpoint(shipped)
    x = torch.rand(1, 3, 64, 64)
    with torch.no_grad():
        a, b = det.net(x).heatmaps, det2.net(x).heatmaps
    torch.testing.assert_close(a, b, atol=0.05, rtol=0.05)  # float16 storage
    assert len(det2.predict_batch([img, img[..., 0], np.dstack([img, img[..., :1]])])) == 3


def test_init_from_loads_the_network_weights_with_a_fresh_schedule(tmp_path: Path, one_thread) -> None:
    common = ["trainer.limit_train_batches=2", "trainer.limit_val_batches=1", "data.n=4", "datamodule.samples_per_epoch=4", "trainer.max_epochs=1"]
    _, model, _ = _fit(compose_train(tmp_path / "a", common))
    shipped = export(tmp_path / "a" / "checkpoints" / "last.ckpt", tmp_path / "ship" / "model")
    for src_path in (tmp_path / "a" / "checkpoints" / "last.ckpt", shipped):
        _, model2, trainer2 = build(compose_train(tmp_path / "b", common + [f"init_from={src_path}"]))
        assert trainer2.global_step == 0
        for k, v in model.net.state_dict().items():
            torch.testing.assert_close(model2.net.state_dict()[k].float(), v.float(), atol=2e-3, rtol=2e-3)
    with pytest.raises(FileNotFoundError, match="init_from"):
        build(compose_train(tmp_path / "c", common + [f"init_from={tmp_path / 'missing.ckpt'}"]))


def test_init_from_partial_loads_the_backbone_under_a_new_neck(tmp_path: Path, one_thread) -> None:
    """init_strict=false: a trained backbone under an FPN neck + offset head (new layers keep
    their fresh init); strict loading of the same checkpoint is an error naming the option."""
    common = ["trainer.limit_train_batches=1", "trainer.limit_val_batches=1", "data.n=4", "datamodule.samples_per_epoch=4", "trainer.max_epochs=1"]
    _, model, _ = _fit(compose_train(tmp_path / "a", common))
    ckpt = tmp_path / "a" / "checkpoints" / "last.ckpt"
    fpn = common + ["model.head.neck=fpn", "model.head.offsets=true", f"init_from={ckpt}"]
    _, model2, _ = build(compose_train(tmp_path / "b", fpn + ["init_strict=false"]))
    src_sd, new_sd = model.net.state_dict(), model2.net.state_dict()
    for k, v in src_sd.items():
        if k.startswith("backbone."):
            torch.testing.assert_close(new_sd[k], v)
    assert any(k.startswith("fpn.") for k in new_sd) and any(k.startswith("offset_head.") for k in new_sd)
    with pytest.raises(ValueError, match="init_strict=false"):
        build(compose_train(tmp_path / "c", fpn))
    other = ["model.backbone.width=1.0", f"init_from={ckpt}", "init_strict=false"]  # a different backbone
    with pytest.raises(ValueError, match="backbone does not match"):
        build(compose_train(tmp_path / "d", common + other))


def _fit(cfg):
    dm, model, trainer = build(cfg)
    trainer.fit(model, datamodule=dm, ckpt_path=cfg.get("ckpt_path"))
    return dm, model, trainer




@pytest.mark.slow
def test_learns_to_find_windows_on_a_handful_of_images(tmp_path: Path, one_thread) -> None:
    """Overfit 6 drawn facades (validated on the same images): AP50 >= 0.9."""
    cfg = compose_train(
        tmp_path,
        [
            "datamodule.val_split=train", "datamodule.batch_size=6", "datamodule.samples_per_epoch=12",
            "datamodule.augment.rotate=3", "datamodule.augment.perspective_p=0", "datamodule.augment.affine_p=0.5",
            "datamodule.augment.scale=[0.9,1.1]", "datamodule.augment.blur_p=0", "datamodule.augment.color_p=0.3",
            "model.optim.lr=3e-3", "model.codec.center_threshold=0.3", "model.codec.score_threshold=0.1",
            "model.val_score_threshold=0.3", "trainer.max_epochs=80", "trainer.check_val_every_n_epoch=80",
            "logger=none", "callbacks=none",
        ],
    )
    metrics = train(cfg)
    assert metrics["val/ap50"] >= 0.9, metrics


def test_ddp_on_cpu_with_two_processes(tmp_path: Path) -> None:
    """trainer=ddp: Lightning relaunches train.py as 2 gloo processes; both finish one epoch."""
    out = tmp_path / "run"
    cmd = [
        sys.executable, str(PROJECT_ROOT / "train.py"), "trainer=ddp", "trainer.accelerator=cpu", "trainer.devices=2", "trainer.sync_batchnorm=false",
        "data=toy", f"hydra.searchpath=[file://{TEST_CONF}]", "data.n=4", "model=shufflenet_small", "model.head.channels=16",
        "model.codec.input_long_side=128", "datamodule.num_workers=0", "datamodule.batch_size=1", "datamodule.eval_batch_size=1",
        "trainer.max_epochs=1", "trainer.limit_train_batches=2", "trainer.limit_val_batches=1", "trainer.num_sanity_val_steps=0",
        "callbacks.progress_bar=null", "trainer.enable_progress_bar=false", "trainer.enable_model_summary=false", "logger=csv", f"hydra.run.dir={out}",
    ]
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT), "NO_ALBUMENTATIONS_UPDATE": "1", "OMP_NUM_THREADS": "1"}
    res = subprocess.run(cmd, cwd=PROJECT_ROOT, env=env, capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr[-3000:]
    ck = torch.load(out / "checkpoints" / "last.ckpt", map_location="cpu", weights_only=True)
    assert ck["global_step"] == 2  # each of the 2 processes ran 2 steps on its shard
    assert "world_size: 2" in res.stderr + res.stdout or "distributed_backend=gloo" in res.stderr + res.stdout


def _run_train_py(args: list[str], cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONPATH": str(PROJECT_ROOT), "NO_ALBUMENTATIONS_UPDATE": "1", "OMP_NUM_THREADS": "1"}
    base = [sys.executable, str(PROJECT_ROOT / "train.py"), "data=toy", f"hydra.searchpath=[file://{TEST_CONF}]", "data.n=2",
            "model=shufflenet_small", "model.head.channels=8", "model.codec.input_long_side=128", "datamodule.num_workers=0",
            "datamodule.batch_size=1", "datamodule.eval_batch_size=1", "trainer.accelerator=cpu", "trainer.fast_dev_run=true",
            "trainer.enable_model_summary=false", "logger=none", "callbacks=none", f"hydra.sweep.dir={cwd}/multirun"]
    flags = [a for a in args if a.startswith("-")]  # hydra wants its flags before the overrides
    base = base[:2] + flags + base[2:]
    return subprocess.run(base + [a for a in args if not a.startswith("-")], cwd=cwd, env=env, capture_output=True, text=True, timeout=300)


def test_basic_and_optuna_sweeps_run(tmp_path: Path) -> None:
    res = _run_train_py(["-m", "model.backbone.width=0.5,1.0"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    assert sorted(p.name for p in (tmp_path / "multirun").iterdir() if p.is_dir()) == ["0", "1"]
    res = _run_train_py(["hparams_search=optuna", "hydra.sweeper.n_trials=2", "hydra.sweeper.sampler.n_startup_trials=2",
                         f"hydra.sweep.dir={tmp_path}/optuna"], tmp_path)
    assert res.returncode == 0, res.stderr[-3000:]
    best = OmegaConf.load(tmp_path / "optuna" / "optimization_results.yaml")
    assert "best_params" in best and "best_value" in best


@pytest.mark.parametrize("experiment", ["combined", "paper_combined", "paper_source_finish"])
def test_combined_experiment_requires_the_source_weights(tmp_path: Path, experiment: str) -> None:
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("train", overrides=[f"experiment={experiment}", f"output_dir={tmp_path}", "logger=none", "callbacks=none"])
    with pytest.raises(ValueError, match="init_from"):
        build(cfg)


def test_paper_experiments_keep_the_paper_network_and_decoder(tmp_path: Path) -> None:
    # issue 16: both columns of Table I train model=paper unchanged (no added heads), decoded by tags
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        source = compose("train", overrides=["experiment=paper_source", f"output_dir={tmp_path}"])
        combined = compose("train", overrides=["experiment=paper_combined", f"output_dir={tmp_path}", "init_from=x.ckpt"])
    for cfg in (source, combined):
        assert cfg.model.name == "paper" and cfg.model.backbone.name == "shufflenet_v2" and cfg.model.backbone.width == 1.0
        assert cfg.model.head.neck == "none" and not cfg.model.head.offsets and cfg.model.codec.decoder == "corners"
    assert source.data.source == "rectified" and combined.data.source == "drone"
    # the ~2 h schedule trains on smaller crops (a multiple of the network's stride 32) and
    # validates at the codec's input size, which the exported model file keeps
    crop = source.datamodule.augment.output_size
    assert crop % 32 == 0 and crop < source.model.codec.input_long_side == 384
    assert source.datamodule.val_long_side is None
    assert combined.datamodule.augment.drone_p > 0 and source.datamodule.augment.drone_p == 0
    # its finishing stage: paper_source's recipe, the same network, on full crops at a lower rate
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        finish = compose("train", overrides=["experiment=paper_source_finish", f"output_dir={tmp_path}", "init_from=x.ckpt"])
    assert finish.model == {**source.model, "epochs": finish.model.epochs, "optim": finish.model.optim}
    assert finish.datamodule.augment.output_size == finish.model.codec.input_long_side == 384
    assert finish.model.optim.lr < source.model.optim.lr and finish.data == source.data
    assert max(finish.model.optim.milestones) < finish.model.epochs  # the schedule fits the run
    assert finish.model.epochs % finish.trainer.check_val_every_n_epoch == 0  # the last epoch is validated
    # what stopped the fine-tune forgetting the source (issue 16): a slower backbone, half the draws on
    # the rectified photos, every weight naming one of data=drone's parts
    assert combined.model.optim.backbone_lr_scale < 1 and source.model.optim.backbone_lr_scale == 1
    weights = combined.data.weights
    assert set(weights) == set(combined.data.parts) and sum(weights.values()) == pytest.approx(1.0)
    assert weights.cmp + weights.spb >= 0.5


def test_paper_experiments_decode_as_the_shipped_paper_file(tmp_path: Path) -> None:
    # a reproduced run validates and exports with the decoding chosen on val for the shipped file
    from windowcount.models.checkpoint import read_model_config

    shipped = read_model_config(PROJECT_ROOT / "checkpoints" / "paper_shufflenet.safetensors")["codec"]
    keys = ("tag_threshold", "center_threshold", "peak_threshold", "weak_peak_threshold", "distance_weight", "missing_corner", "decoder")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        for overrides in (["experiment=paper_source"], ["experiment=paper_combined", "init_from=x.ckpt"],
                          ["experiment=paper_source_finish", "init_from=x.ckpt"]):
            codec = compose("train", overrides=[*overrides, f"output_dir={tmp_path}"]).model.codec
            assert {k: codec[k] for k in keys} == {k: shipped[k] for k in keys}, overrides


@pytest.mark.parametrize("flags, expected", [(["avx2", "fma"], "32-true"), (["avx2", "avx512_bf16"], "bf16-mixed")])
def test_trainer_precision_auto_becomes_what_the_cpu_runs_fast(tmp_path: Path, monkeypatch, flags, expected) -> None:
    # the paper experiments ask for auto: bf16 autocast is 2.6x faster on CPUs with it, far slower where emulated
    import windowcount.hardware as hw

    monkeypatch.setattr(hw, "cpu_flags", lambda cpuinfo=None: list(flags))
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    _, _, trainer = build(compose_train(tmp_path, ["trainer.precision=auto", "logger=none", "callbacks=none"]))
    assert trainer.precision == expected
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        for exp in ("paper_source", "paper_combined", "paper_source_finish"):
            assert compose("train", overrides=[f"experiment={exp}", f"output_dir={tmp_path}"]).trainer.precision == "auto"
