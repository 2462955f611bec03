"""Per-group statistics over flat arrays (boxes of windows, tracks, frames), vectorised: one sort."""
from __future__ import annotations

import numpy as np

__all__ = ["group_medians"]


def group_medians(group: np.ndarray, values: np.ndarray, n_groups: int) -> tuple[np.ndarray, np.ndarray]:
    """The median of ``values`` (N,) in each group ``group`` (N,) of ``range(n_groups)`` and each
    group's count: ((n_groups,) medians, NaN where a group is empty; (n_groups,) counts). Sorted by
    group then value, each group's run gives its median (the mean of the two middle values when
    even)."""
    g = np.asarray(group, dtype=np.int64).reshape(-1)
    v = np.asarray(values, dtype=np.float64).reshape(-1)
    med = np.full(n_groups, np.nan)
    count = np.zeros(n_groups, np.int64)
    if len(g) == 0:
        return med, count
    o = np.lexsort((v, g))
    gs, vs = g[o], v[o]
    keys, start, cnt = np.unique(gs, return_index=True, return_counts=True)
    med[keys] = 0.5 * (vs[start + (cnt - 1) // 2] + vs[start + cnt // 2])
    count[keys] = cnt
    return med, count
