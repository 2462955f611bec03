"""Speed of the synthetic flight generator on one core (target: >= 20 frames/s at 960x720).

Run: ``.venv/bin/python -m benchmarks.bench_synthetic [--flights 3] [--seed 0] [--write DIR]``.

OpenCV is limited to one thread (``cv2.setNumThreads(1)``; NumPy's element-wise ops are single
threaded). Times, per flight of the default config (Tello 960x720, all degradations on):
painting the facade, planning + annotating the flight, rendering every frame (warp, ground,
exposure, motion blur, noise, JPEG round trip); with ``--write``, also encoding and writing the
flight folder (PNG level 1). Prints frames/s of rendering and of rendering + writing.
"""
from __future__ import annotations

import argparse
import os
import platform
import tempfile
import time

import cv2

from windowcount.synthetic.generator import GeneratorConfig, build_facade, make_flight, write_flight


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--flights", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", default=None, help="also write the flights into this folder ('tmp': a temporary one)")
    a = ap.parse_args()
    cv2.setNumThreads(1)
    cfg = GeneratorConfig()
    t_paint = t_plan = t_render = t_write = 0.0
    frames = 0
    tmp = tempfile.TemporaryDirectory() if a.write == "tmp" else None
    out = tmp.name if tmp else a.write
    for i in range(a.flights):
        t0 = time.perf_counter()
        facade, rng = build_facade(cfg, (a.seed, i), f"flight_{i:04d}")
        t1 = time.perf_counter()
        flight, renderer = make_flight(facade, cfg.flight, rng, cfg.render, flight_id=f"flight_{i:04d}", images=False)
        t2 = time.perf_counter()
        flight.frames = [renderer.render(p, s) for p, s in zip(flight.plan.poses, flight.plan.frame_seeds)]
        t3 = time.perf_counter()
        if out:
            write_flight(flight, os.path.join(out, flight.flight_id), cfg.png_compression)
        t4 = time.perf_counter()
        t_paint, t_plan, t_render, t_write = t_paint + t1 - t0, t_plan + t2 - t1, t_render + t3 - t2, t_write + t4 - t3
        frames += len(flight.frames)
    w, h = cfg.flight.camera.width, cfg.flight.camera.height
    print(f"machine: {platform.processor() or platform.machine()} ({os.cpu_count()} cores visible), one OpenCV thread; "
          f"{a.flights} flights, {frames} frames of {w}x{h}")
    print(f"facade painting: {1e3 * t_paint / a.flights:.0f} ms/flight; plan + annotations: {1e3 * t_plan / a.flights:.0f} ms/flight")
    print(f"rendering: {1e3 * t_render / frames:.1f} ms/frame = {frames / t_render:.1f} frames/s (target >= 20)")
    total = t_paint + t_plan + t_render
    print(f"whole generation in memory (painting included): {frames / total:.1f} frames/s")
    if out:
        print(f"PNG encode + write: {1e3 * t_write / frames:.1f} ms/frame; with writing: {frames / (total + t_write):.1f} frames/s")
    if tmp:
        tmp.cleanup()


if __name__ == "__main__":
    main()
