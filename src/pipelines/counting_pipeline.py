"""The counting pipeline: one UAV flight folder (+ a detector or given boxes) -> a :class:`CountReport`.

    python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
        [mapping=paper] [pitch_source=auto|telemetry|fixed|image] [depth_m=auto|7.0]

:func:`build_count_report` runs the stages (read the flight, detect or read the boxes, the
attitude candidates, depth, camera heights, counting under each attitude, choosing one, the
summary) and writes nothing; ``windowcount.pipelines.count_report.write_count_report`` writes
OUT/count.json, OUT/unique_windows.csv, OUT/detections.csv (the boxes counted and the candidates,
re-countable with ``detections=``), OUT/detections.png and OUT/panorama.png
(docs/counting.md); :func:`run_count` (``count.py``) is the two, plus a printed line.
:func:`count_flight_folder` is the library call: a folder (+ detector or boxes) -> the report,
composing the config itself.

Inputs are checked before the work (``windowcount.flights.validation``): impossible depth,
camera, heights or boxes stop with ``SystemExit("count: ...")`` naming the file or key;
what the count can go on with (a frame of another size, boxes of unknown images, the depth
fallback) is warned and recorded in count.json's ``warnings``.

Frames are streamed (:class:`FrameSource`): one pass (:func:`scan_frames`) decodes each frame once,
a few frames ahead in worker threads, and runs every per-frame stage on it (the detector in this
thread; the attitude from line segments and the ORB features in the workers, the features matched
with the earlier frames as they come); it keeps only those small results (attitudes, matches, at
most ``depth.max_gap`` frames' features), never pixels beyond the ``FRAME_WORKERS + 1`` frames in
flight. The report holds no pixels either (the writer decodes the frames once more, for both
pictures), so memory does not grow with the flight's length. count.json's ``timings_s``: seconds
per stage (``frames``: the pass's wall time; ``decode``, ``detect``, ``postproc``,
``line_segments``, ``attitude``, ``orb_features``, ``match``: the per-frame work inside it, summed
over frames and threads, so they overlap).
"""
from __future__ import annotations

import dataclasses
import logging
import warnings
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path
from time import perf_counter
from typing import Any, Callable, Mapping, Sequence

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf
from omegaconf.errors import OmegaConfBaseException

from windowcount.camera import CameraIntrinsics
from windowcount.detections_csv import DetectionsCSVError, check_for_frames, is_legacy, parse_legacy, parse_plain, read_lines
from windowcount.flights.flight import Flight, FlightError, FlightWarning, load_frame, read_detections, read_flight, read_frame
from windowcount.flights.validation import check_depth, check_frame_sizes
from windowcount.image_io import image_size
from windowcount.mapping.attitude import LINE_MAX_SIDE
from windowcount.mapping.counting import CountParams, FlightCount, count_flight, flatten
from windowcount.mapping.depth import ORB_FEATURES
from windowcount.mapping.plane import PITCH_SOURCES, camera_attitude
from windowcount.pipelines.count_report import CountReport, prepare_output_dir, write_count_report
from windowcount.progress import progress_bar
from windowcount.provenance import provenance
from windowcount.structures import Detections, Detector

__all__ = ["CountReport", "FrameSource", "build_count_report", "run_count", "count_flight_folder", "compose_count",
           "read_count_flight", "read_given_detections", "frame_sizes", "fit_camera", "detect_frames", "attitude_candidates",
           "estimate_depth", "camera_tracks", "count_params", "choose_attitude", "write_count_report", "PairRule", "FramePass",
           "scan_frames", "FRAME_WORKERS"]

log = logging.getLogger("count")

UNIQUE_WINDOW_BOX_FORMAT = "[x_left, y_bottom, x_right, y_top] metres on the facade plane (X right, Y up from take-off)"
DETECTIONS_INSTEAD = "detections=FILE (a CSV of per-frame boxes, see docs/counting.md)"  # what count takes without a model


class FrameSource:
    """The frames of a flight, decoded on every use and never kept: memory holds the few frames a
    stage works on, whatever the flight's length (2,000 kept frames are over 4 GB). A frame found
    unreadable is warned and named once (in ``flight.warnings``) and not decoded again."""

    def __init__(self, flight: Flight, unreadable: set[str] | None = None):
        self.flight = flight
        self.unreadable = set() if unreadable is None else unreadable  # image names; shared by selections

    def __getitem__(self, i: int) -> np.ndarray | None:
        name = self.flight.images[i]
        if name in self.unreadable:
            return None
        img = load_frame(self.flight, i)
        if img is None:
            self.unreadable.add(name)
        return img

    def read(self, i: int) -> tuple[np.ndarray | None, str | None]:
        """Frame ``i`` and None, or None and the warning why it is unreadable (None when known
        already), nothing recorded: safe in a decoding thread; :meth:`record` records it."""
        if self.flight.images[i] in self.unreadable:
            return None, None
        return read_frame(self.flight, i)

    def record(self, i: int, msg: str) -> None:
        """Frame ``i`` found unreadable by :meth:`read`: warned and named once."""
        self.unreadable.add(self.flight.images[i])
        _note(self.flight.warnings, msg)

    def __len__(self) -> int:
        return len(self.flight)

    def select(self, idx: np.ndarray) -> "FrameSource":
        """The frames of ``flight.select(idx)``, sharing the warnings list and the unreadable
        names (a frame found unreadable later is still recorded in count.json, once)."""
        sub = self.flight.select(idx)
        sub.warnings = self.flight.warnings
        return FrameSource(sub, self.unreadable)


