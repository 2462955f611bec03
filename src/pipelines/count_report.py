"""The result of counting one flight (:class:`CountReport`) and its writer.

``windowcount.pipelines.counting_pipeline.build_count_report`` builds the report without writing
anything; :func:`write_count_report` writes ``count.json``, ``unique_windows.csv``,
``detections.csv`` (the run's per-frame boxes, re-countable with ``count.py detections=``),
``detections.png`` and ``panorama.png`` from it (every file atomically).
"""
from __future__ import annotations

import csv
import io
import json
from dataclasses import dataclass, field
from pathlib import Path
from time import perf_counter
from typing import Any, Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

from windowcount.atomic_io import atomic_write_bytes
from windowcount.camera import CameraIntrinsics
from windowcount.detections_csv import write_detections_csv
from windowcount.drawing import compose_sheet, sheet_frames, sheet_tile
from windowcount.flights.flight import Flight, load_frame
from windowcount.image_io import write_image_atomic
from windowcount.prefetch import prefetched
from windowcount.mapping.counting import CountParams, FlightCount
from windowcount.progress import progress_bar
from windowcount.provenance import SCHEMA_VERSION
from windowcount.structures import Detections

__all__ = ["CountReport", "OUTPUT_FILES", "OUTPUT_PATTERNS", "preload_writers", "write_count_report", "unique_windows_csv", "labelled_peaks", "run_detections",
           "render_panorama"]

# what a run owns in its folder (cleared before a rerun: windowcount.pipelines.output_folder)
OUTPUT_FILES = ("count.json", "unique_windows.csv", "detections.csv", "detections.png", "panorama.png", "report.html",
                "facade.dxf", "facade.ifc", "building.csv")
OUTPUT_PATTERNS = ("report/frame_*.jpg", "report/window_*.jpg", "report/elevation.jpg")  # report.html's pictures


@dataclass(frozen=True, repr=False, eq=False)  # eq: arrays inside; compared by identity
class CountReport:
    """Everything one counting run found, in memory.

    ``summary``: the result keys of ``count.json`` (``to_json()`` adds ``schema_version`` and
    ``provenance``). ``result``: the count under the chosen attitude; ``candidates``: the count
    under every attitude tried. ``flight``: the frames used (unreadable ones dropped), with
    ``frame_index`` their positions in the flight folder. ``attitude`` / ``centres``: the chosen
    (F, 3) camera attitude and camera centres (lateral, height, depth) in metres, what the
    panorama needs; ``depth_m``: the facade distance used. ``detections``: the per-frame boxes
    that were counted, by image name, in the frames' own pixels (as the lens saw them);
    ``peaks``: the detector's low-score candidates per image (sources ``peak`` / ``redetect``),
    kept so that ``detections.csv`` can be counted again. No decoded frame is held (a long
    flight's would not fit in memory): the writer reads again the frames it draws (:meth:`image`).
    """

    summary: dict[str, Any]
    provenance: dict[str, Any]
    result: FlightCount
    candidates: dict[str, FlightCount]
    params: CountParams
    flight: Flight
    frame_index: np.ndarray
    camera: CameraIntrinsics
    attitude: np.ndarray
    centres: np.ndarray
    depth_m: float
    detections: dict[str, Detections]
    peaks: dict[str, Detections] = field(default_factory=dict)
    window_ids: np.ndarray | None = None  # (K,) count.json's ids of result.unique; None: 0..K-1

    @property
    def ids(self) -> np.ndarray:
        """(K,) the counted windows' ids, as count.json's ``unique_windows[].id``."""
        return np.arange(self.result.windows) if self.window_ids is None else np.asarray(self.window_ids, np.int64)

    def __repr__(self) -> str:  # the summary is long: the counts and where they came from
        s = self.summary
        return (f"CountReport({self.text}, frames={s.get('frames')}, pitch_source={s.get('pitch_source')!r}, "
                f"depth_m={self.depth_m:.2f}, sequence={s.get('sequence')!r})")

    @property
    def windows(self) -> int:
        return self.result.windows

    @property
    def storeys(self) -> int:
        return self.result.storeys

    @property
    def text(self) -> str:
        """``W = .. S = ..``, as printed and drawn on the panorama."""
        return f"W = {self.result.windows}  S = {self.result.storeys}"

    def to_json(self) -> dict[str, Any]:
        """The ``count.json`` document: ``schema_version``, the summary keys, ``provenance``."""
        return {"schema_version": SCHEMA_VERSION, **self.summary, "provenance": self.provenance}

    def image(self, k: int) -> np.ndarray | None:
        """Frame ``k`` of ``flight`` (RGB), read from disk; None when it cannot be read."""
        return load_frame(self.flight, k)


