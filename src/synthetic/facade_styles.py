"""How a synthetic facade looks, apart from where its windows are.

:func:`draw_style` draws the palette and switches a facade is painted with,
:func:`place_distractors` and :func:`place_occluders` place the things that are not windows
(doors, balconies, AC units, pipes, signboards, panels; trees and poles in front), and
:func:`paint_elements` paints them on a :class:`Canvas` (texture pixels addressed in facade
metres). They live apart from :mod:`windowcount.synthetic.facade`, which owns the window layout
(the ground truth) and the wall / window painting, so that the look can grow into a
parameterised, seeded space of styles without touching the geometry. Every function draws from
the ``rng`` it is given in a fixed order: the same stream paints the same facade, byte for byte.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import cv2
import numpy as np

if TYPE_CHECKING:  # facade.py imports this module: the config type only for annotations
    from windowcount.synthetic.facade import FacadeConfig

OCCLUDER_KINDS = ("tree", "pole")

# palettes (RGB) a facade's colours are drawn from, before the per-facade jitter
WALL_COLOURS = ((200, 190, 170), (225, 220, 205), (170, 120, 95), (150, 150, 150), (235, 225, 190),
                (190, 160, 130), (120, 115, 110), (210, 205, 200), (180, 190, 185), (160, 90, 70))
FRAME_COLOURS = ((240, 240, 235), (90, 60, 40), (60, 60, 65), (200, 200, 200), (130, 90, 60))
GLASS_COLOURS = ((40, 55, 70), (60, 75, 90), (30, 40, 45), (70, 90, 100), (45, 60, 55))
GROUND_COLOURS = ((95, 95, 92), (105, 125, 70), (150, 140, 120))


# -- plain data --------------------------------------------------------------------------------


@dataclass
class Element:
    """A painted thing that is not a window (distractor or occluder), for docs/debugging."""

    kind: str
    box: tuple[float, float, float, float]  # x_left, y_bottom, x_right, y_top (m)


def sample_range(rng: np.random.Generator, r: Sequence[float]) -> float:
    """A value drawn uniformly from the inclusive range ``r = (low, high)``; ``low`` (and no
    draw) when the range is empty."""
    lo, hi = float(r[0]), float(r[1])
    return lo if hi <= lo else float(rng.uniform(lo, hi))


# -- style -------------------------------------------------------------------------------------


def draw_style(rng: np.random.Generator, cfg: FacadeConfig) -> dict:
    """Colours and switches the painting reads (``FacadeLayout.style``): wall, frame, glass,
    sky and ground colours, frame width, and which window / wall details are painted."""
    walls, frames, glass = np.array(WALL_COLOURS), np.array(FRAME_COLOURS), np.array(GLASS_COLOURS)
    wall = walls[rng.integers(len(walls))] + rng.integers(-15, 16, 3)
    return {
        "wall": np.clip(wall, 0, 255).tolist(),
        "frame": frames[rng.integers(len(frames))].tolist(),
        "glass": (glass[rng.integers(len(glass))] + rng.integers(-10, 11, 3)).tolist(),
        "frame_m": sample_range(rng, cfg.frame_m),
        "mullion": bool(rng.random() < cfg.mullion_prob),
        "transom": bool(rng.random() < 0.4),
        "blinds": bool(rng.random() < cfg.blinds_prob),
        "reflection": bool(rng.random() < cfg.reflection_prob),
        "grille": bool(rng.random() < 0.25),  # vertical security bars over the glass
        "hood": bool(rng.random() < 0.35),  # sunshade slab above each window (not part of it)
        "bricks": bool(rng.random() < 0.25),
        "bands": bool(rng.random() < 0.5),
        "neighbour": bool(rng.random() < 0.9),  # else sky down to the ground beside the facade
        "sky_top": [int(rng.integers(90, 150)), int(rng.integers(140, 190)), int(rng.integers(200, 250))],
        "ground": list(GROUND_COLOURS[int(rng.integers(len(GROUND_COLOURS)))]),
        "texture_seed": int(rng.integers(2**31)),
    }


# -- distractors and occluders -----------------------------------------------------------------


def _free(box, wins: np.ndarray, pad: float = 0.05) -> bool:
    """True when box (x1, y1, x2, y2) does not touch any window box (with padding)."""
    if len(wins) == 0:
        return True
    return not np.any((box[0] < wins[:, 2] + pad) & (box[2] > wins[:, 0] - pad)
                      & (box[1] < wins[:, 3] + pad) & (box[3] > wins[:, 1] - pad))


def place_distractors(rng: np.random.Generator, cfg: FacadeConfig, width: float, roof: float, bottoms: np.ndarray,
                      heights: np.ndarray, cols: np.ndarray, win_w: float, gap: float, wins: np.ndarray) -> list[Element]:
    """Signboard, down pipe, AC units and flat panels on the wall, clear of the window boxes
    ``wins`` (doors, balconies and recesses take window places: the layout puts those)."""
    out: list[Element] = []
    n_st = len(heights)
    if rng.random() < cfg.signboard_prob:  # over the ground-floor doors/shops
        sw = min(width * 0.8, sample_range(rng, (2.0, 6.0)))
        sx = sample_range(rng, (0.1, max(0.1, width - sw - 0.1)))
        sy = heights[0] - sample_range(rng, (0.35, 0.6))
        box = (sx, sy - 0.55, sx + sw, sy)
        if _free(box, wins):
            out.append(Element("signboard", box))
    if rng.random() < cfg.pipe_prob and len(cols) > 1:  # down pipes in a wall gap
        k = int(rng.integers(len(cols) - 1))
        px = cols[k] + win_w + gap * sample_range(rng, (0.3, 0.7))
        out.append(Element("pipe", (px - 0.05, 0.0, px + 0.05, roof - 0.1)))
    if rng.random() < cfg.ac_unit_prob:
        for _ in range(int(rng.integers(1, 4))):
            s = int(rng.integers(1, n_st)) if n_st > 1 else 0
            k = int(rng.integers(len(cols)))
            aw, ah = sample_range(rng, (0.7, 0.9)), sample_range(rng, (0.45, 0.6))
            ax = cols[k] + win_w + rng.uniform(0.05, max(0.06, gap - aw - 0.05)) if gap > aw + 0.15 else cols[k]
            ay = bottoms[s] + sample_range(rng, (0.1, 0.4))
            box = (ax, ay, ax + aw, ay + ah)
            if _free(box, wins) and box[2] < width:
                out.append(Element("ac_unit", box))
    if rng.random() < cfg.panel_prob:
        for _ in range(int(rng.integers(1, 4))):
            s = int(rng.integers(n_st))
            pw, ph = sample_range(rng, (0.5, 1.4)), sample_range(rng, (0.5, 1.4))
            px = sample_range(rng, (0.2, max(0.2, width - pw - 0.2)))
            py = bottoms[s] + sample_range(rng, (0.3, max(0.3, heights[s] - ph - 0.2)))
            box = (px, py, px + pw, py + ph)
            if _free(box, wins, 0.15):
                out.append(Element("panel", box))
    return out


def place_occluders(rng: np.random.Generator, cfg: FacadeConfig, width: float, roof: float) -> list[Element]:
    """Trees and poles standing on the ground in front of a facade ``width`` wide, ``roof`` high."""
    out: list[Element] = []
    if rng.random() < cfg.tree_prob:
        for _ in range(int(rng.integers(1, 3))):
            r = sample_range(rng, (1.2, 2.8))
            cx = sample_range(rng, (0.0, width))
            cy = sample_range(rng, (r + 1.0, min(roof * 0.8, 8.0) + r * 0.3))
            out.append(Element("tree", (cx - r, 0.0, cx + r, cy + r)))
    if rng.random() < cfg.pole_prob:
        px = sample_range(rng, (0.5, width - 0.5))
        out.append(Element("pole", (px - 0.08, 0.0, px + 0.08, min(roof - 0.5, sample_range(rng, (5.0, 9.0))))))
    return out


# -- painting ----------------------------------------------------------------------------------


class Canvas:
    """Texture pixels addressed by facade metres (Y up)."""

    def __init__(self, img: np.ndarray, ppm: float, x0: float, y_top: float) -> None:
        self.img, self.ppm, self.x0, self.y_top = img, ppm, x0, y_top

    def rows_cols(self, box: Sequence[float]) -> tuple[slice, slice]:
        """Pixel slice of the pixels whose centres lie inside the box (x1, y1, x2, y2)."""
        x1, y1, x2, y2 = box
        s = self.ppm
        c1 = int(np.ceil((x1 - self.x0) * s - 0.5))
        c2 = int(np.floor((x2 - self.x0) * s - 0.5)) + 1
        r1 = int(np.ceil((self.y_top - y2) * s - 0.5))
        r2 = int(np.floor((self.y_top - y1) * s - 0.5)) + 1
        h, w = self.img.shape[:2]
        return slice(max(r1, 0), min(max(r2, 0), h)), slice(max(c1, 0), min(max(c2, 0), w))

    def fill(self, box: Sequence[float], colour: np.ndarray | int, target: np.ndarray | None = None) -> None:
        rs, cs = self.rows_cols(box)
        (self.img if target is None else target)[rs, cs] = colour


def paint_elements(cv: Canvas, elements: list[Element], rng: np.random.Generator, occ_mask: np.ndarray | None,
                   wall: Sequence[float] | None = None) -> None:
    """Paint distractors onto the facade, or occluders onto their RGBA layer (``cv.img`` is
    then the layer, its colour channels written through a view, ``occ_mask`` its alpha)."""
    wall = np.array(wall if wall is not None else [180, 180, 180], np.float32)
    if occ_mask is not None:
        cv = Canvas(cv.img[..., :3], cv.ppm, cv.x0, cv.y_top)
    for e in elements:
        x1, y1, x2, y2 = e.box
        if e.kind == "door":
            col = np.array([[100, 65, 40], [70, 70, 75], [140, 40, 35], [60, 90, 60]][int(rng.integers(4))], np.uint8)
            cv.fill((x1 - 0.08, y1, x2 + 0.08, y2 + 0.08), np.clip(wall * 0.6, 0, 255).astype(np.uint8))
            cv.fill(e.box, col)
            for k in range(2):  # recessed panels
                py = y1 + 0.2 + k * (y2 - y1) * 0.48
                cv.fill((x1 + 0.12, py, x2 - 0.12, py + (y2 - y1) * 0.38), np.clip(col * 0.8, 0, 255).astype(np.uint8))
            hx = x2 - 0.15
            cv.fill((hx - 0.03, y1 + 1.0, hx + 0.03, y1 + 1.1), np.array([200, 190, 120], np.uint8))
        elif e.kind in ("balcony", "recess"):
            cv.fill(e.box, np.clip(wall * 0.25, 0, 255).astype(np.uint8))  # deep shadow, no glass
            if e.kind == "balcony":
                cv.fill((x1 - 0.2, y1 - 0.15, x2 + 0.2, y1 + 0.05), np.array([190, 190, 185], np.uint8))
                rail = np.array([50, 50, 55], np.uint8)
                cv.fill((x1 - 0.2, y1 + 1.0, x2 + 0.2, y1 + 1.06), rail)
                for bx in np.arange(x1 - 0.15, x2 + 0.2, 0.12):
                    cv.fill((bx - 0.015, y1, bx + 0.015, y1 + 1.0), rail)
        elif e.kind == "ac_unit":
            cv.fill(e.box, np.array([215, 215, 210], np.uint8))
            r = 0.38 * (y2 - y1)
            cxy = cv.rows_cols(((x1 + x2) / 2 - r, (y1 + y2) / 2 - r, (x1 + x2) / 2 + r, (y1 + y2) / 2 + r))
            sub = cv.img[cxy]
            hh, ww = sub.shape[:2]
            if hh and ww:
                yy, xx = np.mgrid[:hh, :ww]
                disk = (yy - hh / 2) ** 2 + (xx - ww / 2) ** 2 < (min(hh, ww) / 2) ** 2
                sub[disk] = (90, 90, 95)
        elif e.kind == "pipe":
            cv.fill(e.box, np.array([150, 150, 150] if rng.random() < 0.5 else [225, 225, 225], np.uint8))
        elif e.kind == "signboard":
            bg = rng.integers(30, 230, 3).astype(np.uint8)
            cv.fill(e.box, bg)
            fg = (255 - bg).astype(np.uint8)
            n = int(rng.integers(4, 12))
            for k in range(n):  # "letters"
                lx = x1 + 0.2 + k * (x2 - x1 - 0.4) / n
                cv.fill((lx, y1 + 0.15, lx + (x2 - x1 - 0.4) / n * 0.6, y2 - 0.15), fg)
        elif e.kind == "panel":
            tone = np.clip(wall * rng.uniform(0.7, 1.2) + rng.uniform(-20, 20), 0, 255).astype(np.uint8)
            cv.fill((x1 - 0.04, y1 - 0.04, x2 + 0.04, y2 + 0.04), np.clip(wall * 0.75, 0, 255).astype(np.uint8))
            cv.fill(e.box, tone)
        elif e.kind == "tree":
            cxm, r = (x1 + x2) / 2, (x2 - x1) / 2
            trunk = (cxm - 0.12, 0.0, cxm + 0.12, y2 - r)
            cv.fill(trunk, np.array([85, 60, 40], np.uint8))
            cv.fill(trunk, 255, occ_mask)
            rs, cs = cv.rows_cols((x1, y2 - 2 * r, x2, y2))
            hh, ww = rs.stop - rs.start, cs.stop - cs.start
            if hh <= 0 or ww <= 0:
                continue
            # canopy: union of blobs, leafy colour noise
            m = np.zeros((hh, ww), np.uint8)
            for _ in range(6):
                bx, by = rng.uniform(0.3, 0.7) * ww, rng.uniform(0.3, 0.7) * hh
                br = rng.uniform(0.25, 0.45) * min(hh, ww)
                cv2.circle(m, (int(bx), int(by)), int(br), 255, -1)
            leaf = np.array([[60, 110, 45], [80, 120, 50], [45, 85, 40]][int(rng.integers(3))], np.float32)
            tex = leaf[None, None, :] + rng.normal(0, 18, (hh, ww, 1)).astype(np.float32)
            sel = m > 0
            cv.img[rs, cs][sel] = np.clip(tex, 0, 255).astype(np.uint8)[sel]
            occ_mask[rs, cs][sel] = 255
        elif e.kind == "pole":
            col = np.array([70, 70, 72], np.uint8)
            cv.fill(e.box, col)
            cv.fill(e.box, 255, occ_mask)
            arm = (x1 - 0.8, y2 - 0.12, x2, y2)
            cv.fill(arm, col)
            cv.fill(arm, 255, occ_mask)
