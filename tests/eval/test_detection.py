import math

import numpy as np
import pytest

from windowcount.eval.coco_metrics import coco_ap
from windowcount.eval.detection import (
    best_f1,
    average_precision,
    average_precision_101,
    evaluate_detections,
    match_samples,
    summarize_groups,
)
from windowcount.structures import Detections, FacadeSample, boxes_to_quads

EMPTY_IMG = np.zeros((0, 0, 3), np.uint8)


def gt(boxes, ignore=None, facade="b1", path="img"):
    return FacadeSample(EMPTY_IMG, boxes_to_quads(np.asarray(boxes, np.float32).reshape(-1, 4)), path, "test",
                        facade, ignore=ignore)


def det(boxes, scores, source="model"):
    return Detections(boxes_to_quads(np.asarray(boxes, np.float32).reshape(-1, 4)), scores, source)


def test_hand_computed_tp_fp_and_ap():
    # 3 windows; detections by score: TP, FP, TP, FP -> precision 1, 1/2, 2/3, 1/2; recall 1/3, 1/3, 2/3, 2/3.
    g = gt([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10]])
    d = det([[0, 0, 10, 10], [100, 100, 110, 110], [21, 0, 31, 10], [200, 0, 210, 10]], [0.9, 0.8, 0.7, 0.3])
    r = evaluate_detections([d], [g])
    # All-point: 1/3 * 1 + 1/3 * 2/3 = 5/9.
    assert r["ap"] == pytest.approx(5 / 9)
    # At score >= 0.5: TP, FP, TP.
    assert (r["tp"], r["fp"], r["n_gt"], r["n_pred"]) == (2, 1, 3, 4)
    assert r["precision"] == pytest.approx(2 / 3)
    assert r["recall"] == pytest.approx(2 / 3)
    assert r["accuracy"] == pytest.approx(2 / 3)
    # 101-point: recall 0..0.33 -> 1 (34 points), 0.34..0.66 -> 2/3 (33 points), rest 0.
    m = match_samples([d], [g])
    assert average_precision_101(m.det_score, m.det_label[0], 3) == pytest.approx((34 + 33 * 2 / 3) / 101)


def test_each_ground_truth_matched_once_and_greedy_by_score():
    g = gt([[0, 0, 10, 10]])
    # Two detections on one window: the higher-scored is the TP even though the other fits better.
    d = det([[0, 0, 10, 10], [1, 0, 11, 10]], [0.6, 0.9])
    m = match_samples([d], [g])
    assert m.det_label[0].tolist() == [1, 0]  # stored by decreasing score: 0.9 first
    assert m.det_iou[0, 0] == pytest.approx(9 / 11)
    r = evaluate_detections([d], [g])
    assert (r["tp"], r["fp"]) == (1, 1)


def test_detection_takes_best_free_window():
    g = gt([[0, 0, 10, 10], [5, 0, 15, 10]])
    # First detection overlaps both, best with window 1 (IoU 1); the second then takes window 0.
    d = det([[5, 0, 15, 10], [2, 0, 12, 10]], [0.9, 0.8])
    r = evaluate_detections([d], [g])
    assert (r["tp"], r["fp"]) == (2, 0)


def test_iou_threshold_list_and_operating_score():
    g = gt([[0, 0, 10, 10]])
    d = det([[0, 0, 10, 7]], [0.4])  # IoU 0.7
    r = evaluate_detections([d], [g], iou_thresholds=[0.75])
    assert r["ap"] == 1.0 and r["ap@0.75"] == 0.0
    assert r["tp"] == 0 and r["recall"] == 0.0  # below the operating score 0.5
    assert r["accuracy"] == 1.0  # found at some score
    assert evaluate_detections([d], [g], score_threshold=0.3)["recall"] == 1.0


