"""group_rows_by_overlap: the one sweep that groups windows into rows (storeys), Y up."""
import numpy as np

from windowcount.rows import group_rows_by_overlap


def _boxes(extents):
    return np.array([[0.0, lo, 1.0, hi] for lo, hi in extents])


def test_rows_numbered_from_the_ground_up_whatever_the_input_order():
    labels, bands = group_rows_by_overlap(_boxes([(6.0, 7.5), (0.0, 1.5), (3.0, 4.5), (0.1, 1.4), (3.2, 4.6)]), 0.3)
    assert labels.tolist() == [2, 0, 1, 0, 1]
    assert bands.tolist() == [[0.0, 1.5], [3.0, 4.6], [6.0, 7.5]]
    assert labels.dtype == np.int64


def test_threshold_is_at_least_the_fraction_of_the_smaller_height():
    # the overlap 0.75 is exactly 0.5 of the height 1.5: one row at 0.5, two above it
    boxes = _boxes([(0.0, 1.5), (0.75, 2.25)])
    assert group_rows_by_overlap(boxes, 0.5).labels.tolist() == [0, 0]
    assert group_rows_by_overlap(boxes, 0.51).labels.tolist() == [0, 1]


def test_the_band_grows_with_the_row():
    # the third box overlaps the first by too little, but the band widened by the second
    labels = group_rows_by_overlap(_boxes([(0.0, 1.0), (0.4, 1.6), (1.0, 2.0)]), 0.5).labels
    assert labels.tolist() == [0, 0, 0]


def test_empty():
    labels, bands = group_rows_by_overlap(np.zeros((0, 4)), 0.5)
    assert labels.shape == (0,) and bands.shape == (0, 2)
