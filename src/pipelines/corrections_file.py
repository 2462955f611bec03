"""A person's corrections of a count (``count ... corrections=FILE``), read and checked before any
work, and resolved against the count.json they were made on.

The file (report.html's "Save corrections" writes it)::

    {"remove": [6, 9], "add": [{"frame": "img_012.jpg", "box": [x1, y1, x2, y2]}],
     "sha256": "<sha256 of the count.json the ids are from>"}

Ids are count.json's ``unique_windows[].id``, so the earlier count.json is needed to know which
window an id was: the file's ``count_json`` (a path, relative to the file), else the output
folder's count.json (read before the run clears it), else a count.json beside the file; with a
``sha256``, the first of these that matches it. A removed window is matched on the facade plane
in the new count (``windowcount.mapping.corrections``); an added box joins the fusion as a
detection of score 1, source ``user``. Corrections accumulate: those the earlier count.json
records are applied again, so a window removed once stays out when the page is used again.
"""
from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from windowcount.structures import Detections

__all__ = ["Corrections", "read_corrections", "check_added_frames", "corrections_record", "CORRECTIONS_KEYS"]

CORRECTIONS_KEYS = ("remove", "add", "sha256", "count_json", "note")
_FORM = ('{"remove": [ids], "add": [{"frame": NAME, "box": [x1, y1, x2, y2]}], "sha256": "..." (optional), '
         '"count_json": PATH (optional)}')


@dataclass(frozen=True)
class Corrections:
    """What a corrections file asks, resolved: ``removed_ids`` (as in the earlier count.json), the
    plane boxes ``removed_m`` (R, 4) of every window to leave out (these, and those the earlier
    count's own corrections left out: ``removed_windows``, in the same order), the boxes ``added`` per frame (frame pixels), the
    earlier count (``previous``: its path, sha256, counts, ``ids`` (K,) and ``boxes_m`` (K, 4) of
    its windows; None when none was found and none was needed)."""

    path: Path
    sha256: str
    removed_ids: list[int]
    removed_m: np.ndarray
    added: list[dict[str, Any]]
    previous: dict[str, Any] | None = None
    carried: dict[str, Any] = field(default_factory=dict)  # what the earlier count.json's own corrections held
    removed_windows: list[dict[str, Any]] = field(default_factory=list)  # {id, box_m} of every window left out

    def added_detections(self) -> dict[str, Detections]:
        """The added boxes as detections of score 1, source ``user``, by frame name."""
        out: dict[str, list] = {}
        for a in self.added:
            out.setdefault(a["frame"], []).append(a["box"])
        return {n: Detections.from_boxes(np.asarray(b, np.float64), np.ones(len(b)), source="user") for n, b in out.items()}


def _fail(path: Path, what: str) -> SystemExit:
    return SystemExit(f"count: corrections file {path}: {what}; expected {_FORM}")


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _parse(path: Path) -> dict[str, Any]:
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise SystemExit(f"count: corrections file {path} cannot be read ({e.strerror or e})") from None
    except UnicodeDecodeError:
        raise _fail(path, "not UTF-8 text") from None
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as e:
        raise _fail(path, f"not JSON (line {e.lineno}, column {e.colno}: {e.msg})") from None
    if not isinstance(doc, dict):
        raise _fail(path, f"a JSON {type(doc).__name__}, not an object")
    unknown = sorted(set(doc) - set(CORRECTIONS_KEYS))
    if unknown:
        raise _fail(path, f"unknown key(s) {unknown} (keys: {', '.join(CORRECTIONS_KEYS)})")
    remove = doc.get("remove", [])
    if not isinstance(remove, list) or not all(isinstance(i, int) and not isinstance(i, bool) for i in remove):
        raise _fail(path, f"'remove' must be a list of window ids (integers), got {remove!r}")
    add = doc.get("add", [])
    if not isinstance(add, list):
        raise _fail(path, f"'add' must be a list, got {add!r}")
    for k, a in enumerate(add):
        if not (isinstance(a, dict) and set(a) <= {"frame", "box", "score"} and isinstance(a.get("frame"), str)
                and isinstance(a.get("box"), list) and len(a["box"]) == 4 and all(_number(v) for v in a["box"])):
            raise _fail(path, f"'add' entry {k} is {a!r}, not {{\"frame\": NAME, \"box\": [x1, y1, x2, y2]}}")
        x1, y1, x2, y2 = a["box"]
        if not (x2 > x1 and y2 > y1):
            raise _fail(path, f"'add' entry {k}: box {a['box']} must have x2 > x1 and y2 > y1 (x1, y1, x2, y2 pixels)")
    for key in ("sha256", "count_json"):
        if key in doc and doc[key] is not None and not isinstance(doc[key], str):
            raise _fail(path, f"'{key}' must be a string, got {doc[key]!r}")
    return doc


def _previous(path: Path, doc: Mapping[str, Any], output_dir: Path | None) -> tuple[Path | None, dict | None]:
    """The count.json the corrections were made on (see the module docstring), and its document."""
    options: list[Path] = []
    if doc.get("count_json"):
        given = Path(doc["count_json"]).expanduser()
        options.append(given if given.is_absolute() else path.parent / given)
    if output_dir is not None:
        options.append(Path(output_dir) / "count.json")
    options.append(path.parent / "count.json")
    want = doc.get("sha256")
    for p in dict.fromkeys(options):
        if not p.is_file():
            continue
        try:
            prev = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as e:
            raise SystemExit(f"count: corrections file {path}: the count.json it may be made on, {p}, cannot be read "
                             f"({e})") from None
        # the count.json named, or the count these same corrections already made from it (a rerun)
        if not isinstance(prev, dict):
            raise SystemExit(f"count: corrections file {path}: {p}, the count.json it may be made on, is a JSON "
                             f"{type(prev).__name__}, not count's document")
        made_from = (prev.get("corrections") or {}).get("count_json_sha256")
        if not want or _sha256(p) == want or made_from == want:
            return p, prev
    if want:
        raise SystemExit(f"count: corrections file {path} was made on a count.json of sha256 {want}, and none of "
                         f"{', '.join(str(p) for p in dict.fromkeys(options))} is that file; give \"count_json\": PATH "
                         "in the file, or drop its \"sha256\"")
    return None, None


