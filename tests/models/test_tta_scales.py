"""predict(tta_scales=[...]): multi-scale testing -- one network pass per factor x the input size
that would be used otherwise (a fixed long side, a scale, the model's size or the adapted
window_px size), windows merged by NMS."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from windowcount.codec.window_codec import CodecConfig
from windowcount.models.detector import WindowDetector, check_tta_scales, merge_scale_detections
from windowcount.structures import Detections

W0, H0, SQUARE = 480, 360, 60  # image size and its squares' side (image px)
SQUARES = [(60, 60), (200, 80), (330, 200), (100, 250), (400, 60)]


class SizeRecordingBackend:
    """A network that sees the squares of :func:`squares_image` where the batch shows them: a
    center peak (Gaussian, sigma one cell) at each square's center, as bright as the batch is
    there, and corner offsets of the squares' half side, at the batch's scale (landscape
    images: the batch width is the input long side). Records the input width of every call."""

    name = "fake"
    has_offsets = True

    def __init__(self) -> None:
        self.widths: list[int] = []

    def maps(self, batch: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        b, h, w, _ = batch.shape
        self.widths.append(w)
        scale = w / W0
        yy, xx = np.mgrid[0 : h // 4, 0 : w // 4].astype(np.float32)
        center = np.zeros((b, h // 4, w // 4), np.float32)
        for x, y in SQUARES:
            cx, cy = (x + SQUARE / 2) * scale, (y + SQUARE / 2) * scale  # input px
            seen = batch[:, int(cy), int(cx)].mean(-1) / 255.0  # (B,)
            bump = np.exp(-((xx - (cx / 4 - 0.5)) ** 2 + (yy - (cy / 4 - 0.5)) ** 2) / 2)
            center = np.maximum(center, seen[:, None, None] * bump[None])
        heat = np.concatenate([np.zeros((b, 4, h // 4, w // 4), np.float32), center[:, None]], 1).astype(np.float32)
        half = 0.5 * SQUARE * scale / 4  # cells
        corner = np.array([[-half, -half], [half, -half], [half, half], [-half, half]], np.float32).reshape(8, 1, 1)
        return heat, np.zeros((b, 4, h // 4, w // 4), np.float32), np.broadcast_to(corner, (b, 8, h // 4, w // 4)).copy()


def squares_image() -> np.ndarray:
    img = np.zeros((H0, W0, 3), np.uint8)
    for x, y in SQUARES:
        img[y : y + SQUARE, x : x + SQUARE] = 255
    return img


def detector() -> tuple[WindowDetector, SizeRecordingBackend]:
    fake = SizeRecordingBackend()
    codec = CodecConfig(input_long_side=384, decoder="center", score_threshold=0.3, snap_radius=0.0)
    return WindowDetector(fake, codec), fake


def assert_squares_found(found: Detections) -> None:
    assert len(found) == len(SQUARES)  # each once: the passes' duplicates are merged
    centres = 0.5 * (found.boxes[:, :2] + found.boxes[:, 2:])
    truth = np.array(SQUARES, np.float32) + SQUARE / 2
    near = np.linalg.norm(centres[:, None] - truth[None], axis=-1) < SQUARE / 3  # (found, squares)
    assert (near.sum(0) == 1).all() and (near.sum(1) == 1).all()  # one window at each square
    assert np.all(np.diff(found.scores) <= 0)  # best first


def test_one_factor_of_one_is_the_single_pass():
    img = squares_image()
    det, fake = detector()
    ref = det.predict(img, long_side=384)
    fake.widths.clear()
    got = det.predict(img, long_side=384, tta_scales=[1.0])
    assert fake.widths == [384]
    np.testing.assert_array_equal(got.quads, ref.quads)
    np.testing.assert_array_equal(got.scores, ref.scores)


@pytest.mark.parametrize("kwargs,widths", [
    ({"long_side": 384}, [192, 384, 576]),
    ({}, [192, 384, 576]),                 # the model's own size
    ({"scale": 0.8}, [192, 384, 576]),     # 0.8 x 480 px = 384
])
def test_a_pass_at_each_factor_of_the_size(kwargs, widths):
    det, fake = detector()
    found = det.predict(squares_image(), tta_scales=[0.5, 1.0, 1.5], **kwargs)
    assert fake.widths == widths
    assert_squares_found(found)


def test_factors_apply_to_the_adapted_window_px_size():
    img = squares_image()
    det, fake = detector()
    side = det.adaptive_long_side(img, 48)
    measuring = list(fake.widths)
    fake.widths.clear()
    found = det.predict(img, window_px=48, tta_scales=[0.75, 1.0])
    assert side == measuring[-1] == 384  # 60 px squares at 480 px -> 48 px wide at 384
    # measured, then 0.75 x 384 = 288 run; the 1.0 pass reuses the measuring pass
    assert fake.widths == measuring + [288]
    assert_squares_found(found)


def test_batches_keep_their_images_apart():
    img = squares_image()
    det, _ = detector()
    empty = np.zeros_like(img)
    out = det.predict_batch([img, empty, img], long_side=384, tta_scales=[0.5, 1.0])
    assert [len(d) for d in out] == [5, 0, 5]


def test_merge_keeps_the_better_of_duplicates_and_what_one_scale_alone_found():
    sq = lambda x, y, s: np.array([[x, y], [x + s, y], [x + s, y + s], [x, y + s]], np.float32)  # noqa: E731
    small = Detections(np.stack([sq(0, 0, 10), sq(50, 0, 10)]), np.array([0.6, 0.9], np.float32), "model")
    large = Detections(np.stack([sq(1, 0, 10), sq(100, 100, 20)]), np.array([0.8, 0.4], np.float32), "model")
    merged = merge_scale_detections([small, large], 0.5)
    np.testing.assert_array_equal(merged.scores, np.array([0.9, 0.8, 0.4], np.float32))
    np.testing.assert_array_equal(merged.quads[1], sq(1, 0, 10))  # the 0.8 one beat its 0.6 duplicate


@pytest.mark.parametrize("bad", ["0.8,1", [], [0.0], [-1.0], [True], [float("nan")], 1.0])
def test_bad_factors_are_refused(bad):
    with pytest.raises(ValueError, match="tta_scales"):
        check_tta_scales(bad)
    det, _ = detector()
    with pytest.raises(ValueError, match="tta_scales"):
        det.predict(squares_image(), tta_scales=bad)


def test_factors_are_read_as_floats():
    assert check_tta_scales(None) == (1.0,)
    assert check_tta_scales([1, 1.25]) == (1.0, 1.25)
    assert check_tta_scales((np.float32(0.5), np.int64(2))) == (0.5, 2.0)


def test_scales_are_merged_even_with_the_decoders_nms_off():
    det, _ = detector()
    det.codec = dataclasses.replace(det.codec, nms_iou=None)
    assert_squares_found(det.predict(squares_image(), long_side=384, tta_scales=[0.5, 1.0, 1.5]))
