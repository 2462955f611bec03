"""What every annotated-image dataset shares: the record index, lazy RGB image reading,
corner validation, and the bad-input policy (error naming the file, or warn + count).

A subclass only turns its files into :class:`Record` objects (``_load_records``); annotations
are parsed once at construction so a malformed file fails before training starts, images are
decoded in ``__getitem__`` only.
"""
from __future__ import annotations

import warnings
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from windowcount.datasets.splits import check_split
from windowcount.image_io import (  # noqa: F401  (the datasets' names for them)
    IMAGE_EXTS, ImageTooLarge, TruncatedImage, decode_rgb, image_size, read_rgb,
)
from windowcount.geometry import signed_polygon_area
from windowcount.structures import FacadeSample

BAD_IMAGE_POLICIES = ("warn", "error")
# Windows of (near) zero area (a click without a drag, a box with w = 0): "warn" keeps them with a
# counted warning (the published CMP count of 12,222 includes one 0x0 point), "skip" drops them,
# "error" raises naming the file and the entry.
ZERO_AREA_POLICIES = ("warn", "skip", "error")
ZERO_AREA_PX2 = 1e-3  # |area| below this many square pixels counts as zero
# Corners at most this fraction of the image width/height outside the image are clipped onto
# it (annotation tools let a click land a pixel or two past the border); farther is an error.
DEFAULT_CLIP_TOLERANCE = 0.02


class DatasetWarning(UserWarning):
    """Something was skipped or repaired while reading a dataset (always with a count)."""


@dataclass
class Record:
    """One image of a dataset, its windows already in pixels and CORNER_ORDER."""

    image_path: str
    ann_path: str  # the file the windows came from (named in errors)
    facade_id: str
    quads: np.ndarray  # (N, 4, 2) float32
    ignore: np.ndarray  # (N,) bool
    size: tuple[int, int]  # (height, width) of the image file


def number_array(value: object) -> np.ndarray | None:
    """float64 array of a JSON number or (nested, rectangular) list of numbers; None when an item
    is not a number: strings ("12") or booleans, which numpy would silently convert, a ragged
    list, or an integer too large for a float."""
    def numbers(v: object) -> bool:
        if isinstance(v, (list, tuple)):
            return all(numbers(x) for x in v)
        return isinstance(v, (int, float)) and not isinstance(v, bool)

    if not numbers(value):
        return None
    try:
        return np.asarray(value, dtype=np.float64)
    except (ValueError, OverflowError):
        return None


def instantiate_dataset(node: Any, task: str, **kwargs: Any) -> Any:
    """``hydra.utils.instantiate(node, **kwargs)`` of a dataset config; a dataset that cannot be
    read (missing folder, bad layout) stops with ``SystemExit("TASK: <the reader's message>")``
    rather than Hydra's "Error in call to target" wrapped around it."""
    from hydra.errors import InstantiationException
    from hydra.utils import instantiate

    try:
        return instantiate(node, **kwargs)
    except InstantiationException as e:
        cause = e.__cause__
        if isinstance(cause, (FileNotFoundError, NotADirectoryError, ValueError)):
            raise SystemExit(f"{task}: {cause.args[0] if cause.args else cause}") from None
        raise


def require_dir(path: str | Path, what: str) -> Path:
    p = Path(str(path)).expanduser()
    if not p.is_dir():
        raise FileNotFoundError(f"{what}: root folder {str(p)!r} does not exist; set data.root=PATH, or "
                                f"paths.data_dir=DIR (default: the FACADE_DATA_DIR environment variable) to the folder "
                                f"that holds {p.name}/ (looked in {p.parent})")
    return p


def index_images(folder: Path, exts: Sequence[str] = IMAGE_EXTS) -> dict[str, list[Path]]:
    """stem -> image files with that stem in ``folder`` (one listing, not one stat per lookup)."""
    exts = tuple(e.lower() for e in exts)
    out: dict[str, list[Path]] = defaultdict(list)
    if folder.is_dir():
        for p in sorted(folder.iterdir()):
            if p.is_file() and p.suffix.lower() in exts:
                out[p.stem].append(p)
    return out


def find_image(images: dict[str, list[Path]], folder: Path, stem: str, ann_path: Path, hint: str | None = None) -> Path:
    """The image of an annotation file: ``hint`` (e.g. LabelMe ``imagePath``) if it is there,
    else the single image with the annotation's stem; a clear error otherwise."""
    if hint:
        cand = folder / Path(str(hint).replace("\\", "/")).name
        if cand.is_file():
            return cand
    found = images.get(stem, [])
    if len(found) == 1:
        return found[0]
    if not found:
        raise FileNotFoundError(
            f"{ann_path}: no image for this annotation in {folder} "
            f"(looked for {stem}.<image extension>" + (f" and {hint!r}" if hint else "") + ")"
        )
    raise ValueError(f"{ann_path}: several images share the stem {stem!r}: {[p.name for p in found]}")


