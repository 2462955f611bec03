"""count.json's result keys for one counted flight (:func:`count_summary`, docs/counting.md) and the
flight's confidence warnings (:func:`fusion_warnings`): what a person reads, from the count under
the chosen attitude, the others tried, the frames used and how the camera was placed.
"""
from __future__ import annotations

from typing import Any, Mapping, Sequence

import numpy as np

from windowcount.flights.flight import Flight
from windowcount.mapping.counting import FlightCount

__all__ = ["count_summary", "fusion_warnings", "fusion_warning_records", "facade_size_m", "UNIQUE_WINDOW_BOX_FORMAT"]

UNIQUE_WINDOW_BOX_FORMAT = "[x_left, y_bottom, x_right, y_top] metres on the facade plane (X right, Y up from take-off)"


def _r(v: float | None, nd: int) -> float | None:
    return None if v is None else round(v, nd)


def _finite(v: float, nd: int) -> float | None:
    return round(float(v), nd) if np.isfinite(v) else None


def _window_evidence(res: FlightCount, i: int) -> dict[str, Any]:
    """Why unique window ``i`` was counted (count.json): its support over the flight, and what the
    facade verification measured of it (null where it could not be measured)."""
    if len(res.visibility_support) != len(res.unique):  # a FlightCount without fusion fields
        return {}
    out = {"visibility_support": round(float(res.visibility_support[i]), 4), "detections": int(res.detections[i]),
           "expected_views": int(res.expected_views[i]), "partial": bool(res.partial[i]),
           "visible_fraction": round(float(res.visible_fraction[i]), 4),
           "low_support": bool(res.low_support[i]), "sources": dict(res.sources[i]),
           "frames_in_view": int(res.expected_views[i]), "frames_detected": int(res.detections[i])}
    if len(res.best_score) == len(res.unique):
        out.update({
            "best_score": _finite(res.best_score[i], 4), "depth_m": _finite(res.depth_m[i], 3),
            "plane_offset_m": _finite(res.plane_offset_m[i], 3), "lattice_row": int(res.storey_of[i]),
            "lattice_column": int(res.lattice_column[i]) if res.lattice_column[i] >= 0 else None,
            "off_lattice": bool(res.off_lattice[i]), "size_ratio": _finite(res.size_ratio[i], 3),
            "cell_filled": bool(res.cell_filled[i]) if len(res.cell_filled) == len(res.unique) else False,
        })
    return out


def _fusion_summary(res: FlightCount, names: Sequence[str], frame_of_box: np.ndarray, opts: Mapping[str, Any]) -> dict[str, Any]:
    """count.json's ``fusion``: what was not counted and why, re-detections, empty frames."""
    per = np.bincount(frame_of_box, minlength=len(names)) if len(names) else np.zeros(0, np.int64)
    return {
        "enabled": bool(opts.get("fusion", True)),
        "windows_merged": int(res.extra.get("merged_windows", res.windows)),  # today's per-frame merge, for comparison
        "redetected_boxes": int((res.peak_labels >= 0).sum()),
        "frames_without_detections": [n for n, c in zip(names, per) if c == 0],
        "rejected": [r for r in res.rejected if r["reason"] != "off_plane"],
        "off_plane": [r for r in res.rejected if r["reason"] == "off_plane"],
        "facade_plane_depth_m": _r(res.facade_depth_m, 3),
    }


BORDERLINE_FRACTION = 0.55  # a counted cut window seen at most this much: the share is measured to about +-0.1
MISSED_MIN_DETECTIONS = 4  # a rejected low-support candidate found this often ...
MISSED_MIN_SUPPORT = 0.25  # ... in at least this share of its views is warned (chosen on seeds 0-49)


def fusion_warnings(res: FlightCount, n_frames: int, frame_of_box: np.ndarray,
                    window_ids: np.ndarray | None = None) -> list[str]:
    """The flight's confidence warnings: a count that rests on low-support windows, a partial top
    or bottom storey, many frames without a detection (the texts of :func:`fusion_warning_records`)."""
    return [text for text, _ in fusion_warning_records(res, n_frames, frame_of_box, window_ids)]


