"""Evaluate window detectors: the paper's Tables I and II, metrics.json, PR curve, overlays.

python evaluate.py ckpt=PATH data=NAME [data.root=PATH] [data.split=test] [output_dir=DIR]
python evaluate.py ckpts.pretrained=A ckpts.trained=B data=cmp
(see docs/evaluation.md)
"""
from __future__ import annotations

import os

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import src  # noqa: E402,F401  (registers the config resolvers)
from src.eval.runner import evaluate_from_config  # noqa: E402


@hydra.main(config_path="conf", config_name="evaluate", version_base="1.3")
def main(cfg: DictConfig) -> None:
    evaluate_from_config(cfg)


if __name__ == "__main__":
    main()
