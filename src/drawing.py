"""Windows drawn on images (OpenCV, BGR out): detections coloured by source, with or without the
ground truth, a legend, and the contact sheet of a flight's frames.

Used by predict's annotated images, count's ``detections.png`` and evaluate's worst images, so
one source has one colour everywhere.
"""
from __future__ import annotations

import math
from typing import Callable, Sequence

import cv2
import numpy as np

from windowcount.structures import Detections, FacadeSample

# BGR colours for OpenCV.
GT_COLOUR = (0, 200, 0)
IGNORE_COLOUR = (160, 160, 160)
SOURCE_COLOURS = {"model": (0, 0, 255), "template": (0, 165, 255), "given": (255, 0, 255),
                  "redetect": (255, 128, 0), "peak": (0, 255, 255)}
OTHER_SOURCE_COLOUR = (255, 255, 0)  # a source not named above
SHEET_BG = (30, 30, 30)
CAPTION_BG = (0, 0, 0)


def source_colour(source: str) -> tuple[int, int, int]:
    return SOURCE_COLOURS.get(str(source), OTHER_SOURCE_COLOUR)


def _rgb_to_bgr(image_rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(image_rgb), cv2.COLOR_RGB2BGR)


def _polylines_by_source(img: np.ndarray, quads: np.ndarray, sources: np.ndarray, thickness: int) -> None:
    """Draw ``quads`` (already in ``img``'s pixels) onto ``img``, one polylines call per source."""
    sources = np.asarray(sources).astype(str)
    for src in np.unique(sources):
        polys = list(np.round(quads[sources == src]).astype(np.int32))
        cv2.polylines(img, polys, True, source_colour(src), thickness, cv2.LINE_AA)


def _write_scores(img: np.ndarray, det: Detections, sources: np.ndarray) -> None:
    """Each window's score just above its box's top-left corner, in its source's colour on a dark
    outline (legible on light and dark walls)."""
    h, w = img.shape[:2]
    font, fs = cv2.FONT_HERSHEY_SIMPLEX, max(0.3, max(h, w) / 2000)
    th = max(1, int(round(fs * 2)))
    for box, sc, src in zip(det.boxes, det.scores, sources):
        x, y = int(np.clip(box[0], 0, w - 1)), int(np.clip(box[1] - 3, 10, h - 1))
        text = f"{float(sc):.2f}"
        cv2.putText(img, text, (x, y), font, fs, (0, 0, 0), th + 2, cv2.LINE_AA)
        cv2.putText(img, text, (x, y), font, fs, source_colour(src), th, cv2.LINE_AA)


def draw_detections(image_rgb: np.ndarray, det: Detections, *, scores: bool = True) -> np.ndarray:
    """BGR copy of the image, same size, with the windows' quads as polygons coloured by source,
    each window's score written at its top-left corner (``scores``), and a legend (source:
    count, model and template always listed) on a light panel in the top-left corner; line and
    text sizes scale with the image."""
    img = _rgb_to_bgr(image_rgb)
    h, w = img.shape[:2]
    sources = det.sources.astype(str)
    _polylines_by_source(img, det.quads, sources, max(1, int(round(max(h, w) / 600))))
    if scores and len(det):
        _write_scores(img, det, sources)
    names = ["model", "template"] + sorted(set(sources.tolist()) - {"model", "template"})
    items = [(f"{s}: {int(np.sum(sources == s))}", source_colour(s)) for s in names]
    font, fs = cv2.FONT_HERSHEY_SIMPLEX, max(0.35, max(h, w) / 1600)
    th = max(1, int(round(fs * 2)))
    size = [cv2.getTextSize(text, font, fs, th)[0] for text, _ in items]
    lh = max(s[1] for s in size) + int(8 * fs) + 4
    sw = lh - 4  # colour swatch side
    bw = min(w, 8 + sw + 6 + max(s[0] for s in size) + 8)
    bh = min(h, 6 + lh * len(items))
    box = img[:bh, :bw]
    box[:] = (0.35 * box + 0.65 * 255).astype(np.uint8)  # a light panel keeps the text legible on any facade
    for k, (text, col) in enumerate(items):
        y = 4 + k * lh
        cv2.rectangle(img, (8, y + 2), (8 + sw, y + sw), col, -1)
        cv2.putText(img, text, (8 + sw + 6, y + sw), font, fs, (0, 0, 0), th, cv2.LINE_AA)
    return img