def fusion_warning_records(res: FlightCount, n_frames: int, frame_of_box: np.ndarray,
                           window_ids: np.ndarray | None = None) -> list[tuple[str, list]]:
    """Each warning with the windows it names: ``(text, ids)``, ids as count.json's
    (``window_ids`` (K,), default 0..K-1; a rejected candidate's ``r`` id as a string)."""
    ids_of = np.arange(res.windows) if window_ids is None else np.asarray(window_ids, np.int64)

    def ids(sel) -> list[int]:
        return [int(v) for v in ids_of[np.asarray(sel, np.int64)]]

    out: list[tuple[str, list]] = []
    low = np.flatnonzero(res.low_support) if len(res.low_support) == res.windows else np.zeros(0, np.int64)
    if len(low):
        out.append((f"count: {len(low)} of {res.windows} counted windows have low visibility support (ids "
                    f"{ids(low)[:20]}): found in few of the frames where they were in view; check them on panorama.png",
                    ids(low)))
    if len(res.sources) == res.windows:  # evidence only from template matching / re-detection, never the model's own
        weak = [i for i, src in enumerate(res.sources) if not (set(src) - {"template", "redetect"})]
        if weak:
            out.append((f"count: {len(weak)} of {res.windows} counted windows (ids {ids(weak)[:20]}) rest only on template "
                        "matching and re-detected low-score peaks, never a detection at the operating threshold", ids(weak)))
    if len(res.partial) == res.windows:  # counted from cut views only, near the rule's half in view
        near = np.flatnonzero(res.partial & (res.visible_fraction < BORDERLINE_FRACTION))
        if len(near):
            out.append((f"count: {len(near)} of {res.windows} counted windows (ids {ids(near)[:20]}) were seen only cut "
                        f"by the frame border, at most {100 * float(res.visible_fraction[near].max()):.0f}% in view: "
                        "near the rule's half (a window counts when half of it was seen); check them on panorama.png",
                        ids(near)))
    if len(res.cell_filled) == res.windows and res.cell_filled.any():
        filled = np.flatnonzero(res.cell_filled)
        out.append((f"count: {len(filled)} of {res.windows} counted windows (ids {ids(filled)[:20]}) fill an empty cell of "
                    "the facade's window lattice on weak evidence (found in few of the frames where they were in view); "
                    "check them", ids(filled)))
    missed = [r["id"] for r in res.rejected if r["reason"] == "low_support" and not r["partial"]
              and r["detections"] >= MISSED_MIN_DETECTIONS and r["visibility_support"] >= MISSED_MIN_SUPPORT]
    if missed:
        out.append((f"count: {len(missed)} candidate windows (fusion.rejected ids {', '.join(missed[:20])}) were found in "
                    "several frames but in too few of the frames where they were in view, and not counted; a window may "
                    "be missed there", list(missed)))
    if res.storeys and len(res.low_support) == res.windows:  # a storey that rests only on weak windows
        weak_seen = res.low_support | (res.partial & (res.visible_fraction < 0.5))
        for s_ in range(res.storeys):
            mine = np.flatnonzero(res.storey_of == s_)
            if len(mine) and weak_seen[mine].all():
                out.append((f"count: storey {s_ + 1} (from the lowest) rests only on weakly seen windows (ids "
                            f"{ids(mine)[:20]}); check that it is a storey", ids(mine)))
    part = [i for i, p in enumerate(res.storey_partial) if p]
    if part and res.storeys:
        ends = [(i, name) for i, name in ((0, "bottom"), (res.storeys - 1, "top")) if i in part]
        if ends:
            named = ids(np.flatnonzero(np.isin(res.storey_of, [i for i, _ in ends])))
            out.append((f"count: the {' and '.join(n for _, n in ends)} storey was seen only cut by the frame border "
                        "(partial); its windows were completed to their row's size", named))
    empty = n_frames - len(np.unique(frame_of_box))
    if n_frames and empty / n_frames >= 0.25:
        out.append((f"count: {empty} of {n_frames} frames have no detection; the count rests on the others "
                    "(a detector weak on these frames, or frames off the facade)", []))
    return out


