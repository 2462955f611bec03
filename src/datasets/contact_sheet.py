"""Contact sheet of dataset images with their windows drawn, corner order visible.

    windowcount show data=NAME n=8 out=FILE.png [data.root=PATH] [data.split=...]
        [cols=4] [cell=400] [shuffle=false] [seed=0]

Each window is outlined (green; ``ignore`` regions grey) and each corner gets a dot coloured
by its index in CORNER_ORDER (legend at the bottom): 0 top-left red, 1 top-right yellow,
2 bottom-right blue, 3 bottom-left magenta. The sheet is RGB; ``windowcount show`` writes it
with :func:`windowcount.image_io.write_image_atomic`.
"""
from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from windowcount.structures import CORNER_ORDER, FacadeSample

CORNER_COLOURS: tuple[tuple[int, int, int], ...] = ((255, 40, 40), (255, 220, 0), (40, 120, 255), (230, 0, 230))
OUTLINE = (0, 230, 0)
IGNORED = (160, 160, 160)
HEADER = 22


def draw_sample(sample: FacadeSample, cell: int) -> np.ndarray:
    """The sample's image scaled to fit ``cell`` x ``cell`` (RGB uint8) with its windows drawn."""
    img = np.ascontiguousarray(sample.image)
    h, w = img.shape[:2]
    s = cell / max(h, w)
    img = cv2.resize(img, (max(1, round(w * s)), max(1, round(h * s))), interpolation=cv2.INTER_AREA)
    q = (sample.quads * s).round().astype(np.int32)
    r = max(2, cell // 160)
    thick = 1 if cell < 600 else 2
    for k in range(len(q)):
        cv2.polylines(img, [q[k].reshape(-1, 1, 2)], True, IGNORED if sample.ignore[k] else OUTLINE, thick, cv2.LINE_AA)
    for c, colour in enumerate(CORNER_COLOURS):
        for x, y in q[:, c]:
            cv2.circle(img, (int(x), int(y)), r, colour, -1, cv2.LINE_AA)
    return img


def _put(canvas: np.ndarray, text: str, org: tuple[int, int], colour=(255, 255, 255), scale: float = 0.45) -> None:
    cv2.putText(canvas, text, org, cv2.FONT_HERSHEY_SIMPLEX, scale, colour, 1, cv2.LINE_AA)


def contact_sheet(samples: Sequence[FacadeSample], cols: int = 4, cell: int = 400) -> np.ndarray:
    """Grid of drawn samples, each under a header ``name  N windows``, legend at the bottom.

    Columns are ``cell`` px wide; a row is as tall as its tallest tile (wide images waste no space).
    """
    cols = max(1, min(cols, len(samples)))
    tiles = [draw_sample(smp, cell) for smp in samples]
    row_h = [max(t.shape[0] for t in tiles[r : r + cols]) + HEADER for r in range(0, len(tiles), cols)] or [HEADER]
    legend_h = 28
    sheet = np.full((sum(row_h) + legend_h, max(cols * cell, 540), 3), 30, np.uint8)  # room for the legend
    y_top = np.concatenate([[0], np.cumsum(row_h)]).astype(int)
    for k, (smp, tile) in enumerate(zip(samples, tiles)):
        r, c = divmod(k, cols)
        y0, x0 = int(y_top[r]), c * cell
        sheet[y0 + HEADER : y0 + HEADER + tile.shape[0], x0 : x0 + tile.shape[1]] = tile
        n_ign = int(np.sum(smp.ignore))
        label = f"{Path(smp.path).name}  {len(smp) - n_ign} windows" + (f" +{n_ign} ignored" if n_ign else "")
        _put(sheet, label[: cell // 8], (x0 + 4, y0 + 15))
    y = sheet.shape[0] - 9
    x = 8
    for c, (name, colour) in enumerate(zip(CORNER_ORDER, CORNER_COLOURS)):
        cv2.circle(sheet, (x + 5, y - 4), 5, colour, -1, cv2.LINE_AA)
        _put(sheet, f"{c} {name}", (x + 14, y))
        x += 130
    return sheet


def pick_indices(n_items: int, n: int, shuffle: bool = False, seed: int = 0) -> list[int]:
    """``n`` items spread evenly over the dataset (or a seeded random choice)."""
    n = min(n, n_items)
    if n <= 0:
        return []
    if shuffle:
        return sorted(np.random.default_rng(seed).choice(n_items, n, replace=False).tolist())
    return sorted(set(np.linspace(0, n_items - 1, n).round().astype(int).tolist()))
