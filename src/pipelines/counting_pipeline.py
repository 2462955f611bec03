"""The counting pipeline: one UAV flight folder (+ a detector or given boxes) -> a :class:`CountReport`.

    python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
        [mapping=paper] [pitch_source=auto|telemetry|fixed|image] [depth_m=auto|7.0]

This module is the recipe, a call per stage; each stage has its own module:

=============================  ================================================================
1. ``count_config``            count.yaml read and checked before any work: the flight, the
                               choices, frame sizes and the camera fitted to them, parameters
2. ``frame_detection``         the boxes, given or detected, in one pass over the frames
                               (``frame_pass``: each frame decoded once, no pixels kept)
3. ``camera_trajectory``       attitude candidates, facade distance, heights and sideways track
4. ``windowcount.mapping``     the count under each attitude (plane, fusion, storeys), the
                               attitude whose frames agree best
5. ``count_summary``           count.json's keys and the flight's warnings
   ``count_report``            the report record, and its writer (count.json, CSVs, pictures)
=============================  ================================================================

:func:`build_count_report` runs the stages and writes nothing; :func:`count_flight_folder` is the
library call (a folder + detector or boxes -> the report, composing the config itself, written
when given ``output_dir``); :func:`run_count` is ``count.py``'s (the config composed by Hydra,
the report written, a line printed).

Inputs are checked before the work (``windowcount.flights.validation``): impossible depth,
camera, heights or boxes stop with ``SystemExit("count: ...")`` naming the file or key;
what the count can go on with (a frame of another size, boxes of unknown images, the depth
fallback) is warned and recorded in count.json's ``warnings``. Frames are streamed (one
decoding each, no pixels kept; ``frame_pass``), so memory does not grow with the flight's
length. count.json's ``timings_s``: seconds per stage (``frames``: the pass's wall time;
``decode``, ``detect``, ``postproc``, ``line_segments``, ``attitude``, ``orb_features``,
``match``: the per-frame work inside it, summed over frames and threads, so they overlap).
"""
from __future__ import annotations

import dataclasses
import logging
from contextlib import contextmanager
from pathlib import Path
from time import perf_counter
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf, open_dict
from omegaconf.errors import OmegaConfBaseException

from windowcount.flights.record import FlightError
from windowcount.flights.video import VideoFlight, is_video, video_to_flight_folder
from windowcount.mapping.corrections import carry_ids, match_boxes
from windowcount.mapping.counting import FlightCount, choose_attitude, count_from_boxes
from windowcount.pipelines.camera_trajectory import track_camera
from windowcount.pipelines.count_config import compose_count, read_count_setup
from windowcount.pipelines.count_report import OUTPUT_FILES, OUTPUT_PATTERNS, CountReport, preload_writers, labelled_peaks, write_count_report
from windowcount.pipelines.corrections_file import Corrections, check_added_frames, corrections_record, read_corrections
from windowcount.pipelines.count_summary import count_summary
from windowcount.pipelines.frame_detection import frame_boxes
from windowcount.pipelines.output_folder import staged_output
from windowcount.provenance import provenance
from windowcount.structures import Detections, Detector

# write_count_report and compose_count are re-exported: docs/counting.md promises them here
__all__ = ["CountReport", "build_count_report", "count_flight_folder", "run_count", "count_line", "summary_lines", "warning_lines", "write_count_report",
           "compose_count"]

log = logging.getLogger("count")


def _provenance(cfg: DictConfig, model: str | Path | None, inputs: Mapping[str, str | Path] | None) -> dict[str, Any]:
    try:
        return provenance(config=cfg, models=model, inputs=inputs)
    except OmegaConfBaseException:  # e.g. output_dir=${hydra:...} outside a Hydra app: the config as written
        return provenance(config=OmegaConf.to_container(cfg, resolve=False), models=model, inputs=inputs)


