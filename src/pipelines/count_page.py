"""report.html of a count (``windowcount.report.page``) written into its output folder: the
pictures taken from the frames as the report writer streams them (:class:`PagePictures`: a small
JPEG of every frame and crops of every counted window's best views, under ``report/``), then the
page, last, as it names count.json's sha256 (the corrections it saves are checked against it).
"""
from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from windowcount.atomic_io import atomic_write_bytes, atomic_write_text
from windowcount.report.assets import CROP_SIDE, THUMB_SIDE, best_views, jpeg_bytes, thumbnail, window_crop
from windowcount.report.page import PageView, report_html

__all__ = ["PagePictures", "write_report_page", "PAGE_FOLDER", "PAGE_FILE"]

PAGE_FILE = "report.html"
PAGE_FOLDER = "report"  # the page's pictures, relative to it: the folder can be copied or zipped whole


class PagePictures:
    """Collects the page's pictures from the frames of ``report`` (a CountReport), one frame at a
    time (:meth:`take`), writing each JPEG into ``out_dir/report/`` at once (nothing piles up)."""

    def __init__(self, report: Any, out_dir: Path, opts: Mapping[str, Any]) -> None:
        self.report, self.dir = report, Path(out_dir) / PAGE_FOLDER
        self.thumb_side = int(opts.get("frame_side", THUMB_SIDE))
        self.crop_side = int(opts.get("crop_side", CROP_SIDE))
        self.names = list(report.flight.images)
        res = report.result
        dets = [report.detections[n] for n in self.names]
        self.boxes = np.concatenate([d.boxes for d in dets]) if dets else np.zeros((0, 4))
        scores = np.concatenate([d.scores for d in dets]) if dets else np.zeros(0)
        self.frame_of = np.repeat(np.arange(len(dets)), [len(d) for d in dets])
        self.sources = np.concatenate([d.sources for d in dets]) if dets else np.zeros(0, "<U8")
        labels = np.asarray(res.labels, np.int64)
        self.labels = labels if len(labels) == len(self.boxes) else np.full(len(self.boxes), -1, np.int64)
        size = (report.camera.width, report.camera.height)
        views = best_views(self.labels, scores, self.boxes, size, res.windows)
        self.ids = report.ids
        self.scores = scores
        self.wanted: dict[int, list[tuple[int, int]]] = {}  # frame -> [(window, box)]
        for i, v in enumerate(views):
            for m in v.tolist():
                self.wanted.setdefault(int(self.frame_of[m]), []).append((i, m))
        self.crops: dict[int, list[dict[str, Any]]] = {}
        self.frames: list[dict[str, Any]] = []
        self.dir.mkdir(parents=True, exist_ok=True)

    def take(self, k: int, image: np.ndarray | None) -> None:
        """Frame ``k``'s picture and its windows' crops (an unreadable frame: none)."""
        if image is None:
            return
        name = f"frame_{k:04d}.jpg"
        atomic_write_bytes(self.dir / name, jpeg_bytes(thumbnail(image, self.thumb_side), 80))
        mine = self.frame_of == k
        win = self.labels[mine]
        self.frames.append({
            "name": self.names[k], "src": f"{PAGE_FOLDER}/{name}", "width": int(image.shape[1]), "height": int(image.shape[0]),
            "boxes": [[*(round(float(v), 1) for v in b), str(s), int(self.ids[w]) if w >= 0 else None]
                      for b, s, w in zip(self.boxes[mine], self.sources[mine], win)],
        })
        for i, m in self.wanted.get(k, []):
            wid = int(self.ids[i])
            crop = f"window_{wid}_{len(self.crops.get(wid, []))}.jpg"
            atomic_write_bytes(self.dir / crop, jpeg_bytes(window_crop(image, self.boxes[m], self.crop_side), 85))
            self.crops.setdefault(wid, []).append({"src": f"{PAGE_FOLDER}/{crop}", "frame": self.names[k],
                                                   "score": float(self.scores[m])})

    def elevation(self, mosaic: np.ndarray, extent: np.ndarray) -> None:
        """The facade mosaic (RGB, windows not drawn: the page draws them) and its plane extent."""
        atomic_write_bytes(self.dir / "elevation.jpg", jpeg_bytes(thumbnail(mosaic, 2400), 85))
        self.extent = [float(v) for v in extent]


def _extent(doc: Mapping[str, Any]) -> list[float]:
    """The plane extent to draw without a mosaic: the swept facade, else the windows with a margin."""
    e = doc.get("facade_extent_m") or []
    if len(e) == 4 and all(v is not None for v in e):
        return [float(v) for v in e]
    b = np.array([w["box_m"] for w in doc.get("unique_windows", [])], np.float64).reshape(-1, 4)
    if not len(b):
        return [0.0, 0.0, 1.0, 1.0]
    return [float(b[:, 0].min() - 1), max(0.0, float(b[:, 1].min() - 1)), float(b[:, 2].max() + 1), float(b[:, 3].max() + 1)]


def write_report_page(doc: Mapping[str, Any], out_dir: str | Path, pictures: PagePictures | None) -> Path:
    """``out_dir/report.html`` for the count.json document ``doc`` (already written as
    ``out_dir/count.json``: the page names its sha256), with ``pictures`` (None: none)."""
    out_dir = Path(out_dir)
    count_json = out_dir / "count.json"
    sha = hashlib.sha256(count_json.read_bytes()).hexdigest() if count_json.is_file() else ""
    has_mosaic = pictures is not None and hasattr(pictures, "extent")
    view = PageView(
        elevation_src=f"{PAGE_FOLDER}/elevation.jpg" if has_mosaic else None,
        extent_m=pictures.extent if has_mosaic else _extent(doc),
        crops=pictures.crops if pictures is not None else {}, frames=pictures.frames if pictures is not None else [],
        count_sha256=sha,
    )
    return atomic_write_text(out_dir / PAGE_FILE, report_html(doc, view))
