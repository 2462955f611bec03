"""One row per flight describing the building, for building inventories and GIS joins.

The storey count goes out twice, under the names two inventories read without a mapping:
``numstories`` as NHERI BRAILS names it and ``building:levels`` as OpenStreetMap tags it.
Empty cells stand for unknowns (no window-to-facade ratio, no GPS), never 0.
"""
from __future__ import annotations

import csv
import io
import math
from typing import Any, Mapping, Sequence

from windowcount.exports.elevation import FacadeElevation

__all__ = ["BUILDING_CSV_FIELDS", "building_csv", "building_row"]

BUILDING_CSV_FIELDS = ("sequence", "numstories", "building:levels", "windows", "window_to_wall_ratio",
                       "facade_width_m", "facade_height_m", "latitude", "longitude")
_METRES_DP = 4
_RATIO_DP = 6
# 6 decimal places of a degree are ~0.1 m: 4 (~11 m) could put the flight on the next building
_DEGREES_DP = 6


def _rounded(v: Any, dp: int) -> float | str:
    """``v`` rounded to ``dp`` places, or "" when it is absent or not a finite number."""
    try:
        f = float(v)
    except (TypeError, ValueError):
        return ""
    return round(f, dp) if math.isfinite(f) else ""


def building_row(count: Mapping, elevation: FacadeElevation) -> dict:
    """The building CSV row (keys :data:`BUILDING_CSV_FIELDS`) of a count.json document and its
    elevation (the facade's width and height)."""
    storeys = int(count["storeys"])
    gps = count.get("gps") or {}
    return {
        "sequence": str(count.get("sequence", "")),
        "numstories": storeys,
        "building:levels": storeys,
        "windows": int(count["windows"]),
        "window_to_wall_ratio": _rounded(count.get("window_to_facade_ratio"), _RATIO_DP),
        "facade_width_m": _rounded(elevation.width_m, _METRES_DP),
        "facade_height_m": _rounded(elevation.height_m, _METRES_DP),
        "latitude": _rounded(gps.get("latitude"), _DEGREES_DP),
        "longitude": _rounded(gps.get("longitude"), _DEGREES_DP),
    }


def building_csv(rows: Sequence[dict]) -> bytes:
    """UTF-8 CSV: the header, then one line per row (a row's missing fields are left empty; a key
    outside :data:`BUILDING_CSV_FIELDS` is an error, not a silently dropped value)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=BUILDING_CSV_FIELDS, restval="", lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue().encode("utf-8")
