"""The detector's codec: windows -> training targets (encode) and network maps -> windows (decode).

Coordinates. Quads are continuous pixel coordinates (pixel ``k`` spans ``[k, k+1)``). The network
sees the image resized so its long side is ``input_long_side`` (aspect kept) and padded right and
bottom to a multiple of ``pad_multiple`` (a :class:`Letterbox`). Output maps have stride
``stride``; map cell ``j`` covers input pixels ``[stride*j, stride*(j+1))``, so an input
coordinate ``x`` sits at map coordinate ``u = x / stride - 0.5`` and back ``x = (u + 0.5) * stride``.

Channels. Heatmaps: the 4 corners in ``CORNER_ORDER`` then the window center (5 channels). Tags:
one channel per corner (4), optionally with a trailing embedding dimension ``D`` (flip TTA
concatenates the unflipped and the flipped-back tags, D = 2). Offsets (optional, 8 channels):
at a window's center cell, each corner's map coordinates minus that cell's, (x, y) per corner in
CORNER_ORDER.

Decoders (``decoder``). ``corners``: the paper's -- corner peaks grouped by their tags, kept where
the center heatmap confirms them (Li et al.'s fusion). ``center``: each center peak gives a quad
from its regressed offsets, each corner snapped to a corner peak of its type when one lies near
(``snap_radius`` x the window's size); no grouping can fail. ``fusion``: both, merged by NMS.
"""
from __future__ import annotations

import warnings
from dataclasses import asdict, dataclass, fields

from typing import Any

import cv2
import numpy as np

from windowcount.codec.letterbox import Letterbox
from windowcount.geometry import nms
from windowcount.structures import HFLIP_CORNER_PERM, Detections, quads_to_boxes

NUM_CORNERS = 4
NUM_HEATMAPS = NUM_CORNERS + 1  # + window center
NUM_OFFSETS = 2 * NUM_CORNERS
CENTER = NUM_CORNERS
DECODERS = ("corners", "center", "fusion")
# Position of each corner relative to the window, (sx, sy) in {-1, +1}: TL, TR, BR, BL.
CORNER_SIGNS = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], dtype=np.float32)
_BIG = 1e6


@dataclass
class CodecConfig:
    """Encoding and decoding parameters (the ``model.codec`` config group)."""

    input_long_side: int = 384
    pad_multiple: int = 32
    stride: int = 4
    sigma: float = 2.0
    max_objects: int = 512
    # labelled region (for datasets that leave windows unlabelled): each window's axis-aligned box
    # dilated by this fraction of its width / height on each side
    label_region_margin: float = 0.5
    # decoding
    peak_threshold: float = 0.1
    # corner peaks in (weak_peak_threshold, peak_threshold] never start or contest a group; after the
    # grouping they fill the missing corners of groups with 2-3 (None: off)
    weak_peak_threshold: float | None = None
    top_k: int = 300
    nms_kernel: int = 3
    subpixel: bool = True
    tag_threshold: float = 3.0
    geometric_check: bool = True
    distance_weight: float = 0.01  # tie-breaker: cost per map cell from the group's corners
    missing_corner: str = "complete"  # drop | complete
    center_threshold: float = 0.5  # Li et al.'s heatmap fusion; <= 0 disables
    score_threshold: float = 0.3
    nms_iou: float | None = 0.5  # duplicate groups of one window; None disables
    decoder: str = "corners"  # corners (the paper's) | center | fusion: see the module doc
    snap_radius: float = 0.25  # center decoder: snap a corner within this fraction of the window size

    @classmethod
    def from_dict(cls, d: dict | None) -> "CodecConfig":
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"codec config: unknown keys {sorted(unknown)}; expected some of {sorted(known)}")
        cfg = cls(**d)
        if cfg.decoder not in DECODERS:
            raise ValueError(f"codec config: decoder must be one of {DECODERS}, got {cfg.decoder!r}")
        if cfg.missing_corner not in ("drop", "complete"):
            raise ValueError(f"codec config: missing_corner must be 'drop' or 'complete', got {cfg.missing_corner!r}")
        m = cfg.label_region_margin
        if isinstance(m, bool) or not isinstance(m, (int, float)) or not (np.isfinite(m) and m >= 0):
            raise ValueError(f"codec config: label_region_margin must be a number >= 0, got {cfg.label_region_margin!r}")
        w = cfg.weak_peak_threshold
        if w is not None and (isinstance(w, bool) or not isinstance(w, (int, float)) or not 0 <= w < cfg.peak_threshold):
            raise ValueError(f"codec config: weak_peak_threshold must be null or a number in [0, peak_threshold={cfg.peak_threshold}), got {w!r}")
        if cfg.pad_multiple % cfg.stride:
            raise ValueError(f"codec config: pad_multiple {cfg.pad_multiple} must be a multiple of stride {cfg.stride}")
        return cfg

    def to_dict(self) -> dict:
        return asdict(self)

    def check_network(self, has_offsets: bool) -> None:
        """The ``center`` and ``fusion`` decoders read the offset head: fail at build time, not
        at the first image, when the network has none."""
        if self.decoder != "corners" and not has_offsets:
            raise ValueError(f"codec decoder {self.decoder!r} needs the offset head (model.head.offsets: true); this model has none: use decoder=corners")

    @property
    def positive_threshold(self) -> float:
        """Target value above which a cell is a peak: the nearest cell to a Gaussian center is
        at most half a cell away in x and y, so its value is >= exp(-0.5 / (2 sigma^2))."""
        return float(np.exp(-0.5 / (2 * self.sigma**2))) - 1e-4


