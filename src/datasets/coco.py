"""COCO JSON detection files, the common exchange format.

``CocoDataset(root, split, ann_file)``: ``ann_file`` (relative to ``root`` unless absolute) is a
COCO object with ``images`` (``id``, ``file_name`` relative to ``root``, ``width``, ``height``),
``annotations`` (``image_id``, ``category_id``, ``bbox`` ``[x, y, w, h]`` pixels, optional
``segmentation``, ``iscrowd``) and ``categories``. Windows are the annotations of the category
named ``window`` (``category``, case-insensitive). The quad is the segmentation when it is a
single 4-point polygon (reordered into CORNER_ORDER), else the ``bbox``. ``iscrowd: 1`` ->
``ignore=True`` (neither a window to find nor a false positive).

Splits: if ``ann_file`` contains ``{split}`` (e.g. ``annotations/{split}.json``) each split is
its own file (``all``: the train/val/test files that exist); otherwise ``all`` is the whole file
and train/val/test are the seeded 70/10/20 split of its images by ``file_name``.

``ann_file`` may also be a list of files (each relative to ``root``): their images are pooled
(image ids are local to each file; a ``file_name`` in two files is an error naming both) and
the pool is split by the same seeded rule (``fractions``, ``seed``). LabelMeFacade uses this to
re-split its published train + test files (``conf/data/labelmefacade.yaml``).
"""
from __future__ import annotations

import json
import re
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path, PurePosixPath
from typing import Any

import numpy as np

from windowcount.datasets.base import FacadeDataset, Record, number_array
from windowcount.datasets.splits import hash_split
from windowcount.structures import boxes_to_quads, order_corners
from windowcount.text_io import read_text

EXPECTED_FORM = (
    'a COCO object {"images": [{"id", "file_name", "width", "height"}], "annotations": '
    '[{"image_id", "category_id", "bbox": [x, y, w, h], "segmentation"?, "iscrowd"?}], '
    '"categories": [{"id", "name"}]}'
)


def _load_json(path: Path) -> dict[str, Any]:
    text = read_text(path, expected=EXPECTED_FORM, max_bytes=None, error=ValueError)
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: malformed JSON at line {e.lineno}, column {e.colno} ({e.msg}); expected {EXPECTED_FORM}") from e
    except RecursionError:  # "[[[[..." nested deeper than the parser's stack
        raise ValueError(f"{path}: JSON nested too deeply; expected {EXPECTED_FORM}") from None
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise ValueError(f"{path}: unreadable JSON ({e}); expected {EXPECTED_FORM}") from None
    if not isinstance(doc, dict) or not all(isinstance(doc.get(k), list) for k in ("images", "annotations", "categories")):
        raise ValueError(f"{path}: needs 'images', 'annotations' and 'categories' lists; expected {EXPECTED_FORM}")
    return doc


def _is_id(value: object) -> bool:
    """A usable COCO id: a number or a string (a list or an object cannot key the images)."""
    return isinstance(value, (int, float, str)) and not isinstance(value, bool)


# ../x.jpg, /abs/x.jpg, C:\\x.jpg, \\\\server\\x.jpg: outside the dataset root
_WINDOWS_ABSOLUTE = re.compile(r"^(?:[A-Za-z]:)?[\\/]|^[A-Za-z]:")


def image_file_name(path: Path, k: int, name: str) -> str:
    """``images[k].file_name``, checked to stay inside the root; ValueError naming it otherwise."""
    if not name.strip():
        raise ValueError(f"{path}: images[{k}]: file_name is empty; expected a path relative to the dataset root")
    if "\0" in name:
        raise ValueError(f"{path}: images[{k}]: file_name {name!r} contains a NUL character; expected a path "
                         "relative to the dataset root")
    parts = PurePosixPath(name.replace("\\", "/")).parts
    if _WINDOWS_ABSOLUTE.match(name) or ".." in parts:
        raise ValueError(f"{path}: images[{k}]: file_name {name!r} is not inside the root; expected a path "
                         "relative to the dataset root, without '..' or a leading '/' or drive")
    return name


