"""The counting pipeline: one UAV flight folder (+ a detector or given boxes) -> count.json and its files.

    python count.py sequence=DIR [ckpt=PATH] [detections=FILE] [output_dir=OUT]
        [mapping=paper] [pitch_source=auto|telemetry|fixed|image] [depth_m=auto|7.0]

Writes OUT/count.json, OUT/unique_windows.csv and OUT/panorama.png (docs/counting.md).
"""
from __future__ import annotations

import csv
import io
import json
import logging
import warnings
from pathlib import Path

import hydra
import numpy as np
from omegaconf import DictConfig, OmegaConf

from windowcount.atomic_io import atomic_write_bytes as atomic_write
from windowcount.flights.flight import Flight, FlightError, load_frame, read_detections, read_flight
from windowcount.camera import CameraIntrinsics
from windowcount.mapping.counting import CountParams, FlightCount, count_flight, flatten
from windowcount.mapping.plane import PITCH_SOURCES, camera_attitude
from windowcount.structures import Detections

log = logging.getLogger("count")


def _progress(it, total: int, desc: str, enabled: bool):
    if not enabled:
        return it
    from tqdm import tqdm

    return tqdm(it, total=total, desc=desc, unit="frame")


def _find_checkpoint(cfg: DictConfig) -> Path:
    if cfg.ckpt:
        p = Path(str(cfg.ckpt)).expanduser()
        if not p.exists():
            raise SystemExit(f"count: checkpoint {p} not found")
        return p
    from windowcount.models.checkpoint import find_shipped_checkpoint

    d = Path(str(cfg.paths.checkpoint_dir))
    found = find_shipped_checkpoint(d)
    if found is None:  # (the shipped model is NAME.safetensors + NAME.yaml; it wins over training checkpoints)
        raise SystemExit(f"count: no detector model in {d} and no detections given; pass ckpt=PATH "
                         "or detections=FILE (a CSV of per-frame boxes, see docs/counting.md)")
    return found


class FrameCache:
    """Frames decoded once, on first use; unreadable ones are None (warned and named once)."""

    def __init__(self, flight: Flight):
        self.flight = flight
        self._frames: dict[int, np.ndarray | None] = {}

    def __getitem__(self, i: int) -> np.ndarray | None:
        if i not in self._frames:
            self._frames[i] = load_frame(self.flight, i)
        return self._frames[i]

    def all(self, progress: bool, desc: str = "reading frames") -> list[np.ndarray | None]:
        return [self[i] for i in _progress(range(len(self.flight)), len(self.flight), desc, progress)]


def _fit_camera(flight: Flight, frames: FrameCache) -> CameraIntrinsics:
    """The camera scaled to the frames' real size when it differs (warned)."""
    cam = flight.camera
    for i in range(len(flight)):
        img = frames[i]
        if img is None:
            continue
        h, w = img.shape[:2]
        if (w, h) != (cam.width, cam.height):
            sx, sy = w / cam.width, h / cam.height
            cx, cy = cam.principal_point
            warnings.warn(f"{flight.image_dir}: frames are {w}x{h}, camera says {cam.width}x{cam.height}; intrinsics scaled")
            cam = CameraIntrinsics(w, h, cam.fx * sx, cam.fy * sy, (cx + 0.5) * sx - 0.5, (cy + 0.5) * sy - 0.5)
        break
    return cam


def _flight_long_side(detector, frames: FrameCache, predict: dict) -> int | None:
    """predict.window_px: one input size for the whole flight, at which its windows come out
    window_px wide (measured by the detector on a few evenly spaced frames: a frame alone often
    shows too few windows). None when an explicit long_side / scale is given or window_px is off."""
    wpx = predict.pop("window_px", None)
    if wpx is None or predict.get("long_side") is not None or predict.get("scale") is not None:
        return None
    readable = [frames[i] for i in range(len(frames.flight)) if frames[i] is not None]
    return detector.common_long_side(readable, float(wpx), bool(predict.get("flip_tta", False)))