def _note(notes: list[str], msg: str) -> None:
    """A warning the count goes on with: recorded for count.json and emitted."""
    notes.append(msg)
    warnings.warn(msg, FlightWarning, stacklevel=3)


# ----------------------------------------------------------------------------- input
def read_count_flight(cfg: DictConfig) -> Flight:
    """``cfg.sequence`` with count.yaml's overrides (camera, depth, telemetry, ...)."""
    cam_over = {k: v for k, v in OmegaConf.to_container(cfg.camera, resolve=True).items() if v is not None}
    depth_arg = cfg.depth_m
    try:
        return read_flight(  # depth_m as given: read_flight checks it (a number of metres)
            cfg.sequence, telemetry=cfg.telemetry, frame_times=cfg.frame_times, camera=cam_over or None,
            depth_m=None if depth_arg in (None, "auto") else depth_arg,
            pitch_offset_deg=cfg.pitch_offset_deg, missing_telemetry=cfg.missing_telemetry,
        )
    except (FlightError, FileNotFoundError) as e:
        raise SystemExit(f"count: {e}") from None


def _options(cfg: DictConfig) -> dict[str, Any]:
    """The mapping choices (cfg keys over the mapping group's), checked before any work."""
    m = cfg.mapping
    source = cfg.pitch_source or m.pitch_source
    candidates = list(m.auto_candidates) if source == "auto" else [source]
    for c in candidates:
        if c not in PITCH_SOURCES:
            raise SystemExit(f"count: pitch_source must be one of {PITCH_SOURCES} or auto, got {c!r}")
    heights, lateral = cfg.heights or m.heights, cfg.lateral or m.lateral
    if heights not in ("visual", "telemetry") or lateral not in ("visual", "none"):
        raise SystemExit(f"count: heights must be visual|telemetry and lateral visual|none, got {heights!r}, {lateral!r}")
    try:
        check_depth(cfg.depth.fallback_m, "conf/count.yaml or the command line", key="depth.fallback_m")
    except ValueError as e:
        raise SystemExit(f"count: {e}") from None
    return {"method": cfg.method or m.method, "source": source, "candidates": candidates, "heights": heights, "lateral": lateral,
            "fusion": bool(m.get("fusion", True))}


def frame_sizes(flight: Flight) -> np.ndarray:
    """(F, 2) frame sizes ``(width, height)`` from the file headers; -1 where unreadable (the
    decoder names those later)."""
    out = np.full((len(flight), 2), -1, np.int64)
    for i, p in enumerate(flight.paths()):
        try:
            h, w = image_size(p)
        except (OSError, ValueError):
            continue
        out[i] = w, h
    return out


