"""The numpy decoder gives what the torch decoder it replaced gave (kept here as the reference):
the same peaks, positions, tags and merged maps on random maps with planted peaks; and decoding
at a lower score threshold then filtering gives the windows of decoding at the higher one."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
import torch.nn.functional as F

from windowcount.codec.letterbox import make_letterbox
from windowcount.codec.window_codec import (
    CENTER,
    NUM_CORNERS,
    NUM_OFFSETS,
    CodecConfig,
    _local_maxima,
    decode,
    find_center_peaks,
    find_peaks,
    flip_merge,
    flip_merge_offsets,
)
from windowcount.structures import HFLIP_CORNER_PERM


# ----------------------------------------------------------------------------- the torch reference


def ref_local_maxima(hm: torch.Tensor, kernel: int) -> torch.Tensor:
    h, w = hm.shape[-2:]
    pooled = F.max_pool2d(hm, kernel, stride=1, padding=kernel // 2)
    keep = hm == pooled
    pad = F.pad(hm, (1, 1, 0, 1), value=-1.0)
    for dy, dx in ((0, 1), (1, -1), (1, 0), (1, 1)):
        keep &= pad[:, :, dy : dy + h, 1 + dx : 1 + dx + w] != hm
    return torch.where(keep, hm, torch.zeros_like(hm))


def ref_find_peaks(heatmaps: torch.Tensor, tags: torch.Tensor, cfg: CodecConfig) -> dict[str, np.ndarray]:
    b, _, h, w = heatmaps.shape
    if tags.dim() == 4:
        tags = tags[:, :, None]
    d = tags.shape[2]
    hm = heatmaps[:, :NUM_CORNERS].float()
    peaks = ref_local_maxima(hm, cfg.nms_kernel)
    k = min(cfg.top_k, h * w)
    score, idx = peaks.reshape(b, NUM_CORNERS, -1).topk(k, dim=-1)
    iy, ix = idx // w, idx % w
    fx, fy = ix.float(), iy.float()
    if cfg.subpixel:
        logm = hm.clamp_min(1e-6).log().reshape(b, NUM_CORNERS, -1)

        def at(yy, xx):
            return logm.gather(2, yy.clamp(0, h - 1) * w + xx.clamp(0, w - 1))

        c = at(iy, ix)
        for coord, minus, plus, inside in (
            (fx, at(iy, ix - 1), at(iy, ix + 1), (ix > 0) & (ix < w - 1)),
            (fy, at(iy - 1, ix), at(iy + 1, ix), (iy > 0) & (iy < h - 1)),
        ):
            den = minus - 2 * c + plus
            off = torch.where(inside & (den < -1e-9), 0.5 * (minus - plus) / den.clamp(max=-1e-9), torch.zeros_like(den))
            coord += off.clamp(-0.5, 0.5)
    tg = tags.float().reshape(b, NUM_CORNERS, d, -1)
    tag = tg.gather(3, idx[:, :, None, :].expand(-1, -1, d, -1)).permute(0, 1, 3, 2)
    return {"score": score.numpy(), "idx": idx.numpy(), "xy": torch.stack([fx, fy], -1).numpy(), "tag": tag.numpy()}


def ref_find_center_peaks(heatmaps: torch.Tensor, offsets: torch.Tensor, cfg: CodecConfig) -> dict[str, np.ndarray]:
    b, _, h, w = heatmaps.shape
    peaks = ref_local_maxima(heatmaps[:, CENTER : CENTER + 1].float(), cfg.nms_kernel).reshape(b, -1)
    k = min(cfg.top_k, h * w)
    score, idx = peaks.topk(k, dim=-1)
    off = offsets.float().reshape(b, NUM_OFFSETS, -1).gather(2, idx[:, None, :].expand(-1, NUM_OFFSETS, -1))
    off = off.permute(0, 2, 1).reshape(b, k, NUM_CORNERS, 2)
    cell = torch.stack([idx % w, idx // w], -1).float()
    return {"score": score.numpy(), "quads": (cell[:, :, None, :] + off).numpy()}


# ----------------------------------------------------------------------------- maps


def planted_maps(b: int, h: int, w: int, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Heatmaps of low noise with ``n`` Gaussian peaks per channel (distinct heights, some on the
    border, some on half-cell plateaus), random tags and offsets."""
    rng = np.random.default_rng(seed)
    hm = (0.05 * rng.random((b, 5, h, w))).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w]
    for i in range(b):
        for c in range(5):  # a few maps, each with its n peaks vectorised
            cx = rng.uniform(-0.5, w - 0.5, n)
            cy = rng.uniform(-0.5, h - 0.5, n)
            cx[:2] = [0.0, w - 1.0]  # on the border
            cx[2] = np.floor(cx[2]) + 0.5  # exactly between two cells: a plateau
            amp = rng.uniform(0.2, 1.0, n)
            g = amp[:, None, None] * np.exp(-((xx[None] - cx[:, None, None]) ** 2 + (yy[None] - cy[:, None, None]) ** 2) / 8.0)
            hm[i, c] = np.maximum(hm[i, c], g.max(0))
    tags = rng.standard_normal((b, 4, h, w)).astype(np.float32)
    off = (3 * rng.standard_normal((b, 8, h, w))).astype(np.float32)
    return hm, tags, off


