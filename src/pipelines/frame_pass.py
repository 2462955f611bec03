"""One pass over a flight's frames for counting: each frame decoded once and every per-frame stage
run on it (:func:`scan_frames`), from a :class:`FrameSource` that never keeps pixels.

Why one pass: decoding is the cost that grows with the flight, and a long flight's frames do
not fit in memory (2,000 kept frames are over 4 GB). Worker threads decode a few frames ahead
and find their line segments (the image attitude) and ORB features (depth, visual heights),
matched with the earlier frames as they come, while this thread runs the detector; only those
small results are kept.
"""
from __future__ import annotations

import dataclasses
from collections import deque
from concurrent.futures import Future, ThreadPoolExecutor
from time import perf_counter
from typing import Any, Callable

import numpy as np

from windowcount.camera import CameraIntrinsics
from windowcount.flights.flight import Flight, load_frame, read_frame
from windowcount.flights.warnings_log import record_warning
from windowcount.mapping.attitude import LINE_MAX_SIDE
from windowcount.mapping.depth import ORB_FEATURES
from windowcount.progress import progress_bar

__all__ = ["FrameSource", "PairRule", "FramePass", "scan_frames", "FRAME_WORKERS"]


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
        record_warning(self.flight.warnings, msg)

    def __len__(self) -> int:
        return len(self.flight)

    def select(self, idx: np.ndarray) -> "FrameSource":
        """The frames of ``flight.select(idx)``, sharing the warnings list and the unreadable
        names (a frame found unreadable later is still recorded in count.json, once)."""
        sub = self.flight.select(idx)
        sub.warnings = self.flight.warnings
        return FrameSource(sub, self.unreadable)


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
