"""How the detector's scores are spread on labelled val photos and on the unlabelled Bakul drone
frames: is the operating threshold (0.4, chosen on photos) in the same place for both?

For a checkpoint, the histogram (bins of 0.05 from 0.05 to 1) of the scores of every decoded
window (decoded at ``low``, 0.05, with the centre-peak threshold lowered to it too, so the
0.05-0.10 bin is not empty by construction; scores above 0.1 are those of the default decoding),
per image set and input regime, side by side:

- ``val@eval``: the val set (default ``data=rectified data.split=val``: cmp val + spb val) at
  its evaluation regime (evaluate.yaml's ``predict``: adaptive ``window_px: 40``);
- ``val@384``: the same images at the codec's fixed 384 px (the drone frames' regime);
- ``bakul@384``: the Bakul flights' frames (960x720) at 384 px, as ``count.py`` runs them;
- ``bakul@wpx40``: the same with one adapted size per flight (count's ``+predict.window_px=40``).

Printed: counts and windows per image per bin, then quantiles (median, 90th percentile) of the
top-``top_k`` scores of each image pooled, the median of each image's best score, and windows
per image at >= 0.4. A PNG of the per-image histograms is written to ``out``. No Bakul label is
used (there is none).

    python benchmarks/score_histogram.py [ckpt=PATH] [data=rectified] [data.split=val] [limit=N (evenly spaced)]
        [bakul=GLOB ...] [top_k=10] [low=0.05] [threads=2] [out=PATH.png]
"""
from __future__ import annotations

import glob
import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from hydra.utils import instantiate  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from benchmarks.machine import cpu_model  # noqa: E402
from windowcount.atomic_io import atomic_write_with  # noqa: E402
from windowcount.config import CHECKPOINT_DIR, CONFIG_DIR, default_data_dir, register_resolvers  # noqa: E402
from windowcount.image_io import read_rgb  # noqa: E402
from windowcount.models.checkpoint import find_shipped_checkpoint  # noqa: E402
from windowcount.models.detector import WindowDetector  # noqa: E402

EDGES = np.round(np.arange(0.05, 1.0001, 0.05), 2)  # 19 bins: [0.05, 0.10) ... [0.95, 1.00]
OPTS = ("ckpt", "limit", "bakul", "top_k", "low", "threads", "out", "operating")
BAKUL = "iiith_bakul_uav/sample_seq_data/00{n}_new/images/*.png"
COLOURS = [(200, 80, 0), (230, 170, 90), (0, 0, 220), (90, 140, 255)]  # BGR per regime


def histogram(scores: list[np.ndarray]) -> np.ndarray:
    """Counts per bin (a score of exactly 1 falls in the last bin)."""
    s = np.concatenate(scores) if scores else np.zeros(0)
    return np.histogram(np.clip(s, EDGES[0], EDGES[-1]), bins=EDGES)[0]


def summary(scores: list[np.ndarray], top_k: int, operating: float) -> dict:
    top = np.concatenate([np.sort(s)[::-1][:top_k] for s in scores]) if scores else np.zeros(0)
    best = np.array([s.max() for s in scores if len(s)])
    q = lambda a, p: round(float(np.quantile(a, p)), 3) if len(a) else None  # noqa: E731
    return {"images": len(scores), "windows": int(sum(len(s) for s in scores)),
            "per_image": round(sum(len(s) for s in scores) / max(len(scores), 1), 2),
            f"median_top{top_k}": q(top, 0.5), f"p90_top{top_k}": q(top, 0.9),
            "median_best": q(best, 0.5), "images_without": int(sum(len(s) == 0 for s in scores)),
            f"per_image_at_{operating:g}": round(sum(int(np.sum(s >= operating)) for s in scores) / max(len(scores), 1), 2)}