def build_count_report(cfg: DictConfig, *, detector: Detector | None = None, model: str | Path | None = None,
                       detections: Mapping[str, Detections] | None = None,
                       corrections: Corrections | None = None) -> CountReport:
    """Count the windows and storeys of the flight folder ``cfg.sequence``; writes nothing.

    The boxes: ``detections`` (image name -> :class:`Detections`), else ``cfg.detections`` (a
    CSV), else ``detector`` (``.predict(image, **cfg.predict) -> Detections``; ``model``: the
    file it was loaded from, for the provenance), else the one ``cfg.detector`` / ``cfg.ckpt``
    load. ``corrections`` (else ``cfg.corrections``, read now): a person's removed windows and
    added boxes (:mod:`windowcount.pipelines.corrections_file`). Bad input stops with
    ``SystemExit("count: ...")``.
    """
    t0, timings = perf_counter(), {}
    # 1. the inputs, checked before any work: flight, choices, frame sizes and camera, parameters
    setup = read_count_setup(cfg)
    if corrections is None and cfg.get("corrections"):
        corrections = read_corrections(str(cfg.corrections))
    if corrections is not None:
        check_added_frames(corrections, setup.flight.images, (setup.camera.width, setup.camera.height))
    timings["read"] = perf_counter() - t0
    # 2. one pass over the frames: the boxes (given or detected), line segments, feature matches
    counted = frame_boxes(cfg, setup, detector=detector, model=model, detections=detections,
                          added=corrections.added_detections() if corrections is not None else None)
    for k, v in counted.seconds.items():  # its ``read`` (a detections file) adds to the inputs' read
        timings[k] = timings.get(k, 0.0) + v
    t1 = perf_counter()
    # 3. the camera: the attitude under each pitch source, the facade distance, heights and sideways track
    track = track_camera(counted.frames, setup.camera, setup.opts, counted.scan, estimate_depth_m=setup.estimate_depth,
                         given_depth=setup.given_depth, min_dh_m=cfg.depth.min_dh_m, fallback_m=cfg.depth.fallback_m,
                         progress=bool(cfg.progress))
    # 4. the count under each attitude, and the attitude whose frames agree best
    used, depth = counted.frames.flight, track.depth_m
    results = {c: count_from_boxes(counted.boxes, counted.frame_of_box, counted.scores, track.tracks[c][0],
                                   track.attitudes[c], setup.camera, depth, setup.params, setup.facade_size_m,
                                   track.tracks[c][1], sources=counted.sources, peaks=counted.peak_arrays,
                                   distortion=used.distortion,
                                   removed_m=corrections.removed_m if corrections is not None else None)
               for c in setup.opts["candidates"]}
    chosen = choose_attitude(results)
    if corrections is not None and corrections.previous and corrections.previous.get("pitch_source") in results:
        chosen = corrections.previous["pitch_source"]  # the camera of the count corrected: the ids are its windows
    heights_m, camera_x_m = track.tracks[chosen]
    ids = None  # a corrected count: each window keeps the id it had in the count.json corrected, where it can
    if corrections is not None and corrections.previous is not None:
        ids = carry_ids(results[chosen].unique, corrections.previous["boxes_m"], corrections.previous["ids"])
    # 5. the report: count.json's keys and warnings, where it came from
    summary = count_summary(results[chosen], results, chosen, setup.flight, used, counted.frame_of_box, heights_m,
                            camera_x_m, depth, track.depth_source, track.depth_info, setup.opts, counted.label,
                            counted.input_long_side, counted.skipped, window_ids=ids,
                            facade_given_m=setup.facade_size_m)
    if corrections is not None:
        summary["corrections"] = corrections_record(corrections, _removed_now(results[chosen], corrections), summary)
    timings["mapping"] = perf_counter() - t1
    timings["build"] = perf_counter() - t0
    summary["timings_s"] = {k: round(float(v), 4) for k, v in timings.items()}
    return CountReport(
        summary=summary, provenance=_provenance(cfg, counted.model, counted.inputs), result=results[chosen],
        candidates=results, params=setup.params, flight=used, frame_index=counted.index, camera=setup.camera,
        attitude=track.attitudes[chosen], centres=np.column_stack([camera_x_m, heights_m, np.full(len(used), depth)]),
        depth_m=float(depth), detections={n: counted.windows[n] for n in used.images},
        peaks=labelled_peaks(counted.peaks, used.images, results[chosen].peak_labels), window_ids=ids,
    )


def _removed_now(res: FlightCount, corrections: Corrections) -> list[int]:
    """The ids of ``corrections.removed_ids`` whose window this count left out as ``removed``."""
    gone = [r["box_m"] for r in res.rejected if r["reason"] == "removed"]
    asked = corrections.removed_m[len(corrections.removed_m) - len(corrections.removed_ids):]
    hit = match_boxes(asked, np.asarray(gone, np.float64).reshape(-1, 4)) >= 0
    return [i for i, h in zip(corrections.removed_ids, hit) if h]


@contextmanager
def _staged(cfg: DictConfig) -> Iterator[tuple[Path, Path]]:
    """``(OUT, STAGE)``: the run writes into ``STAGE`` (``OUT/.run-PID/``), and its files replace
    the earlier run's in ``OUT`` only once it has succeeded (``output_folder.staged_output``): a
    run that fails, is interrupted or killed leaves ``OUT`` as it was, and a second run into the
    same folder is refused while the first lives. ``OUT`` is checked for writing before any work;
    ``detections=OUT/detections.csv output_dir=OUT`` recounts in place (the file is replaced last)."""
    out_dir = Path(str(cfg.output_dir))
    video = [f"{VIDEO_FOLDER}/images/frame_*.jpg", f"{VIDEO_FOLDER}/telemetry.csv", f"{VIDEO_FOLDER}/sequence.yaml"]
    with staged_output("count", out_dir, OUTPUT_FILES, [*OUTPUT_PATTERNS, *video], folders=("report", VIDEO_FOLDER),
                       log=log) as stage:
        preload_writers(cfg.get("exports"))  # the writers' imports overlap the count
        yield out_dir, stage


