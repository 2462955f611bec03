"""Facade verification (windowcount.mapping.verification): the lattice of columns, doors, and what
count_from_boxes does with them."""
import numpy as np

from windowcount.mapping.merge import MergeResult, join_cut_pieces
from windowcount.mapping.verification import LatticeParams, door_like, fit_lattice

from tests.helpers.mapping_scenes import facade_windows


def test_lattice_columns_and_a_window_off_every_column():
    win = facade_windows(storeys=3, per_storey=2, x0=-2.0)  # columns at x = -1.4 and 1.1
    sliver = np.array([[3.6, 0.9, 4.0, 1.5]])  # narrow, beside the right column, in storey 0
    b = np.vstack([win, sliver])
    st = np.r_[np.repeat(np.arange(3), 2), 0]
    lat = fit_lattice(b, st, np.r_[np.ones(6, bool), False])
    assert lat.found and len(lat.column_x_m) == 2
    assert (lat.column[:6] >= 0).all() and lat.column[6] == -1
    assert lat.off_lattice.tolist() == [False] * 6 + [True]
    assert lat.unlike[6] and not lat.unlike[:6].any()
    # one storey: no lattice, nothing off it
    one = fit_lattice(win[:2], np.zeros(2, np.int64), np.ones(2, bool))
    assert not one.found and not one.off_lattice.any()


def test_a_tall_box_reaching_below_its_rows_windows_is_a_door():
    win = facade_windows(storeys=2, per_storey=2, x0=-2.0, height=1.4, sill=0.9)
    door = np.array([[3.0, 0.0, 4.1, 2.2]])
    tall_window = np.array([[3.0, 3.2 + 0.9, 4.0, 3.2 + 0.9 + 1.4]])  # a window of the upper row, alike
    b = np.vstack([win, door, tall_window])
    ref = np.r_[np.ones(4, bool), False, False]
    d = door_like(b, np.ones(6, bool), ref, LatticeParams())
    assert d.tolist() == [False] * 4 + [True, False]
    # a row of tall windows down to the floor: none taller than its row, no door
    french = np.array([[-2.0, 0.1, -0.8, 2.3], [0.5, 0.1, 1.7, 2.3], [3.0, 0.1, 4.2, 2.3]])
    assert not door_like(np.vstack([french, win[2:]]), np.ones(5, bool), np.ones(5, bool)).any()


def test_join_cut_pieces_joins_one_windows_pieces_and_keeps_neighbours():
    # window A cut at its right in frames 0-3, merged into two clusters (sliver views apart);
    # window B, the next column's, also cut at its right, seen in frame 0 beside A's sliver
    plane = np.array([
        [3.50, 22.7, 3.90, 24.7], [3.45, 22.6, 3.95, 24.8],  # A: cluster 0 (frames 0, 1)
        [3.80, 22.8, 3.90, 24.8], [3.85, 22.7, 3.92, 24.7],  # A's slivers: cluster 1 (frames 2, 3)
        [6.00, 22.7, 6.40, 24.7],  # B: cluster 2 (frame 2, together with a piece of A)
        [0.0, 22.7, 1.2, 24.7], [0.0, 22.7, 1.2, 24.7], [-2.5, 22.7, -1.3, 24.7],  # whole windows
    ])
    frame = np.array([0, 1, 2, 3, 2, 0, 1, 0])
    cut = np.zeros((8, 4), bool)
    cut[:5, 2] = True  # the right side is the border
    labels = np.array([0, 0, 1, 1, 2, 3, 3, 4])
    boxes = np.array([[3.45, 22.6, 3.95, 24.8], [3.8, 22.7, 3.92, 24.8], [6.0, 22.7, 6.4, 24.7],
                      [0.0, 22.7, 1.2, 24.7], [-2.5, 22.7, -1.3, 24.7]])
    merged = MergeResult(boxes, np.array([2, 2, 1, 2, 1]), np.ones(5), np.array([True, True, True, False, False]), labels)
    out = join_cut_pieces(merged, plane, frame, np.ones(8), cut)
    assert len(out.boxes) == 4
    assert out.labels[0] == out.labels[2] and out.labels[4] != out.labels[0]
    assert out.support[out.labels[0]] == 4 and out.truncated_only[out.labels[0]]
    # pieces whose known edges are a window apart stay apart
    far = plane.copy()
    far[2:4, 0] += 1.5
    assert len(join_cut_pieces(merged, far, frame, np.ones(8), cut).boxes) == 5


def test_a_weak_candidate_fills_an_empty_lattice_cell_but_not_an_occupied_one():
    from windowcount.mapping.verification import fill_empty_cells

    win = facade_windows(storeys=3, per_storey=2, x0=-2.0)  # 6 windows, columns at -1.4 and 1.1
    counted = np.ones(6, bool)
    counted[3] = False  # storey 1, right column: missed in most frames
    st = np.where(counted, np.repeat(np.arange(3), 2), -1)
    lat = fit_lattice(win[counted], st[counted], np.ones(5, bool))
    column = np.full(6, -1, np.int64)
    column[counted] = lat.column
    cand = ~counted
    support, det = np.array([1, 1, 1, 0.35, 1, 1.0]), np.array([9, 9, 9, 6, 9, 9])
    filled = fill_empty_cells(win, counted, st, column, lat, cand, support, det)
    assert filled.tolist() == [False, False, False, True, False, False]
    # too weak, or in a cell a counted window holds: not counted
    assert not fill_empty_cells(win, counted, st, column, lat, cand, np.full(6, 0.1), det).any()
    dup = np.vstack([win, win[2:3] + 0.05])  # a second candidate over a counted window
    assert not fill_empty_cells(dup, np.r_[counted, False], np.r_[st, -1], np.r_[column, -1], lat,
                                np.r_[np.zeros(6, bool), True], np.r_[support, 0.5], np.r_[det, 8]).any()
