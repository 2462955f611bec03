"""Choose ``predict.tiles`` on a validation split: AP50 / P / R / best F1 and ms per image, with
and without the tiled small-window pass, for a grid of ``tile_scale`` x ``max_window_px`` x ``small_from``.

Default: cmp val at the model's fixed 384 px input (where CMP windows are ~15 px wide, under what
the model sees best). The normal pass runs once per image, the tile pass once per scale (the
size limit and the merge are applied afterwards, so the grid costs one tile pass per scale);
ms per image = normal pass + tile pass (+ merge). Val splits only: the tiles are a model choice.

    python benchmarks/tiled_inference.py [data=cmp] [data.split=val] [ckpt=PATH] [long_side=384]
        [scales=[1.5,2.0]] [max_px=[20,28,40]] [small_from=[tiles,both]] [limit=N] [threads=2] [budget_s=180] [device=cpu]
"""
from __future__ import annotations

import json
import os
import platform
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402
from hydra import compose, initialize_config_dir  # noqa: E402
from hydra.utils import instantiate  # noqa: E402

from benchmarks.machine import cpu_model  # noqa: E402
from windowcount.codec.letterbox import make_letterbox, to_rgb3  # noqa: E402
from windowcount.config import CHECKPOINT_DIR, CONFIG_DIR, register_resolvers  # noqa: E402
from windowcount.eval.detection import evaluate_detections, match_samples  # noqa: E402
from windowcount.eval.thresholds import best_f1_from_match  # noqa: E402
from windowcount.models.checkpoint import find_shipped_checkpoint  # noqa: E402
from windowcount.models.detector import TileConfig, WindowDetector, merge_tile_detections  # noqa: E402

OPTS = ("ckpt", "long_side", "scales", "max_px", "small_from", "limit", "threads", "budget_s", "device", "score_threshold")


def _floats(text: str) -> list[float]:
    return [float(t) for t in text.strip("[]").split(",") if t.strip()]


def metrics(preds, samples, score_threshold: float) -> dict:
    m = evaluate_detections(preds, samples, 0.5, score_threshold)
    thr, p, r, f1 = best_f1_from_match(match_samples(preds, samples, (0.5,)), 0.5)
    return {"ap50": round(m["ap"], 4), "precision": round(m["precision"], 4), "recall": round(m["recall"], 4),
            "best_f1": round(f1, 4), "best_f1_threshold": round(thr, 3), "n_pred_above": m["n_pred_above"]}


