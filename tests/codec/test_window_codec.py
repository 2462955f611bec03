"""Codec: ideal targets decode back to the windows they encode, exactly and in original pixels."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from windowcount.codec.letterbox import Letterbox, make_letterbox
from windowcount.codec.window_codec import (
    CodecConfig,
    decode,
    encode,
    find_peaks,
    flip_merge,
    flip_merge_offsets,
)
from windowcount.structures import HFLIP_CORNER_PERM, boxes_to_quads


def grid_windows(n: int, h: int, w: int, seed: int = 0, jitter: float = 3.0) -> np.ndarray:
    """n non-overlapping, slightly perspective-distorted windows on a grid over an h x w image."""
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n * w / h)))
    rows = int(np.ceil(n / cols))
    cw, ch = w / cols, h / rows
    k = np.arange(n)
    x1 = (k % cols) * cw + 0.2 * cw + rng.uniform(-1, 1, n)
    y1 = (k // cols) * ch + 0.2 * ch + rng.uniform(-1, 1, n)
    boxes = np.stack([x1, y1, x1 + 0.6 * cw, y1 + 0.6 * ch], 1)
    quads = boxes_to_quads(boxes)
    return quads + rng.uniform(-jitter, jitter, quads.shape).astype(np.float32)


def ideal_maps(quads_orig: np.ndarray, lb: Letterbox, cfg: CodecConfig, tag_gap: float = 12.0, drop: np.ndarray | None = None):
    """Perfect network outputs: encoded heatmaps and a tag map holding window id * gap in the
    3x3 cells around each corner (a real tag map is smooth, not a single cell)."""
    oh, ow = lb.pad_h // cfg.stride, lb.pad_w // cfg.stride
    vis = None if drop is None else ~drop
    t = encode(lb.to_input(quads_orig), oh, ow, cfg, vis)
    tags = np.zeros((4, oh, ow), np.float32)
    n = len(quads_orig)
    ids = np.arange(n, dtype=np.float32) * tag_gap
    for c in range(4):  # 4 corner channels, vectorised over windows
        m = t["tag_mask"][:n, c]
        iy, ix = np.divmod(t["tag_index"][:n, c][m], ow)
        for dy in (-1, 0, 1):
            for dx in (-1, 0, 1):
                tags[c, np.clip(iy + dy, 0, oh - 1), np.clip(ix + dx, 0, ow - 1)] = ids[m]
    return t["heatmaps"][None], tags[None]


def match_error(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    """Max corner error of each gt window to its nearest predicted window (same corner order)."""
    d = np.abs(pred[None] - gt[:, None]).max(axis=(2, 3))  # (G, P)
    return d.min(axis=1)


@pytest.mark.parametrize("n", [1, 2, 7, 30, 80, 150])
def test_ideal_maps_decode_to_the_same_windows(n: int) -> None:
    h, w = 900, 1300
    cfg = CodecConfig(input_long_side=1024 if n > 80 else 512)
    quads = grid_windows(n, h, w, seed=n)
    lb = make_letterbox(h, w, cfg.input_long_side)
    hm, tg = ideal_maps(quads, lb, cfg)
    det = decode(hm, tg, [lb], cfg)[0]
    assert len(det) == n
    assert set(det.sources) == {"model"}
    assert match_error(det.quads, quads).max() < 1.0
    assert np.all(det.scores > 0.9)


def test_letterbox_round_trip_and_padding() -> None:
    lb = make_letterbox(301, 517, 384, 32)
    assert lb.in_w == 384 and lb.pad_w == 384 and lb.pad_h % 32 == 0 and lb.pad_h >= lb.in_h
    q = grid_windows(5, 301, 517)
    np.testing.assert_allclose(lb.to_original(lb.to_input(q)), q, rtol=1e-5)


def test_missing_corner_completed_or_dropped() -> None:
    h, w = 400, 600
    quads = grid_windows(6, h, w, seed=3, jitter=0.0)  # parallelograms: completion is exact
    drop = np.zeros((6, 4), bool)
    drop[2, 1] = True  # window 2 loses its top-right corner
    drop[4, 3] = True  # window 4 its bottom-left
    for policy, expected in (("complete", 6), ("drop", 4)):
        cfg = CodecConfig(input_long_side=512, missing_corner=policy)
        lb = make_letterbox(h, w, cfg.input_long_side)
        hm, tg = ideal_maps(quads, lb, cfg, drop=drop)
        det = decode(hm, tg, [lb], cfg)[0]
        assert len(det) == expected, policy
        kept = quads if policy == "complete" else quads[[0, 1, 3, 5]]
        assert match_error(det.quads, kept).max() < 1.0


def test_two_missing_corners_are_dropped() -> None:
    quads = grid_windows(3, 300, 300, seed=1)
    drop = np.zeros((3, 4), bool)
    drop[1, :2] = True
    cfg = CodecConfig(input_long_side=384)
    lb = make_letterbox(300, 300, 384)
    det = decode(*ideal_maps(quads, lb, cfg, drop=drop), [lb], cfg)[0]
    assert len(det) == 2


def test_colliding_tags_are_split_by_geometry_and_far_tags_not_grouped() -> None:
    """Two side-by-side windows with the same tag still decode (geometry forbids a top-right
    left of its top-left); corners whose tags differ by more than the threshold never group."""
    cfg = CodecConfig(input_long_side=384, center_threshold=0.0)
    quads = boxes_to_quads(np.array([[40, 40, 120, 140], [200, 40, 280, 140]], np.float32))
    lb = make_letterbox(384, 384, 384)
    hm, tg = ideal_maps(quads, lb, cfg, tag_gap=0.0)  # identical tags
    det = decode(hm, tg, [lb], cfg)[0]
    assert len(det) == 2 and match_error(det.quads, quads).max() < 1.0
    # Now corrupt: each corner of window 0 gets a very different tag -> nothing groups into a 4/3-corner window.
    t = encode(lb.to_input(quads), 96, 96, cfg)
    tags = np.zeros((4, 96 * 96), np.float32)
    for c in range(4):
        tags[c, t["tag_index"][0, c]] = 100.0 * c
        tags[c, t["tag_index"][1, c]] = 50.0 + 0.1 * c
    det = decode(t["heatmaps"][None], tags.reshape(1, 4, 96, 96), [lb], cfg)[0]
    assert len(det) == 1 and match_error(det.quads, quads[1:]).max() < 1.0


def test_center_fusion_and_score_thresholds() -> None:
    quads = grid_windows(4, 300, 300, seed=2)
    cfg = CodecConfig(input_long_side=384)
    lb = make_letterbox(300, 300, 384)
    hm, tg = ideal_maps(quads, lb, cfg)
    hm_nocenter = hm.copy()
    hm_nocenter[:, 4] = 0
    assert len(decode(hm_nocenter, tg, [lb], cfg)[0]) == 0
    assert len(decode(hm_nocenter, tg, [lb], CodecConfig(input_long_side=384, center_threshold=0))[0]) == 4
    assert len(decode(hm * 0.5, tg, [lb], CodecConfig(input_long_side=384, center_threshold=0, score_threshold=0.6))[0]) == 0


def test_empty_maps_decode_to_nothing() -> None:
    cfg = CodecConfig()
    lb = make_letterbox(384, 384, 384)
    det = decode(np.zeros((1, 5, 96, 96), np.float32), np.zeros((1, 4, 96, 96), np.float32), [lb], cfg)
    assert len(det) == 1 and len(det[0]) == 0


def test_encode_masks_corners_outside_and_packs_windows() -> None:
    cfg = CodecConfig(max_objects=8)
    quads = boxes_to_quads(np.array([[-50, -50, -10, -10], [10, 10, 50, 60], [360, 10, 420, 60]], np.float32))
    t = encode(quads, 96, 96, cfg)
    assert t["tag_mask"][:2].tolist() == [[True] * 4, [True, False, False, True]]
    assert not t["tag_mask"][2:].any()
    assert t["heatmaps"].shape == (5, 96, 96) and t["heatmaps"].max() <= 1.0
    # peak of the top-left channel of window 1 at (10, 10) px -> map (2, 2)
    assert np.unravel_index(t["heatmaps"][0].argmax(), (96, 96)) == (2, 2)


def test_subpixel_peak_is_exact_for_a_gaussian() -> None:
    cfg = CodecConfig()
    quad = boxes_to_quads(np.array([[101.3, 57.9, 181.7, 133.1]], np.float32))
    t = encode(quad, 96, 96, cfg)
    p = find_peaks(t["heatmaps"][None], np.zeros((1, 4, 96, 96), np.float32), cfg)
    xy = (p["xy"][0, :, 0] + 0.5) * cfg.stride
    np.testing.assert_allclose(xy, quad[0], atol=0.05)


def test_flip_merge_on_symmetric_input_matches_unflipped() -> None:
    """On a mirror-symmetric scene an ideal network gives the same maps for the image and its
    flip; merging them (flip back + corner swap) must decode to the unflipped result."""
    w, h = 384, 256
    cfg = CodecConfig(input_long_side=384)
    left = np.array([[40, 40, 110, 120], [140, 60, 180, 200]], np.float32)
    right = np.stack([w - left[:, 2], left[:, 1], w - left[:, 0], left[:, 3]], 1)
    quads = boxes_to_quads(np.concatenate([left, right]))
    lb = make_letterbox(h, w, 384)
    assert lb.pad_w == lb.in_w == w  # no padding, so the input itself is symmetric
    hm, tg = ideal_maps(quads, lb, cfg)
    plain = decode(hm, tg, [lb], cfg)[0]
    hm2, tg2 = flip_merge(hm, tg, hm, tg)  # the flipped image is the same image
    assert tg2.shape == (1, 4, 2, hm.shape[2], hm.shape[3])
    merged = decode(hm2, tg2, [lb], cfg)[0]
    assert len(plain) == len(merged) == 4
    assert match_error(merged.quads, plain.quads).max() < 0.5
    # Without the corner swap the merge would be wrong: top-left maps would hold top-right peaks.
    wrong = 0.5 * (hm + hm[..., ::-1])
    assert not np.allclose(wrong, hm2)


def test_flip_merge_swaps_corner_channels() -> None:
    rng = np.random.default_rng(0)
    hm = rng.random((1, 5, 8, 8), np.float32)
    tg = rng.random((1, 4, 8, 8), np.float32)
    hm_f = hm[..., ::-1][:, list(HFLIP_CORNER_PERM) + [4]]
    tg_f = tg[..., ::-1][:, list(HFLIP_CORNER_PERM)]
    m_hm, m_tg = flip_merge(hm, tg, hm_f, tg_f)  # outputs of a perfectly flip-equivariant net
    np.testing.assert_array_equal(m_hm, hm)
    np.testing.assert_array_equal(m_tg[:, :, 0], tg)
    np.testing.assert_array_equal(m_tg[:, :, 1], tg)


def _weaken(hm: np.ndarray, point_map: np.ndarray, corner: int, factor: float, r: int = 8) -> None:
    """Scale corner channel ``corner`` of (1, 5, H, W) heatmaps by ``factor`` near map point (x, y)
    (the whole Gaussian: a cut tail would leave a ring of peaks)."""
    x, y = int(round(point_map[0])), int(round(point_map[1]))
    hm[0, corner, max(y - r, 0): y + r + 1, max(x - r, 0): x + r + 1] *= factor


def test_weak_peaks_fill_missing_corners_but_never_start_a_window() -> None:
    """With weak_peak_threshold, peaks under peak_threshold complete a group of strong corners
    (at their own place, not the parallelogram's) and a window of 2 strong corners; a window
    of weak corners only is still not found."""
    h, w = 400, 600
    quads = grid_windows(4, h, w, seed=5, jitter=3.0)
    base = CodecConfig(input_long_side=512, peak_threshold=0.2, center_threshold=0.0)
    lb = make_letterbox(h, w, base.input_long_side)
    hm, tg = ideal_maps(quads, lb, base)
    pts = lb.to_input(quads) / base.stride - 0.5  # map coordinates
    _weaken(hm, pts[0, 1], 1, 0.15)  # window 0: top-right weak
    _weaken(hm, pts[1, 1], 1, 0.15)  # window 1: top-right and bottom-left weak
    _weaken(hm, pts[1, 3], 3, 0.15)
    for c in range(4):  # window 2: every corner weak
        _weaken(hm, pts[2, c], c, 0.15)
    off = decode(hm, tg, [lb], base)[0]
    on = decode(hm, tg, [lb], dataclasses.replace(base, weak_peak_threshold=0.1))[0]
    assert len(off) == 2 and len(on) == 3
    assert match_error(on.quads, quads[[0, 1, 3]]).max() < 1.0
    # without the weak peaks window 0's top-right is the parallelogram's guess, off by the jitter
    assert match_error(off.quads, quads[[0]]).max() > 1.5 and match_error(off.quads, quads[[3]]).max() < 1.0
    assert match_error(on.quads, quads[[2]]).min() > 10  # never started from weak peaks


def test_bad_config_is_rejected() -> None:
    with pytest.raises(ValueError, match="missing_corner"):
        CodecConfig.from_dict({"missing_corner": "guess"})
    with pytest.raises(ValueError, match="unknown keys"):
        CodecConfig.from_dict({"sigmaa": 2})
    for weak in (0.2, 0.3, -0.1, True, "0.1"):
        with pytest.raises(ValueError, match="weak_peak_threshold"):
            CodecConfig.from_dict({"peak_threshold": 0.2, "weak_peak_threshold": weak})
    assert CodecConfig.from_dict({"peak_threshold": 0.2, "weak_peak_threshold": 0.1}).weak_peak_threshold == 0.1


# ----------------------------------------------------------------------------- center decoder


def ideal_offsets(quads_orig: np.ndarray, lb: Letterbox, cfg: CodecConfig) -> np.ndarray:
    """A perfect offset map: each window's corner offsets written at its center cell."""
    oh, ow = lb.pad_h // cfg.stride, lb.pad_w // cfg.stride
    t = encode(lb.to_input(quads_orig), oh, ow, cfg)
    off = np.zeros((8, oh * ow), np.float32)
    m = t["offset_mask"]
    off[:, t["offset_index"][m]] = t["offset_target"][m].T
    return off.reshape(1, 8, oh, ow).astype(np.float32)


@pytest.mark.parametrize("decoder", ["center", "fusion"])
@pytest.mark.parametrize("n", [1, 7, 40])
def test_center_decoder_recovers_the_windows(decoder: str, n: int) -> None:
    h, w = 700, 1000
    cfg = CodecConfig(input_long_side=768, decoder=decoder)
    quads = grid_windows(n, h, w, seed=10 + n)
    lb = make_letterbox(h, w, cfg.input_long_side)
    hm, tg = ideal_maps(quads, lb, cfg)
    det = decode(hm, tg, [lb], cfg, ideal_offsets(quads, lb, cfg))[0]
    assert len(det) == n  # fusion: the two decoders' copies of a window merge in the NMS
    assert match_error(det.quads, quads).max() < 1.0


def test_center_decoder_needs_no_tags_and_snaps_to_corner_peaks() -> None:
    """With useless tags (all equal, so corner grouping is ambiguous) the center decoder still
    finds every window; regressed corners off by 2 px snap back onto the corner peaks."""
    h, w = 400, 400
    cfg = CodecConfig(input_long_side=384, decoder="center")
    quads = grid_windows(9, h, w, seed=4)
    lb = make_letterbox(h, w, 384)
    hm, _ = ideal_maps(quads, lb, cfg)
    off = ideal_offsets(quads, lb, cfg)
    noisy = off + 0.5 * np.sign(np.random.default_rng(0).standard_normal(off.shape)).astype(np.float32) * (off != 0)  # half a cell (2 px) off
    det = decode(hm, np.zeros((1, 4, *hm.shape[-2:]), np.float32), [lb], cfg, noisy)[0]
    assert len(det) == 9 and match_error(det.quads, quads).max() < 1.0
    raw = decode(hm, np.zeros((1, 4, *hm.shape[-2:]), np.float32), [lb], dataclasses.replace(cfg, snap_radius=0.0), noisy)[0]
    assert match_error(raw.quads, quads).max() > 1.5  # without snapping the error stays


def test_center_decoder_without_offsets_is_an_error() -> None:
    lb = make_letterbox(384, 384, 384)
    with pytest.raises(ValueError, match="offset head"):
        decode(np.zeros((1, 5, 96, 96), np.float32), np.zeros((1, 4, 96, 96), np.float32), [lb], CodecConfig(decoder="center"))
    with pytest.raises(ValueError, match="decoder"):
        CodecConfig.from_dict({"decoder": "magic"})


def test_encode_offsets_point_from_the_center_cell_to_the_corners() -> None:
    cfg = CodecConfig()
    quads = boxes_to_quads(np.array([[10, 10, 50, 60], [-80, -80, -40, -40]], np.float32))
    t = encode(quads, 96, 96, cfg)
    assert t["offset_mask"].tolist()[:2] == [True, False]  # the second window is off the map
    iy, ix = divmod(int(t["offset_index"][0]), 96)
    corners = quads[0] / cfg.stride - 0.5
    np.testing.assert_allclose(t["offset_target"][0].reshape(4, 2) + [ix, iy], corners, atol=1e-5)


def test_flip_merge_offsets_of_an_equivariant_net_is_identity() -> None:
    off = np.random.default_rng(0).standard_normal((1, 8, 6, 10)).astype(np.float32)
    b = off.reshape(1, 4, 2, 6, 10)[:, list(HFLIP_CORNER_PERM)] * np.array([-1.0, 1.0], np.float32).reshape(1, 1, 2, 1, 1)
    off_f = b.reshape(1, 8, 6, 10)[..., ::-1]  # what the net gives on the flipped image
    np.testing.assert_allclose(flip_merge_offsets(off, off_f), off, atol=1e-6)


# ----------------------------------------------------------------------------- labelled region


def reference_region(quads: np.ndarray, h: int, w: int, cfg: CodecConfig) -> np.ndarray:
    """Plain per-window painting of the dilated boxes (cells whose span meets the box)."""
    out = np.zeros((h, w), bool)
    uv = quads / cfg.stride - 0.5
    jx, jy = np.arange(w), np.arange(h)
    for q in uv:
        lo, hi = q.min(0), q.max(0)
        pad = cfg.label_region_margin * (hi - lo)
        lo, hi = lo - pad, hi + pad
        okx = (jx + 0.5 > lo[0]) & (jx - 0.5 <= hi[0])
        oky = (jy + 0.5 > lo[1]) & (jy - 0.5 <= hi[1])
        out |= oky[:, None] & okx[None, :]
    return out


def test_labelled_region_marks_cells_near_a_window_and_scales_with_the_margin() -> None:
    # one 40 x 40 px window (10 x 10 cells, map x in [19.5, 29.5]) in a 96 x 96 map
    quad = boxes_to_quads(np.array([[80, 80, 120, 120]], np.float32))
    for margin, expect_near, expect_far in ((0.0, False, False), (0.5, True, False), (1.5, True, True)):
        cfg = CodecConfig(label_region_margin=margin)
        region = encode(quad, 96, 96, cfg)["labelled_region"]
        assert region.shape == (96, 96) and region.dtype == bool
        assert region[24, 24]  # the window itself, always
        assert region[24, 33] == expect_near  # 4 cells right of its edge: inside a 0.5 x 10 cells margin
        assert region[24, 42] == expect_far  # 12.5 cells right: only with 1.5 x 10
        assert not region[80, 80]  # far away
        np.testing.assert_array_equal(region, reference_region(quad, 96, 96, cfg))
    # width and height scale separately: a wide, short window dilates more sideways
    wide = boxes_to_quads(np.array([[40, 100, 200, 116]], np.float32))  # 40 x 4 cells
    r = encode(wide, 96, 96, CodecConfig(label_region_margin=0.5))["labelled_region"]
    assert r[27, 5] and not r[35, 30]  # 20 cells sideways is in, 8 cells down is not (margin 2)


def test_labelled_region_matches_painting_on_many_windows_and_includes_region_quads() -> None:
    cfg = CodecConfig(label_region_margin=0.7)
    quads = grid_windows(60, 384, 384, seed=4)
    quads[:5] -= 150  # some partly / fully off the map: clipped, still counted while on it
    t = encode(quads, 96, 96, cfg)
    np.testing.assert_array_equal(t["labelled_region"], reference_region(quads, 96, 96, cfg))
    assert encode(np.zeros((0, 4, 2), np.float32), 24, 32, cfg)["labelled_region"].shape == (24, 32)
    extra = boxes_to_quads(np.array([[300, 300, 330, 330]], np.float32))
    none = encode(quads[:1], 96, 96, cfg)
    both = encode(quads[:1], 96, 96, cfg, region_quads=extra)
    assert not none["labelled_region"][78, 78] and both["labelled_region"][78, 78]
    np.testing.assert_array_equal(both["heatmaps"], none["heatmaps"])  # region windows are no targets
    with pytest.raises(ValueError, match="label_region_margin"):
        CodecConfig.from_dict({"label_region_margin": -1})