def plot(hists: dict[str, np.ndarray], n_images: dict[str, int], path: Path, title: str) -> None:
    """Grouped bars of windows per image per bin, one colour per regime, on a square-root axis
    (the low-score bins hold most windows; the tail above the threshold stays readable)."""
    w, h, x0, y0, x1, y1 = 1100, 520, 70, 50, 1080, 460
    img = np.full((h, w, 3), 255, np.uint8)
    rates = {k: np.sqrt(v / max(n_images[k], 1)) for k, v in hists.items()}
    top = max(max(float(r.max()) for r in rates.values()), 1e-6) * 1.05
    bw = (x1 - x0) / len(EDGES[:-1])
    for v in (0.1, 0.5, 1, 2, 5, 10, 20, 50, 100, 200):  # y grid, in windows per image
        if np.sqrt(v) > top:
            break
        y = int(y1 - (y1 - y0) * np.sqrt(v) / top)
        cv2.line(img, (x0, y), (x1, y), (225, 225, 225), 1)
        cv2.putText(img, f"{v:g}", (15, y + 5), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
    for b, lo in enumerate(EDGES[:-1]):
        if b % 2 == 0:
            cv2.putText(img, f"{lo:.2f}", (int(x0 + b * bw), y1 + 20), cv2.FONT_HERSHEY_SIMPLEX, 0.45, (0, 0, 0), 1, cv2.LINE_AA)
        for k, (name, r) in enumerate(rates.items()):
            bx = int(x0 + b * bw + 2 + k * (bw - 4) / len(rates))
            by = int(y1 - (y1 - y0) * r[b] / top)
            cv2.rectangle(img, (bx, by), (int(bx + (bw - 4) / len(rates)) - 1, y1), COLOURS[k % len(COLOURS)], -1)
    cv2.line(img, (x0, y1), (x1, y1), (0, 0, 0), 1)
    cv2.putText(img, "score (bins of 0.05)", ((x0 + x1) // 2 - 80, h - 20), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    cv2.putText(img, title, (x0, 25), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (0, 0, 0), 1, cv2.LINE_AA)
    for k, name in enumerate(rates):
        ly = y0 + 20 + 22 * k
        cv2.rectangle(img, (x1 - 260, ly - 12), (x1 - 240, ly + 2), COLOURS[k % len(COLOURS)], -1)
        cv2.putText(img, f"{name} ({n_images[name]} images)", (x1 - 232, ly), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (0, 0, 0), 1, cv2.LINE_AA)
    atomic_write_with(path, lambda tmp: cv2.imwrite(str(tmp), img))


def main(argv: list[str]) -> None:
    register_resolvers()
    opts: dict[str, list[str]] = {}
    for a in argv:
        k, _, v = a.partition("=")
        if k in OPTS:
            opts.setdefault(k, []).append(v)
    overrides = [a for a in argv if a.partition("=")[0] not in OPTS]
    one = lambda k, d: opts.get(k, [d])[-1]  # noqa: E731
    threads = int(one("threads", 2))
    torch.set_num_threads(threads)
    low, top_k, operating = float(one("low", 0.05)), int(one("top_k", 10)), float(one("operating", 0.4))
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=["data=rectified", "data.split=val", *overrides])
    ckpt = one("ckpt", "") or str(find_shipped_checkpoint(CHECKPOINT_DIR))
    # centre peaks down to `low` as well, so that the lowest bin is measured, not cut off
    det = WindowDetector.from_checkpoint(ckpt, codec={"peak_threshold": low})
    eval_predict = {k: v for k, v in OmegaConf.to_container(cfg.predict, resolve=True).items() if k != "score_threshold"}
    bakul_globs = opts.get("bakul") or [str(Path(default_data_dir()) / BAKUL.format(n=n)) for n in (1, 2, 3)]
    flights = {g: sorted(glob.glob(g)) for g in bakul_globs}
    if not any(flights.values()):
        raise SystemExit(f"score_histogram: no Bakul frame matches {bakul_globs}; give bakul=GLOB")
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores visible, torch {torch.__version__} ({threads} threads), "
          f"python {platform.python_version()}")
    t_start = time.perf_counter()
    ds = instantiate(cfg.data)
    # limit=N: N images evenly spaced over the set (a combined set's sources stay mixed)
    idx = np.unique(np.linspace(0, len(ds) - 1, min(len(ds), int(one("limit", len(ds))))).round().astype(int))
    n = len(idx)
    scores: dict[str, list[np.ndarray]] = {"val@eval": [], "val@384": [], "bakul@384": [], "bakul@wpx40": []}
    sources: dict[str, int] = {}
    for i in idx:
        s = ds[int(i)]
        sources[s.source] = sources.get(s.source, 0) + 1
        im = s.image
        scores["val@eval"].append(det.predict(im, score_threshold=low, **eval_predict).scores)
        scores["val@384"].append(det.predict(im, long_side=det.codec.input_long_side, score_threshold=low).scores)
    n_frames = 0
    for g, files in flights.items():
        frames = [f for f in (read_rgb(p) for p in files) if f is not None]
        n_frames += len(frames)
        for f in frames:  # count.py's default: the codec's size (predict: {})
            scores["bakul@384"].append(det.predict(f, score_threshold=low).scores)
        side = det.common_long_side(frames, 40.0)  # count's +predict.window_px=40: one size per flight
        for f in frames:
            scores["bakul@wpx40"].append(det.predict(f, long_side=side, score_threshold=low).scores)
        print(f"flight {g}: {len(frames)} frames, window_px=40 long side {side}", flush=True)
    print(f"val: {cfg.data.get('_target_')} split={cfg.data.get('split')} ({n} of {len(ds)} images: {sources}), "
          f"evaluation regime {eval_predict}; "
          f"Bakul: {n_frames} frames; decoded at score >= {low:g} (peak_threshold {low:g}); ckpt {ckpt}")
    hists = {k: histogram(v) for k, v in scores.items()}
    counts = {k: len(v) for k, v in scores.items()}
    names = list(scores)
    print("\nwindows per image per score bin (count in brackets)\n")
    print("| bin | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names))
    for b, lo in enumerate(EDGES[:-1]):
        cells = [f"{hists[k][b] / max(counts[k], 1):.2f} ({hists[k][b]})" for k in names]
        print(f"| {lo:.2f}-{EDGES[b + 1]:.2f} | " + " | ".join(cells) + " |")
    stats = {k: summary(v, top_k, operating) for k, v in scores.items()}
    keys = list(next(iter(stats.values())))
    print("\n| statistic | " + " | ".join(names) + " |\n|---|" + "---:|" * len(names))
    for key in keys:
        print(f"| {key} | " + " | ".join(str(stats[k][key]) for k in names) + " |")
    out = Path(one("out", "outputs/benchmarks/score_histogram.png"))
    plot(hists, counts, out, f"{Path(ckpt).name}: decoded windows per image per score bin (square-root axis)")
    print(json.dumps({"stats": stats, "histograms": {k: v.tolist() for k, v in hists.items()}, "bin_edges": EDGES.tolist(),
                      "png": str(out), "seconds": round(time.perf_counter() - t_start, 1)}))


if __name__ == "__main__":
    main(sys.argv[1:])