def test_ignore_regions_are_neither_gt_nor_fp():
    # Window 1 is a don't-care region covering two windows' worth of facade.
    g = gt([[0, 0, 10, 10], [20, 0, 60, 10]], ignore=[False, True])
    d = det([[0, 0, 10, 10], [22, 0, 32, 10], [45, 0, 55, 10], [100, 0, 110, 10]], [0.9, 0.8, 0.7, 0.6])
    r = evaluate_detections([d], [g])
    assert r["n_gt"] == 1
    assert (r["tp"], r["fp"], r["n_ignored_pred"]) == (1, 1, 2)  # both detections inside the region dropped
    assert r["precision"] == pytest.approx(0.5)
    # A detection is tested against a region by the fraction of itself inside it (COCO crowd):
    # half inside -> kept as FP at threshold 0.5 only when below 0.5.
    d2 = det([[54, 0, 66, 10]], [0.9])  # 6/12 = 0.5 inside -> dropped (>= 0.5)
    d3 = det([[56, 0, 66, 10]], [0.9])  # 4/10 inside -> FP
    assert evaluate_detections([d2], [g])["n_ignored_pred"] == 1
    assert evaluate_detections([d3], [g])["fp"] == 1


def test_real_window_wins_over_ignore_region():
    g = gt([[0, 0, 10, 10], [0, 0, 10, 10]], ignore=[True, False])
    r = evaluate_detections([det([[0, 0, 10, 10]], [0.9])], [g])
    assert (r["tp"], r["fp"], r["n_ignored_pred"]) == (1, 0, 0)


def test_empty_predictions_and_empty_ground_truth():
    g = gt([[0, 0, 10, 10]])
    none = Detections()
    r = evaluate_detections([none], [g])
    assert (r["ap"], r["precision"], r["recall"], r["accuracy"]) == (0.0, 0.0, 0.0, 0.0)
    r = evaluate_detections([det([[0, 0, 5, 5]], [0.9])], [gt([])])
    assert math.isnan(r["ap"]) and math.isnan(r["recall"]) and math.isnan(r["accuracy"])
    assert r["precision"] == 0.0 and r["fp"] == 1
    r = evaluate_detections([none], [gt([])])
    assert all(math.isnan(r[k]) for k in ("ap", "precision", "recall", "accuracy"))
    r = evaluate_detections([], [])
    assert r["n_images"] == 0 and math.isnan(r["ap"])
    # An image whose only windows are ignored counts as having no ground truth.
    r = evaluate_detections([none], [gt([[0, 0, 10, 10]], ignore=[True])])
    assert r["n_gt"] == 0 and math.isnan(r["ap"])
    # coco cross-check has the same conventions.
    assert coco_ap([none], [g]) == 0.0
    assert math.isnan(coco_ap([none], [gt([])]))


def test_mismatched_inputs_raise():
    with pytest.raises(ValueError, match="prediction sets"):
        evaluate_detections([Detections()], [])
    with pytest.raises(ValueError, match="iou_type"):
        evaluate_detections([Detections()], [gt([])], iou_type="mask")


def test_quad_iou_used_for_rotated_windows():
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10]], np.float32)
    th = np.deg2rad(45)
    rot = (sq - 5) @ np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]]).T + 5
    g = FacadeSample(EMPTY_IMG, sq[None], "i", "t", "b")
    d = Detections(rot[None], [0.9], "model")
    # Quad IoU 0.707 passes 0.5 but not 0.75; the boxes (rot's hull is 14.1 wide) give IoU 0.5.
    r = evaluate_detections([d], [g], iou_thresholds=[0.75])
    assert r["ap"] == 1.0 and r["ap@0.75"] == 0.0
    rb = evaluate_detections([d], [g], iou_type="box", iou_threshold=0.45)
    assert rb["ap"] == 1.0
    assert evaluate_detections([d], [g], iou_type="box", iou_threshold=0.55)["ap"] == 0.0


