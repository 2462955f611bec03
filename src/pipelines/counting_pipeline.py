"""The counting pipeline: one UAV flight folder (+ a detector or given boxes) -> a :class:`CountReport`.

    python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
        [mapping=paper] [pitch_source=auto|telemetry|fixed|image] [depth_m=auto|7.0]

This module is the recipe, a call per stage; each stage has its own module:

==========================  ===================================================================
``count_config``            count.yaml read and checked before any work (flight, choices, boxes)
``frame_pass``              the frames decoded once, every per-frame stage run on them
``frame_detection``         the detector's part of the pass, given boxes split into windows/peaks
``camera_trajectory``       intrinsics, attitude candidates, depth, camera tracks, the attitude chosen
``windowcount.mapping``     the count itself over arrays (plane, fusion, storeys)
``count_summary``           count.json's keys and the flight's warnings
``count_report``            the report record and its writer (count.json, CSVs, pictures)
==========================  ===================================================================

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

import logging
from pathlib import Path
from time import perf_counter
from typing import Any, Mapping, NamedTuple, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from windowcount.camera import CameraIntrinsics
from windowcount.flights.flight import Flight
from windowcount.mapping.counting import count_from_boxes, flatten
from windowcount.pipelines.camera_trajectory import (attitude_candidates, camera_tracks, choose_attitude, facade_depth,
                                                     fit_camera, frame_sizes, reliable_heights)
from windowcount.pipelines.count_config import (DETECTIONS_INSTEAD, compose_count, count_options, count_params, facade_size,
                                                frame_pass_options, read_count_flight, read_given_detections)
from windowcount.pipelines.count_report import OUTPUT_FILES, CountReport, write_count_report
from windowcount.pipelines.count_summary import count_summary
from windowcount.pipelines.frame_detection import configured_detect_step, labelled_peaks, split_peaks
from windowcount.pipelines.frame_pass import FramePass, FrameSource, scan_frames
from windowcount.pipelines.output_folder import prepare_output_folder
from windowcount.provenance import provenance
from windowcount.structures import Detections, Detector

# write_count_report and compose_count are re-exported: docs/counting.md promises them here
__all__ = ["CountReport", "build_count_report", "count_flight_folder", "run_count", "count_line", "write_count_report",
           "compose_count"]

log = logging.getLogger("count")


class _FrameBoxes(NamedTuple):
    """Every frame's boxes as the pass left them, and where they came from."""

    windows: dict[str, Detections]  # by image name
    peaks: dict[str, Detections]  # the fusion's low-score candidates, by image name
    scan: FramePass
    label: str  # count.json's ``detections``: model, given, or the CSV's path
    model: str | Path | None  # the model file, for the provenance
    inputs: dict[str, Path] | None  # a detections file, traced like a model file
    input_long_side: int | None


def _frame_boxes(cfg: DictConfig, flight: Flight, frames: FrameSource, cam: CameraIntrinsics, scan_opts: dict[str, Any],
                 detector: Detector | None, model: str | Path | None, detections: Mapping[str, Detections] | None,
                 timings: dict[str, float], t0: float) -> _FrameBoxes:
    """The frame pass, with the boxes given (in memory or ``cfg.detections``) or detected in it."""
    if detections is not None or cfg.detections:
        label, inputs = ("given", None) if detections is not None else (str(cfg.detections), None)
        if detections is None:
            detections = read_given_detections(cfg.detections, flight)  # checked against every frame of the folder
            inputs = {"detections": Path(str(cfg.detections)).expanduser()}
        windows, peaks = split_peaks(detections)
        timings["read"] = perf_counter() - t0
        # every frame decoded once (unreadable ones named); the per-frame geometry of the counted ones
        scan = scan_frames(frames, cam, wanted=windows.__contains__, **scan_opts)
        return _FrameBoxes(windows, peaks, scan, label, None, inputs, None)
    if detector is None:  # imported here: torch alone is ~0.7 GB resident, not needed for given boxes
        from windowcount.pipelines.detector_loading import load_detector

        t1 = perf_counter()
        detector, model = load_detector(cfg, "count", alternative=DETECTIONS_INSTEAD)
        timings["load_detector"] = perf_counter() - t1
    t1 = perf_counter()
    step, input_long_side = configured_detect_step(cfg, detector, frames)
    if input_long_side is not None:
        timings["input_size"] = perf_counter() - t1
    scan = scan_frames(frames, cam, detect=step, label="detecting", **scan_opts)
    timings.update(step.seconds)
    return _FrameBoxes(step.out, step.peaks, scan, "model", model, None, input_long_side)