# ----------------------------------------------------------------------------- encode


def _render_gaussians(points: np.ndarray, channels: np.ndarray, num_channels: int, h: int, w: int, sigma: float) -> np.ndarray:
    """Max of Gaussians at float map coordinates ``points`` (P, 2) into ``channels`` (P,)."""
    heat = np.zeros((num_channels, h, w), np.float32)
    if len(points) == 0:
        return heat
    r = int(np.ceil(3 * sigma))
    off = np.arange(-r, r + 1)
    cx = np.floor(points[:, 0] + 0.5).astype(np.int64)
    cy = np.floor(points[:, 1] + 0.5).astype(np.int64)
    gx = cx[:, None] + off[None, :]  # (P, K)
    gy = cy[:, None] + off[None, :]
    vx = np.exp(-((gx - points[:, :1]) ** 2) / (2 * sigma**2))
    vy = np.exp(-((gy - points[:, 1:]) ** 2) / (2 * sigma**2))
    val = (vy[:, :, None] * vx[:, None, :]).astype(np.float32)  # (P, K, K), separable
    ok = ((gy >= 0) & (gy < h))[:, :, None] & ((gx >= 0) & (gx < w))[:, None, :]
    flat = (channels[:, None, None] * h + gy[:, :, None]) * w + gx[:, None, :]
    np.maximum.at(heat.reshape(-1), flat[ok], val[ok])
    return heat


def labelled_region(quads: np.ndarray, out_h: int, out_w: int, cfg: CodecConfig) -> np.ndarray:
    """(out_h, out_w) bool: map cells that touch some window's axis-aligned box dilated by
    ``label_region_margin`` x its width (height) on each side, quads (N, 4, 2) in input pixels.

    Vectorised over windows: +1/-1 at the corners of each clipped cell rectangle in a 2-D
    difference array, then a cumulative sum along both axes."""
    q = np.asarray(quads, np.float32).reshape(-1, 4, 2)
    region = np.zeros((out_h, out_w), bool)
    if len(q) == 0 or out_h <= 0 or out_w <= 0:
        return region
    uv = q / cfg.stride - 0.5  # map coordinates; cell j spans [j - 0.5, j + 0.5)
    lo, hi = uv.min(axis=1), uv.max(axis=1)  # (N, 2)
    pad = cfg.label_region_margin * (hi - lo)
    lo, hi = lo - pad, hi + pad
    # Cells whose span meets [lo, hi]: j in (lo - 0.5, hi + 0.5], so a window always marks its own cells.
    j0 = np.floor(lo - 0.5).astype(np.int64) + 1
    j1 = np.floor(hi + 0.5).astype(np.int64)
    size = np.array([out_w, out_h], np.int64)
    j0 = np.clip(j0, 0, size)
    j1 = np.clip(j1 + 1, 0, size)  # exclusive end
    ok = (j1 > j0).all(axis=1)
    x0, y0, x1, y1 = j0[ok, 0], j0[ok, 1], j1[ok, 0], j1[ok, 1]
    w1 = out_w + 1
    flat = np.concatenate([y0 * w1 + x0, y0 * w1 + x1, y1 * w1 + x0, y1 * w1 + x1])
    sign = np.repeat(np.array([1, -1, -1, 1], np.int64), len(x0))
    diff = np.bincount(flat, weights=sign, minlength=(out_h + 1) * w1).reshape(out_h + 1, w1)
    return diff.cumsum(axis=0).cumsum(axis=1)[:out_h, :out_w] > 0.5


