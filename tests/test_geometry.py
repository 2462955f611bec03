import numpy as np

from windowcount.geometry import box_intersection, box_iou, box_ios, box_iou_ios, nms, polygon_area, signed_polygon_area


def test_box_iou_known_values():
    a = np.array([[0, 0, 2, 2]], float)
    b = np.array([[1, 1, 3, 3], [0, 0, 2, 2], [5, 5, 6, 6]], float)
    np.testing.assert_allclose(box_iou(a, b), [[1 / 7, 1.0, 0.0]])


def test_nms_keeps_best_and_priority_wins_ties():
    boxes = np.array([[0, 0, 10, 10], [1, 1, 11, 11], [20, 20, 30, 30]], float)
    scores = np.array([0.6, 0.9, 0.5])
    assert nms(boxes, scores, 0.5).tolist() == [1, 2]
    # priority first: box 0 (priority 1) beats box 1 despite the lower score
    assert nms(boxes, scores, 0.5, priority=np.array([1, 0, 0])).tolist() == [0, 2]
    assert nms(np.zeros((0, 4)), np.zeros(0), 0.5).tolist() == []


def test_iou_ios_share_one_intersection_and_agree_with_box_iou():
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (40, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(0, 20, (40, 2))], axis=1)
    boxes[3, 2:] = boxes[3, :2]  # a zero-area box: IoU and IoS 0, not NaN
    iou, ios = box_iou_ios(boxes[:15], boxes)
    assert np.array_equal(iou, box_iou(boxes[:15], boxes))
    assert np.array_equal(ios, box_ios(boxes[:15], boxes))
    inter = box_intersection(boxes[:15], boxes)
    area = (boxes[:15, 2] - boxes[:15, 0]) * (boxes[:15, 3] - boxes[:15, 1])
    np.testing.assert_allclose(ios[area > 0], (inter / area[:, None])[area > 0])
    assert (iou[3] == 0).all() and (ios[3] == 0).all()
    np.testing.assert_allclose(box_ios([[0, 0, 10, 10]], [[5, 0, 20, 10]]), [[0.5]])


def test_signed_polygon_area_gives_the_corner_order():
    square = np.array([[0, 0], [2, 0], [2, 2], [0, 2]], np.float32)  # clockwise on an image (y down)
    assert signed_polygon_area(square) == 4.0 and signed_polygon_area(square[::-1]) == -4.0
    assert signed_polygon_area(square).dtype == np.float64
    np.testing.assert_array_equal(polygon_area(np.stack([square, square[::-1]])), [4.0, 4.0])