def test_per_building_grouping():
    samples = [
        gt([[0, 0, 10, 10], [20, 0, 30, 10]], facade="A", path="a1"),
        gt([[0, 0, 10, 10]], facade="B", path="b1"),
        gt([[0, 0, 10, 10], [20, 0, 30, 10]], facade="A", path="a2"),
    ]
    preds = [
        det([[0, 0, 10, 10], [20, 0, 30, 10]], [0.9, 0.8]),  # A: 2/2
        det([[50, 50, 60, 60]], [0.9]),  # B: 0/1, 1 FP
        det([[0, 0, 10, 10]], [0.7]),  # A: 1/2
    ]
    m = match_samples(preds, samples)
    per = summarize_groups(m, [s.facade_id for s in samples])
    assert list(per) == ["A", "B"]
    assert per["A"]["n_gt"] == 4 and per["A"]["tp"] == 3 and per["A"]["recall"] == pytest.approx(0.75)
    assert per["A"]["precision"] == 1.0 and per["A"]["n_images"] == 2
    assert per["B"]["recall"] == 0.0 and per["B"]["fp"] == 1 and per["B"]["ap"] == 0.0
    # Pooled over everything: 3 of 5 found.
    assert evaluate_detections(preds, samples)["recall"] == pytest.approx(0.6)


def random_case(rng, n_images, max_windows, ignore_frac=0.1):
    preds, gts = [], []
    for i in range(n_images):
        n = int(rng.integers(0, max_windows + 1))
        xy = rng.uniform(0, 400, (n, 2))
        wh = rng.uniform(8, 60, (n, 2))
        boxes = np.concatenate([xy, xy + wh], 1)
        gts.append(gt(boxes, ignore=rng.random(n) < ignore_frac, path=f"i{i}"))
        keep = rng.random(n) < 0.8
        pb = boxes[keep] + rng.normal(0, 4, (int(keep.sum()), 4))
        fp_xy = rng.uniform(0, 400, (int(rng.integers(0, 5)), 2))
        pb = np.concatenate([pb, np.concatenate([fp_xy, fp_xy + 30], 1)])
        preds.append(det(pb, rng.random(len(pb))))
    return preds, gts


@pytest.mark.parametrize("seed", range(6))
def test_agrees_with_pycocotools_ap50(seed):
    rng = np.random.default_rng(seed)
    # More than pycocotools' default 100 detections per image in some images.
    preds, gts = random_case(rng, n_images=12, max_windows=150 if seed % 2 else 25)
    m = match_samples(preds, gts, iou_type="box")
    n_gt = int(np.sum(~m.gt_ignore))
    ours_101 = average_precision_101(m.det_score, m.det_label[0], n_gt)
    ours_all = average_precision(m.det_score, m.det_label[0], n_gt)
    coco = coco_ap(preds, gts)
    # Same matching, same 101-point sampling: equal up to float error.
    assert ours_101 == pytest.approx(coco, abs=1e-9)
    # All-point vs 101-point differ by at most 0.01 for any monotone curve (docs/evaluation.md).
    assert abs(ours_all - coco) <= 0.01 + 1e-12


@pytest.mark.parametrize("seed", range(20))
def test_all_point_vs_101_point_bound(seed):
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 40))
    labels = (rng.random(int(rng.integers(0, 60))) < rng.random()).astype(np.int8)
    n_gt = max(n, int(labels.sum()))
    scores = rng.random(len(labels))
    assert abs(average_precision(scores, labels, n_gt) - average_precision_101(scores, labels, n_gt)) <= 0.01 + 1e-12


def test_many_images_batched_matches_per_image():
    rng = np.random.default_rng(7)
    preds, gts = random_case(rng, n_images=40, max_windows=30)
    m_all = match_samples(preds, gts, iou_thresholds=(0.5, 0.7))
    labels = []
    for p, g in zip(preds, gts):
        labels.append(match_samples([p], [g], iou_thresholds=(0.5, 0.7)).det_label)
    np.testing.assert_array_equal(m_all.det_label, np.concatenate(labels, axis=1))


def test_small_pad_budget_gives_same_matching(monkeypatch):
    import windowcount.eval.matching as matching

    rng = np.random.default_rng(8)
    preds, gts = random_case(rng, n_images=30, max_windows=20)
    ref = match_samples(preds, gts)
    monkeypatch.setattr(matching, "_PAD_BUDGET", 50)  # forces many chunks
    m = match_samples(preds, gts)
    np.testing.assert_array_equal(m.det_label, ref.det_label)
    np.testing.assert_array_equal(m.gt_matched, ref.gt_matched)


