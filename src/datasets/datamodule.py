"""LightningDataModule over any ``data=`` config (a dataset class with the shared interface).

Training items are augmented square crops with their encoded targets (made in the workers);
validation/test items are whole images letterboxed like at inference, with their annotations,
so validation decodes and scores exactly what ``WindowDetector.predict`` would.
"""
from __future__ import annotations

from typing import Any

import lightning as L
import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from torch.utils.data import DataLoader, Dataset, WeightedRandomSampler

from windowcount.datasets.base import instantiate_dataset
from windowcount.datasets.augment import AugmentConfig, TrainAugment
from windowcount.codec.window_codec import CodecConfig, encode
from windowcount.codec.letterbox import apply_letterbox, make_letterbox, to_rgb3
from windowcount.structures import FacadeSample


class TrainingSet(Dataset):
    """Augmented crops + encoded targets: image (3, S, S) uint8, the arrays of ``codec.encode``
    (``labelled_region`` included) and ``complete`` (a bool scalar, ``sample.complete_labels``:
    whether an unlabelled place may be trained as background).

    Ignore-flagged windows are dropped before augmenting (the augmentation's rescale reads the
    windows it is given, so passing them would change the crops of existing recipes) and are
    therefore not part of ``labelled_region``."""

    def __init__(self, base: Dataset, augment: TrainAugment, codec: CodecConfig) -> None:
        self.base, self.augment, self.codec = base, augment, codec

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int) -> dict[str, torch.Tensor]:
        sample = self.base[i]
        keep = ~sample.ignore
        # torch's RNG is seeded per worker by Lightning (seed_everything(workers=True)), so the
        # augmentation stream is reproducible.
        rng = np.random.default_rng(int(torch.randint(0, 2**31 - 1, (1,)).item()))
        img, quads, vis = self.augment(to_rgb3(sample.image), sample.quads[keep], rng)
        s = img.shape[0] // self.codec.stride
        t = encode(quads, s, s, self.codec, vis)
        return {"image": torch.from_numpy(img).permute(2, 0, 1).contiguous(), **{k: torch.from_numpy(v) for k, v in t.items()},
                "complete": torch.tensor(bool(sample.complete_labels))}


class EvalSet(Dataset):
    """Whole images letterboxed to ``long_side`` + their annotations (image dropped)."""

    def __init__(self, base: Dataset, codec: CodecConfig, long_side: int | None = None) -> None:
        self.base, self.codec = base, codec
        self.long_side = long_side or codec.input_long_side

    def __len__(self) -> int:
        return len(self.base)

    def __getitem__(self, i: int) -> dict[str, Any]:
        sample = self.base[i]
        img = to_rgb3(sample.image)
        lb = make_letterbox(img.shape[0], img.shape[1], self.long_side, self.codec.pad_multiple)
        ann = FacadeSample(np.zeros((0, 0, 3), np.uint8), sample.quads, sample.path, sample.source, sample.facade_id, sample.ignore, sample.complete_labels)
        return {"image": torch.from_numpy(apply_letterbox(img, lb)).permute(2, 0, 1), "letterbox": lb, "annotation": ann}


def collate_eval(items: list[dict[str, Any]]) -> dict[str, Any]:
    """Pad images right/bottom to the batch's largest (decoding only undoes the scale)."""
    h = max(it["image"].shape[1] for it in items)
    w = max(it["image"].shape[2] for it in items)
    images = torch.zeros((len(items), 3, h, w), dtype=torch.uint8)
    for k, it in enumerate(items):
        images[k, :, : it["image"].shape[1], : it["image"].shape[2]] = it["image"]
    return {"image": images, "letterbox": [it["letterbox"] for it in items], "annotation": [it["annotation"] for it in items]}


class FacadeDataModule(L.LightningDataModule):
    """``data``: the ``cfg.data`` node (instantiated per split with ``split=...``)."""

    def __init__(
        self,
        data: DictConfig | dict,
        codec: dict | None = None,
        augment: dict | None = None,
        batch_size: int = 8,
        eval_batch_size: int = 4,
        num_workers: int = 2,
        train_split: str = "train",
        val_split: str = "val",
        test_split: str = "test",
        weighted_sampling: bool = True,
        samples_per_epoch: int | None = None,
        val_long_side: int | None = None,
        pin_memory: bool = False,
    ) -> None:
        super().__init__()
        self.data_cfg = data if isinstance(data, DictConfig) else OmegaConf.create(data)
        self.codec = CodecConfig.from_dict(codec)
        self.augment_cfg = AugmentConfig.from_dict(augment)
        size = self.augment_cfg.output_size
        # the network's maps must match the encoded targets: a crop the padding would change breaks the loss
        if isinstance(size, bool) or not isinstance(size, int) or size <= 0 or size % self.codec.pad_multiple:
            raise ValueError(f"datamodule.augment.output_size = {size!r}: expected a positive multiple of "
                             f"codec.pad_multiple ({self.codec.pad_multiple}), e.g. 256 or 384")
        self.batch_size, self.eval_batch_size, self.num_workers = batch_size, eval_batch_size, num_workers
        self.splits = {"train": train_split, "val": val_split, "test": test_split}
        self.weighted_sampling, self.samples_per_epoch = weighted_sampling, samples_per_epoch
        self.val_long_side, self.pin_memory = val_long_side, pin_memory
        self.datasets: dict[str, Dataset] = {}

    def make_dataset(self, split: str) -> Dataset:
        return instantiate_dataset(self.data_cfg, "train", split=split)

    def setup(self, stage: str | None = None) -> None:
        wanted = {"fit": ("train", "val"), "validate": ("val",), "test": ("test",), "predict": ("test",)}.get(stage or "fit", ("train", "val"))
        for key in wanted:
            if key not in self.datasets:
                self.datasets[key] = self.make_dataset(self.splits[key])
                if len(self.datasets[key]) == 0:
                    raise ValueError(f"data config {self.data_cfg.get('_target_')}: split {self.splits[key]!r} is empty")

    def _loader_kwargs(self) -> dict[str, Any]:
        return dict(num_workers=self.num_workers, pin_memory=self.pin_memory, persistent_workers=self.num_workers > 0)

    def train_dataloader(self) -> DataLoader:
        base = self.datasets["train"]
        ds = TrainingSet(base, TrainAugment(self.augment_cfg), self.codec)
        n = self.samples_per_epoch or len(base)
        if self.weighted_sampling and hasattr(base, "sample_weights"):
            weights = np.asarray(base.sample_weights(), np.float64)
            if len(weights) != len(base):
                raise ValueError(f"sample_weights(): {len(weights)} weights for {len(base)} items")
            sampler = WeightedRandomSampler(torch.from_numpy(weights), num_samples=n, replacement=True)
            return DataLoader(ds, batch_size=self.batch_size, sampler=sampler, drop_last=len(base) >= self.batch_size, **self._loader_kwargs())
        return DataLoader(ds, batch_size=self.batch_size, shuffle=True, drop_last=len(base) >= self.batch_size, **self._loader_kwargs())

    def _eval_loader(self, key: str) -> DataLoader:
        ds = EvalSet(self.datasets[key], self.codec, self.val_long_side)
        return DataLoader(ds, batch_size=self.eval_batch_size, shuffle=False, collate_fn=collate_eval, **self._loader_kwargs())

    def val_dataloader(self) -> DataLoader:
        return self._eval_loader("val")

    def test_dataloader(self) -> DataLoader:
        return self._eval_loader("test")