def encode(
    quads: np.ndarray, out_h: int, out_w: int, cfg: CodecConfig, visible: np.ndarray | None = None,
    region_quads: np.ndarray | None = None,
) -> dict[str, np.ndarray]:
    """Training targets for windows given in network-input pixels.

    quads (N, 4, 2) in CORNER_ORDER; ``visible`` (N, 4) bool marks corners inside the crop (all by
    default, and corners outside the map are masked regardless). The center is the mean of the
    four corners (also of corners outside the crop). Returns ``heatmaps`` (5, out_h, out_w),
    ``tag_index`` (max_objects, 4) int64 flat map indices, ``tag_mask`` (max_objects, 4) bool;
    ``offset_index`` (max_objects,) flat index of each window's center cell, ``offset_target``
    (max_objects, 8) its corners minus that cell in map cells, ``offset_mask`` (max_objects,)
    bool (center inside the map); windows with at least one visible corner are packed first.
    ``labelled_region`` (out_h, out_w) bool (:func:`labelled_region`) covers every given window,
    also those not encoded (all corners off the map, over ``max_objects``), and ``region_quads``
    (K, 4, 2): windows that mark a labelled place without being targets (ignore-flagged ones).
    """
    q = np.asarray(quads, np.float32).reshape(-1, 4, 2)
    region_src = q if region_quads is None else np.concatenate([q, np.asarray(region_quads, np.float32).reshape(-1, 4, 2)])
    region = labelled_region(region_src, out_h, out_w, cfg)
    vis = np.ones(q.shape[:2], bool) if visible is None else np.asarray(visible, bool).reshape(-1, 4).copy()
    uv = q / cfg.stride - 0.5  # map coordinates
    cell = np.floor(uv + 0.5).astype(np.int64)
    vis &= (cell[..., 0] >= 0) & (cell[..., 0] < out_w) & (cell[..., 1] >= 0) & (cell[..., 1] < out_h)
    keep = vis.any(axis=1)
    q, uv, cell, vis = q[keep], uv[keep], cell[keep], vis[keep]
    if len(q) > cfg.max_objects:
        warnings.warn(f"encode: {len(q)} windows in one crop, keeping the first {cfg.max_objects} (codec.max_objects)")
        q, uv, cell, vis = q[: cfg.max_objects], uv[: cfg.max_objects], cell[: cfg.max_objects], vis[: cfg.max_objects]
    n = len(q)
    center = uv.mean(axis=1)  # (n, 2)
    ccell = np.floor(center + 0.5).astype(np.int64)
    cvis = (ccell[:, 0] >= 0) & (ccell[:, 0] < out_w) & (ccell[:, 1] >= 0) & (ccell[:, 1] < out_h)
    pts = np.concatenate([uv[vis], center[cvis]])
    chans = np.concatenate([np.nonzero(vis)[1], np.full(int(cvis.sum()), CENTER)]).astype(np.int64)
    heat = _render_gaussians(pts, chans, NUM_HEATMAPS, out_h, out_w, cfg.sigma)
    tag_index = np.zeros((cfg.max_objects, NUM_CORNERS), np.int64)
    tag_mask = np.zeros((cfg.max_objects, NUM_CORNERS), bool)
    tag_index[:n] = np.where(vis, cell[..., 1] * out_w + cell[..., 0], 0)
    tag_mask[:n] = vis
    offset_index = np.zeros(cfg.max_objects, np.int64)
    offset_target = np.zeros((cfg.max_objects, NUM_OFFSETS), np.float32)
    offset_mask = np.zeros(cfg.max_objects, bool)
    offset_index[:n] = np.where(cvis, ccell[:, 1] * out_w + ccell[:, 0], 0)
    offset_target[:n] = (uv - ccell[:, None, :]).reshape(n, NUM_OFFSETS)
    offset_mask[:n] = cvis
    return {"heatmaps": heat, "tag_index": tag_index, "tag_mask": tag_mask,
            "offset_index": offset_index, "offset_target": offset_target, "offset_mask": offset_mask,
            "labelled_region": region}