def fit_camera(flight: Flight, sizes: np.ndarray) -> tuple[np.ndarray, CameraIntrinsics]:
    """The frames of the flight's one size (the others warned, recorded and dropped: one set of
    intrinsics cannot map them) and the camera scaled to that size when it differs (warned)."""
    keep, notes = check_frame_sizes(sizes, flight.images, str(flight.image_dir))
    for msg in notes:
        _note(flight.warnings, msg)
    cam = flight.camera
    known = sizes[keep & (sizes > 0).all(axis=1)]
    if len(known):
        w, h = (int(v) for v in known[0])
        if (w, h) != (cam.width, cam.height):
            sx, sy = w / cam.width, h / cam.height
            cx, cy = cam.principal_point
            _note(flight.warnings, f"{flight.image_dir}: frames are {w}x{h}, camera says {cam.width}x{cam.height}; "
                                   "intrinsics scaled")
            cam = CameraIntrinsics(w, h, cam.fx * sx, cam.fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
    return keep, cam


def read_given_detections(path: str | Path, flight: Flight) -> dict[str, Detections]:
    """``detections=FILE`` for ``flight``: an empty file, one without windows or naming none of
    its frames, a score outside [0, 1] stop with ``SystemExit`` naming the file (and line); windows
    of images the flight lacks are a recorded warning."""
    try:
        lines = read_lines(path)
        p = Path(str(path)).expanduser()
        parsed = parse_legacy(lines, p) if is_legacy(lines) else parse_plain(lines, p)
        for msg in check_for_frames(parsed, flight.images):
            _note(flight.warnings, msg)
        return read_detections(path, flight)
    except (FlightError, DetectionsCSVError, FileNotFoundError) as e:
        raise SystemExit(f"count: {e}") from None


# ----------------------------------------------------------------------------- detections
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


def _takes(fn: Callable, name: str) -> bool:
    """Whether ``fn`` accepts keyword ``name`` (a detector without a decoding threshold gives no peaks)."""
    import inspect

    try:
        params = inspect.signature(fn).parameters.values()
    except (TypeError, ValueError):
        return False
    return any(p.name == name or p.kind is inspect.Parameter.VAR_KEYWORD for p in params)


def _prepare_predict(detector: Detector, frames: FrameSource, predict: Mapping[str, Any], score_threshold: float,
                     peak_threshold: float | None) -> tuple[dict[str, Any], float | None]:
    """The detector's keyword arguments for the flight (the input size measured first when
    predict.window_px asks for it) and the low-score peak threshold (None: no peaks)."""
    predict = dict(predict)
    side = _flight_long_side(detector, frames, predict)
    if side is not None:
        predict["long_side"] = side
    low = None if peak_threshold is None else min(float(peak_threshold), float(score_threshold))
    if low is not None and predict.get("score_threshold") is None and _takes(detector.predict, "score_threshold"):
        predict["score_threshold"] = low  # decoded once at the lower threshold, split below
    return predict, low


class _DetectStep:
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
    (:func:`build_count_report` runs the detector inside :func:`scan_frames`, beside the other
    per-frame work.)"""
    predict, low = _prepare_predict(detector, frames, predict, score_threshold, peak_threshold)
    step = _DetectStep(detector, predict, score_threshold, postproc, low)
    scan = scan_frames(frames, detect=step, progress=progress, label="detecting")
    return step.out, scan.unreadable, predict.get("long_side"), step.peaks


def _detect_step(cfg: DictConfig, detector: Detector, frames: FrameSource) -> tuple[_DetectStep, int | None]:
    """count.yaml's detector settings for ``frames``: the pass's detection step and the input long side."""
    post = hydra.utils.instantiate(cfg.postproc) if "postproc" in cfg and cfg.postproc is not None else None
    from windowcount.pipelines.detector_loading import predict_options

    predict = predict_options(cfg.predict)
    peak = cfg.get("peak_threshold") if bool(cfg.mapping.get("redetection", True)) else None
    predict, low = _prepare_predict(detector, frames, predict, float(cfg.score_threshold), None if peak is None else float(peak))
    return _DetectStep(detector, predict, float(cfg.score_threshold), post, low), predict.get("long_side")


# ----------------------------------------------------------------------------- the frame pass
# threads decoding the next frames (and finding their line segments, features, matches) while one is
# detected: cv2 releases the GIL; the results do not depend on the number. 3 even on 2 cores: the
# network's threads leave gaps (Bakul flight 1: 4.6 s with 3, 4.7 s with 2, 5.7 s with 1)
FRAME_WORKERS = 3


@dataclasses.dataclass(frozen=True)
class PairRule:
    """Which kept frames are feature-matched (:func:`windowcount.mapping.depth.pair_indices` for
    the depth, and every consecutive pair for the height steps)."""

    depth: bool
    steps: bool
    min_dh_m: float = 0.4
    max_dh_m: float = 2.5
    max_gap: int = 4
    n_features: int = ORB_FEATURES  # ORB keypoints per frame

    def pairs(self, heights_m: np.ndarray) -> set[tuple[int, int]]:
        """All pairs of a flight with these heights (what :func:`scan_frames` matches as it goes)."""
        from windowcount.mapping.depth import pair_indices

        out = set()
        if self.depth:
            out |= set(pair_indices(heights_m, self.min_dh_m, self.max_dh_m, self.max_gap))
        if self.steps:
            out |= {(k, k + 1) for k in range(len(heights_m) - 1)}
        return out

    def wants(self, a: int, b: int, h_a: float, h_b: float) -> bool:
        """Pair (a, b), a < b, in :meth:`pairs`, from the two frames alone."""
        return (self.steps and b == a + 1) or (self.depth and b - a <= self.max_gap
                                              and self.min_dh_m <= abs(h_b - h_a) <= self.max_dh_m)


@dataclasses.dataclass
class FramePass:
    """What :func:`scan_frames` keeps of a flight's frames: no pixels, only small per-frame results."""

    unreadable: list[str]  # names of the frames that could not be decoded, in frame order
    kept: np.ndarray  # positions (in the source) of the readable frames ``wanted``
    image_attitude: np.ndarray | None  # (len(kept), 3) attitude from line segments; None: not asked
    matches: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]]  # by pair of kept positions (0..len(kept)-1), sorted
    seconds: dict[str, float]  # per-frame work summed over the frames (and threads) and the pass's wall time


class _Inline:
    """An executor that runs each task at once (``workers=0``)."""

    def submit(self, fn: Callable, *args: Any) -> Future:
        fut: Future = Future()
        try:
            fut.set_result(fn(*args))
        except BaseException as e:  # re-raised by result(), as a thread's would be
            fut.set_exception(e)
        return fut

    def shutdown(self, wait: bool = True, cancel_futures: bool = False) -> None:
        pass