def _positive(score: np.ndarray) -> np.ndarray:
    return score > 0  # cells that are no local maximum score 0: which of them fill the top-k is arbitrary


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_local_maxima_equal_torch(seed: int) -> None:
    hm, _, _ = planted_maps(2, 24, 40, 12, seed)
    for kernel in (3, 5):
        np.testing.assert_array_equal(_local_maxima(hm, kernel), ref_local_maxima(torch.from_numpy(hm), kernel).numpy())


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("top_k", [10, 300])
def test_find_peaks_equal_torch(seed: int, top_k: int) -> None:
    hm, tags, _ = planted_maps(2, 24, 40, 12, seed)
    cfg = CodecConfig(top_k=top_k)
    got = find_peaks(hm, tags, cfg)
    ref = ref_find_peaks(torch.from_numpy(hm), torch.from_numpy(tags), cfg)
    pos = _positive(ref["score"])
    assert pos.sum() > 20  # planted peaks were found
    assert got["score"].shape == ref["score"].shape and got["tag"].shape == ref["tag"].shape
    np.testing.assert_array_equal(got["score"], ref["score"])  # the same values, best first
    np.testing.assert_array_equal(got["score"][pos], ref["score"][pos])
    np.testing.assert_array_equal(got["tag"][pos], ref["tag"][pos])
    # sub-pixel positions: numpy's and torch's float32 log differ in the last bit (1e-4 cell = 4e-4 px)
    np.testing.assert_allclose(got["xy"][pos], ref["xy"][pos], atol=1e-4, rtol=0)
    # the 2-D tags of flip TTA
    tags2 = np.stack([tags, -tags], axis=2)
    got2 = find_peaks(hm, tags2, cfg)
    ref2 = ref_find_peaks(torch.from_numpy(hm), torch.from_numpy(tags2), cfg)
    np.testing.assert_array_equal(got2["tag"][pos], ref2["tag"][pos])


@pytest.mark.parametrize("seed", [0, 3])
def test_find_center_peaks_equal_torch(seed: int) -> None:
    hm, _, off = planted_maps(2, 20, 32, 10, seed)
    cfg = CodecConfig(top_k=50)
    got = find_center_peaks(hm, off, cfg)
    ref = ref_find_center_peaks(torch.from_numpy(hm), torch.from_numpy(off), cfg)
    pos = _positive(ref["score"])
    assert pos.sum() >= 10
    np.testing.assert_array_equal(got["score"], ref["score"])
    np.testing.assert_array_equal(got["quads"][pos], ref["quads"][pos])


