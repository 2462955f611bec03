"""Speed of the counting stage's geometry: plane mapping + merging (+ storeys) of 100 frames x
10 windows. Target (issue 7): < 50 ms.

    NO_ALBUMENTATIONS_UPDATE=1 .venv/bin/python benchmarks/bench_mapping.py [--frames 100] [--per-frame 10] [--repeats 30]

Boxes are exact projections of a facade grid seen from a noisy climb (pitch +-3 degrees), so
the merge does real work (every window is seen in ~10-20 frames).
"""
from __future__ import annotations

import argparse
import os
import platform
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import numpy as np  # noqa: E402

from windowcount.camera import CameraIntrinsics, CameraPose, project_points  # noqa: E402
from windowcount.mapping.counting import CountParams, count_from_boxes, flatten  # noqa: E402
from windowcount.mapping.merge import merge_windows  # noqa: E402
from windowcount.mapping.plane import map_boxes_pinhole, truncated_boxes  # noqa: E402
from windowcount.mapping.storeys import count_storeys  # noqa: E402
from benchmarks.machine import cpu_model  # noqa: E402


def make_flight(frames: int, per_frame: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    intr = CameraIntrinsics()
    cols = max(1, per_frame // 2)
    # windows 0.8 x 1.2 m, 1.5 m apart, storeys 2.6 m: ~2 rows of `cols` windows in a frame at 8 m
    xs = (np.arange(cols) - cols / 2) * 1.5
    hs = 1.0 + np.arange(frames) * 0.1
    storeys = int(hs[-1] / 2.6) + 3
    win = np.array([[x, 2.6 * s + 0.9, x + 0.8, 2.6 * s + 2.1] for s in range(storeys) for x in xs])
    boxes, att = [], []
    for h in hs:
        p = CameraPose(0.0, float(h), 8.0, -11.5 + float(rng.uniform(-3, 3)))
        c = np.stack([win[:, [0, 3]], win[:, [2, 3]], win[:, [2, 1]], win[:, [0, 1]]], 1).reshape(-1, 2)
        uv = project_points(np.c_[c, np.zeros(len(c))], intr, p)[0].reshape(-1, 4, 2)
        b = np.c_[uv.min(1), uv.max(1)]
        inside = (b[:, 0] >= 0) & (b[:, 1] >= 0) & (b[:, 2] < intr.width) & (b[:, 3] < intr.height)
        boxes.append(b[inside][:per_frame])
        att.append([p.pitch_deg, 0.0, 0.0])
    return intr, boxes, hs, np.asarray(att)


def time_ms(fn, repeats: int) -> list[float]:
    fn()
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(1e3 * (time.perf_counter() - t0))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--per-frame", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=30)
    a = ap.parse_args()
    intr, boxes, hs, att = make_flight(a.frames, a.per_frame)
    b, fr, s = flatten(boxes)
    centres = np.c_[np.zeros(len(hs)), hs, np.full(len(hs), 8.0)]

    def map_merge():
        plane = map_boxes_pinhole(b, fr, intr, centres, att)
        res = merge_windows(plane, fr, s, truncated_boxes(b, intr.width, intr.height))
        return count_storeys(res.boxes)

    params = CountParams()
    t_mm = time_ms(map_merge, a.repeats)
    t_all = time_ms(lambda: count_from_boxes(b, fr, s, hs, att, intr, 8.0, params), a.repeats)
    res = count_from_boxes(b, fr, s, hs, att, intr, 8.0, params)
    print(f"machine: {cpu_model()}, {os.cpu_count()} cpus visible, numpy {np.__version__}, python {platform.python_version()}")
    print(f"input: {len(hs)} frames, {len(b)} boxes ({len(b) / len(hs):.1f} per frame) -> {res.windows} windows, {res.storeys} storeys")
    print(f"map + merge + storeys: median {statistics.median(t_mm):.1f} ms (min {min(t_mm):.1f}) over {a.repeats} runs  [target < 50 ms]")
    print(f"count_from_boxes (all, with ratio/footprints): median {statistics.median(t_all):.1f} ms (min {min(t_all):.1f})")


if __name__ == "__main__":
    main()
