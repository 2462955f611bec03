"""Strict reader for LabelMe JSON (zju TRAIN/JSON, IIIT-H).

A LabelMe file is an object ``{"imagePath": "...", "imageHeight": H, "imageWidth": W,
"shapes": [{"label": "window", "points": [[x, y], ...], "shape_type": "polygon"}, ...]}``.
"""
from __future__ import annotations

import json
from collections.abc import Callable
from typing import Any
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from windowcount.datasets.base import number_array
from windowcount.text_io import read_text

EXPECTED_FORM = (
    'a LabelMe JSON object {"imagePath": ..., "shapes": [{"label": "window", '
    '"points": [[x, y], ...], "shape_type": "polygon"|"rectangle"}, ...]}'
)


@dataclass
class LabelMeShape:
    index: int  # position in shapes[] (named in errors)
    label: str
    shape_type: str
    points: np.ndarray  # (K, 2) float32 pixels


@dataclass
class LabelMeFile:
    path: Path
    image_path: str | None
    size: tuple[int, int] | None  # (imageHeight, imageWidth) when the file states them
    shapes: list[LabelMeShape]


def read_labelme(path: str | Path, labels: tuple[str, ...] = ("window",)) -> LabelMeFile:
    """Parse a LabelMe file, keeping the shapes whose label (case-insensitive) is in ``labels``."""
    path = Path(path)
    text = read_text(path, expected=EXPECTED_FORM, max_bytes=None, error=ValueError)
    try:
        doc = json.loads(text)
    except RecursionError:  # "[[[[..." nested deeper than the parser's stack
        raise ValueError(f"{path}: JSON nested too deeply; expected {EXPECTED_FORM}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: malformed JSON at line {e.lineno}, column {e.colno} ({e.msg}); expected {EXPECTED_FORM}") from e
    except ValueError as e:  # e.g. an integer of more than 4300 digits
        raise ValueError(f"{path}: unreadable JSON ({e}); expected {EXPECTED_FORM}") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("shapes"), list):
        raise ValueError(f"{path}: no 'shapes' list; expected {EXPECTED_FORM}")
    size = None
    if isinstance(doc.get("imageHeight"), int) and isinstance(doc.get("imageWidth"), int):
        size = (int(doc["imageHeight"]), int(doc["imageWidth"]))
    wanted = {s.strip().lower() for s in labels}
    shapes: list[LabelMeShape] = []
    for k, sh in enumerate(doc["shapes"]):
        if not isinstance(sh, dict) or not isinstance(sh.get("label"), str):
            raise ValueError(f"{path}: shape {k}: expected an object with a string 'label'; file should be {EXPECTED_FORM}")
        label = sh["label"]
        if label.strip().lower() not in wanted:
            continue
        pts = sh.get("points")
        arr = number_array(pts)
        if arr is None or arr.ndim != 2 or arr.shape[1] != 2:
            raise ValueError(f"{path}: shape {k} ({label!r}): 'points' must be a list of [x, y] numbers, got {pts!r:.80}")
        with np.errstate(over="ignore"):  # beyond float32: inf, refused by check_quads naming the entry
            shapes.append(LabelMeShape(k, label, str(sh.get("shape_type") or "polygon"), arr.astype(np.float32)))
    image_path = doc.get("imagePath") if isinstance(doc.get("imagePath"), str) else None
    return LabelMeFile(path, image_path, size, shapes)


def read_labelme_folder(
    ds: Any,
    img_dir: Path,
    ann_files: list[Path],
    to_quads: Callable[[Path, LabelMeShape], np.ndarray],
    facade_id: Callable[[Path], str],
    labels: tuple[str, ...],
) -> list[Any]:
    """Records for LabelMe files whose images are in ``img_dir``.

    ``to_quads(file, shape) -> (4, 2) quad in CORNER_ORDER`` (raises naming file and shape);
    ``facade_id(image_path) -> str``. ``ds`` is the FacadeDataset being built.
    """
    from windowcount.datasets.base import find_image, index_images

    images = index_images(img_dir)
    out = []
    for ann in ann_files:
        lm = read_labelme(ann, labels)
        img = find_image(images, img_dir, ann.stem, ann, hint=lm.image_path)
        size = ds._image_size_or_skip(img)
        if size is None:
            continue
        if lm.size is not None and lm.size != size:
            ds.problems.note("imageHeight/imageWidth differ from the image file (the file's size is used)", ann)
        quads = np.asarray([to_quads(ann, sh) for sh in lm.shapes], np.float32).reshape(-1, 4, 2)
        out.append(ds._record(img, ann, facade_id(img), quads, None, [f"shape {sh.index}" for sh in lm.shapes], size))
    return out