def _unordered_quad(path: Path, ann: dict[str, Any]) -> tuple[np.ndarray, bool]:
    """(4, 2) corners of one COCO annotation as written, and whether they are a polygon (to be
    put into CORNER_ORDER) rather than a bbox (already in order)."""
    aid = ann.get("id", "?")
    seg = ann.get("segmentation")
    if isinstance(seg, list) and len(seg) == 1 and isinstance(seg[0], list) and len(seg[0]) == 8:
        pts = number_array(seg[0])
        if pts is None:
            raise ValueError(f"{path}: annotation id {aid}: segmentation is not 8 numbers: {seg!r:.80}")
        with np.errstate(over="ignore"):  # beyond float32: inf, refused by check_quads naming the entry
            return pts.astype(np.float32).reshape(4, 2), True
    bbox = ann.get("bbox")
    box = number_array(bbox) if isinstance(bbox, list) else None  # a string would be read per character
    if box is None or box.shape != (4,):
        raise ValueError(
            f"{path}: annotation id {aid}: needs 'bbox': [x, y, w, h] (4 numbers; or a single 4-point polygon "
            f"'segmentation'), got bbox={bbox!r:.80}"
        )
    x, y, w, h = (float(v) for v in box)
    if w < 0 or h < 0:
        raise ValueError(f"{path}: annotation id {aid}: negative bbox width/height {bbox}")
    with np.errstate(over="ignore"):  # beyond float32: inf, refused by check_quads naming the entry
        return boxes_to_quads(np.array([x, y, x + w, y + h], np.float32))[0], False


def annotation_quads(path: Path, anns: list[dict[str, Any]]) -> np.ndarray:
    """(N, 4, 2) quads of COCO annotations: 4-point polygon segmentations (reordered into
    CORNER_ORDER, all in one call), else their bboxes."""
    raw = [_unordered_quad(path, a) for a in anns]
    q = np.asarray([r[0] for r in raw], np.float32).reshape(-1, 4, 2)
    poly = np.array([r[1] for r in raw], bool)
    if poly.any():
        with np.errstate(invalid="ignore", over="ignore"):  # inf corners: refused later by check_quads
            q[poly] = order_corners(q[poly])
    return q


