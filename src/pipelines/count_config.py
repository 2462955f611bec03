"""count.yaml read and checked for one run, before any work (:func:`read_count_setup`): the flight
folder with the command line's overrides, the mapping choices, the frames' sizes and the camera
fitted to them, the frame pass's settings, the counting parameters; and the given boxes. A mistake
stops with ``SystemExit("count: ...")`` naming the key or file, so an hour of detection is never
lost to a typo found at the end.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np
from omegaconf import DictConfig, OmegaConf

from windowcount.camera import CameraIntrinsics
from windowcount.flights.flight import Flight, FlightError, read_detections, read_flight
from windowcount.flights.validation import check_depth, check_frame_sizes
from windowcount.flights.warnings_log import record_warning
from windowcount.image_io import image_size
from windowcount.detections_csv import DetectionsCSVError
from windowcount.mapping.counting import CountParams
from windowcount.mapping.plane import PITCH_SOURCES
from windowcount.pipelines.frame_pass import FRAME_WORKERS, PairRule
from windowcount.structures import Detections

__all__ = ["CountSetup", "read_count_setup", "compose_count", "read_count_flight", "count_options", "frame_sizes",
           "fit_camera", "frame_pass_options", "read_given_detections", "count_params", "facade_size", "DETECTIONS_INSTEAD"]

DETECTIONS_INSTEAD = "detections=FILE (a CSV of per-frame boxes, see docs/counting.md)"  # what count takes without a model


@dataclasses.dataclass(frozen=True)
class CountSetup:
    """One count's inputs, checked: what every later stage reads instead of the config."""

    opts: dict[str, Any]  # the mapping choices (count_options), and ``fusion`` (params.fusion)
    flight: Flight  # every frame of the folder; its ``warnings`` collect the run's
    one_size: np.ndarray  # (F,) bool: frames of the flight's one size (the others are never decoded)
    camera: CameraIntrinsics  # scaled to the frames' size
    estimate_depth: bool  # depth_m=auto, or none given nor in sequence.yaml
    given_depth: bool  # depth_m=METRES on the command line
    frame_pass: dict[str, Any]  # scan_frames' keyword arguments
    params: CountParams
    facade_size_m: tuple[float, float] | None


def read_count_setup(cfg: DictConfig) -> CountSetup:
    """count.yaml's checked inputs for ``cfg.sequence``; ``SystemExit("count: ...")`` naming the
    key or file at the first mistake."""
    opts = count_options(cfg)
    flight = at_most(read_count_flight(cfg), cfg.get("max_frames"))
    one_size, cam = fit_camera(flight, frame_sizes(flight))
    estimate = cfg.depth_m == "auto" or flight.depth_m is None
    params = count_params(cfg.mapping, opts["method"])
    return CountSetup({**opts, "fusion": params.fusion}, flight, one_size, cam, estimate, cfg.depth_m not in (None, "auto"),
                      frame_pass_options(cfg, opts, estimate), params, facade_size(cfg, flight))


def at_most(flight: Flight, max_frames: int | None) -> Flight:
    """``flight`` with at most ``max_frames`` frames, evenly spaced along it (first and last kept),
    and a recorded warning; a count's cost grows with its frames, and a climb filmed densely
    (thousands of frames) says no more about the facade than a few hundred of them."""
    n = len(flight)
    if max_frames is None or n <= int(max_frames):
        return flight
    keep = np.unique(np.round(np.linspace(0, n - 1, int(max_frames))).astype(np.int64))
    out = flight.select(keep)
    record_warning(out.warnings, f"{flight.root}: {n} frames; {len(keep)} evenly spaced along the flight are counted "
                                 f"(max_frames={int(max_frames)}; the others' boxes, if given, are ignored)")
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


def count_options(cfg: DictConfig) -> dict[str, Any]:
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
    return {"method": cfg.method or m.method, "source": source, "candidates": candidates, "heights": heights, "lateral": lateral}


def frame_pass_options(cfg: DictConfig, opts: Mapping[str, Any], need_depth: bool) -> dict[str, Any]:
    """The frame pass's keyword arguments (``windowcount.pipelines.frame_pass.scan_frames``): line
    segments when the image attitude is a candidate, the frame pairs to match when the depth is
    estimated or the heights are visual, the decoding threads and the sizes of count.yaml's
    ``depth:`` / ``attitude:`` nodes."""
    need_steps = opts["heights"] == "visual"
    d = cfg.depth
    rule = PairRule(need_depth, need_steps, float(d.min_dh_m), float(d.max_dh_m), int(d.max_gap),
                    _positive_int(d.orb_features, "depth.orb_features")) if (need_depth or need_steps) else None
    return {"lines": "image" in opts["candidates"], "pairs": rule, "workers": _frame_workers(cfg), "progress": bool(cfg.progress),
            "line_max_side": _positive_int(cfg.attitude.line_max_side, "attitude.line_max_side")}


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
        record_warning(flight.warnings, msg)
    cam = flight.camera
    known = sizes[keep & (sizes > 0).all(axis=1)]
    if len(known):
        w, h = (int(v) for v in known[0])
        if (w, h) != (cam.width, cam.height):
            sx, sy = w / cam.width, h / cam.height
            cx, cy = cam.principal_point
            record_warning(flight.warnings, f"{flight.image_dir}: frames are {w}x{h}, camera says "
                                            f"{cam.width}x{cam.height}; intrinsics scaled")
            cam = CameraIntrinsics(w, h, cam.fx * sx, cam.fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
    return keep, cam


def read_given_detections(path: str | Path, flight: Flight) -> dict[str, Detections]:
    """``detections=FILE`` for ``flight``: an empty file, one without windows or naming none of
    its frames, a score outside [0, 1] stop with ``SystemExit`` naming the file (and line); windows
    of images the flight lacks are a recorded warning."""
    try:
        return read_detections(path, flight)
    except (FlightError, DetectionsCSVError, FileNotFoundError) as e:
        raise SystemExit(f"count: {e}") from None


def count_params(mapping: Mapping[str, Any], method: str) -> CountParams:
    """CountParams from the ``mapping`` config group (a key it lacks keeps CountParams' default,
    which tests/mapping/test_defaults.py holds equal to conf/mapping/pinhole.yaml)."""
    keys = {f.name for f in dataclasses.fields(CountParams)} - {"method"}
    try:
        return CountParams(method=method, **{k: mapping[k] for k in keys if k in mapping})
    except (TypeError, ValueError) as e:
        raise SystemExit(f"count: {e}") from None


def facade_size(cfg: DictConfig, flight: Flight) -> tuple[float, float] | None:
    """The facade's size for the window-to-facade ratio: ``facade.width_m`` x ``height_m`` when
    both are given, else the flight's (sequence.yaml; None: the swept extent)."""
    f = cfg.facade
    return (float(f.width_m), float(f.height_m)) if f.width_m and f.height_m else flight.facade_size_m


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