def read_corrections(path: str | Path, *, output_dir: str | Path | None = None) -> Corrections:
    """The corrections file ``path`` checked (its form, ids that exist in the earlier count.json)
    and resolved; read before the run clears ``output_dir`` (whose count.json it may be made on).
    A bad file stops with ``SystemExit("count: corrections file ...")`` naming what is wrong and
    the form expected. :func:`check_added_frames` checks the added boxes against the flight."""
    path = Path(path).expanduser()
    doc = _parse(path)
    prev_path, prev = _previous(path, doc, Path(output_dir) if output_dir is not None else None)
    remove = list(dict.fromkeys(doc.get("remove", [])))
    previous, removed_m, carried, removed = None, np.zeros((0, 4)), {}, []
    if prev is not None:
        carried = prev.get("corrections") or {}
        try:
            wins = [*prev["unique_windows"], *carried.get("removed_windows", [])]  # ids removed before stay known
            ids = np.array([int(w["id"]) for w in wins], np.int64)
            boxes = np.array([w["box_m"] for w in wins], np.float64).reshape(-1, 4)
        except (KeyError, TypeError, ValueError):
            raise SystemExit(f"count: {prev_path} (the count.json of corrections file {path}) has no unique_windows "
                             "with id and box_m") from None
        first = carried.get("before") if carried else None  # a rerun: the counts before any correction
        # the count the ids are from: this file, or (a rerun) the count it was made from, whose sha the file names
        sha = doc.get("sha256") or _sha256(prev_path)
        previous = {"count_json": str(prev_path), "sha256": sha,
                    **{k: (first or prev).get(k) for k in ("windows", "storeys", "windows_per_storey")},
                    "pitch_source": prev.get("pitch_source"), "ids": ids, "boxes_m": boxes}
        missing = [i for i in remove if i not in set(ids.tolist())]
        if missing:
            raise SystemExit(f"count: corrections file {path}: window id(s) {missing} are not in {prev_path} "
                             f"(its ids: {ids.tolist()})")
        pick = [int(np.flatnonzero(ids == i)[-1]) for i in remove]
        removed = [{"id": int(i), "box_m": boxes[j].tolist()} for i, j in zip(remove, pick)]
        # windows removed by the earlier count's own corrections stay out
        earlier = [w for w in carried.get("removed_windows", []) if w.get("id") not in set(remove)]
        removed = [*earlier, *removed]
        removed_m = np.array([w["box_m"] for w in removed], np.float64).reshape(-1, 4)
    elif remove:
        raise SystemExit(f"count: corrections file {path} removes window ids {remove}, but no count.json they are from "
                         f"was found (looked for {Path(output_dir) / 'count.json' if output_dir else 'none in output_dir'} "
                         f"and {path.parent / 'count.json'}); give \"count_json\": PATH in the file")
    added = [{"frame": a["frame"], "box": [float(v) for v in a["box"]]} for a in doc.get("add", [])]
    # boxes the earlier count's corrections added are added again
    old_added = [a for a in carried.get("added", []) if isinstance(a, dict) and "frame" in a and "box" in a]
    added = [*(a for a in old_added if a not in added), *added]
    return Corrections(path, _sha256(path), remove, removed_m, added, previous, carried, removed)


def check_added_frames(c: Corrections, frame_names: Sequence[str], frame_size: tuple[int, int]) -> None:
    """Every added box on a frame of the flight (``frame_names``) and inside its ``frame_size``
    (width, height) pixels, else ``SystemExit`` naming the box."""
    names = set(frame_names)
    w, h = frame_size
    for a in c.added:
        if a["frame"] not in names:
            raise _fail(c.path, f"'add' frame {a['frame']!r} is not a frame of this flight (its frames: "
                                f"{', '.join(sorted(names)[:3])}, ...)")
        x1, y1, x2, y2 = a["box"]
        if x1 < -0.5 or y1 < -0.5 or x2 > w + 0.5 or y2 > h + 0.5:
            raise _fail(c.path, f"'add' box {a['box']} of {a['frame']} is outside its {w}x{h} pixels")


def corrections_record(c: Corrections, removed_now: Sequence[int], after: Mapping[str, Any]) -> dict[str, Any]:
    """count.json's ``corrections``: the file, the count.json it was made on, what was removed
    (``removed``: the ids asked, ``removed_ids_not_found``: those no window of the new count
    matched) and added, the plane boxes removed (so that a later correction keeps them out), and
    the counts before and after."""
    prev = c.previous or {}
    return {
        "file": str(c.path), "file_sha256": c.sha256,
        "count_json": prev.get("count_json"), "count_json_sha256": prev.get("sha256"),
        "removed": list(c.removed_ids), "removed_ids_not_found": [i for i in c.removed_ids if i not in set(removed_now)],
        "removed_windows": [{"id": w["id"], "box_m": [round(float(v), 4) for v in w["box_m"]]} for w in c.removed_windows],
        "added": list(c.added),
        "before": {k: prev.get(k) for k in ("windows", "storeys", "windows_per_storey")} if prev else None,
        "after": {k: after.get(k) for k in ("windows", "storeys", "windows_per_storey")},
    }