def _frame_work(frames: FrameSource, i: int, work: bool, lines: bool, features: bool,
                cam: CameraIntrinsics | None, line_max_side: int, n_features: int) -> tuple[np.ndarray | None, str | None, np.ndarray | None, Any, dict[str, float]]:
    """One frame decoded, then (``work``) its attitude from line segments and its ORB features;
    runs in a worker thread (cv2 releases the GIL), records nothing."""
    from windowcount.mapping.attitude import estimate_attitude, line_segments
    from windowcount.mapping.depth import orb_features

    t0 = perf_counter()
    img, msg = frames.read(i)
    sec = {"decode": perf_counter() - t0}
    att = feats = None
    if img is not None and work and lines:
        t0 = perf_counter()
        seg = line_segments(img, max_side=line_max_side)
        t1 = perf_counter()
        att = np.asarray(estimate_attitude(seg, cam), np.float64)
        sec["line_segments"], sec["attitude"] = t1 - t0, perf_counter() - t1
    if img is not None and work and features:
        t0 = perf_counter()
        feats = orb_features(img, n_features)
        sec["orb_features"] = perf_counter() - t0
    return img, msg, att, feats, sec


def _timed_match(fa: Any, fb: Any) -> tuple[tuple[np.ndarray, np.ndarray], float]:
    from windowcount.mapping.depth import match_feature_sets

    t0 = perf_counter()
    return match_feature_sets(fa, fb), perf_counter() - t0


def scan_frames(frames: FrameSource, cam: CameraIntrinsics | None = None, *, wanted: Callable[[str], bool] | None = None,
                detect: Callable[[str, np.ndarray], None] | None = None, lines: bool = False,
                pairs: PairRule | None = None, workers: int = FRAME_WORKERS, progress: bool = False,
                label: str = "reading frames", line_max_side: int | None = None) -> FramePass:
    """One pass over ``frames``: each frame decoded once, by ``workers`` threads a few frames
    ahead (0: in this thread), and every per-frame stage run on it: ``detect(name, image)`` in
    this thread (the network), and, for the readable frames ``wanted`` (default all) (kept),
    the attitude from line segments (``lines``, needs ``cam``; LSD at ``line_max_side``, default
    ``windowcount.mapping.attitude.LINE_MAX_SIDE``) and ORB features (``pairs.n_features``), matched as
    they come with the earlier kept frames ``pairs`` names. Only the attitudes and matches are
    kept, never pixels: at most ``workers + 1`` decoded frames and ``pairs.max_gap`` frames'
    features are alive, whatever the flight's length. Unreadable frames are warned and named
    once (``frames.record``), in frame order as they are met."""
    n = len(frames)
    names, heights = frames.flight.images, frames.flight.height_m
    features = pairs is not None and (pairs.depth or pairs.steps)
    side = int(LINE_MAX_SIDE if line_max_side is None else line_max_side)
    n_feat = pairs.n_features if pairs is not None else 0
    ahead = max(1, int(workers))
    pool = ThreadPoolExecutor(max_workers=int(workers), thread_name_prefix="count-frames") if workers > 0 else _Inline()
    sec = dict.fromkeys(["decode", "line_segments", "attitude", "orb_features", "match"], 0.0)
    unreadable, kept, atts, match_futs = [], [], [], {}
    recent: deque = deque(maxlen=max(1, pairs.max_gap if pairs is not None and pairs.depth else 1))
    pending: deque = deque()
    t_start, nxt = perf_counter(), 0
    try:
        for i in progress_bar(range(n), n, label, progress, unit="frame"):
            while nxt < n and len(pending) < ahead:  # bounded look-ahead: memory holds ahead + 1 frames
                work = wanted is None or wanted(names[nxt])
                pending.append(pool.submit(_frame_work, frames, nxt, work, lines, features, cam, side, n_feat))
                nxt += 1
            img, msg, att, feats, took = pending.popleft().result()
            for k, v in took.items():
                sec[k] += v
            if img is None:
                if msg is not None:
                    frames.record(i, msg)
                unreadable.append(names[i])
                continue
            if detect is not None:
                detect(names[i], img)
            del img  # the pixels go; what is kept is small
            if wanted is not None and not wanted(names[i]):
                continue
            j = len(kept)
            kept.append(i)
            if lines:
                atts.append(att)
            if features:
                h = float(heights[i])
                for a, h_a, f_a in recent:
                    if pairs.wants(a, j, h_a, h):
                        match_futs[(a, j)] = pool.submit(_timed_match, f_a, feats)
                recent.append((j, h, feats))
        matches = {}
        for p in sorted(match_futs):
            matches[p], dt = match_futs[p].result()
            sec["match"] += dt
    finally:
        for f in pending:
            f.cancel()
        pool.shutdown(wait=True, cancel_futures=True)
    sec["pass"] = perf_counter() - t_start
    att_arr = (np.array(atts, np.float64).reshape(-1, 3) if lines else None)
    return FramePass(unreadable, np.array(kept, np.int64), att_arr, matches, sec)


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