def draw_overlay(image_rgb: np.ndarray, gt: FacadeSample, dets: Detections, title: str = "",
                 min_side: int = 640) -> np.ndarray:
    """Ground truth (green, ignored grey) and detections coloured by source, on a BGR copy.

    Images whose long side is under ``min_side`` are enlarged by an integer factor so that the
    lines and the legend stay readable. A legend bar (wrapped to the width) sits on top.
    """
    img = _rgb_to_bgr(image_rgb) if image_rgb.size else np.full((256, 256, 3), 255, np.uint8)
    k = max(1, int(math.ceil(min_side / max(img.shape[:2]))))
    if k > 1:
        img = cv2.resize(img, (img.shape[1] * k, img.shape[0] * k), interpolation=cv2.INTER_NEAREST)
    t = max(1, int(round(max(img.shape[:2]) / 500)))
    for q, ig in zip(gt.quads, gt.ignore):
        cv2.polylines(img, [np.round(q * k).astype(np.int32)], True, IGNORE_COLOUR if ig else GT_COLOUR, t + 1,
                      cv2.LINE_AA)
    _polylines_by_source(img, dets.quads * k, dets.sources, t)
    gt_items = [("ground truth", GT_COLOUR), ("ignored", IGNORE_COLOUR)] if len(gt) else []
    items = ([(title, (0, 0, 0))] if title else []) + gt_items + \
        [(s, source_colour(s)) for s in sorted(set(dets.sources.tolist()))]
    font, fs, w = cv2.FONT_HERSHEY_SIMPLEX, 0.5, img.shape[1]
    lines, x = [[]], 5
    for text, col in items:
        tw = cv2.getTextSize(text, font, fs, 1)[0][0]
        if x + tw > w - 5 and lines[-1]:
            lines.append([])
            x = 5
        lines[-1].append((text, col, x))
        x += tw + 12
    bar = np.full((24 * len(lines) + 4, w, 3), 255, np.uint8)
    for row, line in enumerate(lines):
        for text, col, x in line:
            cv2.putText(bar, text, (x, 19 + 24 * row), font, fs, col, 1, cv2.LINE_AA)
    return np.concatenate([bar, img], axis=0)


def sheet_frames(n: int, max_frames: int | None = None) -> np.ndarray:
    """Positions of the frames a contact sheet of ``n`` frames shows: all of them, or at most
    ``max_frames`` evenly spaced, the first and the last among them (a long flight's sheet
    would be gigabytes)."""
    if max_frames is None or n <= max(1, int(max_frames)):
        return np.arange(n)
    return np.unique(np.round(np.linspace(0, n - 1, max(1, int(max_frames)))).astype(np.int64))


def _sources_in_order(sources) -> list[str]:
    """The sources present, the named ones first in the order of :data:`SOURCE_COLOURS`."""
    present = set(str(x) for x in sources)
    return [x for x in SOURCE_COLOURS if x in present] + sorted(present - set(SOURCE_COLOURS))


def _fit(text: str, width: int, fs: float, th: int, keep: int = 0) -> str:
    """``text`` shortened from the left (``..`` in front) until it is at most ``width`` pixels
    wide; the last ``keep`` characters (the counts) always stay."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    if cv2.getTextSize(text, font, fs, th)[0][0] <= width:
        return text
    head, tail = text[: len(text) - keep], text[len(text) - keep:]
    while head and cv2.getTextSize(".." + head + tail, font, fs, th)[0][0] > width:
        head = head[1:]
    return ".." + head + tail


def _caption(text: str, width: int, fs: float, th: int, keep: int = 0) -> np.ndarray:
    """A dark band ``width`` wide with ``text`` in white: legible over any frame at 100 %."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    pad = max(3, int(round(6 * fs)))
    text = _fit(text, width - 2 * pad, fs, th, keep)
    (_, lh), base = cv2.getTextSize("Wg", font, fs, th)
    band = np.full((lh + base + 2 * pad, width, 3), CAPTION_BG, np.uint8)
    cv2.putText(band, text, (pad, pad + lh), font, fs, (255, 255, 255), th, cv2.LINE_AA)
    return band


def _source_legend(sources: list[str], counts: list[int], width: int, fs: float, th: int) -> np.ndarray:
    """A band listing each source's colour and its windows on the sheet, wrapped to ``width``."""
    font = cv2.FONT_HERSHEY_SIMPLEX
    pad = max(3, int(round(6 * fs)))
    (_, lh), base = cv2.getTextSize("Wg", font, fs, th)
    row = lh + base + 2 * pad
    items = [(f"{s}: {c}", source_colour(s)) for s, c in zip(sources, counts)] or [("no windows", None)]
    lines, x = [[]], pad
    for text, col in items:
        need = (lh + pad if col is not None else 0) + cv2.getTextSize(text, font, fs, th)[0][0]
        if x + need > width - pad and lines[-1]:
            lines.append([])
            x = pad
        lines[-1].append((text, col, x))
        x += need + 3 * pad
    band = np.full((row * len(lines), width, 3), SHEET_BG, np.uint8)
    for r, line in enumerate(lines):
        y = r * row + pad
        for text, col, x in line:
            if col is not None:
                cv2.rectangle(band, (x, y), (x + lh, y + lh), col, -1)
                x += lh + pad
            cv2.putText(band, text, (x, y + lh), font, fs, (255, 255, 255), th, cv2.LINE_AA)
    return band


