"""The camera's track over a flight, for counting: the attitude under each pitch source, the facade distance from the matches,
the camera heights and sideways positions (:func:`track_camera`: all of them for the frames
counted).

The geometry itself is ``windowcount.mapping`` (pure, over arrays); this module binds it to a
:class:`~windowcount.flights.flight.Flight` and to count's rules (a warning recorded for count.json,
a stop naming the key or file).
"""
from __future__ import annotations

import dataclasses
from typing import Any, Mapping

import numpy as np

from windowcount.camera import CameraIntrinsics
from windowcount.flights.flight import Flight
from windowcount.flights.validation import check_depth
from windowcount.flights.warnings_log import record_warning
from windowcount.mapping.plane import camera_attitude
from windowcount.pipelines.frame_pass import FramePass, FrameSource
from windowcount.progress import progress_bar


__all__ = ["CameraTrack", "track_camera", "attitude_candidates", "reliable_heights", "estimate_depth",
           "facade_depth", "camera_tracks"]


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
        record_warning(flight.warnings, f"count: no depth estimate from {flight.root} (too few feature matches); using "
                                        f"{float(fallback_m)} m (depth.fallback_m; give depth_m= when known)")
        return float(fallback_m), "fallback", info
    try:  # a negative or absurd estimate maps every window to nonsense: stop
        return check_depth(est.depth_m, f"the flight's feature matches, estimated over {est.pairs} frame pairs of "
                                        f"{flight.root}; give depth_m=METRES"), "auto", info
    except ValueError as e:
        raise SystemExit(f"count: {e}") from None


def facade_depth(matches: Mapping[tuple[int, int], tuple], flight: Flight, reliable: np.ndarray, att: np.ndarray,
                 cam: CameraIntrinsics, *, estimate: bool, given: bool, min_dh_m: float,
                 fallback_m: float) -> tuple[float, str, dict]:
    """The facade distance, its source and the estimate's ``{pairs, spread_m}``: estimated from the
    matches when ``estimate`` (:func:`estimate_depth`), else the flight's own (``given`` on the
    command line, else from sequence.yaml)."""
    if estimate:
        return estimate_depth(matches, flight, reliable, att, cam, min_dh_m, fallback_m)
    return flight.depth_m, "given" if given else "sequence.yaml", {}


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


@dataclasses.dataclass(frozen=True)
class CameraTrack:
    """The camera over the frames counted: the (F, 3) attitude under each pitch source tried, the
    facade distance (its source and the estimate's ``{pairs, spread_m}``), and under each pitch
    source the (F,) heights and sideways positions in metres."""

    attitudes: dict[str, np.ndarray]
    depth_m: float
    depth_source: str
    depth_info: dict
    tracks: dict[str, tuple[np.ndarray, np.ndarray]]


def track_camera(frames: FrameSource, cam: CameraIntrinsics, opts: Mapping[str, Any], scan: FramePass, *,
                 estimate_depth_m: bool, given_depth: bool, min_dh_m: float, fallback_m: float,
                 progress: bool = False) -> CameraTrack:
    """The camera stage of a count: the attitude candidates (the frame pass's line segments when it
    found them), the facade distance (estimated from the pass's matches when ``estimate_depth_m``,
    its first candidate's attitude) and every candidate's heights and sideways track."""
    used, candidates = frames.flight, opts["candidates"]
    atts = attitude_candidates(frames, cam, candidates, progress, image_est=scan.image_attitude)
    reliable = reliable_heights(used)
    depth, source, info = facade_depth(scan.matches, used, reliable, atts[candidates[0]], cam, estimate=estimate_depth_m,
                                       given=given_depth, min_dh_m=min_dh_m, fallback_m=fallback_m)
    tracks = {c: camera_tracks(scan.matches, used, reliable, atts[c], cam, depth, opts["heights"], opts["lateral"])
              for c in candidates}
    return CameraTrack(atts, depth, source, info, tracks)
