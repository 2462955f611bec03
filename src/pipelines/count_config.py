"""count.yaml read and checked for one run, before any work: the flight folder with the command
line's overrides, the mapping choices, the frame pass's settings, the given boxes, the counting
parameters. Every mistake stops here with ``SystemExit("count: ...")`` naming the key or file,
so an hour of detection is never lost to a typo found at the end.
"""
from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Mapping, Sequence

from omegaconf import DictConfig, OmegaConf

from windowcount.flights.flight import Flight, FlightError, read_detections, read_flight
from windowcount.flights.validation import check_depth
from windowcount.detections_csv import DetectionsCSVError
from windowcount.mapping.counting import CountParams
from windowcount.mapping.plane import PITCH_SOURCES
from windowcount.pipelines.camera_trajectory import PairRule
from windowcount.pipelines.frame_pass import FRAME_WORKERS
from windowcount.structures import Detections

__all__ = ["compose_count", "read_count_flight", "count_options", "frame_pass_options", "read_given_detections",
           "count_params", "facade_size", "DETECTIONS_INSTEAD"]

DETECTIONS_INSTEAD = "detections=FILE (a CSV of per-frame boxes, see docs/counting.md)"  # what count takes without a model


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
    return {"method": cfg.method or m.method, "source": source, "candidates": candidates, "heights": heights, "lateral": lateral,
            "fusion": bool(m.fusion)}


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
