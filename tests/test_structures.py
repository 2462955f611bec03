import numpy as np

from windowcount.structures import HFLIP_CORNER_PERM, Detections, FacadeSample, boxes_to_quads, order_corners, quads_to_boxes


def test_boxes_quads_round_trip():
    boxes = np.array([[1, 2, 5, 9], [10, 10, 30, 20]], np.float32)
    quads = boxes_to_quads(boxes)
    assert quads.shape == (2, 4, 2)
    np.testing.assert_array_equal(quads[0], [[1, 2], [5, 2], [5, 9], [1, 9]])
    np.testing.assert_array_equal(quads_to_boxes(quads), boxes)


def test_order_corners_any_permutation():
    rng = np.random.default_rng(0)
    quads = boxes_to_quads(np.array([[1, 2, 5, 9], [10, 10, 30, 20]], np.float32))
    quads[0, 1, 1] += 0.7  # slightly skewed quad
    for _ in range(20):
        perm = rng.permutation(4)
        np.testing.assert_array_equal(order_corners(quads[:, perm]), quads)


def test_hflip_perm_restores_order():
    quads = boxes_to_quads(np.array([[1, 2, 5, 9]], np.float32))
    flipped = quads.copy()
    flipped[..., 0] = 100 - flipped[..., 0]
    fixed = flipped[:, list(HFLIP_CORNER_PERM)]
    np.testing.assert_array_equal(fixed, order_corners(flipped))


def test_detections_concat_select():
    a = Detections.from_boxes(np.array([[0, 0, 1, 1]]), source="model")
    b = Detections.from_boxes(np.array([[2, 2, 3, 3], [4, 4, 5, 5]]), np.array([0.5, 0.2]), source="template")
    c = Detections.concat([a, Detections(), b])
    assert len(c) == 3 and list(c.sources) == ["model", "template", "template"]
    assert len(c.select(c.scores > 0.4)) == 2
    assert len(Detections.concat([])) == 0


def test_sample_validates_ignore_length():
    import pytest

    img = np.zeros((4, 4, 3), np.uint8)
    s = FacadeSample(img, np.zeros((2, 4, 2)), "x.png", "t", "f")
    assert s.ignore.tolist() == [False, False]
    with pytest.raises(ValueError, match="x.png"):
        FacadeSample(img, np.zeros((2, 4, 2)), "x.png", "t", "f", ignore=[True])