# ----------------------------------------------------------------------------- geometry
def _image_attitude(frames: FrameSource, cam: CameraIntrinsics, progress: bool) -> np.ndarray:
    from windowcount.mapping.attitude import estimate_attitude, line_segments

    n = len(frames)
    est = np.full((n, 3), np.nan)
    for i in progress_bar(range(n), n, "attitude from lines", progress, unit="frame"):
        img = frames[i]
        if img is not None:
            est[i] = estimate_attitude(line_segments(img), cam)
    return est


def attitude_candidates(frames: FrameSource, cam: CameraIntrinsics, candidates: list[str],
                        progress: bool = False, image_est: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The (F, 3) camera attitude of the flight under each pitch source in ``candidates``;
    ``image_est``: the frames' attitudes from line segments when already found (:func:`scan_frames`)."""
    fl = frames.flight
    if image_est is None and "image" in candidates:
        image_est = _image_attitude(frames, cam, progress)
    return {c: camera_attitude(fl.pitch_deg, fl.roll_deg, fl.yaw_deg, fl.pitch_offset_deg, fl.pitch_is_camera, c, image_est)
            for c in candidates}


def reliable_heights(flight: Flight) -> np.ndarray:
    """Logged heights to trust: the Tello's ToF ground sensor in range (above it the height is
    barometric and drifts); every frame when the log has no ToF at all."""
    tof = np.isfinite(flight.tof_cm)
    return tof if tof.any() else np.ones(len(flight), bool)


def estimate_depth(matches: Mapping[tuple[int, int], tuple], flight: Flight, reliable: np.ndarray, att: np.ndarray,
                   cam: CameraIntrinsics, min_dh_m: float, fallback_m: float) -> tuple[float, str, dict]:
    """Facade distance from the feature matches (pairs of trusted heights first): depth, its
    source (``auto`` or ``fallback``) and ``{pairs, spread_m}``."""
    from windowcount.mapping.depth import depth_from_matches

    trusted = [(a, b, *mt) for (a, b), mt in matches.items() if reliable[a] and reliable[b]]
    est = depth_from_matches(trusted, flight.height_m, att, cam, min_dh_m=min_dh_m)
    if est.pairs < 3:  # too few trusted pairs: every pair
        est = depth_from_matches([(a, b, *mt) for (a, b), mt in matches.items()], flight.height_m, att, cam, min_dh_m=min_dh_m)
    info = {"pairs": est.pairs, "spread_m": est.spread_m}
    if est.depth_m is None:
        _note(flight.warnings, f"count: no depth estimate from {flight.root} (too few feature matches); using "
                               f"{float(fallback_m)} m (depth.fallback_m; give depth_m= when known)")
        return float(fallback_m), "fallback", info
    try:  # a negative or absurd estimate maps every window to nonsense: stop
        return check_depth(est.depth_m, f"the flight's feature matches, estimated over {est.pairs} frame pairs of "
                                        f"{flight.root}; give depth_m=METRES"), "auto", info
    except ValueError as e:
        raise SystemExit(f"count: {e}") from None


def camera_tracks(matches: Mapping[tuple[int, int], tuple], flight: Flight, reliable: np.ndarray, att: np.ndarray,
                  cam: CameraIntrinsics, depth: float, heights: str, lateral: str) -> tuple[np.ndarray, np.ndarray]:
    """(F,) camera heights and sideways positions (metres): the logged heights and 0, or with
    ``heights=visual`` refined by the images' vertical steps (and ``lateral=visual`` their sideways ones)."""
    h, x = flight.height_m, np.zeros(len(flight))
    if heights != "visual":
        return h, x
    from windowcount.mapping.depth import refine_heights, step_scale, visual_height_steps

    steps, ok = visual_height_steps(matches, len(flight), att, cam, depth)
    steps = steps * step_scale(steps[:, 1], ok, flight.height_m, reliable)  # D error would drift
    h = refine_heights(flight.height_m, reliable, steps[:, 1], ok)
    if lateral == "visual":  # no sideways telemetry: the image chain, anchored at 0 on average
        x = refine_heights(np.zeros(len(flight)), np.zeros(len(flight), bool), steps[:, 0], ok, sigma_unreliable_m=10.0)
        x = x - x.mean()
    return h, x


# ----------------------------------------------------------------------------- counting
def count_params(mapping: Mapping[str, Any], method: str) -> CountParams:
    """CountParams from the ``mapping`` config group (a key it lacks keeps CountParams' default)."""
    keys = {f.name for f in dataclasses.fields(CountParams)} - {"method"}
    try:
        return CountParams(method=method, **{k: mapping[k] for k in keys if k in mapping})
    except (TypeError, ValueError) as e:
        raise SystemExit(f"count: {e}") from None


def choose_attitude(results: Mapping[str, FlightCount]) -> str:
    """The attitude under which the frames agree best: fewest windows merged from the frames'
    boxes (wrong attitudes split windows; the fusion's count is not used, as it drops the split
    halves), then the highest mean IoU of the frames' boxes with their window."""
    return min(results, key=lambda c: (results[c].extra.get("merged_windows", results[c].windows),
                                       -results[c].extra["consistency"]))


def _r(v: float | None, nd: int) -> float | None:
    return None if v is None else round(v, nd)


def _window_evidence(res: FlightCount, i: int) -> dict[str, Any]:
    """Why unique window ``i`` was counted (count.json): its support over the flight."""
    if len(res.visibility_support) != len(res.unique):  # a FlightCount without fusion fields
        return {}
    return {"visibility_support": round(float(res.visibility_support[i]), 4), "detections": int(res.detections[i]),
            "expected_views": int(res.expected_views[i]), "partial": bool(res.partial[i]),
            "visible_fraction": round(float(res.visible_fraction[i]), 4),
            "low_support": bool(res.low_support[i]), "sources": dict(res.sources[i])}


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
    }


