"""Facade verification of the fused windows: each counted window checked against the facade it is
on (pure functions over the windows' plane boxes).

- *Lattice*: a facade's windows line up in columns (and in storey rows). Columns are the groups of
  window centres closer than ``column_tolerance`` x the median window width; a column needs
  windows in two storeys. A window in no column is off the lattice: with a size unlike the
  facade's windows (width or height off the median by more than ``size_tolerance``) it is not
  counted (``off_lattice``: a sliver at the frame border, a sign, a neighbour's opening); alike,
  it is counted and flagged for a look.
- *Empty cells*: a lattice cell (a column in a storey row) without a counted window, where a
  candidate the support rule left out lies, alike in size, found in ``cell_min_detections``
  frames at ``cell_min_support`` or more: the window the detector missed in most of its frames is
  counted there, and flagged.
- *Doors*: a window at least ``door_height_ratio`` x as tall as its row's windows whose bottom lies
  below theirs by ``door_drop`` x their height (at a storey's floor) is a door (``door``).
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

__all__ = ["LatticeParams", "Lattice", "fit_lattice", "door_like", "fill_empty_cells"]


@dataclass
class LatticeParams:
    """The verification's keys (``mapping`` group: ``lattice_*``, ``door_*``)."""

    column_tolerance: float = 0.5  # centres closer than this x the median width share a column
    size_tolerance: float = 0.45  # a window this far off the median width or height is unlike the facade's
    door_height_ratio: float = 1.2  # a door: this much taller than its row's windows ...
    door_drop: float = 0.4  # ... its bottom this much (x their height) below theirs
    cell_min_support: float = 0.3  # a weak candidate in an empty lattice cell counts from this support ...
    cell_min_detections: int = 5  # ... and this many frames


@dataclass
class Lattice:
    """Per window (K,): its column (-1: none), whether it is off the lattice, unlike the facade's
    windows in size; the columns' centres (C,) in metres; whether a lattice was found."""

    column: np.ndarray
    off_lattice: np.ndarray
    unlike: np.ndarray
    size_ratio: np.ndarray  # (K,) the larger of width / median width and height / median height, as >= 1 (NaN: no lattice)
    column_x_m: np.ndarray
    found: bool


def _groups_1d(v: np.ndarray, gap: float) -> np.ndarray:
    """(N,) group labels of sorted 1-D values split where consecutive ones are more than ``gap`` apart."""
    if len(v) == 0:
        return np.zeros(0, np.int64)
    o = np.argsort(v, kind="stable")
    brk = np.r_[0, np.cumsum(np.diff(v[o]) > gap)]
    out = np.empty(len(v), np.int64)
    out[o] = brk
    return out


def fit_lattice(boxes: np.ndarray, storey: np.ndarray, use: np.ndarray, params: LatticeParams = LatticeParams()) -> Lattice:
    """The lattice of ``boxes`` (K, 4) in storeys ``storey`` (K,), fitted to the windows ``use``
    (K,) (whole, well supported ones); every window is then placed on it."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    k = len(b)
    use = np.asarray(use, bool) & np.isfinite(b).all(1)
    none = Lattice(np.full(k, -1, np.int64), np.zeros(k, bool), np.zeros(k, bool), np.full(k, np.nan), np.zeros(0), False)
    if use.sum() < 3:
        return none
    wh = b[:, 2:] - b[:, :2]
    med = np.median(wh[use], axis=0)
    ratio = np.maximum(np.maximum(wh / med, med / np.maximum(wh, 1e-9)).max(1), 1.0)
    unlike = ratio > 1.0 + params.size_tolerance
    cx = 0.5 * (b[:, 0] + b[:, 2])
    fit = use & ~unlike
    g = _groups_1d(cx[fit], params.column_tolerance * med[0])
    n_groups = int(g.max()) + 1 if len(g) else 0
    st = np.asarray(storey, dtype=np.int64)[fit]
    # a column: windows of at least two storeys
    storeys_in = np.array([len(np.unique(st[g == c])) for c in range(n_groups)])  # columns: a handful
    centres = np.array([np.median(cx[fit][g == c]) for c in range(n_groups)])
    real = storeys_in >= 2
    centres = centres[real]
    if len(centres) == 0 or len(np.unique(np.asarray(storey)[use])) < 2:
        return Lattice(none.column, none.off_lattice, unlike, ratio, centres, False)
    d = np.abs(cx[:, None] - centres[None, :])
    col = d.argmin(1)
    near = d[np.arange(k), col] <= params.column_tolerance * med[0]
    column = np.where(near, col, -1)
    return Lattice(column, ~near, unlike, ratio, centres, True)


def door_like(boxes: np.ndarray, candidates: np.ndarray, reference: np.ndarray,
              params: LatticeParams = LatticeParams()) -> np.ndarray:
    """(K,) the ``candidates`` that are doors: taller than the ``reference`` windows of their row
    (those overlapping them vertically; all the reference windows when none) by
    ``door_height_ratio`` and reaching below those windows' bottoms by ``door_drop`` x their height."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    k = len(b)
    ref = np.asarray(reference, bool)
    if ref.sum() < 2:
        return np.zeros(k, bool)
    h = b[:, 3] - b[:, 1]
    rb = b[ref]
    # vertical overlap of each window with each reference window (K, R), itself excluded
    ov = np.minimum(b[:, None, 3], rb[None, :, 3]) - np.maximum(b[:, None, 1], rb[None, :, 1])
    row = ov > 0.3 * np.minimum(h[:, None], (rb[:, 3] - rb[:, 1])[None, :])
    row |= ~row.any(1, keepdims=True)
    row &= ~(np.flatnonzero(ref)[None, :] == np.arange(k)[:, None])  # itself excluded, also in the fallback
    row_h = np.where(row, (rb[:, 3] - rb[:, 1])[None, :], np.nan)
    row_b = np.where(row, rb[None, :, 1], np.nan)
    with warnings.catch_warnings():  # a window whose only reference is itself: NaN, never a door
        warnings.simplefilter("ignore", RuntimeWarning)
        mh = np.nanmedian(row_h, axis=1)
        mb = np.nanmedian(row_b, axis=1)
    return np.asarray(candidates, bool) & (h >= params.door_height_ratio * mh) & (b[:, 1] <= mb - params.door_drop * mh)


