"""Multi-view fusion (windowcount.mapping.fusion) through count_from_boxes on simulated climbs: exact
projection of known windows, then a detector's errors put in by hand."""
import numpy as np
import pytest

from windowcount.camera import CameraIntrinsics, CameraPose
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
from windowcount.mapping.fusion import FusionParams, local_slopes, plane_slopes, redetect
from windowcount.mapping.plane import facade_to_pixels, in_image_fraction, pixels_to_facade

from tests.helpers.mapping_scenes import facade_windows, plane_boxes_in_frames, project_boxes, seen_in_view, seen_whole

INTR = CameraIntrinsics()


def _climb(windows, h_end=None, x=0.0, depth=7.5, step=0.35):
    h_end = windows[:, 3].max() + 0.3 if h_end is None else h_end
    poses = [CameraPose(x, float(h), depth, -11.5) for h in np.arange(1.0, h_end, step)]
    boxes = [project_boxes(windows, INTR, p)[0] for p in poses]
    return poses, boxes


def _count(poses, boxes, scores=None, peaks=None, **params):
    b, fr, s = flatten(boxes, scores)
    att = np.array([[p.pitch_deg, 0.0, 0.0] for p in poses])
    h = np.array([p.height for p in poses])
    return count_from_boxes(b, fr, s, h, att, INTR, poses[0].depth, CountParams(border_px=0.0, **params),
                        camera_x_m=np.array([p.x for p in poses]), peaks=peaks)


def test_facade_to_pixels_inverts_pixels_to_facade():
    rng = np.random.default_rng(0)
    centres = np.array([[0.3, 5.0, 7.0], [1.0, 3.0, 6.5]])
    att = np.array([[-11.5, 2.0, 3.0], [-5.0, -1.0, 0.0]])
    px = rng.uniform(0, 1, (2, 10, 2)) * [960, 720]
    fr = np.broadcast_to(np.arange(2)[:, None], (2, 10))
    back = facade_to_pixels(pixels_to_facade(px, fr, INTR, centres, att), fr, INTR, centres, att)
    assert np.abs(back - px).max() < 1e-6


def test_in_image_fraction_of_projected_boxes():
    centres = np.array([[0.0, 5.0, 7.0]])
    att = np.zeros((1, 3))
    # a 1 m box at the image centre, one half off the right edge (plane X of the edge: 480 px * 7 / 920)
    edge = 480.0 * 7.0 / 920
    boxes = np.array([[-0.5, 4.5, 0.5, 5.5], [edge - 0.5, 4.5, edge + 0.5, 5.5], [20, 4.5, 21, 5.5]])
    frac = in_image_fraction(plane_boxes_in_frames(boxes, INTR, centres, att), INTR.width, INTR.height)
    assert frac.shape == (1, 3) and frac[0] == pytest.approx([1.0, 0.5, 0.0], abs=1e-6)


def test_true_boxes_count_every_window_half_in_view():
    # the right column is only ever seen cut (the frame border crosses it): the merge drops it
    win = facade_windows(storeys=4, per_storey=3, x0=-2.0)
    poses, boxes = _climb(win)
    truth = seen_in_view(win, INTR, poses)
    assert truth.sum() > seen_whole(win, INTR, poses).sum()  # the case is there
    res = _count(poses, boxes)
    assert res.windows == truth.sum() and res.storeys == 4
    assert res.partial.any()
    old = _count(poses, boxes, fusion=False)
    assert old.windows == seen_whole(win, INTR, poses).sum()
    # windows never seen whole have their own size (each side from the views that saw it), the
    # partial ones completed to their row's
    # (image boxes are hulls of the tilted camera's trapezoids: every width runs ~5 % over 1.2 m)
    w = res.unique[:, 2] - res.unique[:, 0]
    assert np.allclose(w, np.median(w), rtol=0.06) and np.all(np.abs(w - 1.2) < 0.15)


def test_top_storey_seen_only_cut_is_counted_and_flagged():
    win = facade_windows(storeys=3, per_storey=2, x0=-1.5)
    top = win[:, 3].max()
    # the climb stops low: the top storey's windows stay cut by the top border, about 3/4 in view
    h_end = None
    for h in np.arange(top - 3.0, top, 0.05):
        poses, boxes = _climb(win, h_end=h)
        frac = seen_in_view(win, INTR, poses, 0.7) & ~seen_whole(win, INTR, poses)
        if frac.sum() == 2:
            h_end = h
            break
    assert h_end is not None
    res = _count(poses, boxes)
    assert res.storeys == 3 and res.windows == 6
    assert res.storey_partial == [False, False, True]


