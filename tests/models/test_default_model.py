"""The default model is named (``paths.default_model``), not found by sorting file names: a second
model file shipped beside it does not change what count / evaluate / predict / calibrate use."""
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

from windowcount.config import CONFIG_DIR
from windowcount.models.checkpoint import DEFAULT_MODEL_NAME, find_shipped_checkpoint, resolve_checkpoint
from windowcount.pipelines.evaluation import find_default_checkpoint


def _touch(d: Path, *names: str) -> None:
    for n in names:
        (d / n).write_bytes(b"x")


def test_named_model_wins_over_a_file_that_sorts_first(tmp_path):
    _touch(tmp_path, "a_paper_shufflenet.safetensors", DEFAULT_MODEL_NAME)
    assert find_shipped_checkpoint(tmp_path) == tmp_path / DEFAULT_MODEL_NAME
    assert resolve_checkpoint(None, tmp_path) == tmp_path / DEFAULT_MODEL_NAME
    # another name, relative to the folder or as a path
    assert find_shipped_checkpoint(tmp_path, "a_paper_shufflenet.safetensors") == tmp_path / "a_paper_shufflenet.safetensors"
    other = tmp_path / "elsewhere.safetensors"
    _touch(tmp_path, other.name)
    assert find_shipped_checkpoint(tmp_path / "missing_dir", str(other)) == other


def test_without_the_named_file_the_sorted_rule_applies(tmp_path):
    _touch(tmp_path, "last.ckpt", "epoch_003.ckpt")  # a training run's checkpoints/ folder
    assert find_shipped_checkpoint(tmp_path) == tmp_path / "epoch_003.ckpt"
    _touch(tmp_path, "z.safetensors")
    assert find_shipped_checkpoint(tmp_path, None) == tmp_path / "z.safetensors"  # safetensors before .ckpt
    assert find_shipped_checkpoint(tmp_path / "nothing") is None
    with pytest.raises(FileNotFoundError, match="no detector model in"):
        resolve_checkpoint(None, tmp_path / "nothing")


def test_the_config_names_the_shipped_model_and_the_tasks_follow_it(tmp_path):
    _touch(tmp_path, "a_first.safetensors", DEFAULT_MODEL_NAME, "b_other.safetensors")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        for task in ("count", "evaluate", "predict", "calibrate"):
            cfg = compose(task, overrides=[f"paths.checkpoint_dir={tmp_path}"])
            assert cfg.paths.default_model == DEFAULT_MODEL_NAME, task
        cfg = compose("evaluate", overrides=[f"paths.checkpoint_dir={tmp_path}"])
        assert find_default_checkpoint("auto", cfg.paths.checkpoint_dir, cfg.paths.default_model) == str(tmp_path / DEFAULT_MODEL_NAME)
        cfg = compose("evaluate", overrides=[f"paths.checkpoint_dir={tmp_path}", "paths.default_model=b_other.safetensors"])
        assert find_default_checkpoint("auto", cfg.paths.checkpoint_dir, cfg.paths.default_model) == str(tmp_path / "b_other.safetensors")