def main(argv: list[str]) -> None:
    register_resolvers()
    opts = dict(a.split("=", 1) for a in argv if a.split("=", 1)[0] in OPTS)
    overrides = [a for a in argv if a.split("=", 1)[0] not in OPTS]
    threads = int(opts.get("threads", 2))
    torch.set_num_threads(threads)
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=["data=cmp", "data.split=val", *overrides])
    if str(cfg.data.get("split")) == "test":
        raise SystemExit("tiled_inference: tiles are a model choice; use a val split (data.split=val)")
    ckpt = opts.get("ckpt") or str(find_shipped_checkpoint(CHECKPOINT_DIR))
    device = opts.get("device", "cpu")
    det = WindowDetector.from_checkpoint(ckpt, device=device)
    long_side = int(opts.get("long_side", det.codec.input_long_side))
    scales = _floats(opts.get("scales", "[1.5,2.0]"))
    max_px = _floats(opts.get("max_px", "[20,28,40]"))
    small_from = [t.strip() for t in opts.get("small_from", "[tiles,both]").strip("[]").split(",") if t.strip()]
    budget = float(opts.get("budget_s", 180))
    op = float(opts.get("score_threshold", cfg.score_threshold))
    low = float(cfg.predict.score_threshold)  # decode the low tail AP integrates over (as evaluate)
    ds = instantiate(cfg.data)
    n = min(len(ds), int(opts.get("limit", len(ds))))
    samples = [ds[i] for i in range(n)]
    print(f"machine: {cpu_model()}, {os.cpu_count()} cores visible, torch {torch.__version__} ({threads} threads), "
          f"device {device}{' ' + torch.cuda.get_device_name() if device.startswith('cuda') else ''}, python {platform.python_version()}")
    widths = np.concatenate([(s.boxes[~s.ignore, 2] - s.boxes[~s.ignore, 0]) * long_side / max(s.image.shape[:2]) for s in samples])
    print(f"data: {cfg.data.get('_target_')} split={cfg.data.get('split')}, {n} images, {len(widths)} windows, "
          f"median window {np.median(widths):.1f} px wide at the {long_side} px input; ckpt {ckpt}")
    det.predict(samples[0].image, long_side=long_side)  # warm-up
    t_start, load_start = time.perf_counter(), os.getloadavg()[0]
    imgs = [to_rgb3(s.image) for s in samples]
    lbs = [make_letterbox(im.shape[0], im.shape[1], long_side, det.codec.pad_multiple) for im in imgs]
    # image by image, the normal pass and every scale's tile pass back to back: on a shared
    # machine both see the same load, so their times compare
    normal, tiled = [], {sc: [] for sc in scales}
    t_normal, t_tile = 0.0, {sc: 0.0 for sc in scales}
    for k, (im, lb) in enumerate(zip(imgs, lbs)):
        if time.perf_counter() - t_start > budget:
            print(json.dumps({"stopped_after_images": k, "reason": f"budget_s={budget:g} spent"}))
            break
        t0 = time.perf_counter()
        normal.append(det.predict(im, long_side=long_side, score_threshold=low))
        t_normal += time.perf_counter() - t0
        for sc in scales:
            t0 = time.perf_counter()
            tiled[sc] += det.tile_pass([im], [lb], TileConfig(tile_scale=sc), score_threshold=low)
            t_tile[sc] += time.perf_counter() - t0
    n = len(normal)
    samples, lbs = samples[:n], lbs[:n]
    rows = [{"tiles": None, "ms_per_image": round(1000 * t_normal / n, 1), **metrics(normal, samples, op)}]
    print(json.dumps(rows[-1]), flush=True)
    for sc in scales:
        for src in small_from:
            for px in max_px:
                tc = TileConfig(tile_scale=sc, max_window_px=px, small_from=src)
                t0 = time.perf_counter()
                merged = [merge_tile_detections(d, t, lb.scale_x, tc) for d, t, lb in zip(normal, tiled[sc], lbs)]
                t_merge = time.perf_counter() - t0
                rows.append({"tiles": {"tile_scale": sc, "max_window_px": px, "small_from": src},
                             "ms_per_image": round(1000 * (t_normal + t_tile[sc] + t_merge) / n, 1), **metrics(merged, samples, op)})
                print(json.dumps(rows[-1]), flush=True)
    print(f"\n| tiles | AP50 | P@{op:g} | R@{op:g} | best F1 (thr) | ms / image |\n|---|---:|---:|---:|---:|---:|")
    for r in rows:
        t = r["tiles"]
        name = "off" if t is None else f"x{t['tile_scale']:g}, < {t['max_window_px']:g} px, small from {t['small_from']}"
        print(f"| {name} | {r['ap50']:.3f} | {r['precision']:.3f} | {r['recall']:.3f} | {r['best_f1']:.3f} "
              f"({r['best_f1_threshold']:.2f}) | {r['ms_per_image']:.0f} |")
    best = max(rows, key=lambda r: r["ap50"])
    print(json.dumps({"best_by_ap50": best["tiles"], "images": n, "seconds": round(time.perf_counter() - t_start, 1),
                      "loadavg_1min": [round(load_start, 2), round(os.getloadavg()[0], 2)]}))


if __name__ == "__main__":
    main(sys.argv[1:])
