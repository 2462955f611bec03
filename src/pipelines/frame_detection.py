"""The detector's part of counting a flight: one input size for the flight, each frame's windows
(scores at the operating threshold, then the post-processing) and its low-score peaks, from one
network pass per frame (:class:`DetectStep`, run inside the frame pass); and the split of given
boxes into windows and the fusion's candidates (``peak`` / ``redetect`` rows).
"""
from __future__ import annotations

from time import perf_counter
from typing import Any, Callable, Mapping, Sequence

import hydra
import numpy as np
from omegaconf import DictConfig

from windowcount.pipelines.detector_loading import predict_options, takes_keyword
from windowcount.pipelines.frame_pass import FrameSource, scan_frames
from windowcount.structures import Detections, Detector

__all__ = ["DetectStep", "detect_frames", "configured_detect_step", "split_peaks", "labelled_peaks", "PEAK_SOURCES"]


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


def detect_frames(detector: Detector, frames: FrameSource, predict: Mapping[str, Any], score_threshold: float,
                  postproc: Callable[[np.ndarray, Detections], Detections] | None = None, progress: bool = False,
                  peak_threshold: float | None = None,
                  ) -> tuple[dict[str, Detections], list[str], int | None, dict[str, Detections]]:
    """Every readable frame's windows (scores >= ``score_threshold``, then ``postproc``), the
    unreadable frames' names, the input long side used (None: the model's own) and the low-score
    peaks (``peak_threshold <= score < score_threshold``, source ``peak``) that the fusion looks
    up where a window is expected but was not found: one network pass gives both.
    (``build_count_report`` runs the detector inside :func:`scan_frames`, beside the other
    per-frame work.)"""
    predict, low = _prepare_predict(detector, frames, predict, score_threshold, peak_threshold)
    step = DetectStep(detector, predict, score_threshold, postproc, low)
    scan = scan_frames(frames, detect=step, progress=progress, label="detecting")
    return step.out, scan.unreadable, predict.get("long_side"), step.peaks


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
