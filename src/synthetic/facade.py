"""Procedural building facades (and real rectified facades) for the synthetic UAV flights.

A :class:`Facade` is the plane ``Z = 0`` of the facade frame of :mod:`windowcount.camera`
(X right, Y up, metres; Y = 0 is the take-off ground) painted into an RGB texture, plus its
exact window boxes in metres. Layout (what is where, cheap) and painting (pixels) are separate
steps so that a dataset can plan flights without painting.

Window box = the outer edge of the window frame (glass + frame; the sill below is not part of
it). Boxes are ``[x_left, y_bottom, x_right, y_top]`` in facade metres (Y up).

Distractors a detector must not count (doors, balconies/recesses, AC units, pipes, signboards,
flat panels) are painted onto the texture. Occluders (trees, poles) stand on the ground in front
of the facade: they are painted into a separate RGBA layer on the plane Z = ``occluder_depth_m``,
rendered with its own homography (so they move against the facade from frame to frame), and its
alpha gives each window's occluded fraction per frame. How the facade looks (palettes, the
placement and painting of distractors and occluders) is :mod:`windowcount.synthetic.facade_styles`.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from windowcount.rows import group_rows_by_overlap
from windowcount.synthetic.facade_styles import (OCCLUDER_KINDS, Canvas, Element, draw_style, paint_elements,
                                                 place_distractors, place_occluders, sample_range)

# -- configuration ---------------------------------------------------------------------------


@dataclass
class FacadeConfig:
    """Ranges are inclusive ``[low, high]`` drawn uniformly per facade."""

    storeys: tuple[int, int] = (2, 15)
    storey_height_m: tuple[float, float] = (2.7, 4.0)
    ground_storey_extra_m: tuple[float, float] = (0.0, 0.6)  # ground floors are often taller
    width_m: tuple[float, float] = (9.0, 24.0)
    window_width_m: tuple[float, float] = (0.8, 1.8)
    window_gap_m: tuple[float, float] = (0.7, 2.2)  # wall between neighbouring windows
    window_height_frac: tuple[float, float] = (0.42, 0.62)  # of the storey height
    sill_height_m: tuple[float, float] = (0.75, 1.0)  # floor to window bottom
    parapet_m: tuple[float, float] = (0.3, 1.2)  # wall above the top storey
    irregular_storey_prob: float = 0.2  # a storey with its own window count/size, or gaps
    missing_window_prob: float = 0.05  # a regular column left without a window on one storey
    frame_m: tuple[float, float] = (0.04, 0.1)
    mullion_prob: float = 0.6
    blinds_prob: float = 0.3
    reflection_prob: float = 0.7
    # distractors (not windows)
    door_prob: float = 0.85
    balcony_prob: float = 0.3
    recess_prob: float = 0.15
    ac_unit_prob: float = 0.4
    pipe_prob: float = 0.5
    signboard_prob: float = 0.4
    panel_prob: float = 0.3
    # occluders in front of the facade
    tree_prob: float = 0.5
    pole_prob: float = 0.4
    occluder_depth_m: tuple[float, float] = (1.0, 4.0)  # trees/poles stand this far in front
    occluded_threshold: float = 0.05  # occluded flag: more than this fraction of the box hidden
    # texture
    px_per_m: float = 100.0
    margin_m: float = 6.0  # beside the facade (plain neighbour wall or sky), no windows
    sky_m: float = 6.0  # above the roof
    # test mode: flat wall and flat windows of this RGB colour, no distractors or glass effects, so a test can check rendered pixels against the annotations
    # (occluders still follow tree_prob / pole_prob)
    test_colour: tuple[int, int, int] | None = None


# -- plain data ----------------------------------------------------------------------------


@dataclass
class FacadeLayout:
    width_m: float
    height_m: float  # roof (top of the parapet)
    storey_bottoms_m: np.ndarray  # (S,)
    storey_heights_m: np.ndarray  # (S,)
    windows_m: np.ndarray  # (N, 4) x_left, y_bottom, x_right, y_top
    window_storey: np.ndarray  # (N,) int storey index, 0 = ground floor
    irregular_storeys: list[int]
    elements: list[Element] = field(default_factory=list)
    style: dict = field(default_factory=dict)  # colours and switches for painting
    source: str = "procedural"
    occluder_depth_m: float = 0.0  # plane Z of the trees / poles

    @property
    def occluders(self) -> list[Element]:
        return [e for e in self.elements if e.kind in OCCLUDER_KINDS]

    @property
    def num_storeys(self) -> int:
        return len(self.storey_heights_m)


@dataclass
class Facade:
    """A painted facade. ``texture`` covers X in [x0, x0 + Wt / ppm], Y in [y_top - Ht / ppm, y_top]."""

    layout: FacadeLayout
    texture: np.ndarray  # (Ht, Wt, 3) uint8 RGB
    px_per_m: float
    x0_m: float  # facade X of the texture's left edge
    y_top_m: float  # facade Y of the texture's top edge
    ground_texture: np.ndarray  # (Hg, Wg, 3) uint8 RGB of the ground plane Y = 0
    ground_px_per_m: float
    ground_depth_m: float  # the ground texture covers Z in [0, ground_depth_m]
    facade_id: str = ""
    # occluder layer (RGBA) on the plane Z = layout.occluder_depth_m, on the texture's pixel
    # grid starting at texture pixel occluder_origin = (col, row); None: no occluders
    occluder_rgba: np.ndarray | None = None
    occluder_origin: tuple[int, int] = (0, 0)
    occluded_threshold: float = 0.05  # a window is occluded in a frame above this coverage
    # False when the facade is a photo whose dataset leaves windows unlabelled (spb, LabelMeFacade):
    # an unlabelled window then shows in the frames without a box
    complete_labels: bool = True

    @property
    def texture_from_facade(self) -> np.ndarray:
        """3x3 map facade (X, Y) metres -> texture pixel (col, row), pixel centres at integers."""
        s = self.px_per_m
        return np.array([[s, 0.0, -self.x0_m * s - 0.5], [0.0, -s, self.y_top_m * s - 0.5], [0.0, 0.0, 1.0]])

    @property
    def ground_texture_from_plane(self) -> np.ndarray:
        """3x3 map ground (X, Z) metres -> ground texture pixel (col, row)."""
        s = self.ground_px_per_m
        return np.array([[s, 0.0, -self.x0_m * s - 0.5], [0.0, s, -0.5], [0.0, 0.0, 1.0]])

    @property
    def windows_m(self) -> np.ndarray:
        return self.layout.windows_m


# -- layout ----------------------------------------------------------------------------------


def _columns(width: float, win_w: float, gap: float) -> np.ndarray:
    """Left edges of the most windows of width win_w with gaps `gap` that fit, centred."""
    n = max(1, int((width - 2 * 0.6 * gap + gap) // (win_w + gap)))
    total = n * win_w + (n - 1) * gap
    return (width - total) / 2.0 + np.arange(n) * (win_w + gap)


def generate_layout(rng: np.random.Generator, cfg: FacadeConfig) -> FacadeLayout:
    """Storeys, windows and distractor/occluder placement in metres (no pixels)."""
    n_st = int(rng.integers(cfg.storeys[0], cfg.storeys[1] + 1))
    base_h = sample_range(rng, cfg.storey_height_m)
    heights = np.full(n_st, base_h)
    heights[0] = min(base_h + sample_range(rng, cfg.ground_storey_extra_m), 4.6)
    heights += rng.uniform(-0.03, 0.03, n_st)  # builders are not exact
    bottoms = np.concatenate([[0.0], np.cumsum(heights)[:-1]])
    width = sample_range(rng, cfg.width_m)
    roof = float(bottoms[-1] + heights[-1] + sample_range(rng, cfg.parapet_m))

    win_w = sample_range(rng, cfg.window_width_m)
    gap = sample_range(rng, cfg.window_gap_m)
    cols = _columns(width, win_w, gap)
    h_frac = sample_range(rng, cfg.window_height_frac)
    sill = sample_range(rng, cfg.sill_height_m)
    test = cfg.test_colour is not None

    windows, storey_of, irregular, elements = [], [], [], []
    door_cols: set[int] = set()
    if not test and rng.random() < cfg.door_prob:
        door_cols = {int(rng.integers(len(cols)))}
        if len(cols) > 4 and rng.random() < 0.3:
            door_cols.add(int(rng.integers(len(cols))))
    balcony_storeys = set()
    if not test and n_st > 2 and rng.random() < cfg.balcony_prob:
        balcony_col = int(rng.integers(len(cols)))
        balcony_storeys = {s for s in range(1, n_st) if rng.random() < 0.6}
    else:
        balcony_col = -1
    recess = (int(rng.integers(1, n_st)), int(rng.integers(len(cols)))) if (not test and rng.random() < cfg.recess_prob) else None

    for s in range(n_st):
        h_s = heights[s]
        win_h = min(h_frac * h_s, h_s - sill - 0.25)
        y0 = bottoms[s] + (sill if s > 0 else min(sill + 0.1, h_s - win_h - 0.25))
        if s > 0 and rng.random() < cfg.irregular_storey_prob:
            irregular.append(s)
            if rng.random() < 0.5:  # its own window size and spacing
                w2, g2 = sample_range(rng, cfg.window_width_m), sample_range(rng, cfg.window_gap_m)
                xs = _columns(width, w2, g2)
                ws = np.full(len(xs), w2)
            else:  # the building's columns, uneven widths and some gaps
                keep = rng.random(len(cols)) > 0.3
                keep[int(rng.integers(len(cols)))] = True
                ws = win_w * rng.uniform(0.75, 1.25, len(cols))
                xs = cols + (win_w - ws) / 2.0
                xs, ws = xs[keep], ws[keep]
            for x, w in zip(xs, ws):
                windows.append((x, y0, x + w, y0 + win_h))
                storey_of.append(s)
            continue
        for c, x in enumerate(cols):
            if s == 0 and c in door_cols:
                dw = min(max(win_w, 1.0) * rng.uniform(1.0, 1.3), win_w + gap * 0.8)
                dx = x + win_w / 2 - dw / 2
                elements.append(Element("door", (dx, 0.0, dx + dw, min(2.3, h_s - 0.3))))
                continue
            if s in balcony_storeys and c == balcony_col:
                bw = win_w + gap * 0.8
                bx = x + win_w / 2 - bw / 2
                elements.append(Element("balcony", (bx, bottoms[s], bx + bw, bottoms[s] + min(2.4, h_s - 0.3))))
                continue
            if recess is not None and recess == (s, c):
                elements.append(Element("recess", (x, bottoms[s] + 0.3, x + win_w, y0 + win_h)))
                continue
            if not test and rng.random() < cfg.missing_window_prob and len(cols) > 1:
                if rng.random() < cfg.panel_prob * 2:  # a flat panel where a window could be
                    elements.append(Element("panel", (x, y0, x + win_w, y0 + win_h)))
                continue
            windows.append((x, y0, x + win_w, y0 + win_h))
            storey_of.append(s)
    wins = np.array(windows, dtype=np.float64).reshape(-1, 4)
    storey_of = np.array(storey_of, dtype=np.int64)

    if not test:
        elements += place_distractors(rng, cfg, width, roof, bottoms, heights, cols, win_w, gap, wins)
        for e in elements:  # a down pipe may cross an irregular storey: no window behind it
            if e.kind == "pipe" and len(wins):
                keep = (wins[:, 2] <= e.box[0] - 0.05) | (wins[:, 0] >= e.box[2] + 0.05)
                wins, storey_of = wins[keep], storey_of[keep]
    elements += place_occluders(rng, cfg, width, roof)
    occ_depth = sample_range(rng, cfg.occluder_depth_m)

    style = draw_style(rng, cfg)
    return FacadeLayout(width, roof, bottoms, heights, wins, storey_of, irregular, elements, style,
                        occluder_depth_m=occ_depth)


# -- painting ----------------------------------------------------------------------------------


def _noise_source(rng: np.random.Generator, shape: tuple[int, int], amp: float, tile: int = 256):
    """Random fields behind :func:`_noise_rows`: a fine-grain tile and a coarse stain grid."""
    h, w = shape
    t = rng.normal(0, amp, (tile, tile)).astype(np.float32)
    low = rng.normal(0, amp * 0.7, (max(2, h // 96), max(2, w // 96))).astype(np.float32)
    return t, low, shape


def _noise_rows(src, r0: int, r1: int) -> np.ndarray:
    """Rows r0..r1 of the noise field (float32): tiled grain + bilinearly upsampled stains.
    Made by rows so that a tall wall never needs a full-size float copy."""
    t, low, (h, w) = src
    tile = t.shape[0]
    fine = np.tile(t[np.arange(r0, r1) % tile], (1, w // tile + 1))[:, :w]
    lh, lw = low.shape
    # dst (x, y) <- src ((x + 0.5) * lw / w - 0.5, (y + r0 + 0.5) * lh / h - 0.5)
    m = np.array([[lw / w, 0, 0.5 * lw / w - 0.5], [0, lh / h, (r0 + 0.5) * lh / h - 0.5]], np.float64)
    stains = cv2.warpAffine(low, m, (w, r1 - r0), flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                            borderMode=cv2.BORDER_REPLICATE)
    return fine + stains


def _tiled_noise(rng: np.random.Generator, shape: tuple[int, int], amp: float) -> np.ndarray:
    return _noise_rows(_noise_source(rng, shape, amp), 0, shape[0])


def paint_facade(layout: FacadeLayout, rng: np.random.Generator, cfg: FacadeConfig, facade_id: str = "") -> Facade:
    """Paint the layout into an RGB texture (wall, windows, distractors, occluders, sky)."""
    ppm = float(cfg.px_per_m)
    st = layout.style
    test = cfg.test_colour is not None
    x0 = -cfg.margin_m
    y_top = np.ceil((layout.height_m + cfg.sky_m) * ppm) / ppm  # Y = 0 on a texel boundary
    wt = int(np.ceil((layout.width_m + 2 * cfg.margin_m) * ppm))
    ht = int(np.ceil(y_top * ppm))
    img = np.empty((ht, wt, 3), np.uint8)
    cv = Canvas(img, ppm, x0, y_top)

    # sky: vertical gradient (texture rows above the roof); neighbours: plain wall or sky
    top = np.array(st["sky_top"], np.float32)
    grad = np.linspace(0, 1, ht, dtype=np.float32)[:, None]
    sky = (top * (1 - grad) + np.array([225, 232, 240], np.float32) * grad)
    img[:] = np.clip(sky, 0, 255).astype(np.uint8)[:, None, :]
    if st["neighbour"] and not test:
        nb = np.clip(np.array(st["wall"]) * 0.8 + 20, 0, 255).astype(np.uint8)
        nh = layout.height_m * rng.uniform(0.5, 1.1)
        cv.fill((x0, 0.0, 0.0, nh), nb)
        nh2 = layout.height_m * rng.uniform(0.5, 1.1)
        cv.fill((layout.width_m, 0.0, layout.width_m - x0, nh2), nb)

    # wall
    fb = (0.0, 0.0, layout.width_m, layout.height_m)
    rs, cs = cv.rows_cols(fb)
    wall = np.array(st["wall"], np.float32)
    if test:
        img[rs, cs] = wall.astype(np.uint8)
    else:
        hh, ww = rs.stop - rs.start, cs.stop - cs.start
        shade = _noise_source(rng, (hh, ww), 6.0)
        light = np.linspace(rng.uniform(0.85, 1.0), rng.uniform(0.95, 1.1), ww, dtype=np.float32)[None, :, None]
        base = wall[None, None, :] * light
        course = max(2, int(round(0.075 * ppm)))
        for r0 in range(0, hh, 512):  # in row chunks: a 15-storey wall in float32 would take ~0.3 GB
            w_img = base + _noise_rows(shade, r0, min(r0 + 512, hh))[..., None]
            if st["bricks"]:  # mortar lines
                w_img[(np.arange(r0, r0 + len(w_img)) % course) == 0] *= 0.85
            img[rs.start + r0:rs.start + r0 + len(w_img), cs] = np.clip(w_img, 0, 255).astype(np.uint8)
        if st["bands"]:  # storey cornices
            band = np.clip(wall * 0.8, 0, 255).astype(np.uint8)
            for b in layout.storey_bottoms_m[1:]:
                cv.fill((0.0, b - 0.08, layout.width_m, b + 0.08), band)
        cv.fill((0.0, layout.height_m - 0.15, layout.width_m, layout.height_m), np.clip(wall * 0.7, 0, 255).astype(np.uint8))

    # window edges on texel boundaries, so the painted window is exactly its box (<= half a
    # texel of shift; the layout's boxes are replaced, truth and annotations use these)
    snap = lambda v, o: np.round((v - o) * ppm) / ppm + o  # noqa: E731
    w = layout.windows_m
    layout.windows_m = np.column_stack([snap(w[:, 0], x0), snap(w[:, 1], y_top), snap(w[:, 2], x0), snap(w[:, 3], y_top)])
    _paint_windows(cv, layout, rng, cfg, test)
    paint_elements(cv, [e for e in layout.elements if e.kind not in OCCLUDER_KINDS], rng, None, st["wall"])
    occ_rgba, origin = _occluder_layer(cv, layout, rng)
    ground, gppm, gdepth = _paint_ground(rng, st, x0, layout.width_m - x0, test)
    return Facade(layout, img, ppm, x0, y_top, ground, gppm, gdepth, facade_id, occ_rgba, origin, cfg.occluded_threshold)


def _occluder_layer(cv: Canvas, layout: FacadeLayout, rng) -> tuple[np.ndarray | None, tuple[int, int]]:
    """Trees and poles in their own RGBA layer on the texture's pixel grid, cropped to their
    bounding box: (layer, (col, row) of its top-left texel), or (None, (0, 0)) without any."""
    occluders = layout.occluders
    if not occluders:
        return None, (0, 0)
    boxes = np.array([e.box for e in occluders])
    rs, cs = cv.rows_cols((boxes[:, 0].min() - 1.0, boxes[:, 1].min(), boxes[:, 2].max() + 0.1, boxes[:, 3].max()))
    if rs.stop <= rs.start or cs.stop <= cs.start:
        return None, (0, 0)
    rgba = np.zeros((rs.stop - rs.start, cs.stop - cs.start, 4), np.uint8)
    layer = Canvas(rgba, cv.ppm, cv.x0 + cs.start / cv.ppm, cv.y_top - rs.start / cv.ppm)
    paint_elements(layer, occluders, rng, rgba[..., 3], layout.style["wall"])
    return rgba, (cs.start, rs.start)


def _paint_windows(cv: Canvas, layout: FacadeLayout, rng, cfg: FacadeConfig, test: bool) -> None:
    st = layout.style
    if test:
        for box in layout.windows_m:
            cv.fill(box, np.array(cfg.test_colour, np.uint8))
        return
    fm = st["frame_m"]
    frame = np.array(st["frame"], np.uint8)
    glass = np.array(st["glass"], np.float32)
    sill_col = np.clip(np.array(st["wall"]) * 1.15 + 20, 0, 255).astype(np.uint8)
    for box in layout.windows_m:
        x1, y1, x2, y2 = box
        cv.fill((x1 - 0.06, y1 - 0.07, x2 + 0.06, y1), sill_col)  # sill (not part of the box)
        cv.fill(box, frame)
        inner = (x1 + fm, y1 + fm, x2 - fm, y2 - fm)
        rs, cs = cv.rows_cols(inner)
        h, w = rs.stop - rs.start, cs.stop - cs.start
        if h <= 0 or w <= 0:
            continue
        # glass: darker at the bottom, sky reflected at the top, a diagonal glare streak
        yy = np.linspace(0, 1, h, dtype=np.float32)[:, None, None]
        g = glass[None, None, :] * (1.25 - 0.5 * yy) + rng.uniform(-8, 8)
        if st["reflection"]:
            xx = np.linspace(0, 1, w, dtype=np.float32)[None, :, None]
            off = rng.uniform(-0.5, 1.0)
            streak = np.exp(-(((xx + yy * 0.6) - off) ** 2) / 0.01) * rng.uniform(40, 110)
            g = g + streak
        g = np.broadcast_to(g, (h, w, 3))
        if st["blinds"] and rng.random() < 0.6:
            depth = int(h * rng.uniform(0.15, 0.8))
            stripes = np.full((depth, w, 3), 215.0, np.float32)
            stripes[::max(2, int(0.03 * cv.ppm))] = 170.0
            g = g.copy()
            g[:depth] = stripes
        cv.img[rs, cs] = np.clip(g, 0, 255).astype(np.uint8)
        if st["grille"]:
            for gx in np.arange(x1 + fm + 0.12, x2 - fm - 0.05, 0.12):
                cv.fill((gx - 0.012, y1 + fm, gx + 0.012, y2 - fm), np.clip(frame * 0.5, 0, 255).astype(np.uint8))
        if st["hood"]:
            gap = 0.08
            cv.fill((x1 - 0.2, y2 + gap, x2 + 0.2, y2 + gap + 0.12), np.clip(np.array(st["wall"]) * 1.1 + 15, 0, 255).astype(np.uint8))
            cv.fill((x1 - 0.2, y2 + 0.02, x2 + 0.2, y2 + gap), np.clip(np.array(st["wall"]) * 0.55, 0, 255).astype(np.uint8))
        if st["mullion"] and x2 - x1 > 0.9:
            xm = (x1 + x2) / 2
            cv.fill((xm - fm / 2, y1, xm + fm / 2, y2), frame)
        if st["transom"] and y2 - y1 > 1.2:
            yt = y2 - (y2 - y1) * 0.28
            cv.fill((x1, yt - fm / 2, x2, yt + fm / 2), frame)


def _paint_ground(rng, st: dict, x_lo: float, x_hi: float, test: bool) -> tuple[np.ndarray, float, float]:
    """Ground plane Y = 0 from the facade (Z = 0) out to 20 m: a pavement strip, then street."""
    gppm, depth = 40.0, 20.0
    w = int(np.ceil((x_hi - x_lo) * gppm))
    h = int(np.ceil(depth * gppm))
    base = np.array(st["ground"], np.float32)
    if test:
        return np.full((h, w, 3), base.astype(np.uint8)), gppm, depth
    g = base[None, None, :] + _tiled_noise(rng, (h, w), 10.0)[..., None]
    strip = int(rng.uniform(1.0, 2.5) * gppm)
    g[:strip] = np.array([175, 170, 160], np.float32) + _tiled_noise(rng, (strip, w), 6.0)[..., None]
    g[::int(0.5 * gppm), :][:strip // int(0.5 * gppm) + 1] *= 0.8  # paving slabs
    g[strip:strip + 3] = 120.0  # kerb
    return np.clip(g, 0, 255).astype(np.uint8), gppm, depth


def generate_facade(rng: np.random.Generator, cfg: FacadeConfig, facade_id: str = "") -> Facade:
    """Layout + painting in one call (the layout uses ``rng`` first, then the painting)."""
    layout = generate_layout(rng, cfg)
    return paint_facade(layout, rng, cfg, facade_id)


# -- real rectified facades ---------------------------------------------------------------------


def facade_from_image(image: np.ndarray, boxes_px: np.ndarray, rng: np.random.Generator, cfg: FacadeConfig,
                      window_width_m: float | None = 1.2, storey_height_m: float | None = None,
                      facade_id: str = "", min_window_px: float = 4.0, source: str = "cmp",
                      complete_labels: bool = True) -> Facade:
    """A facade from a rectified facade photo (RGB) with window boxes ``x1, y1, x2, y2`` in pixels.
    ``source`` names the photo's dataset (the truth's ``facade_source``); ``complete_labels``:
    whether every window of the photo is boxed.

    The metric scale comes from the median window width (``window_width_m``) or, when given,
    from the median vertical spacing of window rows (``storey_height_m``). The image bottom is
    the ground (Y = 0), its top the roof; windows are grouped into storeys by row overlap.
    """
    b = np.asarray(boxes_px, np.float64).reshape(-1, 4)
    b = b[((b[:, 2] - b[:, 0]) >= min_window_px) & ((b[:, 3] - b[:, 1]) >= min_window_px)]
    if len(b) == 0:
        raise ValueError(f"{facade_id or 'facade image'}: no window boxes of at least {min_window_px} px")
    h_img, w_img = image.shape[:2]
    # rows in the Y-up frame (image bottom = ground), so that row 0 is the lowest
    rows = group_rows_by_overlap(np.column_stack([b[:, 0], h_img - b[:, 3], b[:, 2], h_img - b[:, 1]]), 0.5).labels
    if storey_height_m is not None and rows.max() > 0:
        centres = np.array([np.median((b[rows == r, 1] + b[rows == r, 3]) / 2) for r in range(rows.max() + 1)])
        ppm = float(np.median(np.abs(np.diff(centres)))) / storey_height_m
    else:
        ppm = float(np.median(b[:, 2] - b[:, 0])) / float(window_width_m or 1.2)
    wm, hm = w_img / ppm, h_img / ppm
    wins = np.column_stack([b[:, 0] / ppm, hm - b[:, 3] / ppm, b[:, 2] / ppm, hm - b[:, 1] / ppm])
    order = np.lexsort((wins[:, 0], rows))
    wins, rows = wins[order], rows[order]
    # storeys from the rows: boundaries half-way between neighbouring rows
    n_rows = int(rows.max()) + 1
    lo = np.array([wins[rows == r, 1].min() for r in range(n_rows)])
    hi = np.array([wins[rows == r, 3].max() for r in range(n_rows)])
    cuts = np.concatenate([[0.0], (hi[:-1] + lo[1:]) / 2, [hm]])
    occluders = place_occluders(rng, cfg, wm, hm)  # trees / poles in front (tree_prob, pole_prob)
    layout = FacadeLayout(wm, hm, cuts[:-1], np.diff(cuts), wins, rows, [], occluders, draw_style(rng, cfg), source,
                          occluder_depth_m=sample_range(rng, cfg.occluder_depth_m))

    margin_px = int(round(cfg.margin_m * ppm))
    sky_px = int(round(cfg.sky_m * ppm))
    tex = cv2.copyMakeBorder(np.ascontiguousarray(image[..., :3]), sky_px, 0, margin_px, margin_px, cv2.BORDER_REPLICATE)
    top = np.array(layout.style["sky_top"], np.float32)
    grad = np.linspace(0, 1, sky_px, dtype=np.float32)[:, None]
    edge = image[:3, :, :3].reshape(-1, 3).mean(axis=0).astype(np.float32)  # meet the photo's top smoothly
    tex[:sky_px] = np.clip(top * (1 - grad) + edge * grad, 0, 255).astype(np.uint8)[:, None, :]
    x0, y_top = -margin_px / ppm, hm + sky_px / ppm
    occ_rgba, origin = _occluder_layer(Canvas(tex, ppm, x0, y_top), layout, rng)
    ground, gppm, gdepth = _paint_ground(rng, layout.style, x0, wm - x0, False)
    return Facade(layout, tex, ppm, x0, y_top, ground, gppm, gdepth, facade_id, occ_rgba, origin, cfg.occluded_threshold,
                  bool(complete_labels))
