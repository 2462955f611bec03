"""Speed of the detection metrics: 1,000 images x 30 windows (target: under 2 s).

Run: ``.venv/bin/python -m benchmarks.bench_eval [--images 1000] [--windows 30] [--repeat 3]``.
Each image gets a 5 x 6 grid of slightly perspective ground-truth quads and as many predictions
(jittered, some dropped, some false positives), so every window overlaps a few neighbours'
boxes; it times ``evaluate_detections`` (quad IoU) and the box-IoU variant, best of ``repeat``.
"""
from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

from windowcount.eval.detection import evaluate_detections
from windowcount.structures import Detections, FacadeSample


def make_case(n_images: int, n_windows: int, seed: int = 0) -> tuple[list[Detections], list[FacadeSample]]:
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n_windows)))
    preds, gts = [], []
    empty = np.zeros((0, 0, 3), np.uint8)
    for i in range(n_images):
        k = np.arange(n_windows)
        x0, y0 = 10 + 40 * (k % cols), 10 + 50 * (k // cols)
        base = np.array([[0, 0], [30, 0], [30, 40], [0, 40]], np.float64)
        q = base[None] + np.stack([x0, y0], 1)[:, None, :] + rng.normal(0, 1.0, (n_windows, 4, 2))
        gts.append(FacadeSample(empty, q, f"img{i}", "bench", f"b{i % 20}", ignore=rng.random(n_windows) < 0.03))
        keep = rng.random(n_windows) > 0.1
        p = q[keep] + rng.normal(0, 2.5, (int(keep.sum()), 4, 2))
        n_fp = int(rng.integers(0, 4))
        fp = base[None] + rng.uniform(0, 300, (n_fp, 1, 2))
        p = np.concatenate([p, fp])
        preds.append(Detections(p, rng.random(len(p)), "model"))
    return preds, gts


def cpu_name() -> str:
    try:
        for line in open("/proc/cpuinfo"):
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def timed(fn, repeat: int) -> tuple[float, object]:
    best, out = float("inf"), None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--images", type=int, default=1000)
    ap.add_argument("--windows", type=int, default=30)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scaling", action="store_true", help="also time 2x and 4x the images")
    ap.add_argument("--coco", action="store_true", help="also time the pycocotools cross-check")
    args = ap.parse_args()
    print(f"machine: {cpu_name()}, {os.cpu_count()} CPUs visible, numpy {np.__version__}")
    sizes = [args.images] + ([2 * args.images, 4 * args.images] if args.scaling else [])
    for n_img in sizes:
        preds, gts = make_case(n_img, args.windows)
        print(f"case: {n_img} images x {args.windows} windows, {sum(len(p) for p in preds)} predictions")
        for iou_type in ("quad", "box"):
            sec, res = timed(lambda: evaluate_detections(preds, gts, iou_type=iou_type), args.repeat)
            print(f"  evaluate_detections iou_type={iou_type}: {sec:.3f} s (best of {args.repeat}); "
                  f"ap={res['ap']:.4f} recall={res['recall']:.4f}")
        sec, res = timed(lambda: evaluate_detections(preds, gts, iou_thresholds=np.arange(0.55, 0.96, 0.05)),
                         args.repeat)
        print(f"  evaluate_detections iou_type=quad, 10 IoU thresholds 0.5:0.95: {sec:.3f} s")
        if args.coco:
            from windowcount.eval.coco_metrics import coco_ap

            sec, ap50 = timed(lambda: coco_ap(preds, gts), 1)
            print(f"  pycocotools AP50 (bbox, maxDets 10000): {sec:.3f} s; ap50={ap50:.4f}")


if __name__ == "__main__":
    main()
