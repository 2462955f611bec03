"""Opt-in tiled inference (``predict.tiles``): off is the old output exactly; on, small windows the
normal pass cannot see are found once each (also across tile edges and in tile overlaps), and
windows the normal pass has are not duplicated.

The network is an oracle, not a trained model: its center heatmap fires where a 12x12 px block
(3x3 map cells) is bright, and its offsets regress a fixed 12 px quad around the cell. So an
8 px square is invisible at the normal scale and seen at 2x, as CMP's small windows are for
the real model at 384 px."""
from __future__ import annotations

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from windowcount.codec.letterbox import apply_letterbox, make_letterbox
from windowcount.codec.window_codec import CodecConfig, decode
from windowcount.models.detector import TileConfig, WindowDetector, merge_tile_detections, tile_origins
from windowcount.models.network import NetOutput, predict_maps
from windowcount.structures import Detections, boxes_to_quads

SIDE = 128  # the oracle's input long side (and tile size)


class BlobNet(torch.nn.Module):
    """Center logit = 40 * (mean brightness of the 12x12 px around the cell - 0.8)."""

    has_offsets = True

    def forward(self, x: torch.Tensor) -> NetOutput:
        cell = F.avg_pool2d(x.mean(1, keepdim=True), 4)
        block = F.avg_pool2d(cell, 3, stride=1, padding=1)
        center = 40.0 * (block - 0.8)
        b, _, h, w = center.shape
        heat = torch.cat([torch.full((b, 4, h, w), -20.0), center], 1)
        corner = torch.tensor([[-1.5, -1.5], [1.5, -1.5], [1.5, 1.5], [-1.5, 1.5]]).reshape(8, 1, 1)
        return NetOutput(heat, torch.zeros(b, 4, h, w), corner.expand(b, 8, h, w).contiguous())


class RandomNet(torch.nn.Module):
    """Any network (one random conv): the off path must be the plain pass, whatever the maps."""

    has_offsets = True

    def __init__(self) -> None:
        super().__init__()
        g = torch.Generator().manual_seed(0)
        self.conv = torch.nn.Conv2d(3, 17, 5, padding=2)
        with torch.no_grad():
            self.conv.weight.copy_(torch.randn(self.conv.weight.shape, generator=g))
            self.conv.bias.copy_(torch.randn(self.conv.bias.shape, generator=g) + 1.0)

    def forward(self, x: torch.Tensor) -> NetOutput:
        y = F.avg_pool2d(self.conv(x), 4)
        return NetOutput(y[:, :5], y[:, 5:9], y[:, 9:])


def detector(net: torch.nn.Module) -> WindowDetector:
    codec = CodecConfig(input_long_side=SIDE, decoder="center", score_threshold=0.3, snap_radius=0.0)
    return WindowDetector(net, codec, channels_last=False)


def squares(centres: list[tuple[float, float]], size: int, shape=(96, 128)) -> np.ndarray:
    img = np.zeros((*shape, 3), np.uint8)
    for cx, cy in centres:
        x0, y0 = int(round(cx - size / 2)), int(round(cy - size / 2))
        img[y0 : y0 + size, x0 : x0 + size] = 255
    return img


def centres(d: Detections) -> np.ndarray:
    return d.quads.mean(axis=1)


TILES = {"tile_scale": 2.0, "max_window_px": 20, "overlap_px": 32}


def test_off_is_the_plain_pass_exactly():
    det = detector(RandomNet())
    rng = np.random.default_rng(0)
    img = rng.integers(0, 256, (90, 120, 3), dtype=np.uint8)
    lb = make_letterbox(90, 120, SIDE, 32)
    # the steps of the plain pass, as predict_batch ran them before tiles existed
    batch = np.zeros((1, lb.pad_h, lb.pad_w, 3), np.uint8)
    batch[0] = apply_letterbox(img, lb)
    x = torch.from_numpy(batch).permute(0, 3, 1, 2).float().div_(255.0)
    with torch.no_grad():
        hm, tg, off = predict_maps(det.net, x)
    (ref,) = decode(hm, tg, [lb], det.codec, off)
    assert len(ref) > 0  # the comparison is not between two empty sets
    for d in (det.predict(img), det.predict(img, tiles=None), det.predict(img, tiles={"tile_scale": None}),
              det.predict_batch([img], tiles=None)[0]):
        np.testing.assert_array_equal(d.quads, ref.quads)
        np.testing.assert_array_equal(d.scores, ref.scores)


