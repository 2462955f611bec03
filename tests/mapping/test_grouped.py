"""Per-group medians over flat arrays (windowcount.mapping.grouped)."""
import numpy as np

from windowcount.mapping.grouped import group_medians


def test_group_medians_match_numpy_per_group_and_leave_empty_groups_nan():
    rng = np.random.default_rng(0)
    g = rng.integers(0, 5, 200)
    g[g == 3] = 4  # group 3 empty
    v = rng.normal(size=200)
    med, count = group_medians(g, v, 6)
    for k in range(6):
        if (g == k).any():
            assert med[k] == np.median(v[g == k]) and count[k] == (g == k).sum()
        else:
            assert np.isnan(med[k]) and count[k] == 0
    med, count = group_medians(np.zeros(0, np.int64), np.zeros(0), 3)
    assert np.isnan(med).all() and (count == 0).all()