def fusion_warnings(res: FlightCount, n_frames: int, frame_of_box: np.ndarray) -> list[str]:
    """The flight's confidence warnings: a count that rests on low-support windows, a partial top
    or bottom storey, many frames without a detection."""
    out = []
    low = np.flatnonzero(res.low_support) if len(res.low_support) == res.windows else np.zeros(0, np.int64)
    if len(low):
        out.append(f"count: {len(low)} of {res.windows} counted windows have low visibility support (ids "
                   f"{low.tolist()[:20]}): found in few of the frames where they were in view; check them on panorama.png")
    if len(res.sources) == res.windows:  # evidence only from template matching / re-detection, never the model's own
        weak = [i for i, src in enumerate(res.sources) if not (set(src) - {"template", "redetect"})]
        if weak:
            out.append(f"count: {len(weak)} of {res.windows} counted windows (ids {weak[:20]}) rest only on template "
                       "matching and re-detected low-score peaks, never a detection at the operating threshold")
    part = [i for i, p in enumerate(res.storey_partial) if p]
    if part and res.storeys:
        ends = [name for i, name in ((0, "bottom"), (res.storeys - 1, "top")) if i in part]
        if ends:
            out.append(f"count: the {' and '.join(ends)} storey was seen only cut by the frame border (partial); "
                       "its windows were completed to their row's size")
    empty = n_frames - len(np.unique(frame_of_box))
    if n_frames and empty / n_frames >= 0.25:
        out.append(f"count: {empty} of {n_frames} frames have no detection; the count rests on the others "
                   "(a detector weak on these frames, or frames off the facade)")
    return out


