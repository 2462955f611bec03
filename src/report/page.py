"""report.html: one self-contained page of a counted flight, from its count.json document and the
pictures the writer saved beside it (pure: a document in, HTML text out; no I/O but the template).

Self-contained means it works from a ``file://`` URL, and when the output folder is copied or
zipped: styles and script are inline, pictures are files under ``report/`` named relatively, and
nothing is fetched from a network. What a person reads numbers storeys from 1 at the lowest
(count.json's ``storey_number``); every counted window is an element with ``data-window-id``
(count.json's id) on the elevation and on its card. The page's script lets a person mark windows
"not a window" and draw missed ones on a frame, then save ``corrections.json`` for
``count ... corrections=FILE`` (a page cannot write files: the browser downloads it).
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from importlib import resources
from typing import Any, Mapping, Sequence

import jinja2

__all__ = ["PageView", "report_html", "scale_bar_m", "STOREY_COLOURS"]

# the panorama's storey colours (windowcount.mapping.panorama.STOREY_PALETTE), as CSS
STOREY_COLOURS = ("#e6194b", "#3cb44b", "#ffe119", "#0082c8", "#f58230", "#911eb4", "#46f0f0", "#f032e6")
SOURCE_COLOURS = {"model": "#ff0000", "template": "#ffa500", "given": "#ff00ff", "user": "#00c8ff"}


@dataclass(frozen=True)
class PageView:
    """What the page shows besides count.json: the elevation picture (``elevation_src``, relative
    path or None) and the plane extent it covers (x0, y0, x1, y1 metres), the crops of each
    window by id (``crops``: [{src, frame, score}]), the frames (``frames``: [{name, src, width,
    height, boxes: [[x1, y1, x2, y2, source, window id or None]]}]) and count.json's sha256."""

    elevation_src: str | None
    extent_m: Sequence[float]
    crops: Mapping[int, Sequence[Mapping[str, Any]]] = field(default_factory=dict)
    frames: Sequence[Mapping[str, Any]] = field(default_factory=list)
    count_sha256: str = ""
    count_json: str = "count.json"


def scale_bar_m(width_m: float) -> float:
    """A round length (1, 2 or 5 x 10^k metres) near a fifth of ``width_m``: the scale bar."""
    target = max(width_m, 1e-3) / 5.0
    k = math.floor(math.log10(target))
    return min((m * 10.0 ** k for m in (1, 2, 5, 10)), key=lambda v: abs(math.log(v / target)))


def _template() -> jinja2.Template:
    files = resources.files("windowcount.report")
    env = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
    env.filters["m"] = lambda v, nd=2: "–" if v is None else f"{float(v):.{nd}f}"
    return env.from_string(files.joinpath("report.html.j2").read_text(encoding="utf-8"))


def _elevation(doc: Mapping[str, Any], view: PageView) -> dict[str, Any]:
    """The elevation's geometry in SVG units (metres, y down from the top of the extent)."""
    x0, y0, x1, y1 = (float(v) for v in view.extent_m)
    wins = doc.get("unique_windows", [])

    def rect(b: Sequence[float]) -> dict[str, float]:
        return {"x": b[0] - x0, "y": y1 - b[3], "w": b[2] - b[0], "h": b[3] - b[1]}

    storeys = {}
    for w in wins:  # each storey's label at the middle of its windows' band, left of the facade
        storeys.setdefault(w["storey_number"], []).append(w["box_m"])
    labels = [{"n": n, "y": y1 - 0.5 * (min(b[1] for b in bs) + max(b[3] for b in bs))} for n, bs in sorted(storeys.items())]
    width, height = x1 - x0, y1 - y0
    bar = scale_bar_m(width)
    return {
        "width": width, "height": height, "pad": 0.06 * max(width, height, 1.0),
        "windows": [{**w, **rect(w["box_m"]), "colour": STOREY_COLOURS[(w["storey_number"] - 1) % len(STOREY_COLOURS)]}
                    for w in wins],
        "rejected": [{**r, **rect(r["box_m"])} for r in _rejected(doc)],
        "storeys": labels, "bar_m": bar, "font": max(0.18, 0.028 * max(width, height)),
    }


def _rejected(doc: Mapping[str, Any]) -> list[dict[str, Any]]:
    f = doc.get("fusion") or {}
    return [*f.get("rejected", []), *f.get("off_plane", [])]


def report_html(doc: Mapping[str, Any], view: PageView) -> str:
    """The page of the count.json document ``doc`` (see the module docstring)."""
    files = resources.files("windowcount.report")
    warnings = [{"text": t[len("count: "):] if t.startswith("count: ") else t, "ids": (doc.get("warning_windows") or [])[k] if k < len(doc.get("warning_windows") or []) else []}
                for k, t in enumerate(doc.get("warnings", []))]
    per_storey = [{"n": k + 1, "windows": n} for k, n in enumerate(doc.get("windows_per_storey", []))]
    prov = doc.get("provenance") or {}
    model = prov.get("model") if isinstance(prov.get("model"), dict) else None
    data = {  # what the script needs: ids, frame sizes, where the corrections are from
        "count_sha256": view.count_sha256, "count_json": view.count_json,
        "windows": [w["id"] for w in doc.get("unique_windows", [])],
        "frames": {f["name"]: [f["width"], f["height"]] for f in view.frames},
    }
    return _template().render(
        doc=doc, view=view, el=_elevation(doc, view), warnings=warnings, per_storey=per_storey, model=model,
        config=json.dumps(prov.get("config"), indent=1, default=str), source_colours=SOURCE_COLOURS,
        data_json=json.dumps(data).replace("</", "<\\/"),
        style=files.joinpath("report.css").read_text(encoding="utf-8"),
        script=files.joinpath("report.js").read_text(encoding="utf-8"),
    )