VIDEO_FOLDER = "video_frames"  # OUT/video_frames/: the flight folder made of a video (count owns it)


def _video_flight(cfg: DictConfig, out_dir: Path, final_dir: Path | None = None) -> tuple[DictConfig, VideoFlight | None]:
    """``cfg.sequence`` a video (with its .SRT): the frames chosen written as a flight folder in
    ``OUT/video_frames/`` (``windowcount.flights.video``; ``out_dir`` the folder written now,
    ``final_dir`` where it will be once the run is swapped in), and ``cfg`` pointing at it (its camera
    in the folder's sequence.yaml). The SRT logs no gimbal pitch, so pitch_source=auto tries the
    image-based estimate and the camera pitch given (``fixed``: ``pitch_offset_deg``, level by
    default), not the telemetry's.
    Anything else: ``cfg`` as it is, None."""
    if not is_video(str(cfg.sequence)):
        return cfg, None
    v = cfg.get("video") or {}
    cam = OmegaConf.to_container(cfg.camera, resolve=True) if cfg.get("camera") is not None else None
    try:
        vf = video_to_flight_folder(str(cfg.sequence), out_dir / VIDEO_FOLDER, telemetry=cfg.telemetry, camera=cam,
                                    step_m=float(v.get("step_m", 0.3)), search=int(v.get("search", 6)),
                                    max_frames=int(v.get("max_frames", 300)),
                                    camera_pitch_deg=float(cfg.pitch_offset_deg or 0.0))
    except FlightError as e:
        raise SystemExit(f"count: {e}") from None
    if final_dir is not None:
        vf = dataclasses.replace(vf, folder=Path(final_dir) / VIDEO_FOLDER)  # what count.json names
    cfg = cfg.copy()
    with open_dict(cfg):
        cfg.sequence, cfg.telemetry, cfg.pitch_offset_deg = str(out_dir / VIDEO_FOLDER), None, None  # pitch: in the folder
        cfg.camera = {k: None for k in cfg.camera}  # the folder's sequence.yaml holds the camera chosen
        if not cfg.pitch_source and cfg.mapping.get("pitch_source", "auto") == "auto":
            # no gimbal pitch in the SRT: the telemetry candidate would be the fixed one again
            cfg.mapping.auto_candidates = [c for c in cfg.mapping.auto_candidates if c != "telemetry"] or ["image"]
    return cfg, vf


def _with_video(report: CountReport, vf: VideoFlight | None) -> CountReport:
    """count.json names the video, its camera (and where it came from) and its GPS fix."""
    if vf is not None:
        s = report.summary
        s["sequence"], s["video"], s["camera"] = str(vf.video), vf.record(), vf.camera
        if vf.gps and not s.get("gps"):
            s["gps"] = {"latitude": round(vf.gps[0], 7), "longitude": round(vf.gps[1], 7)}
        s["telemetry"] = str(vf.telemetry)
        s["warnings"] = [*vf.notes, *s["warnings"]]
        s["warning_windows"] = [*([] for _ in vf.notes), *s.get("warning_windows", [])]
        if isinstance(report.provenance.get("config"), dict):  # the video given, not the folder made of it
            report.provenance["config"]["sequence"] = str(vf.video)
    return report


def _corrections(cfg: DictConfig) -> Corrections | None:
    """``cfg.corrections`` read before the output folder is cleared: its ids may be those of the
    count.json there."""
    if not cfg.get("corrections"):
        return None
    out = cfg.get("output_dir")
    return read_corrections(str(cfg.corrections), output_dir=str(out) if out is not None else None)


def _write(cfg: DictConfig, report: CountReport, out_dir: Path, final_dir: Path | None = None) -> None:
    """The report written as count.yaml's ``detections_sheet:`` / ``panorama:`` ask, and logged."""
    sheet = cfg.get("detections_sheet") or {}
    write_count_report(report, out_dir, detections_sheet=sheet if sheet.get("enabled", False) else None,
                       panorama=cfg.panorama, report_page=cfg.get("report"), exports=cfg.get("exports"),
                       progress=bool(cfg.progress))
    s = report.summary
    log.info("%s: %s (%d frames, pitch source %s, D = %.2f m %s) -> %s", s["sequence"], report.text, s["frames"],
             s["pitch_source"], report.depth_m, s["depth_source"], final_dir or out_dir)