class ProblemLog:
    """Counts repaired/skipped things per kind and reports them as one warning each."""

    def __init__(self, dataset: str) -> None:
        self.dataset = dataset
        self.files: dict[str, list[str]] = defaultdict(list)

    def note(self, kind: str, file: str | Path) -> None:
        self.files[kind].append(str(file))

    def count(self, kind: str) -> int:
        return len(self.files.get(kind, []))

    def report(self) -> None:
        for kind, files in self.files.items():
            eg = ", ".join(files[:3]) + (", ..." if len(files) > 3 else "")
            warnings.warn(f"{self.dataset}: {kind}: {len(files)} (e.g. {eg})", DatasetWarning, stacklevel=3)


def check_quads(
    quads: np.ndarray,
    size: tuple[int, int],
    where: str | Path,
    entries: Sequence[object],
    tolerance: float,
    log: ProblemLog,
) -> np.ndarray:
    """Validate (N, 4, 2) pixel quads against an image of ``size`` = (h, w).

    Non-finite corners or corners farther than ``tolerance`` * width/height outside the image
    raise ValueError naming the file and the entry; nearer ones are clipped onto the image and
    counted in ``log``.
    """
    q = np.asarray(quads, dtype=np.float32).reshape(-1, 4, 2)
    if len(q) == 0:
        return q
    h, w = size
    bad = ~np.isfinite(q).all(axis=(1, 2))
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise ValueError(f"{where}: entry {entries[k]}: corner coordinates are not finite numbers: {q[k].tolist()}")
    lim = np.array([w, h], np.float32)
    tol = lim * float(tolerance)
    outside = (q < 0) | (q > lim)
    far = ((q < -tol) | (q > lim + tol)).any(axis=(1, 2))
    if far.any():
        k = int(np.flatnonzero(far)[0])
        raise ValueError(
            f"{where}: entry {entries[k]}: corners {np.round(q[k], 1).tolist()} lie outside the "
            f"{w}x{h} image (more than {tolerance:.0%} of its size; expected pixels inside [0, W] x [0, H])"
        )
    if outside.any():
        log.note(f"corners clipped onto the image (within {tolerance:.0%})", where)
        q = np.clip(q, 0, lim)
    return q


def zero_area_mask(quads: np.ndarray) -> np.ndarray:
    """(N,) True where a quad's shoelace area is below :data:`ZERO_AREA_PX2`."""
    return np.abs(signed_polygon_area(np.asarray(quads, np.float64).reshape(-1, 4, 2))) < ZERO_AREA_PX2