@pytest.mark.parametrize("small_from", ["tiles", "tiles_then_normal", "both"])
def test_small_windows_found_once_each_also_across_tile_edges(small_from):
    # tiles at 2x start at x = 0, 64, 128 (upscaled px): their edges fall on x = 32, 64, 96 here
    small = [(20.0, 20.0), (32.0, 50.0), (64.0, 30.0), (96.0, 70.0), (110.0, 48.0)]
    big = [(60.0, 75.0)]
    img = np.maximum(squares(small, 8), squares(big, 14))
    det = detector(BlobNet())
    plain = det.predict(img)
    assert len(plain) == 1 and np.abs(centres(plain)[0] - big[0]).max() < 3  # only the big one
    # the normal pass's window (12 px) is "big" under a 10 px limit: it stays, unchanged
    tiled = det.predict(img, tiles={**TILES, "max_window_px": 10, "small_from": small_from})
    c = centres(tiled)
    dist = np.linalg.norm(c[:, None] - np.asarray(small + big)[None], axis=-1)
    assert len(tiled) == len(small) + 1  # every square once: no duplicate from overlaps or the big one
    assert (dist.min(axis=1) < 3).all() and sorted(dist.argmin(axis=1).tolist()) == list(range(len(small) + 1))
    assert np.all(np.isclose(tiled.quads, plain.quads[0]), axis=(1, 2)).sum() == 1
    assert np.all(np.diff(tiled.scores) <= 0)  # best score first


def test_small_windows_come_from_the_tiles():
    img = squares([(60.0, 40.0)], 14)
    det = detector(BlobNet())
    (plain,) = det.predict_batch([img])
    assert len(plain) == 1
    # under a 20 px limit the normal pass's 12 px window is small: the tile pass's (6 px) replaces it
    by_tiles = det.predict(img, tiles=TILES)
    assert len(by_tiles) == 1 and (by_tiles.boxes[0, 2] - by_tiles.boxes[0, 0]) < 8
    both = det.predict(img, tiles={**TILES, "small_from": "both"})
    np.testing.assert_array_equal(both.quads, plain.quads)  # kept, and the tile duplicate inside it dropped


def test_size_limit_keeps_big_windows_from_the_normal_pass():
    img = squares([(40.0, 40.0)], 8)
    det = detector(BlobNet())
    assert len(det.predict(img, tiles=TILES)) == 1
    # the tile window is 6 px wide at the normal scale: a 5 px limit leaves the normal pass alone
    limited = det.predict(img, tiles={**TILES, "max_window_px": 5})
    assert len(limited) == 0


def test_batch_of_different_sizes_maps_back_to_each_image():
    det = detector(BlobNet())
    a = squares([(30.0, 30.0)], 8)
    b = squares([(50.0, 100.0), (150.0, 40.0)], 16, shape=(192, 256))  # 8 px at its normal scale
    da, db = det.predict_batch([a, b], tiles=TILES)
    assert len(da) == 1 and np.abs(centres(da)[0] - (30, 30)).max() < 3
    assert len(db) == 2
    assert np.linalg.norm(centres(db)[:, None] - np.array([(50, 100), (150, 40)])[None], axis=-1).min(axis=1).max() < 5


def test_tile_origins_cover_with_overlap():
    o = tile_origins(300, 128, 32)
    assert o[0] == 0 and o[-1] == 300 - 128
    assert (np.diff(o) <= 128 - 32).all()
    assert tile_origins(100, 128, 32).tolist() == [0]
    with pytest.raises(ValueError, match="overlap_px"):
        tile_origins(300, 128, 128)