def count_flight_folder(sequence: str | Path, *, detector: Detector | None = None,
                        detections: str | Path | Mapping[str, Detections] | None = None, ckpt: str | Path | None = None,
                        output_dir: str | Path | None = None, overrides: Sequence[str] = ()) -> CountReport:
    """The :class:`CountReport` of one flight folder with count.py's settings (``overrides``:
    its ``key=value`` options, e.g. ``pitch_source=telemetry``); written to ``output_dir`` as
    ``count`` writes it when given, else nothing is written.

    The boxes: ``detections`` (image name -> :class:`Detections`, or a CSV file as
    ``detections=FILE``), else ``detector``, else the model count.py loads (``ckpt``, default
    the shipped model)."""
    # output_dir=null: nothing is written (and the provenance's config resolves outside a Hydra app)
    args = [f"sequence={sequence}", f"output_dir={output_dir if output_dir is not None else 'null'}", "progress=false",
            *overrides]
    if ckpt is not None:  # after the overrides: an argument given wins (Hydra keeps the last value)
        args.append(f"ckpt={ckpt}")
    given = None
    if isinstance(detections, (str, Path)):
        args.append(f"detections={detections}")
    elif detections is not None:
        given = detections
    cfg = compose_count(args)
    if output_dir is None:
        if is_video(str(sequence)):
            raise SystemExit(f"count: {sequence} is a video: give output_dir=DIR, where its frames are written")
        return build_count_report(cfg, detector=detector, detections=given)
    return _count_and_write(cfg, detector=detector, detections=given)


def _count_and_write(cfg: DictConfig, **kw: Any) -> CountReport:
    """Build the report and write it, staged (:func:`_staged`): OUT holds the whole new run, or
    the earlier one untouched."""
    corrections = _corrections(cfg)
    with _staged(cfg) as (out_dir, stage):
        built, vf = _video_flight(cfg, stage, out_dir)
        report = _with_video(build_count_report(built, corrections=corrections, **kw), vf)
        _write(built, report, stage, out_dir)
    return report


def run_count(cfg: DictConfig) -> dict:
    """``count.py``: build the report of ``cfg.sequence``, write it to ``cfg.output_dir``, print
    ``W = .. S = ..``; returns the count.json document."""
    report = _count_and_write(cfg)
    out_dir = Path(str(cfg.output_dir))
    print(count_line(report, out_dir))
    for line in summary_lines(report, out_dir):
        print(line)
    return report.to_json()


def summary_lines(report: CountReport, out_dir: str | Path) -> list[str]:
    """What ``count`` prints after :func:`count_line`, for a person: windows per storey numbered
    from 1 at the lowest (as report.html and the panorama), how well the windows were seen, the
    corrections applied, the warnings, and where report.html is."""
    s, res = report.summary, report.result
    out = []
    if s["windows_per_storey"]:
        out.append("storeys (1 = lowest): " + ", ".join(f"{k + 1}: {n} window{'s' if n != 1 else ''}"
                                                       for k, n in enumerate(s["windows_per_storey"])))
    if res.windows and len(res.low_support) == res.windows:
        clear = int((~res.low_support & ~res.partial).sum())
        out.append(f"confidence: {clear} of {res.windows} windows seen whole and in most frames where they were in view; "
                   f"{len(s.get('warnings', []))} warning{'s' if len(s.get('warnings', [])) != 1 else ''}")
    c = s.get("corrections")
    if c:
        before = c.get("before") or {}
        out.append(f"corrected: removed {c['removed'] or 'none'}, added {len(c['added'])} box(es); "
                   f"W {before.get('windows', '?')} -> {s['windows']}, S {before.get('storeys', '?')} -> {s['storeys']}")
    out += warning_lines(s.get("warnings", []))
    page = Path(out_dir) / "report.html"
    if page.is_file():
        out.append(f"report: {page} (check the windows there; mark or draw corrections and save them for corrections=FILE)")
    return out


def warning_lines(warnings: Sequence[str]) -> list[str]:
    """count.json's warnings as the lines ``count`` prints, each ``warning: ...`` (the ``count: ``
    of the record dropped)."""
    return [f"warning: {w[len('count: '):] if w.startswith('count: ') else w}" for w in warnings]


def count_line(report: CountReport, out_dir: str | Path) -> str:
    """The line ``count`` prints: the flight, ``W = .. S = ..``, windows per storey, where count.json is."""
    s = report.summary
    return f"{s['sequence']}: {report.text}, windows per storey {s['windows_per_storey']} -> {Path(out_dir) / 'count.json'}"
