"""Template matching steps: grayscale conversion, templates, peak finding, bad input."""
from __future__ import annotations

import numpy as np
import pytest

from windowcount.geometry import box_iou
from windowcount.synthetic.toy_facade import synthetic_facade
from windowcount.postproc.template_match import MatchStats, score_peaks, make_templates, match_templates, to_gray
from windowcount.structures import Detections, quads_to_boxes


@pytest.fixture(scope="module")
def one_storey():
    img, quads, _ = synthetic_facade(width=600, height=240, storeys=1, per_storey=4, seed=3)
    return img, quads


def test_to_gray_accepts_gray_rgb_rgba_and_rejects_other_shapes():
    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 256, (20, 30, 3), dtype=np.uint8)
    gray = to_gray(rgb)
    assert gray.shape == (20, 30) and gray.dtype == np.uint8
    rgba = np.concatenate([rgb, np.full((20, 30, 1), 7, np.uint8)], axis=2)
    np.testing.assert_array_equal(to_gray(rgba), gray)  # alpha ignored
    np.testing.assert_array_equal(to_gray(gray), gray)
    np.testing.assert_array_equal(to_gray(gray[..., None]), gray)
    assert to_gray(rgb.astype(np.float32)).dtype == np.float32
    with pytest.raises(ValueError, match=r"\(20, 30, 2\)"):
        to_gray(rgb[..., :2])
    with pytest.raises(ValueError, match="HxW"):
        to_gray(np.zeros(5, np.uint8))


def test_score_peaks_returns_local_maxima_above_threshold_best_first():
    yy, xx = np.mgrid[0:60, 0:100].astype(np.float32)
    score = 0.9 * np.exp(-((xx - 20) ** 2 + (yy - 30) ** 2) / 20) + 0.7 * np.exp(-((xx - 70) ** 2 + (yy - 10) ** 2) / 20)
    score += 0.5 * np.exp(-((xx - 45) ** 2 + (yy - 50) ** 2) / 20)  # a peak below the threshold
    peaks = score_peaks(score.astype(np.float32), 0.6, (9, 9))
    np.testing.assert_array_equal(peaks, [[20, 30], [70, 10]])
    assert score_peaks(np.zeros((0, 0), np.float32), 0.5, (3, 3)).shape == (0, 2)


def test_make_templates_crops_raw_frame_with_padding_and_rotates_without_empty_corners():
    rng = np.random.default_rng(1)
    gray = (100 + rng.integers(0, 50, (80, 120))).astype(np.uint8)
    box = np.array([40.0, 20.0, 60.0, 50.0])
    temps, rect = make_templates(gray, box, 0.25, [-2.5, 0.0, 2.5])
    np.testing.assert_array_equal(rect, [35, 12, 65, 58])  # 5 px / 7.5 px padding, rounded outwards
    assert all(t.shape == (46, 30) for t in temps)
    np.testing.assert_array_equal(temps[1], gray[12:58, 35:65])
    assert not np.array_equal(temps[0], temps[1]) and not np.array_equal(temps[0], temps[2])
    assert all(t.min() >= 100 for t in temps)  # no black corners from the rotation


def test_make_templates_clips_at_the_border():
    gray = np.random.default_rng(2).integers(0, 255, (50, 50), dtype=np.uint8)
    temps, rect = make_templates(gray, np.array([0.0, 40.0, 12.0, 50.0]), 0.5, [0.0, 2.5])
    np.testing.assert_array_equal(rect, [0, 35, 18, 50])
    assert all(t.shape == (15, 18) for t in temps)


def test_match_finds_every_window_of_the_storey(one_storey):
    img, quads = one_storey
    det = Detections(quads[1:2], [0.9], "model")
    cand = match_templates(img, det, match_threshold=0.65, known_iou=None)
    assert set(cand.sources) == {"template"}
    assert (cand.scores >= 0.65).all()
    iou = box_iou(quads_to_boxes(quads), cand.boxes)
    assert (iou.max(axis=1) >= 0.9).all()  # all four, the self-match included
    # Candidates of the same window (plateau / neighbouring peaks) are merged later; but every
    # candidate is on some window: none on the wall between windows.
    assert (iou.max(axis=0) >= 0.5).all()
    # By default the self-match (a known window) is dropped at once, the others stay.
    cand = match_templates(img, det, match_threshold=0.65)
    iou = box_iou(quads_to_boxes(quads), cand.boxes).max(axis=1)
    assert iou[1] < 0.5 and (iou[[0, 2, 3]] >= 0.9).all()


def test_match_only_searches_the_windows_own_storey():
    img, quads, storey = synthetic_facade(width=600, height=480, storeys=2, per_storey=4, seed=4)
    det = Detections(quads[:1], [0.9], "model")
    cand = match_templates(img, det, known_iou=None)
    iou = box_iou(quads_to_boxes(quads), cand.boxes).max(axis=1)
    assert (iou[storey == 0] >= 0.9).all()
    assert (iou[storey == 1] < 0.1).all()  # identical windows one storey down are not searched


def test_no_detection_gives_no_candidate(one_storey):
    img, _ = one_storey
    stats = MatchStats()
    out = match_templates(img, Detections(), stats=stats)
    assert len(out) == 0 and stats.templates == 0


