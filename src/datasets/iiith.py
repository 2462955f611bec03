"""IIIT-H window dataset (Patel et al.): ``ROOT/{images,annotation}``, LabelMe JSON.

Window shapes are 4-point polygons (any corner order; reordered into CORNER_ORDER) or 2-point
``rectangle`` shapes (two opposite corners). The facade id is the building, read from the
start of the file name (case-insensitive; spaces, ``_`` and ``-`` ignored):

    bakul -> B, vindhya -> V, nfq / new faculty quarters -> N, obh -> O, anand niwas -> A

An unknown prefix is an error naming the file (``unknown_building: stem`` uses the file stem
as the facade id instead). Split (none published): seeded 70/10/20 by file
(:func:`windowcount.datasets.splits.hash_split`).
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from windowcount.datasets.base import FacadeDataset, Record
from windowcount.datasets.labelme import LabelMeShape, read_labelme_folder
from windowcount.datasets.splits import hash_split
from windowcount.structures import boxes_to_quads, order_corners

# Normalised file-name prefix -> building id (the paper's Table I letters). Longest first so
# "newfacultyquarters" is tried before shorter keys.
BUILDING_PREFIXES: dict[str, str] = {
    "newfacultyquarters": "N",
    "anandniwas": "A",
    "vindhya": "V",
    "bakul": "B",
    "nfq": "N",
    "obh": "O",
}


def building_id(file_name: str) -> str | None:
    """Building letter of an IIIT-H file name, or None when its prefix is unknown."""
    key = re.sub(r"[\s_\-]+", "", Path(file_name).stem.lower())
    for prefix, bid in BUILDING_PREFIXES.items():
        if key.startswith(prefix):
            return bid
    return None


class IiithWindows(FacadeDataset):
    """``IiithWindows(root, split, buildings=None, unknown_building="error")``."""

    default_source = "iiith"

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        buildings: list[str] | None = None,
        unknown_building: str = "error",
        fractions: dict[str, float] | None = None,
        seed: int = 0,
        labels: tuple[str, ...] | list[str] = ("window",),
        **kwargs,
    ) -> None:
        if unknown_building not in ("error", "stem"):
            raise ValueError(f"IiithWindows: unknown_building must be 'error' or 'stem', got {unknown_building!r}")
        self.buildings = None if buildings is None else [str(b).upper() for b in buildings]
        self.unknown_building = unknown_building
        self.fractions = None if fractions is None else dict(fractions)
        self.seed = int(seed)
        self.labels = tuple(labels)
        super().__init__(root, split, **kwargs)

    def _facade_id(self, image_path: Path) -> str:
        bid = building_id(image_path.name)
        if bid is not None:
            return bid
        if self.unknown_building == "stem":
            self.problems.note("file names with no known building prefix (facade id = stem)", image_path)
            return image_path.stem
        raise ValueError(
            f"{image_path}: file name does not start with a known building "
            f"(Bakul, Vindhya, NFQ / New Faculty Quarters, OBH, Anand Niwas; case-insensitive); "
            f"set unknown_building=stem to use the file stem as the facade id"
        )

    @staticmethod
    def _to_quad(ann: Path, sh: LabelMeShape) -> np.ndarray:
        n = len(sh.points)
        if sh.shape_type == "rectangle" and n == 2:
            p = sh.points
            return boxes_to_quads(np.concatenate([p.min(0), p.max(0)]))[0]
        if n == 4:
            return order_corners(sh.points)[0]
        raise ValueError(
            f"{ann}: shape {sh.index} ({sh.label!r}, {sh.shape_type}): {n} points, expected a 4-point polygon "
            f"or a 2-point rectangle"
        )

    def _load_records(self) -> list[Record]:
        img_dir, ann_dir = self.root / "images", self.root / "annotation"
        if not img_dir.is_dir() or not ann_dir.is_dir():
            raise FileNotFoundError(f"IiithWindows: {self.root} must hold images/ and annotation/ (ROOT/{{images,annotation}})")
        anns = {p.stem: p for p in ann_dir.glob("*.json")}
        keep = hash_split(list(anns), self.split, self.fractions, self.seed)
        recs = read_labelme_folder(self, img_dir, [anns[s] for s in keep], self._to_quad, self._facade_id, self.labels)
        if self.buildings is not None:
            recs = [r for r in recs if r.facade_id in self.buildings]
        return recs
