"""Several datasets as one, with a sampling weight per source.

``CombinedDataset(root, split, parts={name: dataset config}, weights={name: w})``. Each part is
a dataset config (``_target_`` + keys) or an already built dataset. The combined ``split`` is
passed to every part; a part's relative ``root`` is taken under the combined ``root`` (so
``data.root=PATH`` moves them all). ``sample_weights()`` gives per-item weights such that a
weighted sampler draws from part ``s`` with probability ``w_s / sum(w)`` (within a part, items
keep that part's own relative weights). ``weights: null`` = in proportion to part size.
"""
from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from windowcount.datasets.base import require_dir
from windowcount.datasets.splits import check_split
from windowcount.structures import FacadeSample


def build_part(cfg: Any, root: Path, split: str) -> Any:
    """Instantiate one part config with the combined split and its root resolved under ``root``."""
    from hydra.utils import instantiate
    from omegaconf import DictConfig, OmegaConf

    if not isinstance(cfg, (Mapping, DictConfig)):
        return cfg  # already a dataset
    d = OmegaConf.to_container(cfg, resolve=True) if isinstance(cfg, DictConfig) else dict(cfg)
    if "_target_" not in d:
        raise ValueError(f"CombinedDataset: part config has no _target_: {d}")
    if "root" in d and d["root"] is None:
        pass  # a generated part (e.g. synthetic flights made on the fly) has no root
    else:
        part_root = Path(str(d.get("root", ".")))
        d["root"] = str(part_root if part_root.is_absolute() else root / part_root)
    d["split"] = split
    # The part builds its own children (a nested CombinedDataset resolves its parts' roots).
    d.setdefault("_recursive_", False)
    d.setdefault("_convert_", "all")
    return instantiate(d)


class CombinedDataset:  # a map-style dataset (len + getitem): DataLoader takes it; no torch import for evaluate
    """Concatenation of named parts with per-source sampling weights."""

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        parts: Mapping[str, Any] | None = None,
        weights: Mapping[str, float] | None = None,
        source: str = "combined",
    ) -> None:
        self.root = require_dir(root, "CombinedDataset")
        self.split = check_split(split, "CombinedDataset")
        self.source = source
        if not parts:
            raise ValueError("CombinedDataset: no parts given (expected parts: {name: dataset config})")
        self.names = list(parts)
        self.parts = [build_part(parts[n], self.root, self.split) for n in self.names]
        w = dict(weights) if weights is not None else None
        if w is not None:
            unknown = set(w) - set(self.names)
            missing = set(self.names) - set(w)
            if unknown or missing:
                raise ValueError(f"CombinedDataset: weights {sorted(w)} must name exactly the parts {self.names}")
            if any(float(v) < 0 for v in w.values()) or sum(float(v) for v in w.values()) <= 0:
                raise ValueError(f"CombinedDataset: weights must be >= 0 and not all 0, got {w}")
        self.weights = w
        self.offsets = np.cumsum([0] + [len(p) for p in self.parts])

    def __len__(self) -> int:
        return int(self.offsets[-1])

    def locate(self, i: int) -> tuple[int, int]:
        """(part index, index inside that part) of item ``i``."""
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for {n} images")
        i %= n
        k = int(np.searchsorted(self.offsets, i, side="right") - 1)
        return k, i - int(self.offsets[k])

    def __getitem__(self, i: int) -> FacadeSample:
        k, j = self.locate(i)
        return self.parts[k][j]

    def annotations(self, i: int) -> FacadeSample:
        k, j = self.locate(i)
        return self.parts[k].annotations(j)

    def part_of(self) -> np.ndarray:
        """(len,) index of the part each item comes from."""
        return np.repeat(np.arange(len(self.parts)), np.diff(self.offsets))

    def sample_weights(self) -> np.ndarray:
        """Per-item weights summing to 1; part ``s`` gets total ``w_s / sum(w)`` (empty parts 0)."""
        sizes = np.diff(self.offsets).astype(np.float64)
        if self.weights is None:
            share = sizes.copy()
        else:
            share = np.array([float(self.weights[n]) for n in self.names])
        share = np.where(sizes > 0, share, 0.0)
        if share.sum() <= 0:
            return np.zeros(len(self))
        share = share / share.sum()
        out = []
        for p, s in zip(self.parts, share):
            if len(p) == 0:
                continue
            inner = np.asarray(p.sample_weights(), np.float64)
            out.append(s * inner / inner.sum())
        return np.concatenate(out) if out else np.zeros(0)

    @property
    def skipped_images(self) -> list[str]:
        return [f for p in self.parts for f in getattr(p, "skipped_images", [])]

    def __repr__(self) -> str:
        inner = ", ".join(f"{n}={len(p)}" for n, p in zip(self.names, self.parts))
        return f"CombinedDataset(split={self.split!r}, {inner})"