def _counted_frames(flight: Flight, one_size: np.ndarray, frames: FrameSource, found: _FrameBoxes) -> tuple[np.ndarray, list[str]]:
    """The positions in ``frames`` of the frames counted (read, of the flight's size, with boxes)
    and the names of the frames skipped (unreadable or of another size), in flight order."""
    dropped = set(found.scan.unreadable) | {n for n, ok in zip(flight.images, one_size) if not ok}
    skipped = [n for n in flight.images if n in dropped]
    keep = np.array([n in found.windows and n not in dropped for n in frames.flight.images])
    if not keep.any():
        raise SystemExit(f"count: no readable frame in {flight.image_dir}")
    idx = np.flatnonzero(keep)
    if not np.array_equal(idx, found.scan.kept):  # the pass kept exactly the frames counted (its attitudes, matches)
        raise RuntimeError(f"count: frame pass kept {found.scan.kept.tolist()}, expected {idx.tolist()}")
    return idx, skipped


def _flat(per_image: Mapping[str, Detections], names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, 4) boxes, (M,) frame index, (M,) scores of the frames ``names`` (none where absent)."""
    none = Detections()
    return flatten([per_image.get(n, none).boxes for n in names], [per_image.get(n, none).scores for n in names])


def _provenance(cfg: DictConfig, model: str | Path | None, inputs: Mapping[str, str | Path] | None) -> dict[str, Any]:
    try:
        return provenance(config=cfg, models=model, inputs=inputs)
    except OmegaConfBaseException:  # e.g. output_dir=${hydra:...} outside a Hydra app: the config as written
        return provenance(config=OmegaConf.to_container(cfg, resolve=False), models=model, inputs=inputs)


def build_count_report(cfg: DictConfig, *, detector: Detector | None = None, model: str | Path | None = None,
                       detections: Mapping[str, Detections] | None = None) -> CountReport:
    """Count the windows and storeys of the flight folder ``cfg.sequence``; writes nothing.

    The boxes: ``detections`` (image name -> :class:`Detections`), else ``cfg.detections`` (a
    CSV), else ``detector`` (``.predict(image, **cfg.predict) -> Detections``; ``model``: the
    file it was loaded from, for the provenance), else the one ``cfg.detector`` / ``cfg.ckpt``
    load. Bad input stops with ``SystemExit("count: ...")``.
    """
    t0, timings = perf_counter(), {}
    # 1. the run's inputs, checked; frames of another size are never decoded nor detected
    opts = count_options(cfg)
    flight = read_count_flight(cfg)
    one_size, cam = fit_camera(flight, frame_sizes(flight))
    sized = np.flatnonzero(one_size)
    frames = FrameSource(flight).select(sized)
    given_depth = cfg.depth_m not in (None, "auto")
    need_depth = cfg.depth_m == "auto" or frames.flight.depth_m is None
    scan_opts = frame_pass_options(cfg, opts, need_depth)
    timings["read"] = perf_counter() - t0

    # 2. one pass over the frames: the boxes (given or detected), line segments, feature matches
    found = _frame_boxes(cfg, flight, frames, cam, scan_opts, detector, model, detections, timings, t0)
    timings["frames"] = found.scan.seconds.pop("pass")
    timings.update({k: v for k, v in found.scan.seconds.items() if v})
    t1 = perf_counter()
    idx, skipped = _counted_frames(flight, one_size, frames, found)
    sub = frames.select(idx)
    used = sub.flight
    boxes, frame_of_box, scores = _flat(found.windows, used.images)
    sources = np.concatenate([found.windows[n].sources for n in used.images]) if len(used) else np.zeros(0, "<U8")

    # 3. the camera: attitude under each pitch source, the facade distance, heights and sideways track
    candidates = opts["candidates"]
    atts = attitude_candidates(sub, cam, candidates, bool(cfg.progress), image_est=found.scan.image_attitude)
    reliable = reliable_heights(used)
    depth, depth_source, depth_info = facade_depth(found.scan.matches, used, reliable, atts[candidates[0]], cam, estimate=need_depth,
                                                   given=given_depth, min_dh_m=cfg.depth.min_dh_m, fallback_m=cfg.depth.fallback_m)
    tracks = {c: camera_tracks(found.scan.matches, used, reliable, atts[c], cam, depth, opts["heights"], opts["lateral"])
              for c in candidates}

    # 4. the count under each attitude (windowcount.mapping), and the attitude whose frames agree best
    params = count_params(cfg.mapping, opts["method"])
    facade, peaks = facade_size(cfg, used), _flat(found.peaks, used.images)
    results = {c: count_from_boxes(boxes, frame_of_box, scores, tracks[c][0], atts[c], cam, depth, params, facade, tracks[c][1],
                               sources=sources, peaks=peaks, distortion=used.distortion)
               for c in candidates}
    chosen = choose_attitude(results)
    heights_m, camera_x_m = tracks[chosen]

    # 5. the summary: count.json's keys and warnings
    summary = count_summary(results[chosen], results, chosen, flight, used, frame_of_box, heights_m, camera_x_m, depth,
                            depth_source, depth_info, opts, found.label, found.input_long_side, skipped)
    timings["mapping"] = perf_counter() - t1
    timings["build"] = perf_counter() - t0
    summary["timings_s"] = {k: round(float(v), 4) for k, v in timings.items()}
    return CountReport(
        summary=summary, provenance=_provenance(cfg, found.model, found.inputs), result=results[chosen], candidates=results,
        params=params, flight=used, frame_index=sized[idx], camera=cam, attitude=atts[chosen],
        centres=np.column_stack([camera_x_m, heights_m, np.full(len(used), depth)]), depth_m=float(depth),
        detections={n: found.windows[n] for n in used.images},
        peaks=labelled_peaks(found.peaks, used.images, results[chosen].peak_labels),
    )


def _prepared(cfg: DictConfig) -> Path:
    """``cfg.output_dir`` checked writable and cleared of an earlier run's files, before any work
    (an unwritable folder is found now, and no older count.json outlives a failed run); this run's
    own detections file stays (``detections=OUT/detections.csv output_dir=OUT`` recounts in place)."""
    out_dir = Path(str(cfg.output_dir))
    keep = [Path(str(cfg.detections)).expanduser()] if cfg.detections else []
    prepare_output_folder("count", out_dir, OUTPUT_FILES, keep=keep, log=log)
    return out_dir


def _write(cfg: DictConfig, report: CountReport, out_dir: Path) -> None:
    sheet = cfg.get("detections_sheet") or {}
    write_count_report(report, out_dir, detections_sheet=sheet if sheet.get("enabled", False) else None,
                       panorama=cfg.panorama, progress=bool(cfg.progress))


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
    args = [f"sequence={sequence}", f"output_dir={output_dir if output_dir is not None else 'null'}", "progress=false"]
    if ckpt is not None:
        args.append(f"ckpt={ckpt}")
    given = None
    if isinstance(detections, (str, Path)):
        args.append(f"detections={detections}")
    elif detections is not None:
        given = detections
    cfg = compose_count([*args, *overrides])
    if output_dir is None:
        return build_count_report(cfg, detector=detector, detections=given)
    out_dir = _prepared(cfg)
    report = build_count_report(cfg, detector=detector, detections=given)
    _write(cfg, report, out_dir)
    return report


def run_count(cfg: DictConfig) -> dict:
    """``count.py``: build the report of ``cfg.sequence``, write it to ``cfg.output_dir``, print
    ``W = .. S = ..``; returns the count.json document."""
    out_dir = _prepared(cfg)
    report = build_count_report(cfg)
    _write(cfg, report, out_dir)
    s = report.summary
    log.info("%s: %s (%d frames, pitch source %s, D = %.2f m %s) -> %s", s["sequence"], report.text, s["frames"],
             s["pitch_source"], report.depth_m, s["depth_source"], out_dir)
    print(count_line(report, out_dir))
    return report.to_json()


def count_line(report: CountReport, out_dir: str | Path) -> str:
    """The line ``count`` prints: the flight, ``W = .. S = ..``, windows per storey, where count.json is."""
    s = report.summary
    return f"{s['sequence']}: {report.text}, windows per storey {s['windows_per_storey']} -> {Path(out_dir) / 'count.json'}"