class FacadeDataset:  # a map-style dataset (len + getitem): DataLoader takes it; no torch import for evaluate
    """Base of every window dataset: ``Dataset(root, split, ...)`` -> :class:`FacadeSample`.

    ``on_bad_image``: what to do with an image that exists but cannot be read. ``"warn"``
    (default, for training on large sets): skip it with a DatasetWarning naming the file and
    the running count (``skipped_images``); ``"error"``: raise. Unreadable covers a header that
    does not parse, a pixel count over :func:`windowcount.image_io.max_image_pixels` and a file
    cut off before its end marker (all found at construction, from the header and the file's
    end). A missing image file is always an error.

    ``zero_area_windows``: see :data:`ZERO_AREA_POLICIES`.

    ``complete_labels``: whether every window of an image is labelled (cmp, synthetic) or many
    are left out (spb, LabelMeFacade); carried by each sample for the training loss.
    """

    default_source = "facade"
    default_complete_labels = True

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        source: str | None = None,
        on_bad_image: str = "warn",
        clip_tolerance: float = DEFAULT_CLIP_TOLERANCE,
        zero_area_windows: str = "warn",
        complete_labels: bool | None = None,
    ) -> None:
        name = type(self).__name__
        if complete_labels is not None and not isinstance(complete_labels, bool):
            raise ValueError(f"{name}: complete_labels must be true or false, got {complete_labels!r}")
        self.complete_labels = self.default_complete_labels if complete_labels is None else complete_labels
        self.root = require_dir(root, name)
        self.split = check_split(split, name)
        self.source = source or self.default_source
        if on_bad_image not in BAD_IMAGE_POLICIES:
            raise ValueError(f"{name}: on_bad_image must be one of {BAD_IMAGE_POLICIES}, got {on_bad_image!r}")
        self.on_bad_image = on_bad_image
        if zero_area_windows not in ZERO_AREA_POLICIES:
            raise ValueError(f"{name}: zero_area_windows must be one of {ZERO_AREA_POLICIES}, got {zero_area_windows!r}")
        self.zero_area_windows = zero_area_windows
        self.clip_tolerance = float(clip_tolerance)
        self.problems = ProblemLog(f"{self.source} ({self.root}, split={self.split})")
        # Unreadable images skipped (at construction, or in __getitem__ of this process).
        self.skipped_images: list[str] = []
        self.records: list[Record] = self._load_records()
        self.problems.report()

    # -- subclass hook -------------------------------------------------------------------------
    def _load_records(self) -> list[Record]:
        raise NotImplementedError

    # -- helpers for subclasses ----------------------------------------------------------------
    def _image_size_or_skip(self, path: Path) -> tuple[int, int] | None:
        """Header size, or None (warned and counted) for an unreadable image under "warn"."""
        if not path.is_file():
            raise FileNotFoundError(f"{path}: image file is missing")
        try:
            return image_size(path)
        except OSError as e:
            if self.on_bad_image == "error":
                raise
            kind = ("images over the pixel limit skipped" if isinstance(e, ImageTooLarge)
                    else "truncated images skipped" if isinstance(e, TruncatedImage) else "unreadable images skipped")
            self.problems.note(kind, path)
            self.skipped_images.append(str(path))
            return None

    def _record(self, image_path: Path, ann_path: Path, facade_id: str, quads: np.ndarray,
                ignore: np.ndarray | None, entries: Sequence[object], size: tuple[int, int]) -> Record:
        quads = check_quads(quads, size, ann_path, entries, self.clip_tolerance, self.problems)
        ign = np.zeros(len(quads), bool) if ignore is None else np.asarray(ignore, bool).reshape(-1)
        zero = zero_area_mask(quads)  # after clipping: a box clipped onto the border can collapse
        if zero.any():
            k = int(np.flatnonzero(zero)[0])
            if self.zero_area_windows == "error":
                raise ValueError(f"{ann_path}: entry {entries[k]}: window of zero area {np.round(quads[k], 1).tolist()}; "
                                 f"expected a box or quad with positive width and height")
            verb = "skipped" if self.zero_area_windows == "skip" else "kept (zero_area_windows=skip drops them)"
            for j in np.flatnonzero(zero):
                self.problems.note(f"zero-area windows {verb}", f"{ann_path} {entries[j]}")
            if self.zero_area_windows == "skip":
                quads, ign = quads[~zero], ign[~zero]
        return Record(str(image_path), str(ann_path), facade_id, quads, ign, size)

    # -- Dataset interface ---------------------------------------------------------------------
    def __len__(self) -> int:
        return len(self.records)

    def _sample(self, rec: Record, image: np.ndarray) -> FacadeSample:
        return FacadeSample(image=image, quads=rec.quads.copy(), path=rec.image_path, source=self.source,
                            facade_id=rec.facade_id, ignore=rec.ignore.copy(), complete_labels=self.complete_labels)

    def annotations(self, i: int) -> FacadeSample:
        """The sample without decoding the image: ``image`` is a zero-size (H, W, 0) array whose
        shape still carries the image size."""
        rec = self.records[i]
        return self._sample(rec, np.zeros((rec.size[0], rec.size[1], 0), np.uint8))

    def __getitem__(self, i: int) -> FacadeSample:
        n = len(self.records)
        if not -n <= i < n:
            raise IndexError(f"index {i} out of range for {n} images")
        i %= n
        for step in range(n):
            rec = self.records[(i + step) % n]
            try:
                img = decode_rgb(rec.image_path)
            except OSError as e:  # the message names the file and why (too large, truncated, ...)
                if self.on_bad_image == "error":
                    raise
                why = str(e)
            else:
                if img.shape[:2] != tuple(rec.size):
                    raise ValueError(
                        f"{rec.image_path}: decoded size {img.shape[1]}x{img.shape[0]} differs from the "
                        f"header size {rec.size[1]}x{rec.size[0]} the annotations were checked against"
                    )
                return self._sample(rec, img)
            self.skipped_images.append(rec.image_path)
            warnings.warn(
                f"{self.source}: {why}, skipped "
                f"({len(self.skipped_images)} skipped so far); using the next image instead",
                DatasetWarning,
                stacklevel=2,
            )
        raise OSError(f"{self.source}: none of the {n} images of {self.root} can be decoded")

    def sample_weights(self) -> np.ndarray:
        """Per-item weights for weighted sampling (uniform)."""
        return np.full(len(self), 1.0 / max(len(self), 1))

    def __repr__(self) -> str:
        return f"{type(self).__name__}(root={str(self.root)!r}, split={self.split!r}, images={len(self)})"