def summarize(res: FlightCount, results: Mapping[str, FlightCount], chosen: str, flight: Flight, used: Flight,
              frame_of_box: np.ndarray, heights_m: np.ndarray, camera_x_m: np.ndarray, depth: float,
              depth_source: str, depth_info: dict, opts: Mapping[str, Any], detections: str,
              input_long_side: int | None, skipped: list[str]) -> dict[str, Any]:
    """count.json's result keys (docs/counting.md)."""
    names = used.images
    return {
        "windows": res.windows,
        "storeys": res.storeys,
        "windows_per_storey": res.windows_per_storey,
        "window_to_facade_ratio": _r(res.window_to_facade_ratio, 6),
        "top_window_height_m": _r(res.top_window_height_m, 4),
        "frames": len(used),
        "unique_windows": [
            {"id": i, "storey": int(res.storey_of[i]), "box_m": [round(float(v), 4) for v in b], "frames": int(res.support[i]),
             **_window_evidence(res, i)}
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
        "facade_extent_m": [round(v, 4) for v in res.facade_extent],
        "unique_window_box_format": UNIQUE_WINDOW_BOX_FORMAT,
        "detections": detections,
        "input_long_side": input_long_side,  # the detector's input size (null: the model's own, or no detector)
        "frames_skipped": skipped,
        "frames_interpolated": [n for n, b in zip(names, used.interpolated) if b],
        "per_frame_windows": {n: int((frame_of_box == k).sum()) for k, n in enumerate(names)},
        "sequence": str(flight.root),
        "telemetry": str(flight.telemetry_path) if flight.telemetry_path else flight.telemetry_kind,
        "warnings": list(flight.warnings) + fusion_warnings(res, len(names), frame_of_box),
    }


def _provenance(cfg: DictConfig, model: str | Path | None, inputs: Mapping[str, str | Path] | None) -> dict[str, Any]:
    try:
        return provenance(config=cfg, models=model, inputs=inputs)
    except OmegaConfBaseException:  # e.g. output_dir=${hydra:...} outside a Hydra app: the config as written
        return provenance(config=OmegaConf.to_container(cfg, resolve=False), models=model, inputs=inputs)


def _positive_int(value: Any, key: str) -> int:
    """A count.yaml size key as an int >= 1; SystemExit naming the key otherwise."""
    if isinstance(value, bool) or not isinstance(value, int) or value < 1:
        raise SystemExit(f"count: {key} must be a whole number >= 1, got {value!r}")
    return int(value)


def _frame_workers(cfg: DictConfig) -> int:
    """``frame_workers`` (null or absent: :data:`FRAME_WORKERS`; 0: no threads)."""
    w = cfg.get("frame_workers")
    if w is None:
        return FRAME_WORKERS
    if isinstance(w, bool) or not isinstance(w, int) or w < 0:
        raise SystemExit(f"count: frame_workers must be a whole number >= 0 (0: no decoding threads), got {w!r}")
    return w


# ----------------------------------------------------------------------------- the pipeline
def build_count_report(cfg: DictConfig, *, detector: Detector | None = None, model: str | Path | None = None,
                       detections: Mapping[str, Detections] | None = None) -> CountReport:
    """Count the windows and storeys of the flight folder ``cfg.sequence``; writes nothing.

    The boxes: ``detections`` (image name -> :class:`Detections`), else ``cfg.detections`` (a
    CSV), else ``detector`` (``.predict(image, **cfg.predict) -> Detections``; ``model``: the
    file it was loaded from, for the provenance), else the one ``cfg.detector`` / ``cfg.ckpt``
    load. Bad input stops with ``SystemExit("count: ...")``.
    """
    t0, timings = perf_counter(), {}
    opts = _options(cfg)
    flight = read_count_flight(cfg)
    one_size, cam = fit_camera(flight, frame_sizes(flight))
    sized = np.flatnonzero(one_size)
    frames = FrameSource(flight).select(sized)  # frames of another size are never decoded nor detected

    candidates = opts["candidates"]
    depth_arg = cfg.depth_m
    need_depth = depth_arg == "auto" or frames.flight.depth_m is None
    need_steps = opts["heights"] == "visual"
    rule = PairRule(need_depth, need_steps, float(cfg.depth.min_dh_m), float(cfg.depth.max_dh_m), int(cfg.depth.max_gap),
                    _positive_int(cfg.depth.get("orb_features", PairRule.n_features), "depth.orb_features")) \
        if (need_depth or need_steps) else None
    attitude_opts = cfg.get("attitude") or {}
    scan_opts = {"lines": "image" in candidates, "pairs": rule, "workers": _frame_workers(cfg), "progress": bool(cfg.progress),
                 "line_max_side": _positive_int(attitude_opts.get("line_max_side", LINE_MAX_SIDE), "attitude.line_max_side")}
    timings["read"] = perf_counter() - t0

    input_long_side, inputs = None, None
    if detections is not None or cfg.detections:
        label = "given" if detections is not None else str(cfg.detections)
        if detections is None:
            detections = read_given_detections(cfg.detections, flight)  # checked against every frame of the folder
            inputs = {"detections": Path(str(cfg.detections)).expanduser()}  # traced like a model file
        dets, peaks = split_peaks(detections)
        model = None
        timings["read"] = perf_counter() - t0
        # every frame decoded once (unreadable ones named); the per-frame geometry of the counted ones
        scan = scan_frames(frames, cam, wanted=dets.__contains__, **scan_opts)
    else:
        label = "model"
        if detector is None:  # imported here: torch alone is ~0.7 GB resident, not needed for given boxes
            from windowcount.pipelines.detector_loading import load_detector

            t1 = perf_counter()
            detector, model = load_detector(cfg, "count", alternative=DETECTIONS_INSTEAD)
            timings["load_detector"] = perf_counter() - t1
        t1 = perf_counter()
        step, input_long_side = _detect_step(cfg, detector, frames)
        if input_long_side is not None:
            timings["input_size"] = perf_counter() - t1
        scan = scan_frames(frames, cam, detect=step, label="detecting", **scan_opts)
        dets, peaks = step.out, step.peaks
        timings.update(step.seconds)
    unreadable = scan.unreadable
    timings["frames"] = scan.seconds.pop("pass")
    timings.update({k: v for k, v in scan.seconds.items() if v})
    t1 = perf_counter()
    dropped = set(unreadable) | {n for n, ok in zip(flight.images, one_size) if not ok}
    skipped = [n for n in flight.images if n in dropped]  # flight order
    keep = np.array([n in dets and n not in dropped for n in frames.flight.images])
    if not keep.any():
        raise SystemExit(f"count: no readable frame in {flight.image_dir}")
    idx = np.flatnonzero(keep)
    if not np.array_equal(idx, scan.kept):  # the pass kept exactly the frames counted (its attitudes, matches)
        raise RuntimeError(f"count: frame pass kept {scan.kept.tolist()}, expected {idx.tolist()}")
    sub = frames.select(idx)
    used = sub.flight
    boxes, frame_of_box, scores = flatten([dets[n].boxes for n in used.images], [dets[n].scores for n in used.images])
    sources = np.concatenate([dets[n].sources for n in used.images]) if len(used) else np.zeros(0, "<U8")
    no_peak = Detections()
    pk_boxes, pk_frame, pk_scores = flatten([peaks.get(n, no_peak).boxes for n in used.images],
                                            [peaks.get(n, no_peak).scores for n in used.images])

    atts = attitude_candidates(sub, cam, candidates, bool(cfg.progress), image_est=scan.image_attitude)

    # depth: given > sequence.yaml > estimated from the flight; heights: refined by the images
    depth_arg = cfg.depth_m
    depth, depth_source, depth_info = used.depth_m, "given" if depth_arg not in (None, "auto") else "sequence.yaml", {}
    matches = scan.matches
    reliable = reliable_heights(used)
    if need_depth:
        depth, depth_source, depth_info = estimate_depth(matches, used, reliable, atts[candidates[0]], cam,
                                                         cfg.depth.min_dh_m, cfg.depth.fallback_m)
    tracks = {c: camera_tracks(matches, used, reliable, atts[c], cam, depth, opts["heights"], opts["lateral"]) for c in candidates}

    params = count_params(cfg.mapping, opts["method"])
    facade = (float(cfg.facade.width_m), float(cfg.facade.height_m)) if cfg.facade.width_m and cfg.facade.height_m else used.facade_size_m
    results = {c: count_flight(boxes, frame_of_box, scores, tracks[c][0], atts[c], cam, depth, params, facade, tracks[c][1],
                               sources=sources, peaks=(pk_boxes, pk_frame, pk_scores),
                               distortion=used.distortion)
               for c in candidates}
    chosen = choose_attitude(results)
    heights_m, camera_x_m = tracks[chosen]

    summary = summarize(results[chosen], results, chosen, flight, used, frame_of_box, heights_m, camera_x_m, depth,
                        depth_source, depth_info, opts, label, input_long_side, skipped)
    timings["mapping"] = perf_counter() - t1
    timings["build"] = perf_counter() - t0
    summary["timings_s"] = {k: round(float(v), 4) for k, v in timings.items()}
    return CountReport(
        summary=summary, provenance=_provenance(cfg, model, inputs), result=results[chosen], candidates=results, params=params,
        flight=used, frame_index=sized[idx], camera=cam, attitude=atts[chosen],
        centres=np.column_stack([camera_x_m, heights_m, np.full(len(used), depth)]), depth_m=float(depth),
        detections={n: dets[n] for n in used.images},
        peaks=_labelled_peaks(peaks, used.images, results[chosen].peak_labels),
    )


def _labelled_peaks(peaks: Mapping[str, Detections], names: Sequence[str], peak_labels: np.ndarray) -> dict[str, Detections]:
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


def compose_count(overrides: Sequence[str] = ()) -> DictConfig:
    """``conf/count.yaml`` with Hydra ``overrides``: composed by the Hydra app that is running
    (e.g. inside evaluate.py, same conf/), else from ``windowcount.config.CONFIG_DIR``."""
    from hydra import compose, initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra

    from windowcount.config import CONFIG_DIR

    if GlobalHydra.instance().is_initialized():
        return compose("count", overrides=list(overrides))
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        return compose("count", overrides=list(overrides))


def count_flight_folder(sequence: str | Path, *, detector: Detector | None = None,
                        detections: str | Path | Mapping[str, Detections] | None = None,
                        overrides: Sequence[str] = ()) -> CountReport:
    """The :class:`CountReport` of one flight folder with count.py's settings (``overrides``:
    its ``key=value`` options, e.g. ``pitch_source=telemetry``); writes nothing.

    The boxes: ``detections`` (image name -> :class:`Detections`, or a CSV file as
    ``detections=FILE``), else ``detector``, else the model count.py loads (``ckpt=``)."""
    # output_dir=null: nothing is written (and the provenance's config resolves outside a Hydra app)
    args = [f"sequence={sequence}", "output_dir=null", "progress=false", *overrides]
    given = None
    if isinstance(detections, (str, Path)):
        args.append(f"detections={detections}")
    elif detections is not None:
        given = detections
    return build_count_report(compose_count(args), detector=detector, detections=given)


def run_count(cfg: DictConfig) -> dict:
    """``count.py``: build the report of ``cfg.sequence``, write it to ``cfg.output_dir``, print
    ``W = .. S = ..``; returns the count.json document."""
    out_dir = Path(str(cfg.output_dir))
    try:  # before any work: an unwritable folder is found now, and no older count.json outlives a failed run
        removed = prepare_output_dir(out_dir, keep=[cfg.detections] if cfg.detections else [])  # a recount in place
    except OSError as e:
        raise SystemExit(f"count: output_dir {out_dir} is not writable ({e.strerror or e}); give output_dir=DIR "
                         "a folder you can write") from None
    if removed:
        log.info("%s: removed %s of a previous run, so none passes for this run's", out_dir, ", ".join(removed))
    report = build_count_report(cfg)
    sheet = cfg.get("detections_sheet") or {}
    write_count_report(report, out_dir, detections_sheet=sheet if sheet.get("enabled", False) else None,
                       panorama=cfg.panorama, progress=bool(cfg.progress))
    s = report.summary
    log.info("%s: %s (%d frames, pitch source %s, D = %.2f m %s) -> %s", s["sequence"], report.text, s["frames"],
             s["pitch_source"], report.depth_m, s["depth_source"], out_dir)
    print(f"{s['sequence']}: {report.text}, windows per storey {s['windows_per_storey']} -> {out_dir / 'count.json'}")
    return report.to_json()
