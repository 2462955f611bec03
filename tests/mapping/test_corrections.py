"""Corrections on the facade plane (mapping.corrections): IoU of plane boxes (Y up), one-to-one
matching of new windows to earlier ones by the largest total IoU, and ids carried from the earlier
count (new windows numbered on from the largest earlier id)."""
import numpy as np
import pytest

from windowcount.mapping.corrections import SAME_WINDOW_IOU, carry_ids, match_boxes, plane_iou


def test_same_window_iou_value():
    assert SAME_WINDOW_IOU == 0.3


def test_plane_iou_of_known_boxes():
    a = np.array([[0.0, 0.0, 2.0, 2.0], [10.0, 10.0, 11.0, 11.0]])
    b = np.array([
        [0.0, 0.0, 2.0, 2.0],  # the same box: 1
        [1.0, 1.0, 3.0, 3.0],  # a 1x1 corner shared: 1 / (4 + 4 - 1)
        [0.0, 0.0, 2.0, 1.0],  # the lower half: 2 / 4
        [2.0, 0.0, 4.0, 2.0],  # touching along an edge: 0
        [5.0, 5.0, 6.0, 6.0],  # apart: 0
    ])
    iou = plane_iou(a, b)
    assert iou.shape == (2, 5)
    np.testing.assert_allclose(iou[0], [1.0, 1.0 / 7.0, 0.5, 0.0, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(iou[1], [0.0, 0.0, 0.0, 0.0, 0.0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(plane_iou(b, a), iou.T, rtol=0, atol=1e-12)


def test_plane_iou_of_one_box_each_and_of_degenerate_boxes():
    np.testing.assert_allclose(plane_iou([0, 0, 4, 1], [1, 0, 5, 1]), [[3.0 / 5.0]], rtol=0, atol=1e-12)
    # two zero-area boxes: no union, IoU 0 (not NaN)
    iou = plane_iou([[1, 1, 1, 1]], [[1, 1, 1, 1]])
    assert iou.tolist() == [[0.0]]


def test_plane_iou_of_empty_inputs():
    assert plane_iou(np.zeros((0, 4)), np.ones((3, 4))).shape == (0, 3)
    assert plane_iou(np.ones((2, 4)), np.zeros((0, 4))).shape == (2, 0)


def test_two_boxes_on_one_earlier_window_only_the_better_matches():
    old = np.array([[0.0, 0.0, 2.0, 2.0]])
    exact = [0.0, 0.0, 2.0, 2.0]  # IoU 1
    shifted = [0.5, 0.0, 2.5, 2.0]  # IoU 3 / 5 = 0.6, above the threshold too
    assert match_boxes(np.array([exact, shifted]), old).tolist() == [0, -1]
    assert match_boxes(np.array([shifted, exact]), old).tolist() == [-1, 0]


def test_matching_maximises_the_total_iou_not_each_box_in_turn():
    old = np.array([[0.0, 0.0, 2.0, 2.0], [1.5, 0.0, 3.5, 2.0]])
    b0 = [0.6, 0.0, 2.6, 2.0]  # IoU 2.8/5.2 = 0.538 with old 0, 2.2/5.8 = 0.379 with old 1
    b1 = [0.0, 0.0, 2.0, 2.0]  # IoU 1 with old 0, 1/7 with old 1
    iou = plane_iou(np.array([b0, b1]), old)
    np.testing.assert_allclose(iou, [[2.8 / 5.2, 2.2 / 5.8], [1.0, 1.0 / 7.0]], atol=1e-12)
    # greedy in order would give b0 -> 0 and leave b1 without a match (total 0.538);
    # the best total is b0 -> 1, b1 -> 0 (1.379)
    m = match_boxes(np.array([b0, b1]), old)
    assert m.tolist() == [1, 0]
    assert m.dtype == np.int64


def test_pairs_under_min_iou_stay_unmatched():
    old = np.array([[0.0, 0.0, 2.0, 2.0]])
    corner = np.array([[1.0, 1.0, 3.0, 3.0]])  # IoU 1/7 = 0.143
    assert match_boxes(corner, old).tolist() == [-1]
    assert match_boxes(corner, old, min_iou=0.1).tolist() == [0]
    half = np.array([[0.0, 0.0, 2.0, 1.0]])  # IoU exactly 0.5: at the threshold it matches
    assert match_boxes(half, old, min_iou=0.5).tolist() == [0]
    assert match_boxes(half, old, min_iou=0.51).tolist() == [-1]
    apart = np.array([[7.0, 0.0, 8.0, 1.0]])
    assert match_boxes(apart, old).tolist() == [-1]


def test_a_pair_above_min_iou_is_not_lost_to_pairs_under_it():
    boxes = np.array([[2.6, 0.0, 3.2, 1.0], [0.9, 0.0, 4.1, 1.0]])
    old = np.array([[0.3, 0.0, 1.9, 1.0], [2.5, 0.0, 6.0, 1.0]])
    iou = plane_iou(boxes, old)
    # only box 1 / old 1 is the same window (0.314 >= 0.3); the others are 0.263 and 0.171
    np.testing.assert_allclose(iou, [[0.0, 0.6 / 3.5], [1.0 / 3.8, 1.6 / 5.1]], atol=1e-12)
    assert match_boxes(boxes, old).tolist() == [-1, 1]


def test_more_earlier_windows_than_boxes():
    old = np.array([[0.0, 0.0, 1.0, 1.0], [2.0, 0.0, 3.0, 1.0], [4.0, 0.0, 5.0, 1.0]])
    boxes = np.array([[4.05, 0.0, 5.05, 1.0]])
    assert match_boxes(boxes, old).tolist() == [2]


def test_match_boxes_empty_inputs():
    m = match_boxes(np.zeros((0, 4)), np.array([[0.0, 0.0, 1.0, 1.0]]))
    assert m.shape == (0,) and m.dtype == np.int64
    m = match_boxes(np.array([[0.0, 0.0, 1.0, 1.0], [2.0, 0.0, 3.0, 1.0]]), np.zeros((0, 4)))
    assert m.tolist() == [-1, -1]
    assert match_boxes(np.zeros((0, 4)), np.zeros((0, 4))).tolist() == []


def test_carry_ids_keeps_old_ids_and_numbers_new_ones_on_from_the_largest():
    old_boxes = np.array([[0.0, 0.0, 1.0, 1.0], [2.0, 0.0, 3.0, 1.0], [4.0, 0.0, 5.0, 1.0]])
    old_ids = np.array([0, 3, 7])
    boxes = np.array([
        [4.02, 0.0, 5.02, 1.0],  # old id 7
        [10.0, 0.0, 11.0, 1.0],  # new
        [0.0, 0.01, 1.0, 1.01],  # old id 0
        [20.0, 0.0, 21.0, 1.0],  # new
    ])
    ids = carry_ids(boxes, old_boxes, old_ids)
    assert ids.tolist() == [7, 8, 0, 9]
    assert ids.dtype == np.int64


def test_carry_ids_two_boxes_on_one_old_window_one_keeps_the_id():
    old_boxes = np.array([[0.0, 0.0, 2.0, 2.0], [5.0, 0.0, 6.0, 1.0]])
    boxes = np.array([[0.5, 0.0, 2.5, 2.0], [0.0, 0.0, 2.0, 2.0]])  # IoU 0.6 and 1 with old id 4
    assert carry_ids(boxes, old_boxes, [4, 2]).tolist() == [5, 4]


def test_carry_ids_without_earlier_windows_or_boxes():
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [2.0, 0.0, 3.0, 1.0], [4.0, 0.0, 5.0, 1.0]])
    assert carry_ids(boxes, np.zeros((0, 4)), np.zeros(0, np.int64)).tolist() == [0, 1, 2]
    assert carry_ids(np.zeros((0, 4)), boxes, [0, 3, 7]).tolist() == []


def test_carry_ids_respects_min_iou():
    old_boxes = np.array([[0.0, 0.0, 2.0, 2.0]])
    boxes = np.array([[1.0, 1.0, 3.0, 3.0]])  # IoU 1/7
    assert carry_ids(boxes, old_boxes, [3]).tolist() == [4]
    assert carry_ids(boxes, old_boxes, [3], min_iou=0.1).tolist() == [3]
