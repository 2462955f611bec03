"""One-line JSON summary of a dataset (annotations only, no image decoding).

    windowcount stats data=NAME [data.root=PATH] [data.split=train|val|test|all]
        [data.ann_file=FILE]     # coco

prints e.g. ``{"dataset": "cmp", "split": "all", "images": 378, "windows": 12222, ...}``.
Keys: dataset, split, root, images, windows (not ignored), ignored, facades, sources (windows
and images per source), images_without_windows, windows_per_image_median, window_width_px_median,
window_height_px_median, skipped_images (unreadable, skipped with a warning).
"""
from __future__ import annotations

import json
from collections import Counter
from typing import Any

import numpy as np


def dataset_stats(ds: Any, name: str | None = None) -> dict[str, Any]:
    """Counts over ``ds.annotations(i)`` for every item of a dataset."""
    n_win: list[int] = []
    widths: list[np.ndarray] = []
    heights: list[np.ndarray] = []
    n_ignored = 0
    facades: set[tuple[str, str]] = set()
    per_source: dict[str, Counter] = {}
    for i in range(len(ds)):
        s = ds.annotations(i)
        keep = ~s.ignore
        b = s.boxes[keep]
        n_win.append(int(keep.sum()))
        n_ignored += int((~keep).sum())
        widths.append(b[:, 2] - b[:, 0])
        heights.append(b[:, 3] - b[:, 1])
        facades.add((s.source, s.facade_id))
        c = per_source.setdefault(s.source, Counter())
        c["images"] += 1
        c["windows"] += int(keep.sum())
    w = np.concatenate(widths) if widths else np.zeros(0)
    h = np.concatenate(heights) if heights else np.zeros(0)

    def med(a: Any) -> float | None:
        return round(float(np.median(a)), 2) if len(a) else None

    return {
        "dataset": name or getattr(ds, "source", type(ds).__name__),
        "split": getattr(ds, "split", None),
        "root": str(getattr(ds, "root", "")),
        "images": len(ds),
        "windows": int(sum(n_win)),
        "ignored": n_ignored,
        "facades": len(facades),
        "sources": {k: dict(v) for k, v in sorted(per_source.items())},
        "images_without_windows": int(sum(1 for k in n_win if k == 0)),
        "windows_per_image_median": med(n_win),
        "window_width_px_median": med(w),
        "window_height_px_median": med(h),
        "skipped_images": len(getattr(ds, "skipped_images", [])),
    }