def _detect(cfg: DictConfig, flight: Flight, frames: FrameCache) -> tuple[dict[str, Detections], list[str], int | None]:
    ckpt = _find_checkpoint(cfg)
    try:
        factory = hydra.utils.instantiate(cfg.detector)
        detector = factory(str(ckpt))
    except Exception as e:  # the detector module or checkpoint is not usable
        raise SystemExit(f"count: the detector could not be loaded from {ckpt} ({type(e).__name__}: {e}); "
                         "pass detections=FILE") from e
    post = hydra.utils.instantiate(cfg.postproc) if "postproc" in cfg and cfg.postproc is not None else None
    out, skipped = {}, []
    predict = OmegaConf.to_container(cfg.predict, resolve=True) or {}
    side = _flight_long_side(detector, frames, predict)
    if side is not None:
        predict["long_side"] = side
    for i in _progress(range(len(flight)), len(flight), "detecting", cfg.progress):
        img = frames[i]
        name = flight.images[i]
        if img is None:
            skipped.append(name)
            continue
        det = detector.predict(img, **predict)
        det = det.select(det.scores >= float(cfg.score_threshold))
        if post is not None:
            det = post(img, det)
        out[name] = det
    return out, skipped, predict.get("long_side")


def _image_attitude(flight: Flight, frames: FrameCache, cam: CameraIntrinsics, progress: bool) -> np.ndarray:
    from windowcount.mapping.attitude import estimate_attitude, line_segments

    est = np.full((len(flight), 3), np.nan)
    for i in _progress(range(len(flight)), len(flight), "attitude from lines", progress):
        img = frames[i]
        if img is not None:
            est[i] = estimate_attitude(line_segments(img), cam)
    return est


def _match_pairs(cfg: DictConfig, flight: Flight, frames: FrameCache, need_depth: bool, need_steps: bool):
    """Feature matches of the frame pairs depth estimation and height refinement use."""
    from windowcount.mapping.depth import match_features, pair_indices

    pairs = set()
    if need_depth:
        pairs |= set(pair_indices(flight.height_m, cfg.depth.min_dh_m, cfg.depth.max_dh_m, cfg.depth.max_gap))
    if need_steps:
        pairs |= {(k, k + 1) for k in range(len(flight) - 1)}
    out = {}
    for a, b in _progress(sorted(pairs), len(pairs), "matching frames", cfg.progress):
        if frames[a] is not None and frames[b] is not None:
            out[(a, b)] = match_features(frames[a], frames[b])
    return out


def _reliable_heights(flight: Flight) -> np.ndarray:
    """Logged heights to trust: the Tello's ToF ground sensor in range (above it the height is
    barometric and drifts); every frame when the log has no ToF at all."""
    tof = np.isfinite(flight.tof_cm)
    return tof if tof.any() else np.ones(len(flight), bool)


def _unique_csv(res: FlightCount) -> bytes:
    s = io.StringIO()
    wr = csv.writer(s)
    wr.writerow(["id", "storey", "x_left_m", "y_bottom_m", "x_right_m", "y_top_m", "width_m", "height_m", "frames"])
    for i, b in enumerate(res.unique):
        wr.writerow([i, int(res.storey_of[i]), *(f"{v:.4f}" for v in b), f"{b[2] - b[0]:.4f}", f"{b[3] - b[1]:.4f}", int(res.support[i])])
    return s.getvalue().encode("utf-8")


