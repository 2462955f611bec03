"""Inference backends of the shipped detector: ms per network pass (median of N, after warm-up)
at the model's 384 input and at ~1000 px, and the agreement of their windows with torch's on
cmp val images. ``PYTHONPATH=. python benchmarks/bench_backends.py [--threads 2] [--runs 12]``.
Timings on a shared machine are noisy: compare medians taken in one run."""
from __future__ import annotations

import argparse
import shutil
import tempfile
import time
from pathlib import Path

import numpy as np

from windowcount.config import CHECKPOINT_DIR, default_data_dir
from windowcount.geometry import box_iou
from windowcount.models.detector import WindowDetector


def _timed(fn, runs: int) -> float:
    fn()
    fn()
    t = []
    for _ in range(runs):
        t0 = time.perf_counter()
        fn()
        t.append(time.perf_counter() - t0)
    return 1000 * float(np.median(t))


def agreement(ref, other) -> tuple[int, int, float, float]:
    """(#ref, #other, min matched box IoU, max |score diff|) over images."""
    n_ref = n_oth = 0
    min_iou, max_ds = 1.0, 0.0
    for a, b in zip(ref, other):
        n_ref, n_oth = n_ref + len(a), n_oth + len(b)
        if len(a) and len(b):
            iou = box_iou(a.boxes, b.boxes)
            j = iou.argmax(1)
            min_iou = min(min_iou, float(iou.max(1).min()))
            max_ds = max(max_ds, float(np.abs(a.scores - b.scores[j]).max()))
    return n_ref, n_oth, min_iou, max_ds


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--runs", type=int, default=12)
    ap.add_argument("--images", type=int, default=10)
    args = ap.parse_args()
    from windowcount.datasets.cmp import CmpFacade

    ds = CmpFacade(str(Path(default_data_dir()) / "cmp_facade"), split="val")
    images = [ds[i].image for i in range(args.images)]
    src = CHECKPOINT_DIR / "window_detector.safetensors"
    tmp = Path(tempfile.mkdtemp())
    variants = {"torch": ("torch", src), "onnxruntime": ("onnxruntime", src), "openvino": ("openvino", src)}
    try:  # the same weights with float32 initializers, to compare the load-time Cast folding
        from windowcount.models.onnx_file import export_onnx

        for suffix in (".safetensors", ".yaml"):
            shutil.copy(src.with_suffix(suffix), tmp / f"m32{suffix}")
        export_onnx(tmp / "m32.safetensors", tmp / "m32.onnx", weights="float32", write_config=False)
        variants["onnxruntime_fp32_file"] = ("onnxruntime", tmp / "m32.safetensors")
    except ImportError:
        pass
    dets = {}
    for name, (backend, path) in variants.items():
        try:
            t0 = time.perf_counter()
            dets[name] = WindowDetector.from_checkpoint(path, backend=backend, threads=args.threads)
            print(f"{name}: loaded in {1000 * (time.perf_counter() - t0):.0f} ms")
        except ImportError as e:
            print(f"{name}: skipped ({e})")
    img = images[0]
    for side in (384, 1024):
        batch, _ = dets["torch"]._letterboxed([img], side, None)
        row = {name: _timed(lambda d=d: d.backend.maps(batch), args.runs) for name, d in dets.items()}
        print(f"input {batch.shape[1]}x{batch.shape[2]}, {args.threads} threads, ms per pass (median of {args.runs}): "
              + ", ".join(f"{k} {v:.1f}" for k, v in row.items()))
    ref = [dets["torch"].predict(im, window_px=40, score_threshold=0.05) for im in images]
    for name, d in dets.items():
        if name == "torch":
            continue
        got = [d.predict(im, window_px=40, score_threshold=0.05) for im in images]
        n_ref, n_oth, iou, ds = agreement(ref, got)
        print(f"{name} vs torch on {len(images)} cmp val images (window_px=40, score >= 0.05): {n_oth} vs {n_ref} windows, "
              f"min matched IoU {iou:.5f}, max score diff {ds:.2e}")
    shutil.rmtree(tmp, ignore_errors=True)


if __name__ == "__main__":
    main()