def test_small_flat_and_invalid_windows_are_skipped_and_counted(one_storey):
    img, quads = one_storey
    flat = np.full((100, 200, 3), 128, np.uint8)
    stats = MatchStats()
    tiny = Detections.from_boxes(np.array([[10, 10, 13, 30]]), source="model")
    assert len(match_templates(img, tiny, min_template_size=4, stats=stats)) == 0
    assert stats.skipped_small == 1 and stats.templates == 0
    stats = MatchStats()
    assert len(match_templates(flat, Detections.from_boxes(np.array([[50, 20, 90, 80]])), stats=stats)) == 0
    assert stats.skipped_flat == 1
    stats = MatchStats()
    bad = Detections.from_boxes(np.array([[np.nan, 0, 10, 10], [700, 10, 800, 60], [-50, -50, -10, -10]]))
    assert len(match_templates(img, bad, stats=stats)) == 0
    assert stats.skipped_invalid == 3


def test_window_cut_by_the_border_still_matches_its_storey(one_storey):
    img, quads = one_storey
    x_cut = int(quads[0, :, 0].min()) + 25  # frame starts inside the first window
    cut = np.ascontiguousarray(img[:, x_cut:])
    q = quads.copy()
    q[..., 0] -= x_cut
    assert q[0, :, 0].min() < 0  # the detected window reaches beyond the frame
    cand = match_templates(cut, Detections(q[:1], [0.9], "model"))
    iou = box_iou(quads_to_boxes(q[1:]), cand.boxes).max(axis=1)
    assert (iou >= 0.5).all()


@pytest.mark.parametrize("form", ["gray", "gray1", "rgba", "float"])
def test_gray_and_four_channel_frames_match_like_rgb(one_storey, form):
    img, quads = one_storey
    det = Detections(quads[:1], [0.9], "model")
    ref = match_templates(img, det)
    g = to_gray(img)
    frame = {"gray": g, "gray1": g[..., None], "rgba": np.dstack([img, np.full(img.shape[:2], 255, np.uint8)]),
             "float": img.astype(np.float32) / 255.0}[form]
    out = match_templates(frame, det)
    assert len(out) == len(ref)
    np.testing.assert_allclose(out.boxes, ref.boxes, atol=1.0)


@pytest.mark.parametrize("match_side", [0, 24])
def test_rotated_templates_match_rotated_windows(match_side):
    # The detected window is upright; the others are rotated by 2.5 degrees (lens distortion or a
    # tilted camera do this across a frame). Only the rotated templates reach a high score.
    angles = np.array([0.0, 2.5, 2.5, -2.5, -2.5])
    img, quads, _ = synthetic_facade(width=700, height=260, storeys=1, per_storey=5, win_w=60, win_h=160, angles=angles)
    det = Detections(quads[:1], [0.9], "model")
    boxes = quads_to_boxes(quads[1:])
    plain = match_templates(img, det, angles=[0.0], match_threshold=0.9, match_side=match_side)
    assert len(plain) == 0 or (box_iou(boxes, plain.boxes).max(axis=0) < 0.5).all()
    rot = match_templates(img, det, angles=[-2.5, 0.0, 2.5], match_threshold=0.9, match_side=match_side)
    iou = box_iou(boxes, rot.boxes)
    assert (iou.max(axis=1) >= 0.95).all()
    # The candidate quads are rotated like the windows: corners within 1.5 px of the truth.
    best = iou.argmax(axis=1)
    err = np.linalg.norm(rot.quads[best] - quads[1:], axis=2).max()
    assert err < 1.5


def test_scale_search_fits_windows_of_another_size():
    sizes = np.array([1.0, 1.15, 1.15, 1.15])
    img, quads, _ = synthetic_facade(width=600, height=280, storeys=1, per_storey=4, sizes=sizes, seed=5)
    det = Detections(quads[:1], [0.9], "model")
    boxes = quads_to_boxes(quads[1:])
    one = match_templates(img, det, scales=[1.0], match_threshold=0.5)
    multi = match_templates(img, det, scales=[1.0, 1.15], match_threshold=0.5)
    iou_one = box_iou(boxes, one.boxes).max(axis=1)
    iou_multi = box_iou(boxes, multi.boxes).max(axis=1)
    assert (iou_multi >= 0.9).all()
    assert (iou_multi > iou_one + 0.1).all()


def test_subpixel_offsets_of_a_sampled_parabola():
    from windowcount.postproc.template_match import subpixel_offsets

    yy, xx = np.mgrid[0:9, 0:11].astype(np.float64)
    score = 1.0 - 0.05 * (xx - 4.3) ** 2 - 0.08 * (yy - 6.8) ** 2
    off = subpixel_offsets(score, np.array([[4, 7], [0, 7]]))
    np.testing.assert_allclose(off[0], [0.3, -0.2], atol=1e-9)
    assert off[1, 0] == 0.0  # at the map's edge: no neighbour, no offset