def reference_labels(pred: Detections, g: FacadeSample, thr: float) -> list[int]:
    """Plain-loop COCO-style greedy matching, for checking the batched one."""
    from windowcount.eval.iou import quad_overlaps

    order = np.argsort(-pred.scores, kind="stable")
    iou = quad_overlaps(pred.quads[order], g.quads, "iou")
    iof = quad_overlaps(pred.quads[order], g.quads, "iof")
    used = np.zeros(len(g), bool)
    out = []
    for k in range(len(order)):
        best, bv = -1, thr
        for j in range(len(g)):
            if not g.ignore[j] and not used[j] and iou[k, j] >= bv and (best < 0 or iou[k, j] > iou[k, best]):
                best, bv = j, iou[k, j]
        if best >= 0:
            used[best] = True
            out.append(1)
        elif any(g.ignore[j] and iof[k, j] >= thr for j in range(len(g))):
            out.append(-1)
        else:
            out.append(0)
    return out


@pytest.mark.parametrize("seed", range(4))
def test_batched_quad_matching_equals_plain_loops(seed):
    rng = np.random.default_rng(50 + seed)
    preds, gts = [], []
    for i in range(8):
        n = int(rng.integers(0, 15))
        c = rng.uniform(20, 180, (n, 1, 2))
        ang = rng.uniform(-0.4, 0.4, n)
        base = np.array([[-10, -14], [10, -14], [10, 14], [-10, 14]], np.float64)
        rot = np.stack([np.cos(ang), -np.sin(ang), np.sin(ang), np.cos(ang)], 1).reshape(n, 2, 2)
        q = np.einsum("nij,kj->nki", rot, base) + c
        gts.append(FacadeSample(EMPTY_IMG, q, f"i{i}", "t", "b", ignore=rng.random(n) < 0.2))
        p = np.concatenate([q + rng.normal(0, 3, q.shape), q[: n // 2] + rng.normal(0, 6, q[: n // 2].shape)])
        preds.append(Detections(p, rng.random(len(p)), "model"))
    m = match_samples(preds, gts, iou_thresholds=(0.5,))
    ref = np.concatenate([reference_labels(p, g, 0.5) for p, g in zip(preds, gts)]).astype(np.int8)
    np.testing.assert_array_equal(m.det_label[0], ref)
    assert (ref == -1).any() and (ref == 1).any() and (ref == 0).any()


def test_best_f1_picks_the_threshold_by_hand() -> None:
    # scores 0.9 TP, 0.8 TP, 0.7 FP, 0.6 TP, 0.5 FP, 4 gt windows
    # thresholds: 0.9 -> P 1, R .25, F1 .4; 0.8 -> 1, .5, .667; 0.7 -> .667, .5, .571;
    #             0.6 -> .75, .75, .75; 0.5 -> .6, .75, .667
    f1, thr = best_f1(np.array([0.9, 0.8, 0.7, 0.6, 0.5]), np.array([1, 1, 0, 1, 0]), 4)
    assert thr == 0.6 and f1 == pytest.approx(0.75)
    # a tie: the two 0.8s can only be taken together (threshold 0.8 -> 1 TP + 1 FP)
    f1, thr = best_f1(np.array([0.9, 0.8, 0.8]), np.array([0, 1, 0]), 1)
    assert thr == 0.8 and f1 == pytest.approx(2 * (1 / 3) * 1 / (1 / 3 + 1))
    assert all(math.isnan(v) for v in best_f1(np.zeros(0), np.zeros(0, int), 3))


# A pair at exactly the IoU threshold is a match (>=), in both IoU modes. The values are exact in
# floating point: [0, 0, 2, 1] vs [0, 0, 1, 1] is 1 / 2; the diamond (1,0) (2,1) (1,2) (0,1) inside
# the square [0, 0, 2, 2] is 2 / 4 as quads (its box is the square: box IoU 1), and as boxes the
# diamond vs [0, 0, 2, 1] is 2 / 4 (quad IoU 1 / 3).
DIAMOND = np.array([[[1, 0], [2, 1], [1, 2], [0, 1]]], np.float32)


def test_box_iou_exactly_at_the_threshold_matches():
    from windowcount.eval.iou import box_overlaps
    from windowcount.eval.matching import match_dataset

    assert box_overlaps(np.array([[0, 0, 2, 1.0]]), np.array([[0, 0, 1, 1.0]]))[0, 0] == 0.5
    g, d = gt([[0, 0, 1, 1]]), det([[0, 0, 2, 1]], [0.9])
    for iou_type in ("box", "quad"):  # axis-aligned: both modes give 0.5
        m = match_samples([d], [g], iou_thresholds=(0.5,), iou_type=iou_type)
        assert m.det_label[0].tolist() == [1] and m.gt_matched[0].tolist() == [True], iou_type
        assert m.det_iou[0, 0] == 0.5
        r = evaluate_detections([d], [g], iou_threshold=0.5, iou_type=iou_type)
        assert (r["tp"], r["fp"], r["ap"], r["recall"], r["accuracy"]) == (1, 0, 1.0, 1.0, 1.0), iou_type
        # just above 0.5 it is no match: the threshold is what decides
        r = evaluate_detections([d], [g], iou_threshold=0.5 + 1e-9, iou_type=iou_type)
        assert (r["tp"], r["fp"], r["ap"]) == (0, 1, 0.0), iou_type
    # box IoU exactly 0.5 where the quads overlap less (1/3): only iou_type="box" matches
    g2, d2 = gt([[0, 0, 2, 1]]), Detections(DIAMOND, [0.9], "model")
    rb = evaluate_detections([d2], [g2], iou_threshold=0.5, iou_type="box")
    assert (rb["tp"], rb["fp"], rb["ap"]) == (1, 0, 1.0)
    assert evaluate_detections([d2], [g2], iou_threshold=0.5, iou_type="quad")["tp"] == 0
    # the low-level matcher on its own, and the pycocotools cross-check (bbox) at 0.5
    m = match_dataset([boxes_to_quads(np.array([[0, 0, 2, 1.0]]))], [np.array([0.9])],
                      [boxes_to_quads(np.array([[0, 0, 1, 1.0]]))], [np.array([False])], (0.5,), "box")
    assert m.det_label.tolist() == [[1]] and m.gt_matched.tolist() == [[True]]
    assert coco_ap([d], [g], 0.5) == pytest.approx(1.0)


def test_quad_iou_exactly_at_the_threshold_matches():
    from windowcount.eval.iou import quad_iou
    from windowcount.eval.matching import match_dataset

    square = boxes_to_quads(np.array([[0, 0, 2, 2]], np.float32))
    assert quad_iou(DIAMOND, square)[0, 0] == 0.5
    g, d = FacadeSample(EMPTY_IMG, square, "i", "t", "b"), Detections(DIAMOND, [0.9], "model")
    m = match_samples([d], [g], iou_thresholds=(0.5,), iou_type="quad")
    assert m.det_label[0].tolist() == [1] and m.gt_matched[0].tolist() == [True] and m.det_iou[0, 0] == 0.5
    r = evaluate_detections([d], [g], iou_threshold=0.5)
    assert (r["tp"], r["fp"], r["ap"], r["precision"], r["recall"], r["accuracy"]) == (1, 0, 1.0, 1.0, 1.0, 1.0)
    assert evaluate_detections([d], [g], iou_threshold=0.5 + 1e-9)["tp"] == 0
    # a second threshold list entry at exactly the IoU: ap@0.5 beside ap at 0.3
    r = evaluate_detections([d], [g], iou_threshold=0.3, iou_thresholds=[0.5, 0.6])
    assert (r["ap"], r["ap@0.5"], r["ap@0.6"]) == (1.0, 1.0, 0.0)
    # two windows, two detections each exactly at 0.5, in one batched call with other images
    shift = np.array([10, 0], np.float32)
    preds = [np.concatenate([DIAMOND, DIAMOND + shift]), np.zeros((0, 4, 2)), DIAMOND]
    gts = [np.concatenate([square, square + shift]), square, square]
    m = match_dataset(preds, [np.array([0.9, 0.8]), np.zeros(0), np.array([0.7])], gts,
                      [np.zeros(2, bool), np.zeros(1, bool), np.zeros(1, bool)], (0.5,), "quad")
    assert m.det_label.tolist() == [[1, 1, 1]] and m.gt_matched.tolist() == [[True, True, False, True]]
