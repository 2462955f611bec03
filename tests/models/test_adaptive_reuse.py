"""window_px: when the final size is the size of the last measuring pass, that pass's maps are
decoded again at the final threshold instead of running the network again: the same windows
as before (measure, then a full pass at that size), one network pass fewer."""
from __future__ import annotations

import cv2
import numpy as np
import pytest

from windowcount.codec.window_codec import CodecConfig
from windowcount.models.detector import WindowDetector

W0, H0, SQUARE = 480, 360, 30  # image size and its squares' side (image px)


class CountingBackend:
    """A backend that finds white squares: center probability from the brightness around each
    cell, corner offsets of the squares' true half side at the batch's scale (the batch width
    is the input long side here: landscape images, sizes multiples of 32). Counts its calls."""

    name = "fake"
    has_offsets = True

    def __init__(self) -> None:
        self.calls = 0

    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        self.calls += 1
        b, h, w, _ = batch.shape
        bright = batch.mean(-1).astype(np.float32) / 255.0
        cell = bright.reshape(b, h // 4, 4, w // 4, 4).mean((2, 4))
        block = np.stack([cv2.blur(c, (3, 3), borderType=cv2.BORDER_CONSTANT) for c in cell])
        center = 1.0 / (1.0 + np.exp(-40.0 * (block - 0.8)))
        heat = np.concatenate([np.zeros((b, 4, h // 4, w // 4), np.float32), center[:, None]], 1).astype(np.float32)
        half = 0.5 * SQUARE * (w / W0) / 4  # cells
        corner = np.array([[-half, -half], [half, -half], [half, half], [-half, half]], np.float32).reshape(8, 1, 1)
        off = np.broadcast_to(corner, (b, 8, h // 4, w // 4)).copy()
        return heat, np.zeros((b, 4, h // 4, w // 4), np.float32), off


def squares_image() -> np.ndarray:
    img = np.zeros((H0, W0, 3), np.uint8)
    for x, y in [(60, 60), (200, 80), (330, 200), (100, 250), (400, 60)]:
        img[y : y + SQUARE, x : x + SQUARE] = 255
    return img


def detector() -> tuple[WindowDetector, CountingBackend]:
    fake = CountingBackend()
    codec = CodecConfig(input_long_side=384, decoder="center", score_threshold=0.3, snap_radius=0.0)
    return WindowDetector(fake, codec), fake


@pytest.mark.parametrize("flip_tta", [False, True])
@pytest.mark.parametrize("window_px,passes,reused", [
    (40, 2, True),   # 384 -> 640 (moved: a second measuring pass) -> 640: the final size is the last pass's
    (24, 1, True),   # 384 -> 384: the first pass's size
    (30, 1, False),  # 384 -> 480 (not moved on): the final pass at 480 runs
])
def test_the_final_pass_reuses_the_last_measuring_pass(window_px, passes, reused, flip_tta):
    img = squares_image()
    det, fake = detector()
    per_pass = 2 if flip_tta else 1
    # before: measure the size, then a full pass at it
    side = det.adaptive_long_side(img, window_px, flip_tta)
    assert fake.calls == passes * per_pass
    ref = det.predict(img, long_side=side, flip_tta=flip_tta, score_threshold=0.05)
    before = fake.calls
    assert len(ref) == 5  # every square found
    fake.calls = 0
    got = det.predict(img, window_px=window_px, flip_tta=flip_tta, score_threshold=0.05)
    assert fake.calls == before - (per_pass if reused else 0)  # one network pass fewer when reused
    np.testing.assert_array_equal(got.quads, ref.quads)
    np.testing.assert_array_equal(got.scores, ref.scores)
    assert list(got.sources) == list(ref.sources)


def test_reuse_with_tiles_gives_the_same_windows():
    img = squares_image()
    det, fake = detector()
    tiles = {"tile_scale": 2.0, "max_window_px": 20, "overlap_px": 64}
    side = det.adaptive_long_side(img, 40)
    ref = det.predict(img, long_side=side, score_threshold=0.05, tiles=tiles)
    got = det.predict(img, window_px=40, score_threshold=0.05, tiles=tiles)
    np.testing.assert_array_equal(got.quads, ref.quads)
    np.testing.assert_array_equal(got.scores, ref.scores)
