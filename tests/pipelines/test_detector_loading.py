"""pipelines.detector_loading.predict_options: a task's predict: node as a detector's keyword
arguments, null keys left out (so a detector without a newer key, e.g. tta_scales, still runs)."""
from __future__ import annotations

from omegaconf import OmegaConf

from windowcount.pipelines.detector_loading import predict_options


def test_null_keys_are_left_out_and_lists_become_plain():
    node = OmegaConf.create({"long_side": None, "window_px": 40, "flip_tta": False, "tta_scales": [0.8, 1, 1.2],
                             "tiles": None, "score_threshold": 0.05})
    got = predict_options(node)
    assert got == {"window_px": 40, "flip_tta": False, "tta_scales": [0.8, 1, 1.2], "score_threshold": 0.05}
    assert type(got["tta_scales"]) is list  # not a ListConfig


def test_empty_and_plain_nodes():
    assert predict_options(OmegaConf.create({})) == {}
    assert predict_options(None) == {}
    assert predict_options({"tta_scales": None, "flip_tta": True}) == {"flip_tta": True}


def test_a_detector_without_the_key_runs_through_evaluate_defaults():
    from hydra import compose, initialize_config_dir

    from windowcount.config import CONFIG_DIR

    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=["ckpt=x.ckpt", "output_dir=out"])
    assert cfg.predict.tta_scales is None  # the default: off, and not passed on

    def predict(image, long_side=None, window_px=None, flip_tta=False, score_threshold=None):
        return window_px

    assert predict(None, **predict_options(cfg.predict)) == 40
