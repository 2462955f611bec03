"""``data=synthetic``: single frames of synthetic UAV flights as a window detection dataset.

Two ways to get the flights:
- ``root=DIR``: flights already written by ``windowcount synthesize out=DIR``; the
  flight folders are split train/val/test by :func:`windowcount.datasets.splits.hash_split` over their
  names (70/10/20).
- ``root=None`` (default): the flights are generated deterministically from ``seed`` into
  ``cache_dir`` on first use (``cache_dir/<key>/<split>-<n>/flight_NNNN``, key = hash of the generator
  settings) and read from there afterwards. Each split has its own seed stream, so train, val
  and test never share a facade.

Each frame is one :class:`FacadeSample`: every window that overlaps the frame, corners clamped
onto the image; ``ignore`` marks windows mostly outside the frame (``in_frame_fraction <
min_in_frame``) or mostly hidden by trees/poles (``occluded_fraction > max_occluded``).
"""
from __future__ import annotations

import dataclasses
import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np

from windowcount.datasets.base import FacadeDataset, Record
from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.splits import check_split, hash_split
from windowcount.synthetic.generator import GeneratorConfig, generate_flights, generator_config

SPLIT_STREAMS = {"train": 1001, "val": 1002, "test": 1003}
DEFAULT_SEQUENCES = {"train": 40, "val": 5, "test": 5}


def _config_key(cfg: GeneratorConfig, seed: int, n: int) -> str:
    text = json.dumps({"cfg": dataclasses.asdict(cfg), "seed": seed, "n": n, "v": 1}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


_CMP_IMAGES: dict[tuple[str, str], CmpFacade] = {}


def cmp_images_for(cfg: GeneratorConfig) -> CmpFacade | None:
    """The CMP dataset a ``facade=cmp`` generator draws from (read once per root and split);
    None for procedural facades."""
    if cfg.source != "cmp":
        return None
    key = (str(cfg.cmp.root), cfg.cmp.split)
    if key not in _CMP_IMAGES:
        _CMP_IMAGES[key] = CmpFacade(cfg.cmp.root, split=cfg.cmp.split)
    return _CMP_IMAGES[key]


def ensure_generated(cfg: GeneratorConfig, folder: Path, n: int, seed: int, stream: int) -> Path:
    """``folder`` holding ``n`` flights of a seed stream; generated (into a temporary sibling,
    then renamed, so a half-written cache is never read) when absent."""
    if (folder / "complete.json").is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".{folder.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    generate_flights(cfg, tmp, n, seed, stream=stream, cmp_images=cmp_images_for(cfg))
    (tmp / "complete.json").write_text(json.dumps({"flights": n, "seed": seed, "stream": stream}))
    try:
        os.rename(tmp, folder)
    except OSError:  # another process finished first
        shutil.rmtree(tmp, ignore_errors=True)
        if not (folder / "complete.json").is_file():
            raise
    return folder


class SyntheticFrames(FacadeDataset):
    """``SyntheticFrames(root=None, split="train", num_sequences=None, seed=0, cache_dir=...)``.

    num_sequences: flights of this split (int) or a dict per split; default 40/5/5.
    generator: overrides of the generator config (same keys as ``conf/synthetic.yaml``:
    ``procedural``, ``flight``, ``render``, ``cmp``, ``source``).
    frame_stride: use every k-th frame of a flight (neighbouring frames overlap a lot).
    """

    default_source = "synthetic"

    def __init__(
        self,
        root: str | Path | None = None,
        split: str = "train",
        num_sequences: int | dict | None = None,
        seed: int = 0,
        cache_dir: str | Path | None = None,
        generator: dict | None = None,
        frame_stride: int = 1,
        min_in_frame: float = 0.5,
        max_occluded: float = 0.6,
        fractions: dict | None = None,
        **kwargs,
    ) -> None:
        check_split(split, type(self).__name__)
        self.seed = int(seed)
        self.frame_stride = max(1, int(frame_stride))
        self.min_in_frame, self.max_occluded = float(min_in_frame), float(max_occluded)
        self.fractions = fractions
        self.generated = root is None
        if root is None:
            self.gen_cfg = generator_config(generator)
            if isinstance(num_sequences, dict):
                counts = {k: int(num_sequences.get(k, DEFAULT_SEQUENCES[k])) for k in DEFAULT_SEQUENCES}
            elif num_sequences is None:
                counts = dict(DEFAULT_SEQUENCES)
            else:
                counts = {k: int(num_sequences) for k in DEFAULT_SEQUENCES}
            self.counts = counts
            base = Path(cache_dir) if cache_dir is not None else Path(os.environ.get("TMPDIR", "/tmp")) / "synthetic_frames"
            key = _config_key(self.gen_cfg, self.seed, 0)
            root = base / key
            for s in (("train", "val", "test") if split == "all" else (split,)):
                ensure_generated(self.gen_cfg, root / f"{s}-{counts[s]}", counts[s], self.seed, SPLIT_STREAMS[s])
        super().__init__(root, split, **kwargs)

    def _flight_dirs(self) -> list[tuple[str, Path]]:
        if self.generated:
            splits = ("train", "val", "test") if self.split == "all" else (self.split,)
            out = []
            for s in splits:
                n = self.counts[s]
                folder = self.root / f"{s}-{n}"
                out += [(f"synthetic/{s}/flight_{i:04d}", folder / f"flight_{i:04d}") for i in range(n)]
            return out
        dirs = {p.name: p for p in sorted(self.root.iterdir()) if (p / "annotations.json").is_file()}
        if not dirs:
            raise FileNotFoundError(f"SyntheticFrames: no flight folders with annotations.json in {self.root}")
        return [(f"synthetic/{n}", dirs[n]) for n in hash_split(list(dirs), self.split, self.fractions, self.seed)]

    def _load_records(self) -> list[Record]:
        records: list[Record] = []
        for fid, d in self._flight_dirs():
            ann_path = d / "annotations.json"
            try:
                ann = json.loads(ann_path.read_text())
                w, h = (int(v) for v in ann["image_size"])
                frames = ann["frames"]
            except (OSError, ValueError, KeyError, TypeError) as e:
                raise ValueError(f"{ann_path}: not a synthetic flight annotation file ({type(e).__name__}: {e}); "
                                 "expected {image_size: [W, H], frames: [{image, windows: [...]}]}") from None
            for k, fr in enumerate(frames[:: self.frame_stride]):
                wins = fr.get("windows", [])
                try:
                    q = np.array([a["quad"] for a in wins], np.float32).reshape(-1, 4, 2)
                    ign = np.array([a["in_frame_fraction"] < self.min_in_frame or a["occluded_fraction"] > self.max_occluded
                                    for a in wins], bool)
                except (KeyError, ValueError, TypeError) as e:
                    raise ValueError(f"{ann_path}: frame {fr.get('image', k)}: bad window entry ({e}); expected "
                                     "{quad: [[x, y] x 4], in_frame_fraction, occluded_fraction}") from None
                if not np.isfinite(q).all():
                    raise ValueError(f"{ann_path}: frame {fr.get('image', k)}: non-finite corner coordinates")
                # truncated windows: corners clamped onto the image (the visible part)
                q = np.clip(q, 0, np.array([w, h], np.float32))
                records.append(Record(str(d / "images" / fr["image"]), str(ann_path), fid, q, ign.reshape(-1), (h, w)))
        return records
