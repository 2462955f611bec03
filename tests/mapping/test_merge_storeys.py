import numpy as np

from windowcount.mapping.merge import merge_windows, register_frames
from windowcount.mapping.storeys import count_storeys, swept_extent, window_to_facade_ratio


def test_merge_averages_the_frames_of_one_window():
    rng = np.random.default_rng(1)
    truth = np.array([[0.0, 1.0, 1.2, 2.5], [2.5, 1.0, 3.7, 2.5]])
    boxes = np.concatenate([truth + rng.normal(0, 0.05, truth.shape) for _ in range(6)])
    frame = np.repeat(np.arange(6), 2)
    res = merge_windows(boxes, frame)
    assert len(res.boxes) == 2
    np.testing.assert_allclose(res.boxes[np.argsort(res.boxes[:, 0])], truth, atol=0.06)
    assert res.support.tolist() == [6, 6]
    assert set(res.labels.tolist()) == {0, 1}


def test_boxes_of_one_frame_never_merge():
    boxes = np.array([[0.0, 0.0, 1.0, 1.0], [0.2, 0.0, 1.2, 1.0]])  # IoU 0.67, same frame
    assert len(merge_windows(boxes, [0, 0]).boxes) == 2
    assert len(merge_windows(boxes, [0, 1]).boxes) == 1


def test_cut_boxes_join_the_whole_window_or_are_left_out():
    whole = np.array([[0.0, 0.0, 1.0, 1.5]])
    cut = np.array([[0.0, 0.9, 1.0, 1.5]])  # top 40 % only (IoU 0.4 < threshold 0.5)
    other_cut = np.array([[5.0, 0.0, 5.4, 1.5]])  # a window never seen whole
    boxes = np.concatenate([whole, cut, other_cut])
    res = merge_windows(boxes, [0, 1, 1], truncated=[False, True, True], iou_threshold=0.5)
    assert len(res.boxes) == 1 and res.support[0] == 2
    np.testing.assert_allclose(res.boxes[0], whole[0])
    res = merge_windows(boxes, [0, 1, 1], truncated=[False, True, True], iou_threshold=0.5, count_truncated_only=True)
    assert len(res.boxes) == 2 and res.truncated_only.tolist() == [False, True]


def test_min_frames_drops_one_frame_ghosts():
    boxes = np.array([[0, 0, 1, 1], [0, 0, 1, 1], [4, 4, 5, 5]], float)
    res = merge_windows(boxes, [0, 1, 1], min_frames=2)
    assert len(res.boxes) == 1 and res.labels.tolist() == [0, 0, -1]


def test_merge_handles_empty_and_nan():
    assert len(merge_windows(np.zeros((0, 4)), np.zeros(0, int)).boxes) == 0
    res = merge_windows(np.array([[np.nan, 0, 1, 1], [0, 0, 1, 1]]), [0, 1])
    assert len(res.boxes) == 1 and res.labels.tolist() == [-1, 0]


def test_register_frames_recovers_a_shift():
    base = np.array([[0.0, 0.0, 1.0, 1.5], [2.5, 0.0, 3.5, 1.5], [0.0, 3.0, 1.0, 4.5]])
    boxes = np.concatenate([base, base + [0.3, 0.1, 0.3, 0.1]])
    shifts = register_frames(boxes, np.repeat([0, 1], 3), 2)
    np.testing.assert_allclose(shifts[1] - shifts[0], [-0.3, -0.1], atol=1e-9)


def test_storey_sweep():
    rows = [0.9, 4.1, 7.3]
    win = np.array([[x, y, x + 1.2, y + 1.5] for y in rows for x in (0.0, 2.5, 5.0)])
    win[4, 1:4:2] += 0.3  # one window a little higher: same storey
    win = np.concatenate([win, [[8.0, 7.5, 9.0, 8.6]]])  # a smaller top window
    st = count_storeys(win)
    assert st.windows_per_storey == [3, 3, 4]
    np.testing.assert_allclose(st.heights_m, [3.2, 3.2], atol=1e-9)
    assert st.top_row_height_m == 8.8
    assert st.labels.tolist() == [0, 0, 0, 1, 1, 1, 2, 2, 2, 2]


def test_storey_needs_real_overlap():
    # touching extents do not chain two storeys; a 50 % overlap joins them
    assert len(count_storeys(np.array([[0, 0, 1, 1.5], [2, 1.4, 3, 2.9]])).windows_per_storey) == 2
    assert len(count_storeys(np.array([[0, 0, 1, 1.5], [2, 0.75, 3, 2.25]])).windows_per_storey) == 1
    assert count_storeys(np.zeros((0, 4))).windows_per_storey == []


def test_swept_extent_and_ratio():
    fp = np.array([[[-2, 3], [2, 3], [2, -1], [-2, -1]], [[-1, 6], [3, 6], [3, 2], [-1, 2]]], float)
    area, ext = swept_extent(fp)
    np.testing.assert_allclose(ext, [-2, 0, 3, 6])
    assert area == 30.0
    assert window_to_facade_ratio(np.array([[0, 0, 1, 1.5], [2, 0, 3, 1.5]]), area) == 0.1
    assert window_to_facade_ratio(np.zeros((0, 4)), 0.0) is None
