"""Choose the inference scale by window size, on a validation split.

For every image the network input is scaled so that the image's median annotated window is
``target`` px wide, for several targets; AP50 per source and pooled is printed. At test time no
annotation is available: ``count.py`` predicts the window width from the flight's geometry
(``f * window_m / D``) and applies the chosen target (``predict_window_px``). Use only val splits
here: the target is a model choice.

    python benchmarks/window_scale.py data=real data.split=val targets=[24,32,40,48,64]
"""
from __future__ import annotations

import json
import sys
import time

import numpy as np
import torch
from hydra import compose, initialize_config_dir
from hydra.utils import instantiate

from windowcount.config import CHECKPOINT_DIR, CONFIG_DIR, register_resolvers
from windowcount.eval.detection import evaluate_detections
from windowcount.models.detector import WindowDetector
from windowcount.models.checkpoint import find_shipped_checkpoint


def median_width(quads: np.ndarray) -> float:
    w = quads[:, :, 0].max(1) - quads[:, :, 0].min(1)
    return float(np.median(w)) if len(w) else float("nan")


def main(argv: list[str]) -> None:
    register_resolvers()
    opts = dict(a.split("=", 1) for a in argv if a.split("=", 1)[0] in ("ckpt", "targets", "threads", "limit"))
    overrides = [a for a in argv if a.split("=", 1)[0] not in opts]
    torch.set_num_threads(int(opts.get("threads", 2)))
    with initialize_config_dir(config_dir=str(CONFIG_DIR), version_base="1.3"):
        cfg = compose("evaluate", overrides=overrides)
    ckpt = opts.get("ckpt") or str(find_shipped_checkpoint(CHECKPOINT_DIR))
    targets = [float(t) for t in opts.get("targets", "[24,32,40,48,64]").strip("[]").split(",")]
    det = WindowDetector.from_checkpoint(ckpt)
    ds = instantiate(cfg.data)
    n = min(len(ds), int(opts.get("limit", len(ds))))
    samples = [ds[i] for i in range(n)]
    keep = [s for s in samples if np.isfinite(median_width(s.quads[~s.ignore] if len(s.quads) else s.quads))]
    t0 = time.time()
    rows = {}
    for t in targets:
        preds = [det.predict(s.image, scale=t / median_width(s.quads[~s.ignore]), score_threshold=0.05) for s in keep]
        by = {}
        for src in sorted({s.source for s in keep}) + ["all"]:
            idx = [i for i, s in enumerate(keep) if src == "all" or s.source == src]
            m = evaluate_detections([preds[i] for i in idx], [keep[i] for i in idx], score_threshold=0.4)
            by[src] = round(m["ap"], 4)
        rows[t] = by
        print(json.dumps({"target_px": t, "ap50": by}), flush=True)
    print(json.dumps({"ckpt": ckpt, "images": len(keep), "seconds": round(time.time() - t0, 1),
                      "best_target_px": max(rows, key=lambda t: rows[t]["all"])}))


if __name__ == "__main__":
    main(sys.argv[1:])