def unique_windows_csv(res: FlightCount, window_ids: np.ndarray | None = None) -> bytes:
    """``unique_windows.csv``: one row per unique window (id, storey from 0 and ``storey_number``
    from 1 at the lowest, box and size in metres, frames); ids ``window_ids`` (default 0..K-1)."""
    ids = np.arange(len(res.unique)) if window_ids is None else np.asarray(window_ids, np.int64)
    s = io.StringIO()
    wr = csv.writer(s)
    wr.writerow(["id", "storey", "storey_number", "x_left_m", "y_bottom_m", "x_right_m", "y_top_m", "width_m", "height_m",
                 "frames"])
    for i, b in enumerate(res.unique):
        wr.writerow([int(ids[i]), int(res.storey_of[i]), int(res.storey_of[i]) + 1, *(f"{v:.4f}" for v in b),
                     f"{b[2] - b[0]:.4f}", f"{b[3] - b[1]:.4f}", int(res.support[i])])
    return s.getvalue().encode("utf-8")


def run_detections(report: CountReport) -> dict[str, Detections]:
    """What ``detections.csv`` holds: per image (flight order, then any other image named), the
    boxes counted (``report.detections``) followed by the candidates (``report.peaks``), each with
    its source, so ``count.py detections=OUT/detections.csv`` sees what this run saw."""
    names = list(dict.fromkeys([*report.flight.images, *report.detections, *report.peaks]))
    return {n: Detections.concat([report.detections.get(n, Detections()), report.peaks.get(n, Detections())])
            for n in names}


def labelled_peaks(peaks: Mapping[str, Detections], names: Sequence[str], peak_labels: np.ndarray) -> dict[str, Detections]:
    """The candidates per frame, source ``redetect`` where one re-detected a counted window
    (``peak_labels``, in the order of ``names``), else ``peak``."""
    out, k = {}, 0
    for n in names:
        d = peaks.get(n, Detections())
        used = peak_labels[k:k + len(d)] >= 0
        k += len(d)
        if len(d):
            out[n] = Detections(d.quads, d.scores, np.where(used, "redetect", "peak"))
    return out


def render_panorama(report: CountReport, images: Iterable[np.ndarray | None], px_per_m: float = 40.0,
                    max_side: int = 6000, on_mosaic: Callable[[np.ndarray, np.ndarray], None] | None = None) -> np.ndarray:
    """The frames warped onto the facade plane (RGB), unique windows drawn by storey, W/S written.
    ``images``: the frames of ``report.flight`` in order, consumed one at a time (a generator
    keeps one frame in memory). ``on_mosaic(mosaic, extent)``: given the mosaic before anything
    is drawn on it, and its plane extent (x0, y0, x1, y1 metres)."""
    from windowcount.mapping.panorama import build_panorama, draw_windows
    from windowcount.mapping.plane import frame_footprints

    cam, centres, att, res = report.camera, report.centres, report.attitude, report.result
    fp = frame_footprints(cam, centres, att)
    ok = np.isfinite(fp).all(axis=(1, 2))
    lo = np.nanmin(fp[ok].reshape(-1, 2), axis=0) if ok.any() else np.zeros(2)
    hi = np.nanmax(fp[ok].reshape(-1, 2), axis=0) if ok.any() else np.ones(2)
    lo[1] = max(lo[1], 0.0)  # nothing below the take-off ground
    extent = np.r_[lo, hi]
    ppm = min(float(px_per_m), float(max_side) / max(float((hi - lo).max()), 1e-6))
    pano = build_panorama(images, cam, centres, att, extent, ppm, res.shifts if report.params.register else None,
                          distortion=getattr(report.flight, "distortion", None))
    if on_mosaic is not None:
        on_mosaic(pano, extent)
    # per-window flags of the multi-view fusion (absent before it: every window confident)
    return draw_windows(pano, res.unique, res.storey_of, extent, ppm, report.text,
                        partial=getattr(res, "partial", None), low_support=getattr(res, "low_support", None),
                        ids=report.ids)


