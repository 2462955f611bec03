"""A tiny in-test facade dataset: grids of dark windows with light frames drawn with numpy.

Follows the shared dataset interface (``root``, ``split``, ``annotations``, ``sample_weights``)
so the datamodule and ``train.py`` can use it through a ``data=`` config; nothing is read from
disk (``root`` is ignored).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np
from hydra import compose, initialize_config_dir
from omegaconf import DictConfig

from windowcount.config import CONFIG_DIR
from windowcount.structures import FacadeSample, boxes_to_quads

_SPLIT_SEED = {"train": 0, "val": 1000, "test": 2000, "all": 0}


def draw_facade(rng: np.random.Generator, h: int, w: int, window_width: float) -> tuple[np.ndarray, np.ndarray]:
    wall = rng.integers(150, 220, 3)
    img = np.empty((h, w, 3), np.uint8)
    img[:] = wall
    img = np.clip(img.astype(np.int16) + rng.integers(-12, 13, (h, w, 1)), 0, 255).astype(np.uint8)
    ww = window_width * rng.uniform(0.85, 1.15)
    wh = ww * rng.uniform(1.1, 1.6)
    pitch_x, pitch_y = ww * rng.uniform(1.6, 2.2), wh * rng.uniform(1.5, 2.0)
    x0, y0 = rng.uniform(6, pitch_x - ww), rng.uniform(6, pitch_y - wh)
    xs = np.arange(x0, w - ww - 4, pitch_x)
    ys = np.arange(y0, h - wh - 4, pitch_y)
    gx, gy = np.meshgrid(xs, ys)
    boxes = np.stack([gx.ravel(), gy.ravel(), gx.ravel() + ww, gy.ravel() + wh], 1).astype(np.float32)
    frame = rng.integers(230, 256, 3)
    glass = rng.integers(20, 80, 3)
    yy, xx = np.mgrid[0:h, 0:w] + 0.5
    for x1, y1, x2, y2 in boxes:  # a few dozen windows per image: drawing, not a hot path
        outer = (xx >= x1) & (xx < x2) & (yy >= y1) & (yy < y2)
        inner = (xx >= x1 + 3) & (xx < x2 - 3) & (yy >= y1 + 3) & (yy < y2 - 3)
        img[outer] = frame
        img[inner] = glass
    return img, boxes_to_quads(boxes)


class ToyFacadeDataset:
    def __init__(self, root: str = "", split: str = "train", n: int = 6, height: int = 256, width: int = 256,
                 window_width: float = 30.0, seed: int = 0) -> None:
        if split not in _SPLIT_SEED:
            raise ValueError(f"split {split!r}: expected train|val|test|all")
        self.root, self.split, self.n = root, split, n
        self.h, self.w, self.window_width = height, width, window_width
        self.seed = seed + _SPLIT_SEED[split]

    def __len__(self) -> int:
        return self.n

    def __getitem__(self, i: int) -> FacadeSample:
        if not 0 <= i < self.n:
            raise IndexError(i)
        img, quads = draw_facade(np.random.default_rng(self.seed + i), self.h, self.w, self.window_width)
        return FacadeSample(img, quads, f"toy/{self.split}/{i}.png", "toy", f"toy{i}")

    def annotations(self, i: int) -> FacadeSample:
        s = self[i]
        s.image = np.zeros((0, 0, 3), np.uint8)
        return s

    def sample_weights(self) -> np.ndarray:
        return np.ones(self.n)


# ----------------------------------------------------------------------------- train.yaml on toy data
TEST_CONF = Path(__file__).resolve().parent / "conf"

# Toy images 256 px, windows 30 px, no rescale: what the network sees is what it is scored on.
TOY_OVERRIDES = [
    "data=toy",
    f"hydra.searchpath=[file://{TEST_CONF}]",
    "model=shufflenet_small",
    "model.codec.input_long_side=256",
    "datamodule.augment.window_width=[30,30]",
    "datamodule.num_workers=0",
    "datamodule.batch_size=2",
    "datamodule.eval_batch_size=2",
    "trainer.accelerator=cpu",
    "trainer.num_sanity_val_steps=0",
    "trainer.enable_model_summary=false",
]


def compose_train(output_dir: Path, overrides: list[str]) -> DictConfig:
    """``train.yaml`` composed for the toy dataset, writing under ``output_dir``."""
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose("train", overrides=TOY_OVERRIDES + [f"output_dir={output_dir}"] + list(overrides))