def fill_empty_cells(boxes: np.ndarray, counted: np.ndarray, storey: np.ndarray, column: np.ndarray, lattice: Lattice,
                     candidates: np.ndarray, support: np.ndarray, detections: np.ndarray,
                     params: LatticeParams = LatticeParams()) -> np.ndarray:
    """(K,) the ``candidates`` (windows not counted for low support) that fill an empty cell of the
    ``lattice`` (its column centres; ``column`` (K,): each counted window's column, -1: none):
    centred in one of its columns, overlapping a storey row of the ``counted`` windows
    (``storey`` (K,): their row, -1 elsewhere) by half, alike the counted windows in
    size, in a cell holding no counted window, with ``support`` and ``detections`` enough; one
    candidate per cell (the best supported)."""
    b = np.asarray(boxes, dtype=np.float64).reshape(-1, 4)
    k = len(b)
    out = np.zeros(k, bool)
    cand = np.flatnonzero(np.asarray(candidates, bool) & (support >= params.cell_min_support)
                          & (detections >= params.cell_min_detections) & np.isfinite(b).all(1))
    cnt = np.flatnonzero(counted)
    if not lattice.found or len(cand) == 0 or len(cnt) < 3:
        return out
    wh = b[cnt, 2:] - b[cnt, :2]
    med = np.median(wh, axis=0)
    st = np.asarray(storey, dtype=np.int64)[cnt]
    rows = np.unique(st)
    row_lo = np.array([np.median(b[cnt][st == r, 1]) for r in rows])  # rows: a handful
    row_hi = np.array([np.median(b[cnt][st == r, 3]) for r in rows])
    cb = b[cand]
    cx = 0.5 * (cb[:, 0] + cb[:, 2])
    d = np.abs(cx[:, None] - lattice.column_x_m[None, :])
    col = d.argmin(1)
    in_col = d[np.arange(len(cand)), col] <= params.column_tolerance * med[0]
    ov = np.minimum(cb[:, None, 3], row_hi[None]) - np.maximum(cb[:, None, 1], row_lo[None])
    row = ov.argmax(1)
    in_row = ov[np.arange(len(cand)), row] >= 0.5 * np.minimum(cb[:, 3] - cb[:, 1], (row_hi - row_lo)[row])
    cwh = cb[:, 2:] - cb[:, :2]
    alike = (np.maximum(cwh / med, med / np.maximum(cwh, 1e-9)).max(1) <= 1.0 + params.size_tolerance)
    occupied = {(int(r), int(c)) for r, c in zip(st, np.asarray(column)[cnt]) if c >= 0}
    ok = in_col & in_row & alike
    taken: set[tuple[int, int]] = set()
    for i in np.argsort(-support[cand], kind="stable"):  # the few candidates, best supported first
        cell = (int(rows[row[i]]), int(col[i]))
        if ok[i] and cell not in occupied and cell not in taken:
            taken.add(cell)
            out[cand[i]] = True
    return out
