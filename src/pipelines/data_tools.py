"""The data tasks: ``synthesize`` (render flights), ``stats`` (one JSON line), ``show`` (a contact sheet)."""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from omegaconf import DictConfig, OmegaConf


def run_synthesize(cfg: DictConfig) -> list[Path]:
    """Flights from a composed ``conf/synthetic.yaml``; the photo facades (``facade=cmp|spb|labelmefacade``)
    are read here."""
    from windowcount.datasets.synthetic_frames import texture_images_for
    from windowcount.synthetic.generator import generate_flights, generator_config

    if cfg.out is None:
        raise SystemExit("synthesize: give the output folder, e.g. out=DIR")
    d = OmegaConf.to_container(cfg, resolve=True)
    gen = generator_config({"facade": d["procedural"], "flight": d["flight"], "render": d["render"],
                            "cmp": d["cmp"], "spb": d["spb"], "labelmefacade": d["labelmefacade"],
                            "source": d["facade"], "png_compression": d["png_compression"]})
    return generate_flights(gen, d["out"], d["sequences"], d["seed"], progress=True, cmp_images=texture_images_for(gen))


def run_stats(cfg: DictConfig, dataset_name: str | None) -> dict[str, Any]:
    """Print and return the statistics of ``cfg.data`` (annotations only, nothing written)."""
    from windowcount.datasets.base import instantiate_dataset
    from windowcount.datasets.dataset_stats import dataset_stats

    stats = dataset_stats(instantiate_dataset(cfg.data, "stats"), dataset_name)
    print(json.dumps(stats), flush=True)
    return stats


def run_show(cfg: DictConfig) -> Path:
    """A contact sheet of ``cfg.n`` images of ``cfg.data`` with their windows, written to ``cfg.out``."""
    from windowcount.datasets.base import instantiate_dataset
    from windowcount.datasets.contact_sheet import contact_sheet, pick_indices
    from windowcount.image_io import write_image_atomic

    ds = instantiate_dataset(cfg.data, "show")
    if len(ds) == 0:
        raise SystemExit(f"show: dataset {ds!r} has no images")
    idx = pick_indices(len(ds), int(cfg.n), bool(cfg.shuffle), int(cfg.seed))
    out = write_image_atomic(cfg.out, contact_sheet([ds[i] for i in idx], int(cfg.cols), int(cfg.cell)), order="rgb")
    print(out)
    return Path(out)
