"""The vectorised COCOeval.evaluateImg gives pycocotools' own per-image results, bit for bit."""
import numpy as np
import pytest

from windowcount.eval.coco_metrics import COCO_IOUS, _cocoeval, coco_summary
from windowcount.structures import Detections, FacadeSample, boxes_to_quads


def _scene(rng, n_gt: int, n_det: int, ties: bool):
    gt = rng.uniform(0, 200, (n_gt, 2))
    gt = np.concatenate([gt, gt + rng.uniform(8, 40, (n_gt, 2))], axis=1)
    if ties and n_gt > 1:
        gt[1] = gt[0]  # two identical windows: equal IoUs, the loop keeps the last
    ignore = rng.random(n_gt) < 0.2
    near = gt[rng.integers(0, n_gt, n_det)] + rng.normal(0, 3, (n_det, 4)) if n_gt else rng.uniform(0, 200, (n_det, 4))
    near[:, 2:] = np.maximum(near[:, 2:], near[:, :2] + 1)
    scores = rng.uniform(0.05, 1, n_det)
    if ties:
        scores[: n_det // 2] = 0.5  # tied scores keep their order (mergesort)
    sample = FacadeSample(np.zeros((1, 1, 3), np.uint8), boxes_to_quads(gt), "x.png", "t", "f", ignore)
    return Detections(boxes_to_quads(near), scores, "model"), sample


@pytest.mark.parametrize("seed", range(6))
def test_fast_evaluate_img_equals_pycocotools(seed):
    rng = np.random.default_rng(seed)
    scenes = [_scene(rng, int(rng.integers(0, 25)), int(rng.integers(0, 60)), ties=seed % 2 == 0) for _ in range(8)]
    preds, gts = [d for d, _ in scenes], [g for _, g in scenes]
    if not any(len(d) for d in preds):
        pytest.skip("no detection drawn")
    thrs = np.sort(np.append(COCO_IOUS, 0.3))
    fast, slow = _cocoeval(preds, gts, thrs, 10_000, fast=True), _cocoeval(preds, gts, thrs, 10_000, fast=False)
    assert len(fast.evalImgs) == len(slow.evalImgs)
    for a, b in zip(fast.evalImgs, slow.evalImgs):
        assert (a is None) == (b is None)
        if a is None:
            continue
        assert a.keys() == b.keys()
        for k in a:
            va, vb = np.asarray(a[k]), np.asarray(b[k])
            assert va.dtype == vb.dtype and np.array_equal(va, vb), k
    for k in ("precision", "recall", "scores"):
        assert np.array_equal(fast.eval[k], slow.eval[k])


def test_summary_of_a_crowd_region_matches_again():
    """A detection on an ignored (crowd) region is ignored, not a false positive, however many."""
    gt = FacadeSample(np.zeros((1, 1, 3), np.uint8), boxes_to_quads(np.array([[0, 0, 10, 10], [20, 0, 30, 10.0]])),
                      "x.png", "t", "f", np.array([False, True]))
    det = Detections(boxes_to_quads(np.array([[0, 0, 10, 10], [20, 0, 30, 10], [20, 0, 30, 10.0]])), [0.9, 0.8, 0.7], "model")
    assert coco_summary([det], [gt])["ap"] == pytest.approx(1.0)