def test_single_frame_false_windows_are_rejected_by_visibility_support():
    win = facade_windows(storeys=3, per_storey=2, x0=-1.5)
    poses, boxes = _climb(win)
    rng = np.random.default_rng(1)
    noisy = []
    for k, b in enumerate(boxes):
        if k % 5 == 2:  # a window-sized box on plain wall, in this frame only
            b = np.vstack([b, [60.0 + rng.uniform(0, 30), 300.0, 60.0 + 150 + rng.uniform(0, 30), 480.0]])
        noisy.append(b)
    truth = int(seen_in_view(win, INTR, poses).sum())
    assert _count(poses, noisy, fusion=False).windows > truth  # the merge counts them
    res = _count(poses, noisy)
    assert res.windows == truth
    assert any(r["reason"] == "low_support" for r in res.rejected)


def test_missed_views_are_found_again_by_low_score_peaks():
    win = facade_windows(storeys=3, per_storey=2, x0=-1.5)
    poses, boxes = _climb(win)
    rng = np.random.default_rng(2)
    kept, peaks = [], []
    for k, b in enumerate(boxes):
        drop = rng.random(len(b)) < 0.7  # a weak detector: 70 % of the views below its threshold
        kept.append(b[~drop])
        peaks.append(b[drop])
    pb, pf, ps = flatten(peaks, [np.full(len(p), 0.2) for p in peaks])
    res = _count(poses, kept, peaks=(pb, pf, ps), min_support=0.6)
    base = _count(poses, kept, min_support=0.6)
    assert res.windows == seen_in_view(win, INTR, poses).sum()
    assert base.windows < res.windows  # without the peaks their support is too low
    assert (res.peak_labels >= 0).sum() > 0
    assert all("redetect" in s for s in res.sources)
    assert np.all(res.visibility_support > base.visibility_support.max(initial=0) - 1e-9)


def test_windows_of_a_farther_plane_are_off_plane():
    win = facade_windows(storeys=3, per_storey=2, x0=-1.5)
    poses, boxes = _climb(win)
    # a neighbouring building at twice the distance, seen at the left of every frame
    far = facade_windows(storeys=2, per_storey=1, x0=-6.0, storey_h=5.0, width=1.0, height=1.2, sill=2.0)
    far_poses = [CameraPose(p.x, p.height, 2 * p.depth, p.pitch_deg) for p in poses]
    far_boxes = [project_boxes(far, INTR, p)[0] for p in far_poses]
    both = [np.vstack([a, b]) for a, b in zip(boxes, far_boxes)]
    res = _count(poses, both)
    assert res.windows == seen_in_view(win, INTR, poses).sum()
    assert any(r["reason"] == "off_plane" for r in res.rejected)
    assert all(abs(r["slope"] - 0.5) < 0.15 for r in res.rejected if r["reason"] == "off_plane")


def test_plane_slopes_ignore_cut_sides():
    # a window cut at its top in every frame: the top (the image border) climbs with the camera
    cam = np.column_stack([np.zeros(5), np.linspace(1, 3, 5)])
    plane = np.column_stack([np.zeros(5), np.full(5, 2.0), np.ones(5), 2.5 + cam[:, 1]])
    cut = np.zeros((5, 4), bool)
    cut[:, 3] = True
    args = (cam, np.zeros(5, np.int64), np.arange(5), 1)
    s = plane_slopes(plane, cut, *args, 0.6)
    assert np.isnan(s[0, 0]) and s[0, 1] == pytest.approx(0.0, abs=1e-9)  # X: the camera did not move
    cut[:, 3] = False
    assert plane_slopes(plane, cut, *args, 0.6)[0, 1] == pytest.approx(0.0)  # the bottom's slope, the smaller
    plane[:, 1] += 0.5 * cam[:, 1]  # now the bottom moves too
    plane[:, 3] = plane[:, 1] + 0.5
    assert plane_slopes(plane, cut, *args, 0.6)[0, 1] == pytest.approx(0.5)
    assert local_slopes(plane, cut, *args, min_pairs=2)[0, 1] == pytest.approx(0.5)


def test_drift_is_judged_against_the_facades_own_drift_at_that_height():
    from windowcount.mapping.fusion import drift_beyond_trend

    # heights off high up a long climb: the facade's windows drift more with height (0 -> 0.25);
    # a farther building's window at 30 m drifts 0.7
    cy = np.array([3.0, 6, 9, 12, 15, 18, 21, 24, 27, 30, 30])
    boxes = np.column_stack([np.zeros(11), cy - 0.7, np.ones(11), cy + 0.7])
    drift = np.r_[np.linspace(0, 0.25, 10), 0.7]
    signed = np.column_stack([np.full(11, np.nan), drift])
    rel = drift_beyond_trend(signed, boxes, np.ones(11, bool), 0.25)
    assert rel[:10].max() < 0.05 and rel[10] > 0.4
    # against a constant (no gradient allowed) the top of the facade would look off-plane
    assert drift_beyond_trend(signed, boxes, np.ones(11, bool), 0.25, max_gradient=0.0)[:10].max() > 0.1


