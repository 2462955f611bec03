"""YOLO txt labels: ``ROOT/images/SUBSET/*.jpg`` + ``ROOT/labels/SUBSET/<stem>.txt``.

One object per line, ``class cx cy w h`` normalised to [0, 1] (an axis-aligned box), or
``class x1 y1 x2 y2 x3 y3 x4 y4`` normalised (a quad in any order, as YOLO-OBB writes it).
Only lines whose class is ``window_class`` are windows. An image without a label file has no
objects (the YOLO convention; counted in a warning). Each image is its own facade.

Splits: ``split_mode: hash`` (default) splits the one ``subset`` folder with
:func:`windowcount.datasets.splits.hash_split` (70/10/20, seed 0); ``split_mode: folders`` reads
``images/<split>`` (``all``: every ``train``/``val``/``test`` folder present).
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from windowcount.datasets.base import IMAGE_EXTS, FacadeDataset, Record, index_images
from windowcount.datasets.splits import hash_split
from windowcount.structures import boxes_to_quads, order_corners
from windowcount.text_io import read_text

EXPECTED_LINE = "'class cx cy w h' (5 numbers, coordinates normalised to [0, 1]) or 'class x1 y1 ... x4 y4' (9 numbers)"


def read_yolo_txt(path: str | Path, window_class: int) -> tuple[np.ndarray, list[int]]:
    """Normalised (N, 4, 2) quads in CORNER_ORDER for ``window_class`` and their line numbers."""
    path = Path(path)
    quads: list[np.ndarray] = []
    lines: list[int] = []
    text = read_text(path, expected=f"lines {EXPECTED_LINE}", max_bytes=None, error=ValueError)
    for ln, raw in enumerate(text.splitlines(), start=1):
        parts = raw.split()
        if not parts:
            continue
        if len(parts) not in (5, 9):
            raise ValueError(f"{path}: line {ln}: {len(parts)} fields in {raw.strip()!r}, expected {EXPECTED_LINE}")
        try:
            cls_f = float(parts[0])
            vals = np.array([float(v) for v in parts[1:]], np.float32)
        except ValueError:
            raise ValueError(f"{path}: line {ln}: not numbers: {raw.strip()!r}, expected {EXPECTED_LINE}") from None
        if not math.isfinite(cls_f) or cls_f != int(cls_f) or cls_f < 0:  # (int(nan) would raise bare)
            raise ValueError(f"{path}: line {ln}: class {parts[0]!r} is not a non-negative integer, expected {EXPECTED_LINE}")
        if int(cls_f) != window_class:
            continue
        if len(vals) == 4:
            cx, cy, w, h = vals
            if w < 0 or h < 0:
                raise ValueError(f"{path}: line {ln}: negative width/height in {raw.strip()!r}, expected {EXPECTED_LINE}")
            quads.append(boxes_to_quads(np.array([cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2]))[0])
        else:
            quads.append(order_corners(vals.reshape(4, 2))[0])
        lines.append(ln)
    return np.asarray(quads, np.float32).reshape(-1, 4, 2), lines


class YoloDataset(FacadeDataset):
    """``YoloDataset(root, split, window_class=0, subset="train", split_mode="hash")``."""

    default_source = "yolo"

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        window_class: int = 0,
        subset: str = "train",
        split_mode: str = "hash",
        images_dir: str = "images",
        labels_dir: str = "labels",
        fractions: dict[str, float] | None = None,
        seed: int = 0,
        **kwargs,
    ) -> None:
        if split_mode not in ("hash", "folders"):
            raise ValueError(f"YoloDataset: split_mode must be 'hash' or 'folders', got {split_mode!r}")
        self.window_class = int(window_class)
        self.subset = subset
        self.split_mode = split_mode
        self.images_dir, self.labels_dir = images_dir, labels_dir
        self.fractions = None if fractions is None else dict(fractions)
        self.seed = int(seed)
        super().__init__(root, split, **kwargs)

    def _folders(self) -> list[str]:
        if self.split_mode == "hash":
            return [self.subset]
        if self.split != "all":
            return [self.split]
        return [s for s in ("train", "val", "test") if (self.root / self.images_dir / s).is_dir()]

    def _load_records(self) -> list[Record]:
        out: list[Record] = []
        for sub in self._folders():
            img_dir = self.root / self.images_dir / sub
            lbl_dir = self.root / self.labels_dir / sub
            if not img_dir.is_dir():
                raise FileNotFoundError(f"YoloDataset: image folder {img_dir} does not exist (expected ROOT/{self.images_dir}/{sub}/)")
            images = index_images(img_dir, IMAGE_EXTS)
            dup = [s for s, ps in images.items() if len(ps) > 1]
            if dup:
                raise ValueError(f"YoloDataset: {img_dir}: several images share a stem: {dup[:5]}")
            # a label whose image is gone (renamed, or another extension) would drop out silently
            if lbl_dir.is_dir():
                for txt in sorted(lbl_dir.glob("*.txt")):
                    if txt.stem not in images and txt.name != "classes.txt":
                        self.problems.note("label files without an image (not loaded)", txt)
            stems = list(images)
            if self.split_mode == "hash":
                stems = hash_split(stems, self.split, self.fractions, self.seed)
            for stem in stems:
                img = images[stem][0]
                txt = lbl_dir / f"{stem}.txt"
                if txt.is_file():
                    quads_n, lines = read_yolo_txt(txt, self.window_class)
                else:
                    self.problems.note("images without a label file (no objects)", img)
                    quads_n, lines = np.zeros((0, 4, 2), np.float32), []
                size = self._image_size_or_skip(img)
                if size is None:
                    continue
                h, w = size
                out.append(self._record(img, txt, stem, quads_n * np.array([w, h], np.float32), None,
                                        [f"line {ln}" for ln in lines], size))
        return out