@pytest.mark.parametrize("match_side", [0, 24])
def test_recovered_windows_are_placed_to_a_fraction_of_a_pixel(match_side):
    # Window centres at x = 95.3, 285.9, 476.5, ...: each one at another sub-pixel phase.
    img, quads, _ = synthetic_facade(width=953, height=240, storeys=1, per_storey=5, win_w=67.3, win_h=101.7, seed=3)
    cand = match_templates(img, Detections(quads[:1], [0.9], "model"), match_side=match_side)
    iou = box_iou(quads_to_boxes(quads[1:]), cand.boxes)
    err = np.linalg.norm(cand.quads[iou.argmax(axis=1)] - quads[1:], axis=2)
    assert err.max() < 0.2


@pytest.mark.parametrize("match_side", [0, 32])
def test_black_border_region_gives_no_match(match_side):
    # CMP images carry black borders from rectification: zero variance, no correlation.
    img, quads, _ = synthetic_facade(width=800, height=240, storeys=1, per_storey=4, seed=1)
    img[:, 420:] = 0  # windows 2 and 3 are gone
    cand = match_templates(img, Detections(quads[:1], [0.9], "model"), match_threshold=0.3, match_side=match_side)
    assert len(cand) >= 1 and (cand.boxes[:, 2] <= 420).all()
    assert box_iou(quads_to_boxes(quads[1:2]), cand.boxes).max() >= 0.9


def test_storey_groups_and_template_budget():
    from windowcount.postproc.template_match import pick_templates, storey_groups

    boxes = np.array(
        [[0, 0, 10, 20], [20, 2, 30, 22], [40, 1, 50, 21], [0, 50, 10, 70], [20, 52, 30, 72], [60, 30, 70, 42]], float
    )
    labels = storey_groups(boxes)
    assert labels[0] == labels[1] == labels[2] and labels[3] == labels[4]
    assert len({labels[0], labels[3], labels[5]}) == 3  # the box between storeys overlaps neither by half
    scores = np.array([0.5, 0.9, 0.7, 0.6, 0.8, 0.9])
    np.testing.assert_array_equal(pick_templates(boxes, scores, 1), [False, True, False, False, True, True])
    np.testing.assert_array_equal(pick_templates(boxes, scores, 2), [False, True, True, True, True, True])
    assert pick_templates(boxes, scores, 0).all()
    assert storey_groups(np.zeros((0, 4))).shape == (0,)


def test_template_budget_limits_templates_not_output(one_storey):
    img, quads = one_storey
    det = Detections(quads[:3], [0.7, 0.9, 0.8], "model")
    stats = MatchStats()
    cand = match_templates(img, det, templates_per_storey=1, stats=stats)
    assert stats.templates == 1
    assert box_iou(quads_to_boxes(quads[3:]), cand.boxes).max() >= 0.9  # the missing 4th window


def test_box_std_equals_numpy():
    import cv2

    from windowcount.postproc.template_match import box_std

    rng = np.random.default_rng(1)
    gray = rng.integers(0, 256, (50, 70), dtype=np.uint8)
    boxes = np.array([[0, 0, 70, 50], [10.2, 5.7, 30.4, 20.1], [60, 40, 90, 80], [5, 5, 5, 9]])
    got = box_std(cv2.integral2(gray, sdepth=cv2.CV_64F), boxes)
    ref = [gray.std(), gray[6:20, 10:30].std(), gray[40:50, 60:70].std(), 0.0]
    np.testing.assert_allclose(got, ref, rtol=1e-6, atol=1e-6)


def test_min_contrast_drops_a_faint_ghost_of_the_window_and_keeps_real_ones():
    """A faint (10% contrast) copy of the windows in the same storey correlates like a window
    (normalised correlation ignores contrast); min_contrast rejects it, keeps the real match."""
    img, quads, _ = synthetic_facade(width=600, height=240, storeys=1, per_storey=4, seed=3)
    gray = img.astype(np.float32)
    boxes = quads_to_boxes(quads).round().astype(int)
    wall = float(np.median(gray))
    x1, y1, x2, y2 = boxes[3]
    px, py = int(0.2 * (x2 - x1)), int(0.2 * (y2 - y1))  # with the wall the template keeps around it
    x1, y1, x2, y2 = x1 - px, y1 - py, x2 + px, y2 + py
    ghost = wall + 0.1 * (gray[y1:y2, x1:x2] - wall)  # window 3 replaced by a faint ghost of itself
    gray[y1:y2, x1:x2] = ghost
    img2 = np.clip(gray, 0, 255).astype(np.uint8)
    det = Detections(quads[:1], np.array([0.9]), "model")
    plain = match_templates(img2, det, min_contrast=0.0)
    assert (box_iou(quads_to_boxes(quads[3:4]), plain.boxes) >= 0.5).any()  # the ghost matches without the check
    stats = MatchStats()
    checked = match_templates(img2, det, stats=stats)  # the default (0.5, conf/postproc/default.yaml's)
    assert not (box_iou(quads_to_boxes(quads[3:4]), checked.boxes) >= 0.5).any() and stats.low_contrast >= 1
    assert (box_iou(quads_to_boxes(quads[1:3]), checked.boxes).max(axis=1) >= 0.5).all()  # real windows stay