def test_redetect_takes_one_peak_per_window_and_frame():
    boxes = np.array([[0, 0, 1, 1.0], [3, 0, 4, 1.0]])
    peaks = np.array([[0.05, 0, 1.05, 1], [0.3, 0, 1.3, 1], [3, 0, 4, 1], [3, 0, 4, 1]])
    frame = np.array([0, 0, 0, 1])
    wanted = np.array([[True, True], [False, True]])
    lab = redetect(peaks, frame, np.array([0.2, 0.3, 0.2, 0.2]), boxes, wanted, 0.3)
    assert lab.tolist() == [0, -1, -1, 1]  # the better overlap; window 1 not wanted in frame 0


def test_fusion_params_are_checked():
    with pytest.raises(ValueError, match="min_support"):
        FusionParams(min_support=1.5)
    with pytest.raises(ValueError, match="min_detections"):
        CountParams(min_detections=0)


def test_quad_in_image_fraction_is_exact_polygon_clipping():
    import cv2

    from windowcount.mapping.plane import quad_in_image_fraction

    rng = np.random.default_rng(4)
    rect = np.array([[-0.5, -0.5], [959.5, -0.5], [959.5, 719.5], [-0.5, 719.5]], np.float32)
    quads, want = [], []
    while len(quads) < 100:
        c, r = rng.uniform(-200, 1200, 2), rng.uniform(20, 300)
        ang = np.sort(rng.uniform(0, 2 * np.pi, 4))
        q = cv2.convexHull(np.stack([c[0] + r * np.cos(ang), c[1] + r * np.sin(ang)], 1).astype(np.float32)).reshape(-1, 2)
        if len(q) == 4:
            quads.append(q.astype(np.float64))
            want.append(cv2.intersectConvexConvex(q, rect)[0] / cv2.contourArea(q))
    assert np.abs(quad_in_image_fraction(np.array(quads), 960, 720) - want).max() < 1e-5
    assert quad_in_image_fraction(np.full((1, 4, 2), np.nan), 960, 720).tolist() == [0.0]


def test_pieces_of_one_window_are_one_but_neighbours_seen_together_are_not():
    from windowcount.mapping.fusion import duplicate_of

    boxes = np.array([[0, 0, 1, 1.0], [0.5, 0, 1.5, 1.0], [3, 0, 4, 1], [3.5, 0, 4.5, 1]])
    det = np.array([[1, 1, 0], [0, 0, 1], [1, 0, 0], [1, 0, 0]], bool)  # 2 and 3 share frame 0
    dup = duplicate_of(boxes, np.ones(4, bool), np.array([5.0, 1, 3, 2]), det, 0.3)
    assert dup.tolist() == [-1, 0, -1, -1]


def test_a_cut_window_is_completed_from_the_window_of_its_own_column():
    from windowcount.mapping.fusion import complete_partial

    # two columns of different widths; the top window of the narrow one is cut at its top
    boxes = np.array([[0, 0, 1.0, 1.5], [2, 0, 4.0, 1.5], [0, 3, 1.0, 3.6], [2, 3, 4.0, 4.5]])
    unknown = np.zeros((4, 4), bool)
    unknown[2, 3] = True
    out, frac, ok = complete_partial(boxes, unknown, np.array([True, True, False, True]), 0.35)
    assert out[2].tolist() == pytest.approx([0, 3, 1.0, 4.5]) and frac[2] == pytest.approx(0.4) and ok[2]
    unknown[2, 3] = False
    unknown[2, 2] = True  # cut at its right: its height (0.6) fits no window (1.5)
    assert not complete_partial(boxes, unknown, np.array([True, True, False, True]), 0.35)[2][2]


def test_flights_without_windows_and_with_only_peaks():
    att = np.tile([-11.5, 0.0, 0.0], (5, 1))
    peaks = (np.array([[100, 100, 200, 300.0]]), np.array([0]), np.array([0.2]))
    res = count_from_boxes(np.zeros((0, 4)), np.zeros(0, np.int64), np.zeros(0), np.linspace(1, 2, 5), att, INTR, 7.0, peaks=peaks)
    assert (res.windows, res.storeys) == (0, 0) and res.peak_labels.tolist() == [-1]
    one = count_from_boxes(np.array([[100, 100, 200, 300.0]]), np.array([0]), np.ones(1), np.ones(1), att[:1], INTR, 7.0)
    assert (one.windows, one.storeys) == (1, 1) and one.expected_views.tolist() == [1]
