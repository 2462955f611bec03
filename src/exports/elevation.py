"""The facade elevation every export draws: count.json's windows moved into facade coordinates.

count.json places windows on the facade plane with X right and Y up from the take-off point,
which is neither the facade's left edge nor a floor. CAD and BIM want a building's own frame:
x from the facade's left edge, y up from the lowest storey's floor. The rules, and why:

- sill_k = median y_bottom of storey k's windows: a storey's windows share a sill, and the
  median ignores one odd box. A storey with no window left (a hand-corrected count) takes its
  sill linearly from its neighbours.
- H = median of diff(sill), the storey height (3.0 m, a common one, with fewer than 2 storeys).
- floor_0 = clip(0.0, sill_0 - H, sill_0) on the plane: the drone takes off from the ground, so
  0.0 is the ground floor, unless the windows start more than a storey above it (the flight
  began higher up: then one storey below the lowest sill), and never above the lowest sill.
- floor_k = floor_0 + (sill_k - sill_0): floors follow the sills, whatever the sill height.
- x0 = facade_extent_m's x0 when finite (the swept facade's left edge), else the leftmost
  window's x_left (the extent is NaN when the user gave the facade size).
- width = facade_size_m[0], else the extent's x1 - x0, else the windows' span; height =
  facade_size_m[1], else the extent's y1 - floor_0, else up to the top window. Both at least
  reach the rightmost / top window, so the outline holds every window on those sides.
- No windows: no storeys, and width / height from facade_size_m or the extent (0 if unknown).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Mapping

import numpy as np

from windowcount.mapping.grouped import group_medians

__all__ = ["DEFAULT_STOREY_HEIGHT_M", "FacadeElevation", "facade_elevation"]

DEFAULT_STOREY_HEIGHT_M = 3.0  # with one storey there is no spacing to measure a height from
# micrometres: drops the float noise of the subtractions (4.1741 - 3.40265 = 0.7714500000000006)
# that would otherwise reach the drawings and the CSV; count.json itself has 4 decimals
_DP = 6


@dataclass(frozen=True)
class FacadeElevation:
    """Windows (K,4) ``x_left, y_bottom, x_right, y_top`` in facade metres (x from the left edge,
    y up from the lowest storey's floor), their count.json ids (K,) and 0-based storeys (K,), each
    storey's floor (S,) (lowest 0.0), the outline ``[0, width_m] x [0, height_m]``, and the point
    ``origin_m`` (x0, floor_0) of the facade plane that was subtracted."""

    windows: np.ndarray
    window_ids: np.ndarray
    storey_of: np.ndarray
    storey_floors_m: np.ndarray
    width_m: float
    height_m: float
    origin_m: tuple[float, float]

    def __post_init__(self) -> None:
        windows = np.asarray(self.windows, dtype=np.float64)
        windows = _frozen(windows.reshape(0, 4) if windows.size == 0 else windows)
        ids = _frozen(_as_int(self.window_ids, "window_ids"))
        storey = _frozen(_as_int(self.storey_of, "storey_of"))
        floors = _frozen(np.asarray(self.storey_floors_m, dtype=np.float64).reshape(-1))
        if windows.ndim != 2 or windows.shape[1] != 4:
            raise ValueError(f"FacadeElevation.windows must be (K, 4), got shape {windows.shape}")
        k = len(windows)
        if ids.shape != (k,) or storey.shape != (k,):
            raise ValueError(f"FacadeElevation: window_ids {ids.shape} and storey_of {storey.shape} must be ({k},)")
        if not np.isfinite(windows).all():
            raise ValueError(f"FacadeElevation: windows {ids[~np.isfinite(windows).all(1)].tolist()} are not finite")
        bad = (windows[:, 2] <= windows[:, 0]) | (windows[:, 3] <= windows[:, 1])
        if bad.any():
            raise ValueError(f"FacadeElevation: windows {ids[bad].tolist()} need x_left < x_right and y_bottom < y_top")
        if len(np.unique(ids)) != k:
            raise ValueError(f"FacadeElevation: window ids repeat: {sorted(ids.tolist())}")
        s = len(floors)
        if k and not ((storey >= 0) & (storey < s)).all():
            raise ValueError(f"FacadeElevation: storey_of must lie in [0, {s}), got {sorted(set(storey.tolist()))}")
        if s and (not np.isfinite(floors).all() or floors[0] != 0.0 or (np.diff(floors) < 0).any()):
            raise ValueError(f"FacadeElevation: storey_floors_m must be finite, non-decreasing and start at 0.0, "
                             f"got {floors.tolist()}")
        for name in ("width_m", "height_m"):
            v = float(getattr(self, name))
            if not (math.isfinite(v) and v >= 0.0):
                raise ValueError(f"FacadeElevation.{name} must be finite and >= 0, got {v}")
            object.__setattr__(self, name, v)
        origin = tuple(float(v) for v in self.origin_m)
        if len(origin) != 2 or not all(math.isfinite(v) for v in origin):
            raise ValueError(f"FacadeElevation.origin_m must be 2 finite numbers, got {self.origin_m}")
        for name, value in (("windows", windows), ("window_ids", ids), ("storey_of", storey),
                            ("storey_floors_m", floors), ("origin_m", origin)):
            object.__setattr__(self, name, value)

    @property
    def storeys(self) -> int:
        return len(self.storey_floors_m)


def _as_int(values: Any, name: str) -> np.ndarray:
    a = np.asarray(values).reshape(-1)
    if a.size and not np.issubdtype(a.dtype, np.integer):
        if not np.issubdtype(a.dtype, np.floating) or not (np.isfinite(a) & (a == np.round(a))).all():
            raise ValueError(f"FacadeElevation.{name} must be integers, got {a.tolist()}")
    return a.astype(np.int64)


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a)  # a copy: the caller's array stays writable, ours does not
    a.setflags(write=False)
    return a


def _finite(v: Any) -> float | None:
    try:
        f = float(v)
    except (TypeError, ValueError):
        return None
    return f if math.isfinite(f) else None


def _pair(count: Mapping, key: str, n: int) -> list[float | None]:
    """count[key]'s first n values as floats, None where absent, null or NaN."""
    raw = count.get(key)
    raw = list(raw) if isinstance(raw, (list, tuple)) else []
    return [_finite(raw[i]) if i < len(raw) else None for i in range(n)]


def _read_windows(count: Mapping) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """unique_windows as (K,4) boxes, (K,) ids, (K,) storeys; errors name the bad window."""
    items = count.get("unique_windows") or []
    try:
        ids = np.array([int(w["id"]) for w in items], dtype=np.int64)
        storey = np.array([int(w["storey"]) for w in items], dtype=np.int64)
        boxes = np.array([[float(v) for v in w["box_m"]] for w in items], dtype=np.float64).reshape(-1, 4)
    except (KeyError, TypeError, ValueError) as e:
        raise ValueError(f"count.json unique_windows: each needs an int id, an int storey and a 4-number "
                         f"box_m ({type(e).__name__}: {e})") from e
    if (storey < 0).any():
        raise ValueError(f"count.json unique_windows: negative storey on windows {ids[storey < 0].tolist()}")
    return boxes, ids, storey


def _sills(boxes: np.ndarray, storey: np.ndarray) -> np.ndarray:
    """Each storey's median y_bottom; a storey with no windows is interpolated from its neighbours."""
    sill, n = group_medians(storey, boxes[:, 1], int(storey.max()) + 1)
    if not n.all():
        have = np.flatnonzero(n)
        sill = np.interp(np.arange(len(sill)), have, sill[have])
    return sill


def facade_elevation(count: Mapping) -> FacadeElevation:
    """The facade elevation of a count.json document (rules in the module docstring)."""
    boxes, ids, storey = _read_windows(count)
    ex0, _, ex1, ey1 = _pair(count, "facade_extent_m", 4)  # y0: the floor, not the extent, is the base
    size_w, size_h = _pair(count, "facade_size_m", 2)
    if len(boxes) == 0:
        x0 = ex0 if ex0 is not None else 0.0
        width = size_w if size_w is not None else (ex1 - x0 if ex0 is not None and ex1 is not None else 0.0)
        height = size_h if size_h is not None else (ey1 if ey1 is not None else 0.0)  # floor_0 = take-off
        return FacadeElevation(np.zeros((0, 4)), ids, storey, np.zeros(0), round(max(width, 0.0), _DP),
                               round(max(height, 0.0), _DP), (x0, 0.0))
    sill = _sills(boxes, storey)
    h = float(np.median(np.diff(sill))) if len(sill) >= 2 else DEFAULT_STOREY_HEIGHT_M
    floor0 = float(np.clip(0.0, sill[0] - h, sill[0]))
    x0 = ex0 if ex0 is not None else float(boxes[:, 0].min())
    windows = np.round(boxes - np.array([x0, floor0, x0, floor0]), _DP)
    right, top = float(windows[:, 2].max()), float(windows[:, 3].max())
    if size_w is not None:
        width = size_w
    elif ex0 is not None and ex1 is not None:
        width = ex1 - x0
    else:
        width = right
    if size_h is not None:
        height = size_h
    elif ey1 is not None:
        height = ey1 - floor0
    else:
        height = top
    return FacadeElevation(windows, ids, storey, np.round(sill - sill[0], _DP), round(max(width, right), _DP),
                           round(max(height, top), _DP), (x0, floor0))
