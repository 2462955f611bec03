"""Per-frame latency of the whole count.py pipeline on 960x720 frames, on this machine.

    python -m benchmarks.bench_pipeline [--ckpt checkpoints/window_detector.safetensors]
        [--frames 30] [--threads 2] [--long-side 384] [--window-px 40]

Stages timed per frame: detector (letterbox resize + network + decoding), template-matching
post-processing, and the mapping + merging + storey sweep of the whole flight (divided by the
number of frames), at count.py's operating point (conf/count.yaml: score threshold, and with
predict.window_px the one-off per-flight measurement of the input size, also divided by the
number of frames). `count_defaults_*` add what count.py's default mapping also does per frame
(conf/mapping/pinhole.yaml): line segments for the `image` pitch candidate and feature matches
with the previous frame for visual heights; `pitch_source=telemetry heights=telemetry
lateral=none depth_m=7` skips both. `end_to_end_*`: the library pipeline itself
(`windowcount.pipelines.counting_pipeline.build_count_report`, conf/count.yaml's defaults, this detector
injected), from the flight folder to the report, frame decoding included, nothing written
(`--no-end-to-end` skips it). Frames come from a synthetic flight generated on the spot (960x720,
the Tello camera). Prints one JSON line with the medians and frames per second.
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from benchmarks.machine import cpu_model  # noqa: E402
from windowcount.config import CHECKPOINT_DIR  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--ckpt", default=str(CHECKPOINT_DIR / "window_detector.safetensors"))
    ap.add_argument("--frames", type=int, default=30)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--long-side", type=int, default=None, help="network input size (default: count.py's choice)")
    ap.add_argument("--window-px", type=float, default=None,
                    help="count.py's predict.window_px: one input size per flight, measured on <= 8 frames (default: conf/count.yaml's)")
    ap.add_argument("--no-end-to-end", dest="end_to_end", action="store_false", help="skip timing build_count_report")
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)

    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from windowcount.config import CONFIG_DIR
    from windowcount.flights.flight import read_flight
    from windowcount.synthetic.generator import generate_flights, generator_config
    from windowcount.mapping.counting import CountParams, count_from_boxes, flatten
    from windowcount.models.detector import WindowDetector

    det = WindowDetector.from_checkpoint(a.ckpt)
    post = instantiate(OmegaConf.load(CONFIG_DIR / "postproc" / "default.yaml"))
    count_cfg = OmegaConf.load(CONFIG_DIR / "count.yaml")  # the operating point count.py runs at
    threshold = float(count_cfg.score_threshold)
    window_px = a.window_px if a.window_px is not None else (count_cfg.get("predict") or {}).get("window_px")
    tmp_dir = tempfile.TemporaryDirectory()  # kept until the end-to-end run has read the flight
    gen = generator_config({"facade": {"storeys": [4, 6]}, "flight": {"max_frames": a.frames}})
    (flight_dir,) = generate_flights(gen, tmp_dir.name, sequences=1, seed=0)
    images = sorted((flight_dir / "images").glob("*.png"))
    import cv2

    frames = [cv2.cvtColor(cv2.imread(str(p)), cv2.COLOR_BGR2RGB) for p in images]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        flight = read_flight(flight_dir)
    det.predict(frames[0], long_side=a.long_side)  # warm-up
    t_scale, side = 0.0, a.long_side
    if side is None and window_px is not None:  # as count.py: once per flight (on a few evenly spaced frames)
        t0 = time.perf_counter()
        side = det.common_long_side(frames, float(window_px))
        t_scale = time.perf_counter() - t0
    t_det, t_post, dets = [], [], []
    for img in frames:
        t0 = time.perf_counter()
        d = det.predict(img, long_side=side)
        d = d.select(d.scores >= threshold)
        t1 = time.perf_counter()
        d = post(img, d)
        t2 = time.perf_counter()
        t_det.append(t1 - t0)
        t_post.append(t2 - t1)
        dets.append(d)
    boxes, frame, scores = flatten([d.boxes for d in dets], [d.scores for d in dets])
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        att = np.column_stack([np.full(len(frames), flight.pitch_offset_deg), np.zeros(len(frames)), np.zeros(len(frames))])
        count_from_boxes(boxes, frame, scores, np.asarray(flight.height_m, float)[: len(frames)], att, flight.camera,
                     7.5, CountParams())
    t_map = (time.perf_counter() - t0) / len(frames)
    per_frame = float(np.median(t_det) + np.median(t_post) + t_map + t_scale / len(frames))
    # count.py's default mapping also reads the images: the pitch_source=image candidate (line
    # segments) and heights/lateral=visual (feature matches of consecutive frames)
    from windowcount.mapping.attitude import estimate_attitude, line_segments
    from windowcount.mapping.depth import match_features

    t_att, t_match = [], []
    for k, img in enumerate(frames):
        t0 = time.perf_counter()
        estimate_attitude(line_segments(img), flight.camera)
        t_att.append(time.perf_counter() - t0)
        if k:
            t0 = time.perf_counter()
            match_features(frames[k - 1], img)
            t_match.append(time.perf_counter() - t0)
    with_images = per_frame + float(np.median(t_att) + np.median(t_match))
    end_to_end = _end_to_end(flight_dir, det, a) if a.end_to_end else None
    tmp_dir.cleanup()
    out = {
        "machine": f"{os.cpu_count()} cores, {cpu_model()}", "torch_threads": a.threads,
        "frame_size": list(frames[0].shape[1::-1]), "frames": len(frames), "model": Path(a.ckpt).name,
        "long_side": side or det.codec.input_long_side, "window_px": None if a.long_side else window_px,
        "scale_ms_per_flight": round(1e3 * t_scale, 1), "score_threshold": threshold,
        "detector_ms": round(1e3 * float(np.median(t_det)), 1), "postproc_ms": round(1e3 * float(np.median(t_post)), 1),
        "mapping_ms_per_frame": round(1e3 * t_map, 2), "pipeline_ms_per_frame": round(1e3 * per_frame, 1),
        "frames_per_s": round(1.0 / per_frame, 1),
        "windows_per_frame": round(float(np.mean([len(d) for d in dets])), 1),
        "image_attitude_ms": round(1e3 * float(np.median(t_att)), 1), "feature_matching_ms": round(1e3 * float(np.median(t_match)), 1),
        "count_defaults_ms_per_frame": round(1e3 * with_images, 1), "count_defaults_frames_per_s": round(1.0 / with_images, 1),
    }
    if end_to_end is not None:
        out.update(end_to_end)
    print(json.dumps(out))
    return out


def _end_to_end(flight_dir: Path, detector, a: argparse.Namespace) -> dict:
    """``build_count_report`` on the flight folder at conf/count.yaml's defaults, ``detector`` injected."""
    from hydra import compose, initialize_config_dir

    from windowcount.config import CONFIG_DIR
    from windowcount.pipelines.counting_pipeline import build_count_report

    over = [f"sequence={flight_dir}", f"output_dir={flight_dir / 'count'}", "progress=false"]
    if a.long_side is not None:
        over.append(f"+predict.long_side={a.long_side}")
    elif a.window_px is not None:
        over.append(f"+predict.window_px={a.window_px}")
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("count", overrides=over)
    t0 = time.perf_counter()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        report = build_count_report(cfg, detector=detector, model=a.ckpt)
    dt = (time.perf_counter() - t0) / max(report.summary["frames"], 1)
    return {"end_to_end_ms_per_frame": round(1e3 * dt, 1), "end_to_end_frames_per_s": round(1.0 / dt, 1),
            "end_to_end_windows": report.windows, "end_to_end_storeys": report.storeys}


if __name__ == "__main__":
    main()
