"""Speed of the post-processing (template matching + merge) on one core.

Target (issue 5): template matching <= 30 ms for a 960x720 frame with 4 detected windows.

    NO_ALBUMENTATIONS_UPDATE=1 .venv/bin/python benchmarks/bench_postproc.py [--repeats 30] [--cmp 42]

Frames are synthetic facades (src/synthetic/toy_facade.py): 4 storeys x 5 windows; the detections
are one window per storey (4 templates, 3 angles each); the other 16 windows are to be found.
``--cmp N`` also runs the recovery protocol on N real CMP images (every 9th file of
``<data>/cmp_facade/base``): ground-truth windows, every other window of each storey deleted,
recall of the deleted ones and precision of the template windows (IoU >= 0.5).
"""
from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import cv2  # noqa: E402
import numpy as np  # noqa: E402

from windowcount.geometry import box_iou  # noqa: E402
from windowcount.postproc.nms import merge  # noqa: E402
from windowcount.postproc.post_processor import PostProcessor  # noqa: E402
from windowcount.synthetic.toy_facade import synthetic_facade  # noqa: E402
from windowcount.structures import Detections, quads_to_boxes  # noqa: E402
from benchmarks.machine import cpu_model  # noqa: E402


def time_ms(fn, repeats: int) -> tuple[float, float]:
    fn()  # warm-up (allocations, OpenCV's DFT plans)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        ts.append((time.perf_counter() - t0) * 1000.0)
    return statistics.median(ts), min(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=30)
    ap.add_argument("--cmp", type=int, default=0, help="also run the recovery protocol on this many CMP images")
    ap.add_argument("--min-contrast", type=float, nargs="*", default=None, help="CMP protocol only: these postproc.min_contrast values instead of the default")
    ap.add_argument("--cmp-only", action="store_true", help="skip the timing cases")
    args = ap.parse_args()
    cv2.setNumThreads(1)
    print(f"machine: nproc={os.cpu_count()}, cpu={cpu_model()!r}, cv2 {cv2.__version__}, threads=1")
    if args.cmp_only:
        for mc in args.min_contrast if args.min_contrast is not None else [None]:
            cmp_recovery(args.cmp, {} if mc is None else {"min_contrast": mc})
        return
    print(f"{'case':44s} {'median ms':>10s} {'min ms':>8s} {'found':>7s}")
    for win_w, win_h in [(70, 100), (120, 170)]:
        img, quads, storey = synthetic_facade(960, 720, storeys=4, per_storey=5, win_w=win_w, win_h=win_h, seed=0)
        first = np.flatnonzero(np.r_[True, storey[1:] != storey[:-1]])  # first window of each storey
        det = Detections(quads[first], np.full(len(first), 0.9), "model")
        gt = quads_to_boxes(quads)
        for match_side in (32, 0):
            pp = PostProcessor(match_side=match_side)
            med, best = time_ms(lambda: pp.match(img, det), args.repeats)
            out = pp(img, det)
            found = int((box_iou(gt, out.boxes).max(axis=1) >= 0.5).sum())
            name = f"match {win_w}x{win_h} windows, match_side={match_side}"
            print(f"{name:44s} {med:10.2f} {best:8.2f} {found:4d}/{len(gt)}")
            med, best = time_ms(lambda: pp(img, det), args.repeats)
            print(f"{'  + merge (full PostProcessor call)':44s} {med:10.2f} {best:8.2f}")
    # Cost grows with the number of templates: 12 of the 20 windows detected.
    img, quads, storey = synthetic_facade(960, 720, storeys=4, per_storey=5, seed=0)
    det = Detections(quads[np.arange(20) % 5 < 3], np.full(12, 0.9), "model")
    for per_storey in (0, 1):
        pp = PostProcessor(templates_per_storey=per_storey)
        med, best = time_ms(lambda: pp(img, det), args.repeats)
        out = pp(img, det)
        found = int((box_iou(quads_to_boxes(quads), out.boxes).max(axis=1) >= 0.5).sum())
        name = f"12 detected (70x100), templates_per_storey={per_storey}"
        print(f"{name:44s} {med:10.2f} {best:8.2f} {found:4d}/20")
    # Merge alone at a larger scale: 60 model windows, 600 candidates.
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 900, (660, 2))
    boxes = np.concatenate([xy, xy + rng.uniform(20, 60, (660, 2))], axis=1)
    model = Detections.from_boxes(boxes[:60], rng.uniform(0.5, 1, 60), "model")
    cand = Detections.from_boxes(boxes[60:], rng.uniform(0.65, 1, 600), "template")
    med, best = time_ms(lambda: merge(model, cand, 0.3, 0.5), args.repeats)
    print(f"{'merge 60 model + 600 template windows':44s} {med:10.2f} {best:8.2f}")
    if args.cmp:
        for mc in args.min_contrast if args.min_contrast is not None else [None]:
            cmp_recovery(args.cmp, {} if mc is None else {"min_contrast": mc})


def _storeys(boxes: np.ndarray) -> np.ndarray:
    """Storey label per box: sorted by centre row, a new storey after a gap > half a window."""
    cy = (boxes[:, 1] + boxes[:, 3]) / 2
    order = np.argsort(cy)
    labels = np.empty(len(boxes), np.int64)
    labels[order] = np.concatenate([[0], np.cumsum(np.diff(cy[order]) > 0.5 * np.median(boxes[:, 3] - boxes[:, 1]))])
    return labels


def cmp_recovery(n_images: int, overrides: dict | None = None) -> None:
    from windowcount.config import default_data_dir
    from windowcount.datasets.cmp_xml import read_cmp_xml

    base = Path(default_data_dir()) / "cmp_facade" / "base"
    xmls = sorted(base.glob("*.xml"))[::9][:n_images]
    if not xmls:
        print(f"no CMP data at {base}")
        return
    pp = PostProcessor(**(overrides or {}))
    deleted = recovered = made = correct = 0
    elapsed = 0.0
    for xml in xmls:
        bgr = cv2.imread(str(xml.with_suffix(".jpg")), cv2.IMREAD_COLOR)
        norm, _ = read_cmp_xml(xml)
        if bgr is None or len(norm) < 4:
            continue
        h, w = bgr.shape[:2]
        gt = norm * np.array([w, h, w, h], np.float32)
        storey = _storeys(gt)
        keep = np.zeros(len(gt), bool)
        for s in np.unique(storey):
            idx = np.flatnonzero(storey == s)
            keep[idx[np.argsort(gt[idx, 0])][::2]] = True
        t0 = time.perf_counter()
        out = pp(bgr[..., ::-1], Detections.from_boxes(gt[keep], np.full(keep.sum(), 0.9), "model"))
        elapsed += time.perf_counter() - t0
        new = out.select(out.sources == "template")
        deleted += int((~keep).sum())
        made += len(new)
        if len(new):
            recovered += int((box_iou(gt[~keep], new.boxes).max(axis=1) >= 0.5).sum())
            correct += int((box_iou(new.boxes, gt).max(axis=1) >= 0.5).sum())
    print(f"CMP {len(xmls)} images {overrides or 'defaults'}: recall {recovered}/{deleted} = {recovered / max(deleted, 1):.3f}, "
          f"precision {correct}/{made} = {correct / max(made, 1):.3f}, {1000 * elapsed / len(xmls):.0f} ms/image")


if __name__ == "__main__":
    main()