def _enabled(opts: Mapping[str, Any] | None) -> bool:
    return opts is not None and bool(opts.get("enabled", True))


def write_count_report(report: CountReport, out_dir: str | Path,
                       images: Sequence[np.ndarray | None] | Callable[[int], np.ndarray | None] | None = None, *,
                       detections_sheet: Mapping[str, Any] | None = None, panorama: Mapping[str, Any] | None = None,
                       report_page: Mapping[str, Any] | None = None, exports: Mapping[str, Any] | None = None,
                       progress: bool = False) -> dict[str, Path]:
    """Write ``out_dir/unique_windows.csv``, ``detections.csv`` (:func:`run_detections`, by the
    one detections-CSV writer), when asked ``detections.png`` (``detections_sheet``: ``{cols,
    cell, max_frames}``) and ``panorama.png`` (``panorama``: ``{px_per_m, max_side}``), the
    exports ``facade.dxf``, ``facade.ifc``, ``building.csv`` (``exports``: ``{dxf, ifc, csv}``
    booleans, default all), then ``count.json`` (its ``timings_s`` with the writing's,
    ``report.summary`` updated too), and last ``report.html`` with its pictures under
    ``report/`` (``report_page``: ``{frame_side, crop_side}``; it names count.json's sha256).
    An options mapping with ``enabled: false`` is off, as the nodes of ``conf/count.yaml``;
    ``detections_sheet`` / ``panorama`` None: off, ``report_page`` / ``exports`` None: on.
    ``images``: the frames of ``report.flight`` by position, a sequence or a function (default:
    read from disk, :meth:`CountReport.image`); each frame is taken once for all the pictures
    (the next one decoded meanwhile), so memory holds two frames and the pictures (each capped
    in size). Returns the paths written by name."""
    t0 = perf_counter()
    out_dir = Path(out_dir)
    written = {"count.json": out_dir / "count.json", "unique_windows.csv": out_dir / "unique_windows.csv"}
    atomic_write_bytes(written["unique_windows.csv"], unique_windows_csv(report.result, report.ids))
    written["detections.csv"] = write_detections_csv(out_dir / "detections.csv", run_detections(report))
    timings = {"report_files": perf_counter() - t0}
    want_sheet, want_pano = _enabled(detections_sheet), _enabled(panorama)
    page_opts = {} if report_page is None else report_page
    want_page = _enabled(page_opts)
    pictures = None
    _preloaded()
    if want_sheet or want_pano or want_page:
        t1 = perf_counter()
        if want_page:
            from windowcount.pipelines.count_page import PagePictures

            pictures = PagePictures(report, out_dir, page_opts)
        written.update(_write_pictures(report, out_dir, images, detections_sheet if want_sheet else None,
                                       panorama if want_pano else None, progress, pictures))
        timings["report_pictures"] = perf_counter() - t1
    t1 = perf_counter()
    doc = report.to_json()
    written.update(_write_exports(doc, out_dir, {} if exports is None else exports))
    timings["exports"] = perf_counter() - t1
    if isinstance(report.summary.get("timings_s"), dict):  # a report built by build_count_report
        report.summary["timings_s"].update({k: round(v, 4) for k, v in timings.items()})
        doc = report.to_json()
    atomic_write_bytes(written["count.json"], json.dumps(doc, indent=1).encode("utf-8"))
    if want_page:
        from windowcount.pipelines.count_page import write_report_page

        written["report.html"] = write_report_page(doc, out_dir, pictures)
    return {k: written[k] for k in OUTPUT_FILES if k in written}


_preloading: list = []  # the preload thread(s) started by preload_writers, joined before the writers import


def preload_writers(exports: Mapping[str, Any] | None = None) -> None:
    """Import the exports' libraries (ifcopenshell, ezdxf: about 0.5 s) in a background thread,
    so that it overlaps the frame pass instead of adding to the writing; the writer waits for it
    (:func:`_preloaded`) before importing them itself, so two threads never import them at once."""
    import importlib
    import threading

    opts = {} if exports is None else exports
    names = ["windowcount.report.page"] + [f"windowcount.exports.{k}" for k in ("dxf", "ifc") if
                                          _enabled(opts) and opts.get(k, True)]

    def run() -> None:
        for n in names:
            try:
                importlib.import_module(n)
            except Exception:  # an import that fails here fails again, with its message, where it is used
                pass

    t = threading.Thread(target=run, name="count-preload", daemon=True)
    t.start()
    _preloading.append(t)