def run_count(cfg: DictConfig) -> dict:
    out_dir = Path(str(cfg.output_dir))
    cam_over = {k: v for k, v in OmegaConf.to_container(cfg.camera, resolve=True).items() if v is not None}
    depth_arg = cfg.depth_m
    try:
        flight = read_flight(
            cfg.sequence, telemetry=cfg.telemetry, frame_times=cfg.frame_times, camera=cam_over or None,
            depth_m=None if depth_arg in (None, "auto") else float(depth_arg),
            pitch_offset_deg=cfg.pitch_offset_deg, missing_telemetry=cfg.missing_telemetry,
        )
    except (FlightError, FileNotFoundError) as e:
        raise SystemExit(f"count: {e}") from None
    frames = FrameCache(flight)
    cam = _fit_camera(flight, frames)

    if cfg.detections:
        try:
            dets = read_detections(cfg.detections, flight)
        except (FlightError, FileNotFoundError) as e:
            raise SystemExit(f"count: {e}") from None
        skipped = [n for i, n in enumerate(flight.images) if frames[i] is None]  # unreadable: skipped, named
        input_long_side = None
    else:
        dets, skipped, input_long_side = _detect(cfg, flight, frames)
    keep = np.array([n in dets and n not in skipped for n in flight.images])
    if not keep.any():
        raise SystemExit(f"count: no readable frame in {flight.image_dir}")
    used = flight.select(keep)
    idx = np.flatnonzero(keep)
    boxes, frame, scores = flatten([dets[n].boxes for n in used.images], [dets[n].scores for n in used.images])

    m = cfg.mapping
    method = cfg.method or m.method
    source = cfg.pitch_source or m.pitch_source
    candidates = list(m.auto_candidates) if source == "auto" else [source]
    for c in candidates:
        if c not in PITCH_SOURCES:
            raise SystemExit(f"count: pitch_source must be one of {PITCH_SOURCES} or auto, got {c!r}")
    image_est = None
    if "image" in candidates:
        image_est = _image_attitude(flight, frames, cam, cfg.progress)[idx]
    atts = {c: camera_attitude(used.pitch_deg, used.roll_deg, used.yaw_deg, used.pitch_offset_deg, used.pitch_is_camera, c, image_est)
            for c in candidates}

    # depth: given > sequence.yaml > estimated from the flight; heights: refined by the images
    from windowcount.mapping.depth import depth_from_matches, refine_heights, step_scale, visual_height_steps

    depth_source = "given" if depth_arg not in (None, "auto") else "sequence.yaml"
    depth, depth_info = used.depth_m, {}
    need_depth = depth_arg == "auto" or depth is None
    heights_source = cfg.heights or m.heights
    lateral_source = cfg.lateral or m.lateral
    if heights_source not in ("visual", "telemetry") or lateral_source not in ("visual", "none"):
        raise SystemExit(f"count: heights must be visual|telemetry and lateral visual|none, got {heights_source!r}, {lateral_source!r}")
    need_steps = heights_source == "visual"
    sub = FrameCache(used)
    sub._frames = {k: frames[i] for k, i in enumerate(idx)}
    matches = _match_pairs(cfg, used, sub, need_depth, need_steps) if (need_depth or need_steps) else {}
    reliable = _reliable_heights(used)
    if need_depth:
        att0 = atts[candidates[0]]
        trusted = [(a, b, *mt) for (a, b), mt in matches.items() if reliable[a] and reliable[b]]
        est = depth_from_matches(trusted, used.height_m, att0, cam, min_dh_m=cfg.depth.min_dh_m)
        if est.pairs < 3:
            est = depth_from_matches([(a, b, *mt) for (a, b), mt in matches.items()], used.height_m, att0, cam,
                                     min_dh_m=cfg.depth.min_dh_m)
        depth_info = {"pairs": est.pairs, "spread_m": est.spread_m}
        if est.depth_m is None:
            depth, depth_source = float(cfg.depth.fallback_m), "fallback"
            warnings.warn(f"count: no depth estimate from {flight.root} (too few feature matches); using {depth} m")
        else:
            depth, depth_source = est.depth_m, "auto"
    heights, lateral = {}, {}
    for c in candidates:
        heights[c], lateral[c] = used.height_m, np.zeros(len(used))
        if need_steps:
            steps, ok = visual_height_steps(matches, len(used), atts[c], cam, depth)
            steps = steps * step_scale(steps[:, 1], ok, used.height_m, reliable)  # D error would drift
            heights[c] = refine_heights(used.height_m, reliable, steps[:, 1], ok)
            if lateral_source == "visual":  # no sideways telemetry: the image chain, anchored at 0 on average
                x = refine_heights(np.zeros(len(used)), np.zeros(len(used), bool), steps[:, 0], ok,
                                   sigma_unreliable_m=10.0)
                lateral[c] = x - x.mean()

    params = CountParams(
        method=method, merge_iou=m.merge_iou, contain_threshold=m.contain_threshold, min_frames=m.min_frames,
        count_truncated_only=m.count_truncated_only, border_px=m.border_px, register=m.register,
        register_max_shift=m.register_max_shift, storey_overlap=m.storey_overlap,
    )
    facade = (float(cfg.facade.width_m), float(cfg.facade.height_m)) if cfg.facade.width_m and cfg.facade.height_m else used.facade_size_m
    results = {c: count_flight(boxes, frame, scores, heights[c], atts[c], cam, depth, params, facade, lateral[c]) for c in candidates}
    # the attitude under which the frames agree best: fewest unique windows (wrong attitudes split
    # windows), then the highest mean IoU of the frames' boxes with their window
    chosen = min(candidates, key=lambda c: (results[c].windows, -results[c].extra["consistency"]))
    res, att = results[chosen], atts[chosen]

    text = f"W = {res.windows}  S = {res.storeys}"
    unique = [
        {"id": i, "storey": int(res.storey_of[i]), "box_m": [round(float(v), 4) for v in b], "frames": int(res.support[i])}
        for i, b in enumerate(res.unique)
    ]
    summary = {
        "windows": res.windows,
        "storeys": res.storeys,
        "windows_per_storey": res.windows_per_storey,
        "window_to_facade_ratio": None if res.window_to_facade_ratio is None else round(res.window_to_facade_ratio, 6),
        "top_window_height_m": None if res.top_window_height_m is None else round(res.top_window_height_m, 4),
        "frames": len(used),
        "unique_windows": unique,
        "storey_heights_m": [round(v, 4) for v in res.storey_heights_m],
        "depth_m": round(float(depth), 4),
        "depth_source": depth_source,
        "depth_estimate": depth_info,
        "heights": heights_source,
        "lateral": lateral_source,
        "camera_x_m": {n: round(float(v), 3) for n, v in zip(used.images, lateral[chosen])},
        "heights_m": {n: round(float(v), 3) for n, v in zip(used.images, heights[chosen])},
        "method": method,
        "pitch_source": chosen,
        "pitch_source_requested": source,
        "consistency": {c: round(r.extra["consistency"], 4) for c, r in results.items()},
        "counts_by_pitch_source": {c: {"windows": r.windows, "storeys": r.storeys} for c, r in results.items()},
        "facade_area_m2": None if res.facade_area_m2 is None else round(res.facade_area_m2, 4),
        "facade_extent_m": [round(v, 4) for v in res.facade_extent],
        "unique_window_box_format": "[x_left, y_bottom, x_right, y_top] metres on the facade plane (X right, Y up from take-off)",
        "detections": str(cfg.detections) if cfg.detections else "model",
        "input_long_side": input_long_side,  # the detector's input size (null: the model's own, or no detector)
        "frames_skipped": skipped,
        "frames_interpolated": [n for n, b in zip(used.images, used.interpolated) if b],
        "per_frame_windows": {n: int((frame == k).sum()) for k, n in enumerate(used.images)},
        "sequence": str(flight.root),
        "telemetry": str(flight.telemetry_path) if flight.telemetry_path else flight.telemetry_kind,
        "warnings": flight.warnings,
    }
    atomic_write(out_dir / "count.json", json.dumps(summary, indent=1).encode("utf-8"))
    atomic_write(out_dir / "unique_windows.csv", _unique_csv(res))

    if cfg.get("detections_sheet", {}).get("enabled", False):
        import cv2

        from windowcount.pipelines.report import detections_sheet

        sheet = detections_sheet([frames[i] for i in idx], [dets[n] for n in used.images], list(used.images),
                                 cols=int(cfg.detections_sheet.cols), cell=int(cfg.detections_sheet.cell))
        ok_png, buf = cv2.imencode(".png", sheet)
        if ok_png:
            atomic_write(out_dir / "detections.png", buf.tobytes())
    if cfg.panorama.enabled:
        import cv2

        from windowcount.mapping.panorama import build_panorama, draw_windows
        from windowcount.mapping.plane import frame_footprints

        centres = np.column_stack([lateral[chosen], heights[chosen], np.full(len(used), depth)])
        fp = frame_footprints(cam, centres, att)
        ok = np.isfinite(fp).all(axis=(1, 2))
        lo = np.nanmin(fp[ok].reshape(-1, 2), axis=0) if ok.any() else np.zeros(2)
        hi = np.nanmax(fp[ok].reshape(-1, 2), axis=0) if ok.any() else np.ones(2)
        lo[1] = max(lo[1], 0.0)
        extent = np.r_[lo, hi]
        ppm = min(float(cfg.panorama.px_per_m), float(cfg.panorama.max_side) / max(float((hi - lo).max()), 1e-6))
        imgs = [frames[i] for i in _progress(idx, len(idx), "panorama", cfg.progress)]
        pano = build_panorama(imgs, cam, centres, att, extent, ppm, res.shifts if params.register else None)
        pano = draw_windows(pano, res.unique, res.storey_of, extent, ppm, text)
        ok_png, buf = cv2.imencode(".png", cv2.cvtColor(pano, cv2.COLOR_RGB2BGR))
        if ok_png:
            atomic_write(out_dir / "panorama.png", buf.tobytes())
    log.info("%s: %s (%d frames, pitch source %s, D = %.2f m %s) -> %s", flight.root, text, len(used), chosen, depth, depth_source, out_dir)
    print(f"{flight.root}: {text}, windows per storey {res.windows_per_storey} -> {out_dir / 'count.json'}")
    return summary