def test_merge_drops_duplicates_and_parts_of_normal_windows():
    normal = Detections.from_boxes(np.array([[0, 0, 40, 40]]), np.array([0.9]), "model")
    tiled = Detections.from_boxes(np.array([[10, 10, 20, 20], [60, 0, 70, 10], [61, 0, 71, 10], [100, 0, 160, 60]]),
                                  np.array([0.95, 0.5, 0.6, 0.8]), "model")
    out = merge_tile_detections(normal, tiled, 1.0, TileConfig(max_window_px=20))
    # the pane inside the normal window goes, the better of the two duplicates stays, the wide one is cut
    np.testing.assert_allclose(out.boxes, [[0, 0, 40, 40], [61, 0, 71, 10]])
    # a small normal window: replaced by the tiles' one (small_from tiles), or kept (both)
    normal2 = Detections.concat([normal, Detections.from_boxes(np.array([[200, 0, 210, 10]]), np.array([0.99]), "model")])
    tiled2 = Detections.from_boxes(np.array([[201, 0, 211, 10]]), np.array([0.5]), "model")
    np.testing.assert_allclose(merge_tile_detections(normal2, tiled2, 1.0, TileConfig()).boxes, [[0, 0, 40, 40], [201, 0, 211, 10]])
    np.testing.assert_allclose(merge_tile_detections(normal2, tiled2, 1.0, TileConfig(small_from="both")).boxes,
                               [[200, 0, 210, 10], [0, 0, 40, 40]])
    # tiles_then_normal: the tiles' window wins its place; a small normal window the tiles missed is kept
    normal3 = Detections.concat([normal2, Detections.from_boxes(np.array([[300, 0, 310, 10]]), np.array([0.3]), "model")])
    np.testing.assert_allclose(merge_tile_detections(normal3, tiled2, 1.0, TileConfig(small_from="tiles_then_normal")).boxes,
                               [[0, 0, 40, 40], [201, 0, 211, 10], [300, 0, 310, 10]])
    assert len(merge_tile_detections(normal3, tiled2, 1.0, TileConfig())) == 2
    # the size is taken at the normal pass's scale: at 0.25 input px per image px the 40 px window is small
    assert len(merge_tile_detections(normal, Detections(), 0.25, TileConfig())) == 0


def test_bad_tile_config_is_named():
    with pytest.raises(ValueError, match=r"predict.tiles: unknown keys \['scale'\]"):
        TileConfig.from_value({"scale": 2})
    with pytest.raises(ValueError, match="tile_scale must be > 1"):
        TileConfig.from_value({"tile_scale": 0.5})
    with pytest.raises(ValueError, match="small_from must be one of"):
        TileConfig.from_value({"small_from": "normal"})
    with pytest.raises(ValueError, match="predict.tiles: expected null or a mapping"):
        TileConfig.from_value(2.0)


class FixedTileDetector(WindowDetector):
    """Every tile 'sees' the same two windows: one inside, one cut by the tile's right edge."""

    def _run(self, batch, lbs, codec, flip_tta):
        s = batch.shape[1]
        boxes = np.array([[10, 10, 20, 20], [s - 10, 40, s, 50]], np.float32)
        return [Detections(boxes_to_quads(boxes), np.array([0.9, 0.8]), "model") for _ in range(len(batch))]


def test_tile_windows_map_back_and_cut_ones_are_dropped():
    det = FixedTileDetector(BlobNet(), CodecConfig(input_long_side=SIDE, decoder="center"), channels_last=False)
    img = np.zeros((96, 128, 3), np.uint8)
    lb = make_letterbox(96, 128, SIDE, 32)
    (found,) = det.tile_pass([img], [lb], TILES)
    # 2x: 256 x 192 upscaled px, tiles at x 0, 64, 128 and y 0, 64 (side 128, overlap >= 32)
    inside = np.array([[(x0 + 10) / 2, (y0 + 10) / 2, (x0 + 20) / 2, (y0 + 20) / 2] for y0 in (0, 64) for x0 in (0, 64, 128)])
    cut_at_image_edge = np.array([[(128 + 118) / 2, (y0 + 40) / 2, 256 / 2, (y0 + 50) / 2] for y0 in (0, 64)])
    expected = np.concatenate([inside, cut_at_image_edge])
    got = found.boxes
    assert len(got) == len(expected)  # the 4 windows at inner right edges are gone
    np.testing.assert_allclose(got[np.lexsort(got.T[::-1])], expected[np.lexsort(expected.T[::-1])], atol=1e-4)
