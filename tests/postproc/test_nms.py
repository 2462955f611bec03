"""Merging template candidates into the input windows."""
from __future__ import annotations

import numpy as np

from windowcount.geometry import box_ios
from windowcount.postproc.nms import merge, suppress_candidates
from windowcount.structures import Detections


def test_box_ios_is_intersection_over_the_first_box():
    a = np.array([[0, 0, 10, 10], [0, 0, 2, 2]], float)
    b = np.array([[5, 0, 15, 10]], float)
    np.testing.assert_allclose(box_ios(a, b), [[0.5], [0.0]])
    np.testing.assert_allclose(box_ios(b, a), [[0.5, 0.0]])
    assert box_ios(np.zeros((0, 4)), b).shape == (0, 1)


def test_suppress_candidates_against_fixed_and_each_other():
    fixed = np.array([[0, 0, 10, 10]], float)
    cand = np.array(
        [
            [1, 0, 11, 10],  # IoU 0.82 with the fixed box
            [6, 0, 16, 10],  # IoU 0.25 but 40 % of it on the fixed box: kept at max_overlap 0.5
            [30, 0, 40, 10],  # new window
            [31, 1, 41, 11],  # duplicate of the one above, lower score
            [32, 2, 36, 6],  # small box inside the new window (scale search): duplicate
            [3, 2, 8, 8],  # inside the fixed box: IoU 0.3 but all of it on the fixed box
        ],
        float,
    )
    scores = np.array([0.99, 0.7, 0.9, 0.8, 0.95, 0.9])
    keep = suppress_candidates(cand, scores, fixed, iou_threshold=0.3, max_overlap=0.5)
    assert keep.tolist() == [4, 1]  # best first; 4 beats 2 and 3 (it lies inside them)
    keep = suppress_candidates(cand, scores, fixed, iou_threshold=0.3, max_overlap=1.0)
    # Plain IoU NMS: the small boxes no longer suppress the big one or go (IoU 0.3 is not > 0.3).
    assert keep.tolist() == [4, 2, 5, 1]
    assert suppress_candidates(np.zeros((0, 4)), np.zeros(0), fixed, 0.3).shape == (0,)
    assert suppress_candidates(cand[:1], scores[:1], np.zeros((0, 4)), 0.3).tolist() == [0]


def test_merge_keeps_every_input_window_and_input_wins_ties():
    model = Detections.from_boxes(np.array([[0, 0, 10, 10], [1, 0, 11, 10], [50, 0, 60, 10]]), [0.5, 0.4, 0.3], "model")
    template = Detections.from_boxes(
        np.array([[0, 0, 10, 10], [50, 0, 60, 10], [20, 0, 30, 10], [21, 0, 31, 10]]), [0.99, 0.99, 0.8, 0.9], "template"
    )
    out = merge(model, template, iou=0.3)
    assert len(out) == 4
    np.testing.assert_array_equal(out.quads[:3], model.quads)  # model windows unchanged, even overlapping ones
    np.testing.assert_array_equal(out.scores[:3], model.scores)
    assert out.sources.tolist() == ["model", "model", "model", "template"]
    np.testing.assert_array_equal(out.boxes[3], [21, 0, 31, 10])  # best of the two template duplicates
    assert np.isclose(out.scores[3], 0.9)


def test_merge_with_nothing_to_merge():
    model = Detections.from_boxes(np.array([[0, 0, 10, 10]]), source="model")
    out = merge(model, Detections())
    np.testing.assert_array_equal(out.quads, model.quads)
    assert len(merge(Detections(), Detections())) == 0
    t = Detections.from_boxes(np.array([[0, 0, 10, 10]]), [0.7], "template")
    assert merge(Detections(), t).sources.tolist() == ["template"]


def test_iou_from_the_shared_intersection_agrees_with_geometry():
    from windowcount.geometry import box_iou
    from windowcount.geometry import box_iou_ios

    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 50, (30, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(0, 20, (30, 2))], axis=1)
    boxes[3, 2:] = boxes[3, :2]  # a zero-area box
    iou, ios = box_iou_ios(boxes[:12], boxes)
    np.testing.assert_allclose(iou, box_iou(boxes[:12], boxes), atol=1e-12)
    assert ((ios >= iou - 1e-12) & (ios <= 1 + 1e-12)).all()
