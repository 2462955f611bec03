"""zju_facade_jcst2020 (Li et al., JCST 2020), as published::

    ROOT/TRAIN/JSON/{images,annotation}   LabelMe, 4 points per window: left-top, left-bottom,
                                          right-bottom, right-top
    ROOT/TRAIN/XML/{images,annotation}    CMP-format XML (normalised rectangles, "window")
    ROOT/TEST/{images,annotation}         either format, by file extension

Annotation files share the image's stem. Splits: ``test`` = TEST; ``train``/``val`` = TRAIN/JSON
+ TRAIN/XML minus / only a seeded hold-out of ``val_fraction`` of it (files ranked by
``sha256("<seed>:<TRAIN/...relative stem>")``); ``val_fraction: 0`` trains on all of TRAIN as the
paper did (val is then empty); ``all`` = TRAIN + TEST. Each image is its own facade (id = stem).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from windowcount.datasets.base import FacadeDataset, Record, index_images
from windowcount.datasets.cmp import read_cmp_folder
from windowcount.datasets.labelme import LabelMeShape, read_labelme_folder
from windowcount.datasets.splits import hash_split
from windowcount.geometry import signed_polygon_area
from windowcount.structures import order_corners

# LabelMe order of the published files (left-top, left-bottom, right-bottom, right-top) ->
# CORNER_ORDER (top-left, top-right, bottom-right, bottom-left).
ZJU_TO_CORNER_ORDER = (0, 3, 2, 1)
PARTS = {"json": "TRAIN/JSON", "xml": "TRAIN/XML", "test": "TEST"}


class ZjuFacade(FacadeDataset):
    """``ZjuFacade(root, split, val_fraction=0.1, seed=0)``."""

    default_source = "zju"

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        val_fraction: float = 0.1,
        seed: int = 0,
        labels: tuple[str, ...] | list[str] = ("window",),
        xml_transposed: bool = True,
        **kwargs,
    ) -> None:
        if not 0.0 <= float(val_fraction) < 1.0:
            raise ValueError(f"ZjuFacade: val_fraction must be in [0, 1), got {val_fraction}")
        self.val_fraction = float(val_fraction)
        self.seed = int(seed)
        self.labels = tuple(labels)
        self.xml_transposed = bool(xml_transposed)
        super().__init__(root, split, **kwargs)

    def _to_quad(self, ann: Path, sh: LabelMeShape) -> np.ndarray:
        if len(sh.points) != 4:
            raise ValueError(
                f"{ann}: shape {sh.index} ({sh.label!r}): {len(sh.points)} points, expected exactly 4 [x, y] "
                f"in the order left-top, left-bottom, right-bottom, right-top"
            )
        q = sh.points[list(ZJU_TO_CORNER_ORDER)]
        if signed_polygon_area(q) <= 0:  # not the documented order: recover it from the geometry
            self.problems.note("windows not in the documented corner order (reordered by geometry)", ann)
            q = order_corners(q)[0]
        return q

    def _part_files(self, part: str) -> tuple[Path, Path, list[Path]]:
        base = self.root / PARTS[part]
        img_dir, ann_dir = base / "images", base / "annotation"
        if not img_dir.is_dir() or not ann_dir.is_dir():
            raise FileNotFoundError(
                f"ZjuFacade: {base} must hold images/ and annotation/ (expected ROOT/TRAIN/JSON, ROOT/TRAIN/XML "
                f"and ROOT/TEST, each with images/ and annotation/)"
            )
        exts = {"json": (".json",), "xml": (".xml",), "test": (".json", ".xml")}[part]
        anns = sorted(p for p in ann_dir.iterdir() if p.is_file() and p.suffix.lower() in exts)
        stems = {p.stem for p in anns}
        unannotated = [p for s, ps in index_images(img_dir).items() if s not in stems for p in ps]
        for p in unannotated:
            self.problems.note("images without an annotation file (not loaded)", p)
        return img_dir, ann_dir, anns

    def _read(self, img_dir: Path, anns: list[Path]) -> list[Record]:
        json_files = [a for a in anns if a.suffix.lower() == ".json"]
        xml_files = [a for a in anns if a.suffix.lower() == ".xml"]
        recs = read_labelme_folder(self, img_dir, json_files, self._to_quad, lambda p: p.stem, self.labels)
        recs += read_cmp_folder(self, img_dir, xml_files, self.labels, self.xml_transposed)
        return sorted(recs, key=lambda r: r.ann_path)

    def _load_records(self) -> list[Record]:
        out: list[Record] = []
        if self.split in ("train", "val", "all"):
            pool: dict[str, tuple[Path, Path]] = {}
            for part in ("json", "xml"):
                img_dir, _, anns = self._part_files(part)
                for a in anns:
                    pool[f"{PARTS[part]}/{a.stem}"] = (img_dir, a)
            fr = {"train": 1.0 - self.val_fraction, "val": self.val_fraction, "test": 0.0}
            names = hash_split(list(pool), "all" if self.split == "all" else self.split, fr, self.seed)
            by_dir: dict[Path, list[Path]] = {}
            for n in names:
                img_dir, a = pool[n]
                by_dir.setdefault(img_dir, []).append(a)
            for img_dir, anns in by_dir.items():
                out += self._read(img_dir, anns)
        if self.split in ("test", "all"):
            img_dir, _, anns = self._part_files("test")
            out += self._read(img_dir, anns)
        return out
