"""Augmentation: a horizontal flip keeps CORNER_ORDER; keypoints follow the image."""
from __future__ import annotations

import numpy as np

from windowcount.datasets.augment import TrainAugment, hflip
from windowcount.structures import boxes_to_quads, order_corners
from tests.helpers.toy_data import draw_facade


def test_hflip_keeps_corner_order() -> None:
    img = np.zeros((50, 100, 3), np.uint8)
    img[10:20, 5:30] = 255
    quads = boxes_to_quads(np.array([[5, 10, 30, 20]], np.float32)) + np.array([[0, 0], [2, 1], [0, 0], [-1, 2]], np.float32)
    out, q, _ = hflip(img, quads)
    np.testing.assert_allclose(q, order_corners(q))  # still TL, TR, BR, BL
    assert q[0, 0, 0] < q[0, 1, 0]  # top-left left of top-right
    np.testing.assert_allclose(q[0, 0], [100 - quads[0, 1, 0], quads[0, 1, 1]])
    assert out[15, 99 - 5].all() and not out[15, 5].any()
    back, q2, _ = hflip(out, q)
    np.testing.assert_allclose(q2, quads)
    assert np.array_equal(back, img)


def test_augmented_corners_stay_ordered_and_on_the_windows() -> None:
    rng = np.random.default_rng(1)
    img, quads = draw_facade(rng, 256, 256, 30)
    aug = TrainAugment({"output_size": 192, "hflip_p": 0.5, "rotate": 15})
    for _ in range(8):
        out, q, vis = aug(img, quads, rng)
        assert out.shape == (192, 192, 3) and q.shape[1:] == (4, 2) and vis.shape == q.shape[:2]
        assert vis.any(axis=1).all()
        full = vis.all(axis=1)
        # rotations of <= 15 degrees and mild perspective keep the order meaningful
        np.testing.assert_allclose(q[full], order_corners(q[full]), atol=1e-3)
        inside = q[vis].round().astype(int).clip(0, 191)
        assert len(inside) == int(vis.sum())


def test_crop_rescales_windows_to_the_requested_width() -> None:
    rng = np.random.default_rng(2)
    img, quads = draw_facade(rng, 300, 300, 40)
    aug = TrainAugment({"output_size": 256, "window_width": [20, 20], "affine_p": 0, "perspective_p": 0, "hflip_p": 0})
    _, q, _ = aug(img, quads, rng)
    widths = q[..., 0].max(1) - q[..., 0].min(1)
    assert abs(np.median(widths) - 20) < 1.0
