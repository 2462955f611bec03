"""The boxes of a count: every frame's windows and low-score peaks, given or detected, from one
pass over the frames (:func:`frame_boxes`), and the frames counted with their boxes as flat
arrays (:class:`CountedFrames`).

Detected: one input size for the flight, each frame's windows (scores at the operating threshold,
then the post-processing) and its low-score peaks, from one network pass per frame
(:class:`DetectStep`, run inside the frame pass). Given: the rows split into windows and the
fusion's candidates (``peak`` / ``redetect`` rows).
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from time import perf_counter
from typing import Any, Callable, Mapping, Sequence

import hydra
import numpy as np
from omegaconf import DictConfig

from windowcount.flights.flight import Flight
from windowcount.mapping.counting import flatten
from windowcount.pipelines.count_config import DETECTIONS_INSTEAD, CountSetup, read_given_detections
from windowcount.pipelines.detector_loading import predict_options, takes_keyword
from windowcount.pipelines.frame_pass import FramePass, FrameSource, scan_frames
from windowcount.structures import Detections, Detector

__all__ = ["CountedFrames", "frame_boxes", "DetectStep", "configured_detect_step", "split_peaks", "PEAK_SOURCES", "with_added"]


def _flight_long_side(detector: Detector, frames: FrameSource, predict: dict) -> int | None:
    """predict.window_px: one input size for the whole flight, at which its windows come out
    window_px wide (measured by the detector on a few evenly spaced frames: a frame alone often
    shows too few windows). None when an explicit long_side / scale is given or window_px is off.

    The detector gets every readable frame of a short flight, else the evenly spaced ones
    ``WindowDetector.common_long_side`` measures (the same size, without a list of all frames)."""
    wpx = predict.pop("window_px", None)
    if wpx is None or predict.get("long_side") is not None or predict.get("scale") is not None:
        return None
    from windowcount.models.detector import ADAPTIVE_MAX_IMAGES

    readable = [i for i in range(len(frames)) if frames[i] is not None]  # decoded and dropped
    if len(readable) > 2 * ADAPTIVE_MAX_IMAGES:
        readable = readable[:: -(-len(readable) // ADAPTIVE_MAX_IMAGES)]  # its step; of these it measures every one
    return detector.common_long_side([frames[i] for i in readable], float(wpx), bool(predict.get("flip_tta", False)))


def _prepare_predict(detector: Detector, frames: FrameSource, predict: Mapping[str, Any], score_threshold: float,
                     peak_threshold: float | None) -> tuple[dict[str, Any], float | None]:
    """The detector's keyword arguments for the flight (the input size measured first when
    predict.window_px asks for it) and the low-score peak threshold (None: no peaks)."""
    predict = dict(predict)
    side = _flight_long_side(detector, frames, predict)
    if side is not None:
        predict["long_side"] = side
    low = None if peak_threshold is None else min(float(peak_threshold), float(score_threshold))
    if low is not None and predict.get("score_threshold") is None and takes_keyword(detector.predict, "score_threshold"):
        predict["score_threshold"] = low  # decoded once at the lower threshold, split below
    return predict, low


class DetectStep:
    """The detector's part of the frame pass (main thread): a frame's windows (scores >=
    ``score_threshold``, then ``postproc``) and its low-score peaks, kept by image name."""

    def __init__(self, detector: Detector, predict: Mapping[str, Any], score_threshold: float,
                 postproc: Callable[[np.ndarray, Detections], Detections] | None, low: float | None):
        self.detector, self.predict, self.score_threshold = detector, dict(predict), float(score_threshold)
        self.postproc, self.low = postproc, low
        self.out: dict[str, Detections] = {}
        self.peaks: dict[str, Detections] = {}
        self.seconds = {"detect": 0.0, "postproc": 0.0}

    def __call__(self, name: str, img: np.ndarray) -> None:
        t0 = perf_counter()
        det = self.detector.predict(img, **self.predict)
        high = det.scores >= self.score_threshold
        if self.low is not None:
            weak = det.select(~high & (det.scores >= self.low))
            self.peaks[name] = Detections(weak.quads, weak.scores, "peak")
        det = det.select(high)
        t1 = perf_counter()
        if self.postproc is not None:
            det = self.postproc(img, det)
        self.out[name] = det
        self.seconds["detect"] += t1 - t0
        self.seconds["postproc"] += perf_counter() - t1


def configured_detect_step(cfg: DictConfig, detector: Detector, frames: FrameSource) -> tuple[DetectStep, int | None]:
    """count.yaml's detector settings for ``frames``: the pass's detection step and the input long side."""
    post = hydra.utils.instantiate(cfg.postproc) if "postproc" in cfg and cfg.postproc is not None else None
    predict = predict_options(cfg.predict)
    peak = cfg.get("peak_threshold") if bool(cfg.mapping.get("redetection", True)) else None
    predict, low = _prepare_predict(detector, frames, predict, float(cfg.score_threshold), None if peak is None else float(peak))
    return DetectStep(detector, predict, float(cfg.score_threshold), post, low), predict.get("long_side")


PEAK_SOURCES = ("peak", "redetect")  # rows of a detections file that are candidates, not windows


def split_peaks(dets: Mapping[str, Detections]) -> tuple[dict[str, Detections], dict[str, Detections]]:
    """Given boxes -> (windows, candidates): rows whose source is ``peak`` / ``redetect`` (what
    count.py's own detections.csv holds besides the windows) are the fusion's candidates again."""
    win, peaks = {}, {}
    for n, d in dets.items():
        cand = np.isin(d.sources, PEAK_SOURCES)
        win[n] = d.select(~cand) if cand.any() else d
        if cand.any():
            c = d.select(cand)
            peaks[n] = Detections(c.quads, c.scores, "peak")
    return win, peaks


@dataclasses.dataclass(frozen=True)
class CountedFrames:
    """The frames a count rests on (read, of the flight's one size, with boxes), their boxes, and
    where the boxes came from."""

    frames: FrameSource  # the frames counted (``frames.flight``: their poses)
    index: np.ndarray  # their positions in the flight folder
    skipped: list[str]  # frames dropped (unreadable, another size), in flight order
    windows: dict[str, Detections]  # by image name (every frame counted has an entry)
    peaks: dict[str, Detections]  # the fusion's low-score candidates, by image name
    scan: FramePass  # the pass's line-segment attitudes and feature matches, of the frames counted
    boxes: np.ndarray  # (M, 4) every window box of the frames counted, in frame order
    frame_of_box: np.ndarray  # (M,)
    scores: np.ndarray  # (M,)
    sources: np.ndarray  # (M,)
    peak_arrays: tuple[np.ndarray, np.ndarray, np.ndarray]  # the candidates' boxes, frame index, scores
    label: str  # count.json's ``detections``: model, given, or the CSV's path
    model: str | Path | None  # the model file, for the provenance
    inputs: dict[str, Path] | None  # a detections file, traced like a model file
    input_long_side: int | None
    seconds: dict[str, float]  # count.json's timings_s of this stage (``read``: the detections file)


def frame_boxes(cfg: DictConfig, setup: CountSetup, *, detector: Detector | None = None, model: str | Path | None = None,
                detections: Mapping[str, Detections] | None = None,
                added: Mapping[str, Detections] | None = None) -> CountedFrames:
    """One pass over the frames of ``setup`` (of the flight's one size): the boxes given
    (``detections``, else ``cfg.detections``) or detected (``detector``, else the one count
    loads), with the line segments and feature matches the camera stage needs. ``added``: a
    person's boxes (source ``user``) joined to their frames' (:func:`with_added`)."""
    timings: dict[str, float] = {}
    flight = setup.flight
    sized = np.flatnonzero(setup.one_size)
    frames = FrameSource(flight).select(sized)
    if detections is not None or cfg.detections:
        label, inputs = "given", None
        if detections is None:
            t0 = perf_counter()
            detections = read_given_detections(cfg.detections, flight)  # checked against every frame of the folder
            label, inputs = str(cfg.detections), {"detections": Path(str(cfg.detections)).expanduser()}
            timings["read"] = perf_counter() - t0
        windows, peaks = split_peaks(detections)
        windows = with_added(windows, added)
        # every frame decoded once (unreadable ones named); the per-frame geometry of the counted ones
        scan = scan_frames(frames, setup.camera, wanted=windows.__contains__, **setup.frame_pass)
        input_long_side = model = None
    else:
        label, inputs = "model", None
        if detector is None:  # imported here: torch alone is ~0.7 GB resident, not needed for given boxes
            from windowcount.pipelines.detector_loading import load_detector

            t1 = perf_counter()
            detector, model = load_detector(cfg, "count", alternative=DETECTIONS_INSTEAD)
            timings["load_detector"] = perf_counter() - t1
        t1 = perf_counter()
        step, input_long_side = configured_detect_step(cfg, detector, frames)
        if input_long_side is not None:
            timings["input_size"] = perf_counter() - t1
        scan = scan_frames(frames, setup.camera, detect=step, label="detecting", **setup.frame_pass)
        timings.update(step.seconds)
        windows, peaks = with_added(step.out, added), step.peaks
    timings["frames"] = scan.seconds.pop("pass")
    timings.update({k: v for k, v in scan.seconds.items() if v})
    idx, skipped = _counted(flight, setup.one_size, frames, windows, scan)
    sub = frames.select(idx)
    names = sub.flight.images
    boxes, frame_of_box, scores = _flat(windows, names)
    sources = np.concatenate([windows[n].sources for n in names]) if len(names) else np.zeros(0, "<U8")
    return CountedFrames(sub, sized[idx], skipped, windows, peaks, scan, boxes, frame_of_box, scores, sources,
                         _flat(peaks, names), label, model, inputs, input_long_side, timings)


def with_added(windows: Mapping[str, Detections], added: Mapping[str, Detections] | None) -> dict[str, Detections]:
    """``windows`` with the boxes ``added`` (by image name) after each frame's own; an added box
    already there as a ``user`` box (a corrected run's detections.csv counted again with the same
    corrections) is not added twice."""
    out = dict(windows)
    for name, extra in (added or {}).items():
        have = out.get(name, Detections())
        mine = have.sources == "user"
        if mine.any() and len(extra):
            same = (np.abs(extra.boxes[:, None, :] - have.boxes[mine][None, :, :]).max(axis=2) < 0.5).any(axis=1)
            extra = Detections(extra.quads[~same], extra.scores[~same], extra.sources[~same])
        out[name] = Detections.concat([have, extra])
    return out


def _counted(flight: Flight, one_size: np.ndarray, frames: FrameSource, windows: Mapping[str, Detections],
             scan: FramePass) -> tuple[np.ndarray, list[str]]:
    """The positions in ``frames`` of the frames counted (read, of the flight's size, with boxes)
    and the names of the frames skipped (unreadable or of another size), in flight order."""
    dropped = set(scan.unreadable) | {n for n, ok in zip(flight.images, one_size) if not ok}
    skipped = [n for n in flight.images if n in dropped]
    keep = np.array([n in windows and n not in dropped for n in frames.flight.images])
    if not keep.any():
        raise SystemExit(f"count: no readable frame in {flight.image_dir}")
    idx = np.flatnonzero(keep)
    if not np.array_equal(idx, scan.kept):  # the pass kept exactly the frames counted (its attitudes, matches)
        raise RuntimeError(f"count: frame pass kept {scan.kept.tolist()}, expected {idx.tolist()}")
    return idx, skipped


def _flat(per_image: Mapping[str, Detections], names: Sequence[str]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(M, 4) boxes, (M,) frame index, (M,) scores of the frames ``names`` (none where absent)."""
    none = Detections()
    return flatten([per_image.get(n, none).boxes for n in names], [per_image.get(n, none).scores for n in names])
