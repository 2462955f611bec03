"""CMP Facade Database (Tylecek & Sara, GCPR 2013): ``ROOT/base/cmp_bNNNN.{jpg,xml}``.

Windows are the XML objects whose ``labelname`` is ``window`` (see :mod:`windowcount.datasets.cmp_xml`
for the x/y transposition of the format). Each image is its own facade (facade id = stem).
No official split: :func:`windowcount.datasets.splits.hash_split` over the file stems (70/10/20, seed 0).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from windowcount.datasets.base import IMAGE_EXTS, FacadeDataset, Record, find_image, index_images
from windowcount.datasets.cmp_xml import EmptyAnnotationFile, read_cmp_xml
from windowcount.datasets.splits import hash_split
from windowcount.structures import boxes_to_quads


def read_cmp_folder(
    ds: FacadeDataset,
    img_dir: Path,
    xml_files: list[Path],
    labels: tuple[str, ...],
    transposed: bool,
    image_exts: tuple[str, ...] | None = None,
) -> list[Record]:
    """Records for CMP-format XML files (shared by cmp and zju's TRAIN/XML)."""
    images = index_images(img_dir, image_exts or IMAGE_EXTS)
    out: list[Record] = []
    for xml in xml_files:
        img = find_image(images, img_dir, xml.stem, xml)
        size = ds._image_size_or_skip(img)
        if size is None:
            continue
        try:
            boxes, entries = read_cmp_xml(xml, labels, transposed)
        except EmptyAnnotationFile:  # its image would teach "no windows here": leave both out, say so
            ds.problems.note("empty annotation files (image not loaded)", xml)
            continue
        h, w = size
        quads = boxes_to_quads(boxes * np.array([w, h, w, h], np.float32))
        out.append(ds._record(img, xml, xml.stem, quads, None,
                              [f"<object> {k}" for k in entries], size))
    return out


class CmpFacade(FacadeDataset):
    """``CmpFacade(root, split)``; ``root`` holds ``base/`` (or the XML/JPG files directly)."""

    default_source = "cmp"

    def __init__(
        self,
        root: str | Path,
        split: str = "train",
        subset: str = "base",
        labels: tuple[str, ...] | list[str] = ("window",),
        transposed: bool = True,
        fractions: dict[str, float] | None = None,
        seed: int = 0,
        image_exts: tuple[str, ...] | list[str] = (".jpg",),
        **kwargs,
    ) -> None:
        self.subset = subset
        self.labels = tuple(labels)
        self.transposed = bool(transposed)
        self.fractions = None if fractions is None else dict(fractions)
        self.seed = int(seed)
        self.image_exts = tuple(image_exts)  # the .png beside each image is the label mask
        super().__init__(root, split, **kwargs)

    def _load_records(self) -> list[Record]:
        folder = self.root / self.subset if (self.root / self.subset).is_dir() else self.root
        xmls = {p.stem: p for p in folder.glob("*.xml")}
        if not xmls:
            raise FileNotFoundError(f"CmpFacade: no .xml annotation files in {folder} (expected ROOT/{self.subset}/*.xml)")
        keep = hash_split(list(xmls), self.split, self.fractions, self.seed)
        # an image without its XML would pass for one without windows if it were loaded: left out, said
        for img in sorted(p for p in folder.iterdir() if p.suffix.lower() in self.image_exts and p.stem not in xmls):
            self.problems.note("images without their .xml annotation (not loaded)", img)
        return read_cmp_folder(self, folder, [xmls[s] for s in keep], self.labels, self.transposed,
                               self.image_exts)