def test_ties_are_ordered_by_index() -> None:
    """Equal peak values come out by cell index: the order does not depend on the sort."""
    hm = np.zeros((1, 5, 8, 8), np.float32)
    hm[0, :, [1, 1, 5, 6], [1, 5, 2, 6]] = 0.7
    hm[0, :, 3, 3] = 0.9
    p = find_peaks(hm, np.zeros((1, 4, 8, 8), np.float32), CodecConfig(top_k=5, subpixel=False))
    np.testing.assert_array_equal(p["score"][0, 0], np.array([0.9, 0.7, 0.7, 0.7, 0.7], np.float32))
    np.testing.assert_array_equal(p["xy"][0, 0, 1:], [[1, 1], [5, 1], [2, 5], [6, 6]])


def test_flip_merges_equal_torch() -> None:
    rng = np.random.default_rng(5)
    hm, hm_f = rng.random((2, 2, 5, 6, 10), np.float32)
    tg, tg_f = rng.standard_normal((2, 2, 4, 6, 10)).astype(np.float32)
    off, off_f = rng.standard_normal((2, 2, 8, 6, 10)).astype(np.float32)
    t = torch.from_numpy
    perm = list(HFLIP_CORNER_PERM)
    ref_hm = 0.5 * (t(hm) + t(hm_f).flip(-1)[:, perm + [CENTER]])
    ref_tg = torch.cat([t(tg)[:, :, None], t(tg_f).flip(-1)[:, perm][:, :, None]], dim=2)
    back = t(off_f).flip(-1).reshape(2, 4, 2, 6, 10)[:, perm] * torch.tensor([-1.0, 1.0]).view(1, 1, 2, 1, 1)
    ref_off = 0.5 * (t(off) + back.reshape(2, 8, 6, 10))
    m_hm, m_tg = flip_merge(hm, tg, hm_f, tg_f)
    np.testing.assert_array_equal(m_hm, ref_hm.numpy())
    np.testing.assert_array_equal(m_tg, ref_tg.numpy())
    np.testing.assert_array_equal(flip_merge_offsets(off, off_f), ref_off.numpy())


def test_decode_takes_torch_tensors_too() -> None:
    """The training loop hands torch tensors: they decode as their numpy arrays do."""
    hm, tags, off = planted_maps(1, 24, 32, 8, 7)
    lb = make_letterbox(96, 128, 128)
    cfg = CodecConfig(input_long_side=128, decoder="fusion", score_threshold=0.1, tag_threshold=10.0)
    a = decode(hm, tags, [lb], cfg, off)[0]
    b = decode(torch.from_numpy(hm), torch.from_numpy(tags), [lb], cfg, torch.from_numpy(off))[0]
    assert len(a) > 0
    np.testing.assert_array_equal(a.quads, b.quads)
    np.testing.assert_array_equal(a.scores, b.scores)


@pytest.mark.parametrize("decoder", ["center", "corners", "fusion"])
def test_a_lower_threshold_then_filtering_gives_the_same_windows(decoder: str) -> None:
    """NMS keeps a window unless a better-scoring one covers it, so windows under a threshold
    never remove one above it: decode at 0.05 then keep >= t == decode at t."""
    hm, tags, off = planted_maps(2, 32, 40, 25, 11)
    lbs = [make_letterbox(128, 160, 160)] * 2
    cfg = CodecConfig(input_long_side=160, decoder=decoder, score_threshold=0.05, tag_threshold=10.0, center_threshold=0.1)
    low = decode(hm, tags, lbs, cfg, off)
    all_scores = np.concatenate([d.scores for d in low])
    for t in np.quantile(all_scores, [0.3, 0.7]):  # thresholds that cut
        high = decode(hm, tags, lbs, dataclasses.replace(cfg, score_threshold=float(t)), off)
        for lo, hi in zip(low, high):
            sel = lo.select(lo.scores >= t)
            np.testing.assert_array_equal(sel.quads, hi.quads)
            np.testing.assert_array_equal(sel.scores, hi.scores)
        assert 0 < sum(map(len, high)) < len(all_scores)
