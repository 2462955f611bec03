"""Compare decoding settings of one model on a validation split, one network pass per image.

Each image's maps are computed once (at the adaptive size ``window_px`` picks with the model's
own codec, as evaluate.py does, or at a fixed ``long_side``); then every combination of the codec
values given as ``codec.KEY=[a,b,...]`` decodes them, and AP50 (per source and pooled) and the
best-F1 point are printed, one JSON line per combination, then the best by pooled AP50.
``flip_tta=true`` and ``tta_scales=[a,b,...]`` compute the maps as ``predict`` would with them
(mirrored too; one pass per factor x the size, the scales' windows merged by NMS). Decoding
keys are model choices: val splits only (a test split is refused).

    python benchmarks/decoder_sweep.py ckpt=checkpoints/paper_shufflenet.safetensors data=rectified \\
        'codec.tag_threshold=[0.5,1,2]' 'codec.center_threshold=[0,0.3,0.5]' [window_px=40 | long_side=640] \\
        [flip_tta=true] ['tta_scales=[0.8,1,1.2]'] [backend=onnxruntime] [limit=N] [out=sweep.json]
"""
from __future__ import annotations

import dataclasses
import itertools
import json
import os
import sys
import time

import yaml
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.atomic_io import atomic_write_text
from windowcount.codec.window_codec import CodecConfig, decode
from windowcount.config import CONFIG_DIR, register_resolvers
from windowcount.eval.detection import match_samples, summarize
from windowcount.codec.letterbox import Letterbox
from windowcount.models.detector import Maps, WindowDetector, check_tta_scales, merge_scale_detections, scale_merge_iou
from windowcount.structures import Detections

from benchmarks.machine import cpu_model

OPTIONS = ("ckpt", "backend", "window_px", "long_side", "limit", "out", "threads", "flip_tta", "tta_scales")


def parse_grid(argv: list[str]) -> dict[str, list]:
    """``codec.KEY=[a,b]`` arguments -> {KEY: [a, b]} (values read as YAML scalars); unknown keys are an error."""
    fields = {f.name for f in dataclasses.fields(CodecConfig)}
    grid = {}
    for a in argv:
        key, _, value = a.partition("=")
        name = key[len("codec."):]
        if name not in fields:
            raise SystemExit(f"{key}: not a codec key (expected one of {sorted(fields)})")
        values = yaml.safe_load(value)
        grid[name] = values if isinstance(values, list) else [values]
    return grid


def decode_sample(maps: tuple[Maps, Letterbox] | list[tuple[Maps, Letterbox]], codec: CodecConfig) -> Detections:
    """One sample's windows from its maps: one ((heatmaps, tags, offsets), letterbox), or a list of
    them (test scales) merged as ``predict(tta_scales=...)`` merges them."""
    if isinstance(maps, list):
        return merge_scale_detections([decode(hm, tg, [lb], codec, off)[0] for (hm, tg, off), lb in maps], scale_merge_iou(codec))
    (hm, tg, off), lb = maps
    return decode(hm, tg, [lb], codec, off)[0]


def sweep(det: WindowDetector, samples: list, maps: list, grid: dict[str, list]) -> list[dict]:
    """AP50 / best F1 of every combination in ``grid`` over the precomputed ``maps`` (per sample,
    ((heatmaps, tags, offsets), letterbox), or a list of them, one per test scale, whose windows
    are merged as ``predict(tta_scales=...)`` merges them)."""
    rows = []
    sources = sorted({s.source for s in samples})
    keys = list(grid)
    for combo in itertools.product(*(grid[k] for k in keys)):
        # decode down to 0.05 so AP sees the low-score tail, as evaluate.py does
        codec = dataclasses.replace(det.codec, **dict(zip(keys, combo)), score_threshold=0.05)
        preds = [decode_sample(m, codec) for m in maps]
        match = match_samples(preds, samples)
        pooled = summarize(match, 0.5, 0.4)
        by = {src: round(summarize(match, 0.5, 0.4, [i for i, s in enumerate(samples) if s.source == src])["ap"], 4)
              for src in sources}
        rows.append({"codec": dict(zip(keys, combo)), "ap50": {**by, "all": round(pooled["ap"], 4)},
                     "best_f1": round(pooled["best_f1"], 4), "best_f1_threshold": round(pooled["best_f1_threshold"], 4)})
        print(json.dumps(rows[-1]), flush=True)
    return rows


def main(argv: list[str]) -> None:
    register_resolvers()
    opts = dict(a.split("=", 1) for a in argv if a.split("=", 1)[0] in OPTIONS)
    grid = parse_grid([a for a in argv if a.startswith("codec.")])
    overrides = [a for a in argv if a.split("=", 1)[0] not in OPTIONS and not a.startswith("codec.")]
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=["data.split=val", *overrides])
    if str(cfg.data.split) != "val":
        raise SystemExit(f"data.split={cfg.data.split}: decoding is a model choice, made on val splits only")
    if "ckpt" not in opts:
        raise SystemExit("give ckpt=PATH")
    det = WindowDetector.from_checkpoint(opts["ckpt"], backend=opts.get("backend", "onnxruntime"),
                                         threads=int(opts["threads"]) if "threads" in opts else None)
    ds = instantiate(cfg.data)
    n = min(len(ds), int(opts.get("limit", len(ds))))
    t0 = time.time()
    samples, maps = [], []
    flip = yaml.safe_load(opts.get("flip_tta", "false"))
    if not isinstance(flip, bool):
        raise SystemExit(f"flip_tta={opts['flip_tta']}: expected true or false")
    factors = check_tta_scales(yaml.safe_load(opts["tta_scales"])) if "tta_scales" in opts else None
    if factors == (1.0,):
        factors = None  # one pass, as predict runs it
    for i in range(n):
        s = ds[i]
        side = int(opts["long_side"]) if "long_side" in opts else det.adaptive_long_side(s.image, float(opts.get("window_px", 40)), flip)
        if factors is None:
            maps.append(det.maps_at(s.image, side, flip))
        else:
            maps.append([det.maps_at(s.image, det.scaled_long_side(side, f), flip) for f in factors])
        samples.append(dataclasses.replace(s, image=s.image[:0, :0]))
    t_net = time.time() - t0
    rows = sweep(det, samples, maps, grid or {"tag_threshold": [det.codec.tag_threshold]})
    best = max(rows, key=lambda r: r["ap50"]["all"])
    doc = {"ckpt": opts["ckpt"], "data": str(cfg.data.get("source", "")), "images": n, "grid": grid,
           "flip_tta": flip, "tta_scales": None if factors is None else list(factors),
           "network_s": round(t_net, 1), "decode_s": round(time.time() - t0 - t_net, 1), "best": best,
           "rows": rows, "machine": {"cpu": cpu_model(), "cores": os.cpu_count()}}
    print(json.dumps({"best": best, "images": n, "network_s": doc["network_s"], "decode_s": doc["decode_s"]}))
    if "out" in opts:
        atomic_write_text(opts["out"], json.dumps(doc, indent=1))


if __name__ == "__main__":
    main(sys.argv[1:])