class CocoDataset(FacadeDataset):
    """``CocoDataset(root, split, ann_file, category="window")``."""

    default_source = "coco"

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        ann_file: str | Sequence[str] = "annotations.json",
        category: str = "window",
        fractions: dict[str, float] | None = None,
        seed: int = 0,
        **kwargs,
    ) -> None:
        if isinstance(ann_file, (str, Path)):
            self.ann_file: str | list[str] = str(ann_file)
        elif isinstance(ann_file, Sequence) and ann_file and all(isinstance(f, (str, Path)) for f in ann_file):
            self.ann_file = [str(f) for f in ann_file]
            if any("{split}" in f for f in self.ann_file):
                raise ValueError(f"CocoDataset: ann_file list {self.ann_file}: a list of files is pooled and hash-split, "
                                 "so its entries cannot contain '{split}' (give one pattern string instead)")
        else:
            raise ValueError(f"CocoDataset: ann_file must be a file name or a non-empty list of file names "
                             f"(relative to root), got {ann_file!r:.80}")
        self.category = category
        self.fractions = None if fractions is None else dict(fractions)
        self.seed = int(seed)
        super().__init__(root, split, **kwargs)

    def _resolve(self, name: str) -> Path:
        p = Path(name).expanduser()
        return p if p.is_absolute() else self.root / p

    def _ann_path(self, split: str) -> Path:
        assert isinstance(self.ann_file, str)
        return self._resolve(self.ann_file.replace("{split}", split))

    def _load_records(self) -> list[Record]:
        if isinstance(self.ann_file, list):
            return self._read_pooled([self._resolve(f) for f in self.ann_file])
        if "{split}" in self.ann_file:
            splits = [self.split] if self.split != "all" else ["train", "val", "test"]
            files = [self._ann_path(s) for s in splits]
            if self.split == "all":
                files = [f for f in files if f.is_file()]
                if not files:
                    raise FileNotFoundError(f"CocoDataset: none of {[str(self._ann_path(s)) for s in splits]} exists")
            return [r for f in files for r in self._read(f, None)]
        return self._read(self._ann_path(self.split), self.split)

    def _read(self, path: Path, hash_split_name: str | None) -> list[Record]:
        entries = self._parse(path)
        names = sorted(entries) if hash_split_name is None else hash_split(list(entries), hash_split_name, self.fractions, self.seed)
        return self._build(path, names, entries)

    def _read_pooled(self, paths: list[Path]) -> list[Record]:
        """Images of several files as one pool, hash-split by file_name."""
        pool: dict[str, tuple[Path, dict[str, Any], list[dict[str, Any]]]] = {}
        for path in paths:
            for name, (im, anns) in self._parse(path).items():
                if name in pool:
                    raise ValueError(f"CocoDataset: file_name {name!r} is in both {pool[name][0]} and {path}; "
                                     "expected each image in one annotation file of the ann_file list")
                pool[name] = (path, im, anns)
        names = hash_split(list(pool), self.split, self.fractions, self.seed)
        out: list[Record] = []
        for path in paths:  # one pass per file keeps error messages naming the file
            mine = [n for n in names if pool[n][0] == path]
            out += self._build(path, mine, {n: pool[n][1:] for n in mine})
        return sorted(out, key=lambda r: r.image_path)

    def _parse(self, path: Path) -> dict[str, tuple[dict[str, Any], list[dict[str, Any]]]]:
        """file_name -> (image entry, its window annotations) of one file, validated."""
        if not path.is_file():
            raise FileNotFoundError(f"CocoDataset: annotation file {path} does not exist (set data.ann_file=FILE)")
        doc = _load_json(path)
        for k, c in enumerate(doc["categories"]):
            if not isinstance(c, dict):
                raise ValueError(f"{path}: categories[{k}]: expected an object {{\"id\", \"name\"}}, got {c!r:.60}")
        cats = [c for c in doc["categories"] if str(c.get("name", "")).strip().lower() == self.category.lower()]
        if not cats:
            names = [c.get("name") for c in doc["categories"]]
            raise ValueError(f"{path}: no category named {self.category!r} (categories: {names})")
        for c in cats:
            if not _is_id(c.get("id")):
                raise ValueError(f"{path}: category {c.get('name')!r}: 'id' must be an integer or a string, got {c.get('id')!r:.60}")
        cat_ids = {c.get("id") for c in cats}
        images: dict[Any, dict[str, Any]] = {}
        for k, im in enumerate(doc["images"]):
            if not isinstance(im, dict) or "id" not in im or not isinstance(im.get("file_name"), str):
                raise ValueError(f"{path}: images[{k}]: needs 'id' and 'file_name'; expected {EXPECTED_FORM}")
            if not _is_id(im["id"]):
                raise ValueError(f"{path}: images[{k}]: 'id' must be an integer or a string, got {im['id']!r:.60}")
            image_file_name(path, k, im["file_name"])
            images[im["id"]] = im
        per_image: dict[Any, list[dict[str, Any]]] = defaultdict(list)
        for k, ann in enumerate(doc["annotations"]):
            if not isinstance(ann, dict) or "image_id" not in ann:
                raise ValueError(f"{path}: annotations[{k}]: needs 'image_id'; expected {EXPECTED_FORM}")
            for key in ("image_id", "category_id"):
                if key in ann and not _is_id(ann[key]):
                    raise ValueError(f"{path}: annotations[{k}] (id {ann.get('id', '?')!r:.40}): {key!r} must be an "
                                     f"integer or a string, got {ann[key]!r:.60}")
            if ann.get("category_id") not in cat_ids:
                continue
            if ann.get("iscrowd", 0) not in (0, 1):  # also False/True; a string "0" would read as crowd
                raise ValueError(f"{path}: annotation id {ann.get('id', k)!r:.40}: 'iscrowd' must be 0 or 1, "
                                 f"got {ann.get('iscrowd')!r:.40}")
            if ann["image_id"] not in images:
                raise ValueError(f"{path}: annotation id {ann.get('id', k)}: image_id {ann['image_id']!r} is not in 'images'")
            per_image[ann["image_id"]].append(ann)
        by_name = {im["file_name"]: iid for iid, im in images.items()}
        if len(by_name) != len(images):
            raise ValueError(f"{path}: several images share a file_name")
        return {name: (images[iid], per_image.get(iid, [])) for name, iid in by_name.items()}

    def _build(self, path: Path, names: list[str],
               entries: dict[str, tuple[dict[str, Any], list[dict[str, Any]]]]) -> list[Record]:
        out: list[Record] = []
        for name in names:
            im, anns = entries[name]
            img_path = self.root / name
            size = self._image_size_or_skip(img_path)
            if size is None:
                continue
            if (im.get("height"), im.get("width")) not in ((None, None), size):
                self.problems.note("image width/height differ from the image file (the file's size is used)", img_path)
            quads = annotation_quads(path, anns)
            ignore = np.array([bool(a.get("iscrowd", 0)) for a in anns], bool)
            out.append(self._record(img_path, path, Path(name).stem, quads, ignore,
                                    [f"annotation id {a.get('id', '?')}" for a in anns], size))
        return out
