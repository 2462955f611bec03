"""One Hydra entry point per task of ``windowcount TASK key=value ...``: each composes its config
(``conf/<task>.yaml``, shipped in the package), checks its required input, and calls its
runner in ``windowcount.pipelines``. The checkout's ``train.py``, ``evaluate.py`` and
``count.py`` call these too."""
from __future__ import annotations

import os

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import hydra  # noqa: E402
from omegaconf import DictConfig, OmegaConf  # noqa: E402

import windowcount  # noqa: E402,F401  (registers the config resolvers)

CONFIG_PATH = "pkg://windowcount.conf"


def require(cfg: DictConfig, task: str, *keys: str) -> None:
    """A clear message (not a traceback) for a required key left out, and for a value that is no
    number, out of its range or too large (``pipelines.task_values``), before any work."""
    for key in keys:
        if OmegaConf.is_missing(cfg, key):
            raise SystemExit(f"{task}: give {key}=... (windowcount {task} --help lists the keys)")
    from windowcount.pipelines.task_values import check_values

    wrong = check_values(task, cfg)
    if wrong:
        raise SystemExit(wrong)


@hydra.main(config_path=CONFIG_PATH, config_name="train", version_base="1.3")
def train(cfg: DictConfig) -> float | None:
    from windowcount.pipelines.training import train as run_training

    metrics = run_training(cfg)
    metric = cfg.get("optimized_metric")
    return metrics.get(metric) if metric else None  # what sweepers (Optuna) optimise


@hydra.main(config_path=CONFIG_PATH, config_name="evaluate", version_base="1.3")
def evaluate(cfg: DictConfig) -> None:
    require(cfg, "evaluate")
    from windowcount.pipelines.evaluation import evaluate_from_config

    evaluate_from_config(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="calibrate", version_base="1.3")
def calibrate(cfg: DictConfig) -> None:
    require(cfg, "calibrate")
    from windowcount.pipelines.calibration import calibrate_from_config

    calibrate_from_config(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="count", version_base="1.3")
def count(cfg: DictConfig) -> None:
    require(cfg, "count", "sequence")
    from windowcount.pipelines.counting_pipeline import run_count

    run_count(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="predict", version_base="1.3")
def predict(cfg: DictConfig) -> None:
    require(cfg, "predict", "source")
    from windowcount.pipelines.predict import run_predict

    run_predict(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="synthetic", version_base="1.3")
def synthesize(cfg: DictConfig) -> None:
    require(cfg, "synthesize")
    from windowcount.pipelines.data_tools import run_synthesize

    run_synthesize(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="export", version_base="1.3")
def export(cfg: DictConfig) -> None:
    require(cfg, "export", "ckpt", "out")  # (its format checked there too)
    from windowcount.pipelines.export import export_from_config

    export_from_config(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="stats", version_base="1.3")
def stats(cfg: DictConfig) -> None:
    from hydra.core.hydra_config import HydraConfig

    from windowcount.pipelines.data_tools import run_stats

    run_stats(cfg, HydraConfig.get().runtime.choices.get("data"))


@hydra.main(config_path=CONFIG_PATH, config_name="show", version_base="1.3")
def show(cfg: DictConfig) -> None:
    require(cfg, "show")
    from windowcount.pipelines.data_tools import run_show

    run_show(cfg)


TASKS = {"train": train, "evaluate": evaluate, "calibrate": calibrate, "count": count, "predict": predict, "synthesize": synthesize,
         "export": export, "stats": stats, "show": show}
