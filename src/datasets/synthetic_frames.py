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

Facades (``generator.source``): procedural, or photos of ``cmp``, ``spb`` or ``labelmefacade``
read by :func:`texture_images_for` (the loader and split of ``conf/data/<source>.yaml``). A
texture ``split: match`` takes each flight split's photos from the same split of the photo
dataset. Frames over spb / labelmefacade photos have ``complete_labels=False`` (their datasets
leave windows unlabelled; the flight's ``annotations.json`` says so) unless ``complete_labels``
is given.
"""
from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path

import numpy as np

from windowcount.datasets.base import FacadeDataset, Record
from windowcount.datasets.cmp import CmpFacade
from windowcount.datasets.coco import CocoDataset
from windowcount.datasets.splits import check_split, hash_split
from windowcount.datasets.yolo import YoloDataset
from windowcount.structures import FacadeSample
from windowcount.synthetic.generator import (
    MATCH_SPLIT, GeneratorConfig, config_key_fields, generate_flights, generator_config, image_source,
)

SPLIT_STREAMS = {"train": 1001, "val": 1002, "test": 1003}
DEFAULT_SEQUENCES = {"train": 40, "val": 5, "test": 5}


def _config_key(cfg: GeneratorConfig, seed: int, n: int) -> str:
    # config_key_fields: generator fields added later are left out while at their default, so
    # the key of an older config (and its cached flights) does not change
    text = json.dumps({"cfg": config_key_fields(cfg), "seed": seed, "n": n, "v": 1}, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()[:16]


# The photo datasets a generator can draw facades from: the reader and its keys, as in
# conf/data/<source>.yaml (a test checks that the splits agree), so that the photos of a texture
# split are exactly that split of the dataset.
TEXTURE_LOADERS: dict[str, tuple[type[FacadeDataset], dict]] = {
    "cmp": (CmpFacade, {}),
    "spb": (YoloDataset, {"source": "spb", "window_class": 0, "subset": "train", "split_mode": "hash",
                          "fractions": {"train": 0.7, "val": 0.1, "test": 0.2}, "seed": 0, "complete_labels": False}),
    "labelmefacade": (CocoDataset, {"source": "labelmefacade", "category": "window",
                                    "ann_file": ["annotations_train.json", "annotations_test.json"],
                                    "fractions": {"train": 0.75, "val": 0.10, "test": 0.15}, "seed": 0,
                                    "complete_labels": False}),
}

_TEXTURE_IMAGES: dict[tuple[str, str, str], FacadeDataset] = {}


def texture_split(split: str, flight_split: str | None) -> str:
    """The photo split a texture ``split`` setting means for flights of ``flight_split``:
    ``match`` -> the flights' split (train when there is none, as for ``synthesize``)."""
    if split == MATCH_SPLIT:
        return flight_split if flight_split in ("train", "val", "test") else "train"
    return check_split(split, "synthetic generator texture split (train|val|test|all|match)")


def texture_images_for(cfg: GeneratorConfig, flight_split: str | None = None) -> FacadeDataset | None:
    """The photo dataset a ``facade=cmp|spb|labelmefacade`` generator draws from, for flights of
    ``flight_split`` (read once per source, root and split); None for procedural facades."""
    if cfg.source == "procedural":
        return None
    src = image_source(cfg)
    if not str(src.root).strip():
        raise ValueError(f"facade={cfg.source}: no photo folder; set generator.{cfg.source}.root "
                         f"(e.g. ${{paths.data_dir}}/{'spb_facades' if cfg.source == 'spb' else cfg.source})")
    split = texture_split(src.split, flight_split)
    key = (cfg.source, str(src.root), split)
    if key not in _TEXTURE_IMAGES:
        cls, kw = TEXTURE_LOADERS[cfg.source]
        _TEXTURE_IMAGES[key] = cls(src.root, split=split, **kw)
    return _TEXTURE_IMAGES[key]


def ensure_generated(cfg: GeneratorConfig, folder: Path, n: int, seed: int, stream: int,
                     split: str | None = None) -> Path:
    """``folder`` holding ``n`` flights of a seed stream (of flight ``split``, which picks the
    photos of a ``match`` texture split); generated (into a temporary sibling, then renamed, so a
    half-written cache is never read) when absent."""
    if (folder / "complete.json").is_file():
        return folder
    folder.parent.mkdir(parents=True, exist_ok=True)
    tmp = folder.parent / f".{folder.name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    generate_flights(cfg, tmp, n, seed, stream=stream, cmp_images=texture_images_for(cfg, split))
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
    ``procedural``, ``flight``, ``render``, ``cmp``, ``spb``, ``labelmefacade``, ``source``).
    frame_stride: use every k-th frame of a flight (neighbouring frames overlap a lot).
    complete_labels: None (default) = per flight, from its ``annotations.json`` (false for flights
    over spb / labelmefacade photos); true / false = for every frame.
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
        complete_labels: bool | None = None,
        **kwargs,
    ) -> None:
        check_split(split, type(self).__name__)
        self.labels_override = complete_labels
        self.incomplete_flights: set[str] = set()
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
                ensure_generated(self.gen_cfg, root / f"{s}-{counts[s]}", counts[s], self.seed, SPLIT_STREAMS[s], s)
        super().__init__(root, split, complete_labels=complete_labels, **kwargs)
        if complete_labels is None:
            self.complete_labels = not self.incomplete_flights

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
                complete = ann.get("complete_labels", True)
            except (OSError, ValueError, KeyError, TypeError, AttributeError) as e:
                raise ValueError(f"{ann_path}: not a synthetic flight annotation file ({type(e).__name__}: {e}); "
                                 "expected {image_size: [W, H], frames: [{image, windows: [...]}]}") from None
            if not isinstance(complete, bool):
                raise ValueError(f"{ann_path}: complete_labels must be true or false, got {complete!r:.40}")
            if not complete:
                self.incomplete_flights.add(fid)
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

    def _sample(self, rec: Record, image) -> FacadeSample:
        s = super()._sample(rec, image)
        if self.labels_override is None:
            s.complete_labels = rec.facade_id not in self.incomplete_flights
        return s