# ----------------------------------------------------------------------------- decode


def as_maps(x: Any) -> np.ndarray:
    """A network map as a float32 numpy array; a torch tensor (the training loop's) is moved to the
    CPU first. Duck-typed so that decoding never imports torch."""
    if hasattr(x, "detach"):
        x = x.detach().float().cpu().numpy()
    return np.asarray(x, dtype=np.float32)


def flip_merge(heatmaps: np.ndarray, tags: np.ndarray, heatmaps_f: np.ndarray, tags_f: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Merge outputs on an image and on its horizontal flip (test-time augmentation).

    The flipped outputs are flipped back and their corner channels swapped (the flipped image's
    top-left channel holds the original's top-right corners). Heatmaps are averaged; tags of the
    two passes are two independent embeddings, so they are concatenated into a 2-D tag
    (B, 4, 2, H, W) rather than averaged or left out. numpy float32 in and out.
    """
    heatmaps, tags, heatmaps_f, tags_f = (as_maps(a) for a in (heatmaps, tags, heatmaps_f, tags_f))
    perm = list(HFLIP_CORNER_PERM)
    hm_back = heatmaps_f[..., ::-1][:, perm + [CENTER]]
    tg_back = tags_f[..., ::-1][:, perm]
    if tags.ndim == 4:
        tags, tg_back = tags[:, :, None], tg_back[:, :, None]
    return 0.5 * (heatmaps + hm_back), np.concatenate([tags, tg_back], axis=2)


def flip_merge_offsets(offsets: np.ndarray, offsets_f: np.ndarray) -> np.ndarray:
    """Average offsets (B, 8, H, W) with those of the flipped image, flipped back: x offsets change
    sign and the corner slots swap (the flipped image's top-left is the original's top-right).
    A center's flipped-back cell is its own only up to the map's mirror, exact at cell centers."""
    offsets, offsets_f = as_maps(offsets), as_maps(offsets_f)
    b, _, h, w = offsets_f.shape
    back = offsets_f[..., ::-1].reshape(b, NUM_CORNERS, 2, h, w)[:, list(HFLIP_CORNER_PERM)]
    back = back * np.array([-1.0, 1.0], np.float32).reshape(1, 1, 2, 1, 1)
    return 0.5 * (offsets + back.reshape(b, NUM_OFFSETS, h, w))


def _local_maxima(hm: np.ndarray, kernel: int) -> np.ndarray:
    """(B, C, H, W) float32 -> the same with every cell that is not a local maximum set to 0."""
    b, c, h, w = hm.shape
    se = np.ones((kernel, kernel), np.uint8)
    # a max filter per map (the border counts as -inf, as max_pool2d's padding); a few maps per batch
    pooled = np.stack([cv2.dilate(m, se) for m in hm.reshape(-1, h, w)]).reshape(hm.shape)
    keep = hm == pooled
    # A peak exactly between cells is a plateau of equal maxima: keep only its last cell (the
    # one ``floor(u + 0.5)`` of the encoder), so a window does not yield duplicate peaks.
    pad = np.full((b, c, h + 1, w + 2), -1.0, np.float32)
    pad[:, :, :h, 1 : w + 1] = hm
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        keep &= pad[:, :, dy : dy + h, 1 + dx : 1 + dx + w] != hm
    return np.where(keep, hm, np.float32(0.0))


def _top_k(values: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The ``k`` largest of each row of (..., N): values and indices, best first, equal values by
    index (argpartition then a sort of the k only)."""
    n = values.shape[-1]
    if k < n:
        idx = np.argpartition(-values, k - 1, axis=-1)[..., :k]
    else:
        idx = np.broadcast_to(np.arange(n), values.shape).copy()
    val = np.take_along_axis(values, idx, axis=-1)
    order = np.lexsort((idx, -val), axis=-1)
    return np.take_along_axis(val, order, axis=-1), np.take_along_axis(idx, order, axis=-1)


def find_center_peaks(heatmaps: np.ndarray, offsets: np.ndarray, cfg: CodecConfig) -> dict[str, np.ndarray]:
    """Top-k center peaks and the quads their offsets regress, in map coordinates.

    Returns ``score`` (B, K) and ``quads`` (B, K, 4, 2) (cell + offset per corner)."""
    heatmaps, offsets = as_maps(heatmaps), as_maps(offsets)
    b, _, h, w = heatmaps.shape
    peaks = _local_maxima(heatmaps[:, CENTER : CENTER + 1], cfg.nms_kernel).reshape(b, -1)
    k = min(cfg.top_k, h * w)
    score, idx = _top_k(peaks, k)  # (B, K)
    off = np.take_along_axis(offsets.reshape(b, NUM_OFFSETS, -1), idx[:, None, :], axis=2)  # (B, 8, K)
    off = off.transpose(0, 2, 1).reshape(b, k, NUM_CORNERS, 2)
    cell = np.stack([idx % w, idx // w], -1).astype(np.float32)  # (B, K, 2)
    return {"score": score, "quads": cell[:, :, None, :] + off}


def snap_corners(quads: np.ndarray, corner_score: np.ndarray, corner_xy: np.ndarray, cfg: CodecConfig) -> tuple[np.ndarray, np.ndarray]:
    """Move each regressed corner to the nearest corner peak of its type within ``snap_radius``
    x the window's smaller side (at least one cell): peaks localise better than a regression
    read at a distant center. quads (N, 4, 2); corner peaks score (4, K), xy (4, K, 2).
    Returns the snapped quads and (N, 4) bool, which corners snapped."""
    q = quads.copy()
    snapped = np.zeros(q.shape[:2], bool)
    if len(q) == 0:
        return q, snapped
    side = np.minimum(np.linalg.norm(q[:, 1] - q[:, 0], axis=-1), np.linalg.norm(q[:, 3] - q[:, 0], axis=-1))
    radius = np.maximum(cfg.snap_radius * side, 1.0)  # (N,)
    for c in range(NUM_CORNERS):
        ok = corner_score[c] > cfg.peak_threshold
        if not ok.any():
            continue
        cand = corner_xy[c][ok]  # (K, 2)
        dist = np.linalg.norm(q[:, None, c] - cand[None], axis=-1)  # (N, K)
        j = dist.argmin(axis=1)
        hit = dist[np.arange(len(q)), j] <= radius
        q[hit, c] = cand[j[hit]]
        snapped[hit, c] = True
    return q, snapped


def find_peaks(heatmaps: np.ndarray, tags: np.ndarray, cfg: CodecConfig) -> dict[str, np.ndarray]:
    """Top-k corner peaks per channel at map resolution, with sub-pixel offsets and their tags.

    heatmaps (B, 5, H, W) probabilities; tags (B, 4, H, W) or (B, 4, D, H, W).
    Returns numpy arrays: ``score`` (B, 4, K), ``xy`` (B, 4, K, 2) map coordinates, ``tag``
    (B, 4, K, D).
    """
    heatmaps, tags = as_maps(heatmaps), as_maps(tags)
    b, _, h, w = heatmaps.shape
    if tags.ndim == 4:
        tags = tags[:, :, None]
    d = tags.shape[2]
    hm = heatmaps[:, :NUM_CORNERS]
    peaks = _local_maxima(hm, cfg.nms_kernel)
    k = min(cfg.top_k, h * w)
    score, idx = _top_k(peaks.reshape(b, NUM_CORNERS, -1), k)  # (B, 4, K)
    iy, ix = idx // w, idx % w
    fx, fy = ix.astype(np.float32), iy.astype(np.float32)
    if cfg.subpixel:
        # Parabola through the log of the 3 neighbours: exact for a Gaussian peak. The log is
        # taken at the peaks' neighbours only, not over the whole map.
        flat = hm.reshape(b, NUM_CORNERS, -1)

        def at(yy: np.ndarray, xx: np.ndarray) -> np.ndarray:
            v = np.take_along_axis(flat, np.clip(yy, 0, h - 1) * w + np.clip(xx, 0, w - 1), axis=2)
            return np.log(np.maximum(v, np.float32(1e-6)))

        c = at(iy, ix)
        for coord, minus, plus, inside in (
            (fx, at(iy, ix - 1), at(iy, ix + 1), (ix > 0) & (ix < w - 1)),
            (fy, at(iy - 1, ix), at(iy + 1, ix), (iy > 0) & (iy < h - 1)),
        ):
            den = minus - 2 * c + plus
            ok = inside & (den < -1e-9)
            off = np.where(ok, 0.5 * (minus - plus) / np.minimum(den, np.float32(-1e-9)), np.float32(0.0))
            coord += np.clip(off, np.float32(-0.5), np.float32(0.5))
    tg = tags.reshape(b, NUM_CORNERS, d, -1)
    tag = np.take_along_axis(tg, idx[:, :, None, :], axis=3).transpose(0, 1, 3, 2)  # (B, 4, K, D)
    return {"score": score, "xy": np.stack([fx, fy], -1), "tag": np.ascontiguousarray(tag)}


def _geometry_violation(group_xy: np.ndarray, cand_xy: np.ndarray, corner: int) -> np.ndarray:
    """(G, 4, 2) groups (NaN = missing corner), (K, 2) candidates of type ``corner`` -> (G, K) bool:
    True where the candidate is on the wrong side of one of the group's corners (a top-right
    corner must lie right of the top-left one, ...)."""
    d = CORNER_SIGNS[corner][None, :] - CORNER_SIGNS  # (4, 2): required direction per existing corner
    diff = cand_xy[None, :, None, :] - group_xy[:, None, :, :]  # (G, K, 4, 2)
    with np.errstate(invalid="ignore"):
        wrong = (diff * d[None, None]) <= 0
    wrong &= (d != 0)[None, None] & ~np.isnan(diff)
    return wrong.any(axis=(2, 3))


def _assignment_cost(gxy: np.ndarray, mean_tag: np.ndarray, cxy: np.ndarray, ctag: np.ndarray, corner: int, cfg: CodecConfig) -> np.ndarray:
    """(G, K) cost of giving groups (corners (G, 4, 2), NaN = missing; mean tags (G, D)) the
    candidates of type ``corner`` (K, 2) with tags (K, D): RMS tag distance + ``distance_weight`` x
    the distance in cells to the group's corners; ``_BIG`` where forbidden (tag distance above
    ``tag_threshold``, a geometrically impossible pair)."""
    dist = np.sqrt(((mean_tag[:, None, :] - ctag[None, :, :]) ** 2).mean(-1))  # (G, K)
    bad = dist > cfg.tag_threshold
    if cfg.geometric_check:
        bad |= _geometry_violation(gxy, cxy, corner)
    if cfg.distance_weight > 0:
        anchor = np.nanmean(gxy, axis=1)  # (G, 2) mean of the corners found so far
        dist = dist + cfg.distance_weight * np.sqrt(((anchor[:, None] - cxy[None]) ** 2).sum(-1))
    return np.where(bad, _BIG, dist)


def _assign(groups: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], rows: np.ndarray, cxy: np.ndarray,
            cscore: np.ndarray, ctag: np.ndarray, corner: int, cfg: CodecConfig) -> np.ndarray:
    """Give the groups ``rows`` of ``groups`` (corners, corner scores, tag sums, corner counts;
    updated in place) the candidates of type ``corner`` by the Hungarian algorithm on
    :func:`_assignment_cost`. Returns the indices of the candidates assigned."""
    from scipy.optimize import linear_sum_assignment  # here: scipy.optimize costs ~0.5 s to import, the center decoder needs none

    gxy, gscore, gtag_sum, gcount = groups
    cost = _assignment_cost(gxy[rows], gtag_sum[rows] / gcount[rows, None], cxy, ctag, corner, cfg)
    r, cols = linear_sum_assignment(cost)
    good = cost[r, cols] < _BIG
    r, cols = rows[r[good]], cols[good]
    gxy[r, corner] = cxy[cols]
    gscore[r, corner] = cscore[cols]
    gtag_sum[r] += ctag[cols]
    gcount[r] += 1
    return cols


def group_corners(score: np.ndarray, xy: np.ndarray, tag: np.ndarray, cfg: CodecConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Group one image's corner peaks into windows.

    score (4, K), xy (4, K, 2), tag (4, K, D), peaks below ``peak_threshold`` ignored. Corner types
    are added in CORNER_ORDER; each step assigns the candidates to the groups so far with the
    Hungarian algorithm on the tag distance (RMS over D) to the group's mean tag (plus
    ``distance_weight`` x the distance in cells to the group's corners, a tie-breaker), forbidding
    tag distances above ``tag_threshold`` and geometrically impossible pairs; unassigned candidates
    start new groups. With ``weak_peak_threshold``, the weaker peaks then fill the missing corners
    of groups with 2 or 3 (the same cost; one peak to one group), so they can complete a window
    without displacing a strong peak from its own. Returns quads (G, 4, 2) in map coordinates,
    corner scores (G, 4) and a (G, 4) bool mask of the corners found (NaN where missing).
    """
    d = tag.shape[-1]
    gxy = np.zeros((0, 4, 2), np.float32)
    gscore = np.zeros((0, 4), np.float32)
    gtag_sum = np.zeros((0, d), np.float32)
    gcount = np.zeros((0,), np.float32)
    for c in range(NUM_CORNERS):
        ok = score[c] > cfg.peak_threshold
        cxy, cscore, ctag = xy[c][ok], score[c][ok], tag[c][ok]
        k = len(cxy)
        if k == 0:
            continue
        new = np.ones(k, bool)
        if len(gxy):
            new[_assign((gxy, gscore, gtag_sum, gcount), np.arange(len(gxy)), cxy, cscore, ctag, c, cfg)] = False
        m = int(new.sum())
        add_xy = np.full((m, 4, 2), np.nan, np.float32)
        add_xy[:, c] = cxy[new]
        add_score = np.full((m, 4), np.nan, np.float32)
        add_score[:, c] = cscore[new]
        gxy = np.concatenate([gxy, add_xy])
        gscore = np.concatenate([gscore, add_score])
        gtag_sum = np.concatenate([gtag_sum, ctag[new]])
        gcount = np.concatenate([gcount, np.ones(m, np.float32)])
    if cfg.weak_peak_threshold is not None and len(gxy):
        fill = (gcount >= 2) & (gcount < NUM_CORNERS)  # fixed before filling: a pair may gain two corners
        for c in range(NUM_CORNERS):
            rows_c = np.flatnonzero(fill & np.isnan(gscore[:, c]))
            ok = (score[c] > cfg.weak_peak_threshold) & (score[c] <= cfg.peak_threshold)
            if not len(rows_c) or not ok.any():
                continue
            _assign((gxy, gscore, gtag_sum, gcount), rows_c, xy[c][ok], score[c][ok], tag[c][ok], c, cfg)
    found = ~np.isnan(gscore)
    return gxy, gscore, found


def _complete_quads(quads: np.ndarray, found: np.ndarray) -> np.ndarray:
    """Fill the one missing corner of 3-corner groups as a parallelogram: p_k = p_{k-1} + p_{k+1} - p_{k+2}."""
    q = quads.copy()
    missing = ~found
    one = missing.sum(1) == 1
    if one.any():
        k = np.argmax(missing[one], axis=1)
        qq = q[one]
        r = np.arange(len(k))
        qq[r, k] = qq[r, (k + 1) % 4] + qq[r, (k + 3) % 4] - qq[r, (k + 2) % 4]
        q[one] = qq
    return q


def _bilinear(channel: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Sample (H, W) at float map coordinates (N, 2), clamped to the map."""
    h, w = channel.shape
    u = np.clip(uv[:, 0], 0, w - 1)
    v = np.clip(uv[:, 1], 0, h - 1)
    x0 = np.clip(np.floor(u).astype(np.int64), 0, max(w - 2, 0))
    y0 = np.clip(np.floor(v).astype(np.int64), 0, max(h - 2, 0))
    x1, y1 = np.minimum(x0 + 1, w - 1), np.minimum(y0 + 1, h - 1)
    ax, ay = u - x0, v - y0
    return (
        channel[y0, x0] * (1 - ax) * (1 - ay)
        + channel[y0, x1] * ax * (1 - ay)
        + channel[y1, x0] * (1 - ax) * ay
        + channel[y1, x1] * ax * ay
    )


def _decode_corner_groups(score: np.ndarray, xy: np.ndarray, tag: np.ndarray, center: np.ndarray, cfg: CodecConfig) -> tuple[np.ndarray, np.ndarray]:
    """The paper's decoder for one image: grouped corner peaks, completed, confirmed by the center
    heatmap. Returns quads (N, 4, 2) in map coordinates and scores (N,)."""
    quads, cscore, found = group_corners(score, xy, tag, cfg)
    nfound = found.sum(1)
    keep = nfound == 4 if cfg.missing_corner == "drop" else nfound >= 3
    quads, cscore, found = quads[keep], cscore[keep], found[keep]
    quads = _complete_quads(quads, found)
    scores = np.nanmean(cscore, axis=1) if len(cscore) else np.zeros(0, np.float32)
    if cfg.center_threshold > 0 and len(quads):
        keep = _bilinear(center, quads.mean(axis=1)) >= cfg.center_threshold
        quads, scores = quads[keep], scores[keep]
    return quads, scores


def _decode_centers(score: np.ndarray, quads: np.ndarray, corner_score: np.ndarray, corner_xy: np.ndarray, cfg: CodecConfig) -> tuple[np.ndarray, np.ndarray]:
    """The center decoder for one image: center peaks above ``peak_threshold``, their regressed
    quads snapped to corner peaks. Score: the center peak's value."""
    ok = score > cfg.peak_threshold
    quads, scores = quads[ok], score[ok]
    if cfg.snap_radius > 0:
        quads, _ = snap_corners(quads, corner_score, corner_xy, cfg)
    return quads.astype(np.float32), scores.astype(np.float32)


def decode(
    heatmaps: np.ndarray, tags: np.ndarray, letterboxes: list[Letterbox], cfg: CodecConfig, offsets: np.ndarray | None = None
) -> list[Detections]:
    """Network outputs -> windows in original image pixels, one :class:`Detections` per image.

    heatmaps (B, 5, H, W) probabilities (after the sigmoid); tags (B, 4, H, W) or (B, 4, D, H, W);
    offsets (B, 8, H, W), needed by the ``center`` and ``fusion`` decoders. numpy float32 arrays
    (torch tensors are accepted and moved to numpy once).
    """
    heatmaps, tags = as_maps(heatmaps), as_maps(tags)
    offsets = None if offsets is None else as_maps(offsets)
    if len(letterboxes) != heatmaps.shape[0]:
        raise ValueError(f"decode: {heatmaps.shape[0]} outputs but {len(letterboxes)} letterboxes")
    use_corners = cfg.decoder in ("corners", "fusion")
    use_centers = cfg.decoder in ("center", "fusion")
    if use_centers and offsets is None:
        raise ValueError(f"codec decoder {cfg.decoder!r} needs the offset head (model.head.offsets: true); this model has none: use decoder=corners")
    peaks = find_peaks(heatmaps, tags, cfg)
    centers = find_center_peaks(heatmaps, offsets, cfg) if use_centers else None
    center = heatmaps[:, CENTER]
    out = []
    for i, lb in enumerate(letterboxes):
        parts_q, parts_s = [np.zeros((0, 4, 2), np.float32)], [np.zeros(0, np.float32)]
        if use_centers:
            q, sc = _decode_centers(centers["score"][i], centers["quads"][i], peaks["score"][i], peaks["xy"][i], cfg)
            parts_q.append(q)
            parts_s.append(sc)
        if use_corners:
            q, sc = _decode_corner_groups(peaks["score"][i], peaks["xy"][i], peaks["tag"][i], center[i], cfg)
            parts_q.append(q.astype(np.float32))
            parts_s.append(sc.astype(np.float32))
        quads, scores = np.concatenate(parts_q), np.concatenate(parts_s)
        keep = scores >= cfg.score_threshold
        quads, scores = quads[keep], scores[keep]
        quads = lb.to_original((quads + 0.5) * cfg.stride)
        if cfg.nms_iou is not None and len(quads) > 1:
            k = nms(quads_to_boxes(quads), scores, cfg.nms_iou)
            quads, scores = quads[k], scores[k]
        out.append(Detections(quads, scores, "model"))
    return out
