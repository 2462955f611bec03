"""Train the window detector:  python train.py [data=cmp] [model=shipped] [experiment=...]

Sweeps: python train.py -m model.backbone.width=0.5,1.0   |   python train.py -m hparams_search=optuna
See docs/detector.md.
"""
from __future__ import annotations

import os

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import src  # noqa: E402,F401  (registers the config resolvers)
from src.models.training import train  # noqa: E402


@hydra.main(config_path="conf", config_name="train", version_base="1.3")
def main(cfg: DictConfig) -> float | None:
    metrics = train(cfg)
    metric = cfg.get("optimized_metric")
    return metrics.get(metric) if metric else None


if __name__ == "__main__":
    main()