def count_summary(res: FlightCount, results: Mapping[str, FlightCount], chosen: str, flight: Flight, used: Flight,
                  frame_of_box: np.ndarray, heights_m: np.ndarray, camera_x_m: np.ndarray, depth: float,
                  depth_source: str, depth_info: dict, opts: Mapping[str, Any], detections: str,
                  input_long_side: int | None, skipped: list[str], window_ids: np.ndarray | None = None,
                  facade_given_m: tuple[float, float] | None = None) -> dict[str, Any]:
    """count.json's result keys (docs/counting.md). ``window_ids`` (K,): the windows' ids (default
    0..K-1; a corrected count keeps the earlier ids, ``mapping.corrections.carry_ids``);
    ``facade_given_m``: the facade size given (width, height), if any."""
    names = used.images
    wid = np.arange(res.windows) if window_ids is None else np.asarray(window_ids, np.int64)
    records = fusion_warning_records(res, len(names), frame_of_box, wid)
    return {
        "windows": res.windows,
        "storeys": res.storeys,
        "windows_per_storey": res.windows_per_storey,
        "window_to_facade_ratio": _r(res.window_to_facade_ratio, 6),
        "top_window_height_m": _r(res.top_window_height_m, 4),
        "frames": len(used),
        "unique_windows": [
            {"id": int(wid[i]), "storey": int(res.storey_of[i]), "storey_number": int(res.storey_of[i]) + 1,
             "box_m": [round(float(v), 4) for v in b], "frames": int(res.support[i]), **_window_evidence(res, i)}
            for i, b in enumerate(res.unique)
        ],
        "storeys_partial": [bool(v) for v in res.storey_partial],
        "fusion": _fusion_summary(res, names, frame_of_box, opts),
        "storey_heights_m": [round(v, 4) for v in res.storey_heights_m],
        "depth_m": round(float(depth), 4),
        "depth_source": depth_source,
        "depth_estimate": depth_info,
        "heights": opts["heights"],
        "lateral": opts["lateral"],
        "camera_x_m": {n: round(float(v), 3) for n, v in zip(names, camera_x_m)},
        "heights_m": {n: round(float(v), 3) for n, v in zip(names, heights_m)},
        "method": opts["method"],
        "pitch_source": chosen,
        "pitch_source_requested": opts["source"],
        "consistency": {c: round(r.extra["consistency"], 4) for c, r in results.items()},
        "counts_by_pitch_source": {c: {"windows": r.windows, "storeys": r.storeys} for c, r in results.items()},
        "facade_area_m2": _r(res.facade_area_m2, 4),
        "facade_extent_m": [round(v, 4) if np.isfinite(v) else None for v in res.facade_extent],
        "facade_size_m": facade_size_m(res, facade_given_m),
        "unique_window_box_format": UNIQUE_WINDOW_BOX_FORMAT,
        "detections": detections,
        "input_long_side": input_long_side,  # the detector's input size (null: the model's own, or no detector)
        "frames_skipped": skipped,
        "frames_interpolated": [n for n, b in zip(names, used.interpolated) if b],
        "per_frame_windows": {n: int((frame_of_box == k).sum()) for k, n in enumerate(names)},
        "sequence": str(flight.root),
        "telemetry": str(flight.telemetry_path) if flight.telemetry_path else flight.telemetry_kind,
        # where the building is, when the telemetry logs GPS (building.csv's latitude / longitude)
        "gps": ({"latitude": round(flight.gps[0], 7), "longitude": round(flight.gps[1], 7)}
                if getattr(flight, "gps", None) else None),
        "warnings": list(flight.warnings) + [t for t, _ in records],
        # the windows each warning names (ids as unique_windows' or fusion.rejected's), in the order of warnings
        "warning_windows": [[] for _ in flight.warnings] + [w for _, w in records],
    }


def facade_size_m(res: FlightCount, given: tuple[float, float] | None = None) -> list[float] | None:
    """[width, height] of the facade in metres: as given, else the swept extent's (above take-off);
    None when neither is known."""
    if given is not None:
        return [round(float(given[0]), 4), round(float(given[1]), 4)]
    e = np.asarray(res.facade_extent, np.float64)
    if len(e) != 4 or not np.isfinite(e).all():
        return None
    return [round(float(e[2] - e[0]), 4), round(float(e[3] - e[1]), 4)]
