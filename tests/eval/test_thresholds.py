"""best_f1_threshold: the one-matching cumulative sweep equals a brute-force sweep that evaluates
every candidate threshold on its own (evaluate_detections at score_threshold=t)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from windowcount.eval.detection import evaluate_detections, match_samples
from windowcount.eval.thresholds import best_f1_from_match, best_f1_threshold, f1_curve, prf_at_threshold
from windowcount.structures import Detections, FacadeSample, boxes_to_quads

EMPTY = np.zeros((0, 0, 3), np.uint8)


def random_case(seed: int, n_images: int = 8) -> tuple[list[Detections], list[FacadeSample]]:
    """Grids of windows; detections: jittered windows (some badly: IoU < 0.5), duplicates, false
    positives, a don't-care region that swallows some; scores rounded so that ties occur."""
    rng = np.random.default_rng(seed)
    preds, gts = [], []
    for i in range(n_images):
        k = int(rng.integers(0, 12))
        x0 = 10 + 40 * (np.arange(k) % 4)
        y0 = 10 + 50 * (np.arange(k) // 4)
        gt = np.stack([x0, y0, x0 + 30, y0 + 40], 1).astype(np.float64)
        ignore = np.zeros(k, bool)
        if k and rng.random() < 0.4:
            ignore[-1] = True
        found = gt[rng.random(k) < 0.8]
        jit = rng.normal(0, 1.5, found.shape) + (rng.random((len(found), 1)) < 0.15) * 14.0  # some miss IoU 0.5
        dup = found[rng.random(len(found)) < 0.2] + 2.0  # second hits on one window
        fp = rng.uniform(0, 200, (int(rng.integers(0, 4)), 1)) + np.array([0, 0, 25, 30])
        boxes = np.concatenate([found + jit, dup, fp]).reshape(-1, 4)
        scores = np.round(rng.uniform(0.05, 1.0, len(boxes)), 2)
        preds.append(Detections(boxes_to_quads(boxes), scores, "model"))
        gts.append(FacadeSample(EMPTY, boxes_to_quads(gt), f"im{i}", "src", f"b{i}", ignore))
    return preds, gts


def brute_force(preds, gts, iou=0.5):
    best = (-1.0, None)
    for t in sorted({float(s) for p in preds for s in p.scores}, reverse=True):
        m = evaluate_detections(preds, gts, iou, t)
        if m["tp"] + m["fp"] == 0:
            continue
        p, r = m["precision"], m["recall"]
        f1 = 2 * p * r / (p + r) if p + r > 0 else 0.0
        if f1 > best[0] + 1e-12:  # strictly better: ties keep the higher threshold
            best = (f1, (t, p, r, f1))
    return best[1]


@pytest.mark.parametrize("seed", range(6))
def test_equals_brute_force_sweep(seed):
    preds, gts = random_case(seed)
    got = best_f1_threshold(preds, gts)
    want = brute_force(preds, gts)
    assert want is not None
    np.testing.assert_allclose(got, want, rtol=0, atol=1e-9)
    # the threshold is one of the scores, and applying it gives the reported numbers
    thr = got[0]
    kept = [p.select(p.scores >= thr) for p in preds]
    m = evaluate_detections(kept, gts, 0.5, 0.0)
    assert math.isclose(m["precision"], got[1]) and math.isclose(m["recall"], got[2])


def test_box_iou_and_other_iou_threshold_match_brute_force():
    preds, gts = random_case(11)
    for iou in (0.3, 0.7):
        assert np.allclose(best_f1_threshold(preds, gts, iou), brute_force(preds, gts, iou))
    got = best_f1_threshold(preds, gts, iou_type="box")
    assert len(got) == 4 and 0 < got[3] <= 1


def test_hand_case_ties_and_ignored():
    # scores 0.9 TP, 0.8 FP, 0.8 TP (tie: only both or neither), 0.5 TP, 0.3 FP; 4 windows
    scores = np.array([0.9, 0.8, 0.8, 0.5, 0.3, 0.7])
    labels = np.array([1, 0, 1, 1, 0, -1])  # the 0.7 one lies on a don't-care region
    c = f1_curve(scores, labels, 4)
    np.testing.assert_allclose(c["threshold"], [0.9, 0.8, 0.5, 0.3])
    np.testing.assert_array_equal(c["tp"], [1, 2, 3, 3])
    np.testing.assert_array_equal(c["fp"], [0, 1, 1, 2])
    np.testing.assert_allclose(c["f1"], [2 / 5, 4 / 7, 6 / 8, 6 / 9])


def test_highest_threshold_wins_a_tie_in_f1():
    c = f1_curve(np.array([0.9, 0.8]), np.array([1, 0]), 1)  # F1 1.0 at 0.9, 2/3 at 0.8
    assert c["f1"][0] == 1.0
    preds = [Detections(boxes_to_quads(np.array([[0, 0, 10, 10], [20, 0, 30, 10], [40, 0, 50, 10], [60, 0, 70, 10]])),
                        np.array([0.9, 0.7, 0.6, 0.5]), "model")]
    gts = [FacadeSample(EMPTY, boxes_to_quads(np.array([[0, 0, 10, 10], [60, 0, 70, 10]])), "a", "s", "b")]
    # 0.9: P 1, R 1/2, F1 2/3; 0.7: 1/2, 1/2; 0.6: 1/3, 1/2; 0.5: 1/2, 1, F1 2/3 (equal): 0.9 kept
    thr, p, r, f1 = best_f1_threshold(preds, gts)
    assert (thr, p, r) == (pytest.approx(0.9), 1.0, 0.5) and f1 == pytest.approx(2 / 3)


def test_empty_cases():
    gts = [FacadeSample(EMPTY, boxes_to_quads(np.array([[0, 0, 10, 10]])), "a", "s", "b")]
    thr, p, r, f1 = best_f1_threshold([Detections()], gts)
    assert math.isnan(thr) and (p, r, f1) == (0.0, 0.0, 0.0)
    no_gt = [FacadeSample(EMPTY, np.zeros((0, 4, 2)), "a", "s", "b")]
    assert all(math.isnan(v) for v in best_f1_threshold([Detections.from_boxes(np.array([[0, 0, 5, 5]]))], no_gt))
    with pytest.raises(ValueError, match="prediction sets"):
        best_f1_threshold([], gts)


def test_operating_point_equals_evaluate():
    preds, gts = random_case(3)
    match = match_samples(preds, gts)
    for t in (0.2, 0.4, 0.77):
        p, r, f1 = prf_at_threshold(match, t)
        m = evaluate_detections(preds, gts, 0.5, t)
        assert (p, r) == (pytest.approx(m["precision"]), pytest.approx(m["recall"]))
        assert f1 == pytest.approx(2 * p * r / (p + r))
    assert best_f1_from_match(match) == best_f1_threshold(preds, gts)
