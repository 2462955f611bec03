"""One Hydra entry point per task of ``windowcount TASK key=value ...``; each only composes its
config (``conf/<task>.yaml``, shipped in the package) and calls its runner below. The top-level
``train.py``, ``evaluate.py`` and ``count.py`` of a checkout call these too."""
from __future__ import annotations

import os

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import hydra  # noqa: E402
from omegaconf import DictConfig  # noqa: E402

import windowcount  # noqa: E402,F401  (registers the config resolvers)

CONFIG_PATH = "pkg://windowcount.conf"


@hydra.main(config_path=CONFIG_PATH, config_name="train", version_base="1.3")
def train(cfg: DictConfig) -> float | None:
    from windowcount.pipelines.training import train as run_training

    metrics = run_training(cfg)
    metric = cfg.get("optimized_metric")
    return metrics.get(metric) if metric else None  # what sweepers (Optuna) optimise


@hydra.main(config_path=CONFIG_PATH, config_name="evaluate", version_base="1.3")
def evaluate(cfg: DictConfig) -> None:
    from windowcount.pipelines.evaluation import evaluate_from_config

    evaluate_from_config(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="count", version_base="1.3")
def count(cfg: DictConfig) -> None:
    from windowcount.pipelines.counting import run_count

    run_count(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="predict", version_base="1.3")
def predict(cfg: DictConfig) -> None:
    from windowcount.pipelines.predict import run_predict

    run_predict(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="synthetic", version_base="1.3")
def synthesize(cfg: DictConfig) -> None:
    from omegaconf import OmegaConf

    from windowcount.datasets.synthetic_frames import cmp_images_for
    from windowcount.synthetic.generator import generate_flights, generator_config

    if cfg.out is None:
        raise SystemExit("synthesize: give the output folder, e.g. out=DIR")
    d = OmegaConf.to_container(cfg, resolve=True)
    gen = generator_config({"facade": d["procedural"], "flight": d["flight"], "render": d["render"],
                            "cmp": d["cmp"], "source": d["facade"], "png_compression": d["png_compression"]})
    generate_flights(gen, d["out"], d["sequences"], d["seed"], progress=True, cmp_images=cmp_images_for(gen))


@hydra.main(config_path=CONFIG_PATH, config_name="export", version_base="1.3")
def export(cfg: DictConfig) -> None:
    from windowcount.pipelines.export import export_from_config

    export_from_config(cfg)


@hydra.main(config_path=CONFIG_PATH, config_name="stats", version_base="1.3")
def stats(cfg: DictConfig) -> None:
    import json

    from hydra.core.hydra_config import HydraConfig
    from hydra.utils import instantiate

    from windowcount.datasets.dataset_stats import dataset_stats

    ds = instantiate(cfg.data)
    print(json.dumps(dataset_stats(ds, HydraConfig.get().runtime.choices.get("data"))), flush=True)


@hydra.main(config_path=CONFIG_PATH, config_name="show", version_base="1.3")
def show(cfg: DictConfig) -> None:
    from hydra.utils import instantiate

    from windowcount.datasets.contact_sheet import contact_sheet, pick_indices, write_png_atomic

    ds = instantiate(cfg.data)
    if len(ds) == 0:
        raise SystemExit(f"show: dataset {ds!r} has no images")
    idx = pick_indices(len(ds), int(cfg.n), bool(cfg.shuffle), int(cfg.seed))
    print(write_png_atomic(cfg.out, contact_sheet([ds[i] for i in idx], int(cfg.cols), int(cfg.cell))))


TASKS = {"train": train, "evaluate": evaluate, "count": count, "predict": predict, "synthesize": synthesize,
         "export": export, "stats": stats, "show": show}