def sheet_text_scale(cell: int) -> tuple[float, int]:
    """Font scale and thickness of a contact sheet's text for tiles ``cell`` pixels wide: about
    11 px letters on the default 384 px tiles, never under ~8 px (readable at 100 %)."""
    fs = max(0.35, cell / 800.0)
    return fs, 1 if fs < 0.75 else 2


def sheet_tile(img: np.ndarray | None, det: Detections, name: str, cell: int) -> np.ndarray:
    """One frame of a contact sheet (BGR): scaled to ``cell`` wide first, then its windows drawn
    by source at that size (lines and caption stay legible however large the frame), the caption
    above; a grey tile for an unreadable frame (None). :func:`compose_sheet` lays tiles out."""
    fs, th = sheet_text_scale(cell)
    return _sheet_tile(img, det, name, cell, fs, th)


def _sheet_tile(img: np.ndarray | None, det: Detections, name: str, cell: int, fs: float, th: int) -> np.ndarray:
    srcs = det.sources.astype(str)
    extra = [f"{int(np.sum(srcs == x))} {x}" for x in _sources_in_order(srcs) if x != "model"]
    counts = f": {len(det)}" + (f" ({', '.join(extra)})" if extra else "")
    if img is None:
        body = np.full((cell * 3 // 4, cell, 3), 128, np.uint8)
        counts = ": unreadable"
    else:
        k = cell / max(img.shape[1], 1)
        # scaled, then RGB -> BGR: a per-channel resize and a channel swap commute, on a tile's pixels only
        body = _rgb_to_bgr(cv2.resize(img, (cell, max(1, round(img.shape[0] * k))), interpolation=cv2.INTER_AREA))
        _polylines_by_source(body, det.quads * k, srcs, max(1, int(round(cell / 200))))
    return np.concatenate([_caption(name + counts, cell, fs, th, keep=len(counts)), body])


def compose_sheet(tiles: Sequence[np.ndarray], sources: Sequence[np.ndarray], n_frames: int, cols: int = 5,
                  cell: int = 384) -> np.ndarray:
    """The contact sheet (BGR) of :func:`sheet_tile` tiles (``sources``: each tile's detection
    sources) of ``n_frames`` frames: the legend of the sources on top, a line saying how many
    frames are shown when the tiles are fewer than the frames."""
    cols = max(1, min(cols, len(tiles)))
    fs, th = sheet_text_scale(cell)
    srcs = np.concatenate([np.asarray(x).astype(str) for x in sources]) if len(sources) else np.zeros(0, str)
    order = _sources_in_order(srcs)
    legend = _source_legend(order, [int(np.sum(srcs == x)) for x in order], cols * cell, fs, th)
    if not tiles:
        legend = np.concatenate([legend, _caption("no frames", cols * cell, fs, th)])
    row_h = [max(t.shape[0] for t in tiles[r: r + cols]) for r in range(0, len(tiles), cols)]
    top = 0 if len(tiles) == n_frames else 28  # the note: which share of the flight this is
    sheet = np.full((top + legend.shape[0] + sum(row_h), cols * cell, 3), SHEET_BG, np.uint8)
    if top:
        note = f"{len(tiles)} of {n_frames} frames shown, evenly spaced"
        cv2.putText(sheet, note, (8, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (255, 255, 255), 1, cv2.LINE_AA)
    sheet[top: top + legend.shape[0]] = legend
    y = top + legend.shape[0]
    for r, h in enumerate(row_h):
        for c, tile in enumerate(tiles[r * cols: (r + 1) * cols]):
            sheet[y: y + tile.shape[0], c * cell: c * cell + tile.shape[1]] = tile
        y += h
    return sheet


def detections_sheet(images: Sequence[np.ndarray | None] | Callable[[int], np.ndarray | None],
                     detections: Sequence[Detections], names: Sequence[str], cols: int = 5, cell: int = 384,
                     max_frames: int | None = None) -> np.ndarray:
    """Contact sheet (BGR) of frames with their detections coloured by source (no ground truth):
    how a user checks per-frame detections of a flight. Each tile has a caption on a dark band
    (the frame's name, its windows, how many of them each source other than the model gave),
    its text sized to the tile; a legend of the sources on the sheet sits on top. Unreadable
    frames (None) are grey tiles.

    ``images``: the frames by position, a sequence or a function (only the frames shown are
    taken, one at a time). ``max_frames``: at most that many tiles (:func:`sheet_frames`), with
    a line on top saying how many of the frames are shown."""
    frame = images if callable(images) else images.__getitem__
    shown = sheet_frames(len(names), max_frames)
    tiles = []
    for k in shown:
        img = frame(int(k))
        tiles.append(sheet_tile(img, detections[int(k)], names[int(k)], cell))
        del img  # one decoded frame at a time
    return compose_sheet(tiles, [detections[int(k)].sources for k in shown], len(names), cols, cell)