def _preloaded() -> None:
    """Wait for the preload threads (they are done long before the writing, on any real flight)."""
    while _preloading:
        _preloading.pop().join()


def _write_exports(doc: Mapping[str, Any], out_dir: Path, opts: Mapping[str, Any]) -> dict[str, Path]:
    """facade.dxf, facade.ifc and building.csv of the count.json document ``doc``, as ``opts``
    (``{enabled, dxf, ifc, csv}``) ask."""
    if not _enabled(opts) or not any(opts.get(k, True) for k in ("dxf", "ifc", "csv")):
        return {}
    from windowcount.exports.building_csv import building_csv, building_row
    from windowcount.exports.elevation import facade_elevation

    elevation = facade_elevation(doc)
    out = {}
    if opts.get("dxf", True):
        from windowcount.exports.dxf import write_facade_dxf

        out["facade.dxf"] = write_facade_dxf(out_dir / "facade.dxf", elevation)
    if opts.get("ifc", True):
        from windowcount.exports.ifc import write_facade_ifc

        out["facade.ifc"] = write_facade_ifc(out_dir / "facade.ifc", elevation, Path(str(doc.get("sequence", "facade"))).name)
    if opts.get("csv", True):
        out["building.csv"] = atomic_write_bytes(out_dir / "building.csv", building_csv([building_row(doc, elevation)]))
    return out


def _write_pictures(report: CountReport, out_dir: Path, images: Any, sheet_opts: Mapping[str, Any] | None,
                    pano_opts: Mapping[str, Any] | None, progress: bool, pictures: Any = None) -> dict[str, Path]:
    """detections.png, panorama.png and report.html's pictures (``pictures``: a
    ``count_page.PagePictures``), every frame decoded once for all: the sheet's tiles and the
    page's pictures (small) are made as the panorama takes the frames."""
    frame = report.image if images is None else images if callable(images) else images.__getitem__
    names = list(report.flight.images)
    n = len(names)
    shown = sheet_frames(n, None if sheet_opts is None or sheet_opts.get("max_frames", 60) is None
                         else int(sheet_opts.get("max_frames", 60))) if sheet_opts is not None else np.zeros(0, np.int64)
    on_sheet = set(shown.tolist())
    cell = int(sheet_opts.get("cell", 384)) if sheet_opts is not None else 0
    tiles: dict[int, np.ndarray] = {}
    positions = range(n) if pano_opts is not None or pictures is not None else shown.tolist()

    def frames() -> Iterator[np.ndarray | None]:
        src = prefetched(frame, positions, thread_name="count-report")
        for k in positions:  # no zip: its reused tuple would keep the last frame alive
            img = next(src)
            if k in on_sheet:
                tiles[k] = sheet_tile(img, report.detections[names[k]], names[k], cell)
            if pictures is not None:
                pictures.take(k, img)
            yield img
            del img  # one frame alive here (the next one is being decoded)

    def with_bar() -> Iterator[np.ndarray | None]:
        src = frames()
        for _ in progress_bar(range(n), n, "panorama", progress, unit="frame"):
            img = next(src)
            yield img
            del img

    written = {}
    if pano_opts is not None:
        pano = render_panorama(report, with_bar(), float(pano_opts.get("px_per_m", 40.0)), int(pano_opts.get("max_side", 6000)),
                               on_mosaic=pictures.elevation if pictures is not None else None)
    else:
        for _ in frames():
            pass
    if sheet_opts is not None:
        sheet = compose_sheet([tiles[int(k)] for k in shown], [report.detections[names[int(k)]].sources for k in shown], n,
                              int(sheet_opts.get("cols", 5)), cell)
        tiles.clear()
        written["detections.png"] = write_image_atomic(out_dir / "detections.png", sheet, order="bgr")
        del sheet
    if pano_opts is not None:
        written["panorama.png"] = write_image_atomic(out_dir / "panorama.png", pano, order="rgb")
    return written
