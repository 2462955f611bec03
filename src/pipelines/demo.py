"""``make demo``: the whole pipeline on built-in data, on a fresh machine with no dataset.

1. Generates one synthetic Tello-like flight along a procedural facade (exact ground truth).
2. Counts its windows and storeys with ``count.py``'s pipeline and the shipped detector
   (``checkpoints/``): detection, template-matching post-processing, vertical plane mapping,
   merging, storey sweep; writes ``count.json`` and ``panorama.png``.
3. Counts the same flight from its ground-truth boxes (the counting stage alone) and prints
   both against the truth.

    python -m windowcount.pipelines.demo [--out demo_out] [--seed 0] [--storeys 4 6]
"""
from __future__ import annotations

import argparse
import json
import os
import warnings
from pathlib import Path

os.environ.setdefault("NO_ALBUMENTATIONS_UPDATE", "1")

from windowcount.config import CHECKPOINT_DIR, default_root_dir  # noqa: E402
from windowcount.synthetic.generator import generator_config, generate_flights  # noqa: E402
from windowcount.pipelines.evaluation import count_for_metrics  # noqa: E402
from windowcount.models.checkpoint import find_shipped_checkpoint  # noqa: E402


def main(argv: list[str] | None = None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--out", default=str(Path(default_root_dir()) / "demo_out"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--storeys", type=int, nargs=2, default=(4, 6), help="storey range of the generated facade")
    a = ap.parse_args(argv)
    out = Path(a.out)

    gen = generator_config({"facade": {"storeys": list(a.storeys)}})
    # each step's label before the step (a step takes seconds to a minute), its result after
    print(f"[1/3] rendering a synthetic flight into {out / 'flights'} ...", flush=True)
    (flight,) = generate_flights(gen, out / "flights", sequences=1, seed=a.seed)
    truth = json.loads((flight / "truth.json").read_text())
    print(f"      {flight}: {len(truth['poses'])} frames; truth W = {truth['windows']}, "
          f"S = {truth['storeys']}, windows per storey {truth['windows_per_storey']}")

    results: dict[str, dict] = {}
    ckpt = find_shipped_checkpoint(CHECKPOINT_DIR)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        if ckpt is None:
            print("[2/3] no shipped model in checkpoints/: skipping detection (see checkpoints/README.md)")
        else:
            print(f"[2/3] counting with the detector {ckpt.name} + post-processing + mapping ...", flush=True)
            results["detector"] = count_for_metrics(flight, out / "count_detector", ckpt=str(ckpt))
            print(f"      -> {out / 'count_detector' / flight.name} (report.html there)")
        print("[3/3] counting from the ground-truth boxes + mapping ...", flush=True)
        results["ground_truth_boxes"] = count_for_metrics(flight, out / "count_ground_truth", detections="ground_truth")
        print(f"      -> {out / 'count_ground_truth' / flight.name}")

    print(f"\n| input | windows | storeys | windows per storey | window/facade ratio |\n|---|---|---|---|---|")
    print(f"| truth | {truth['windows']} | {truth['storeys']} | {truth['windows_per_storey']} | "
          f"{truth.get('window_to_facade_ratio_strip', truth['window_to_facade_ratio']):.3f} |")
    for name, r in results.items():
        print(f"| {name} | {r['windows']} | {r['storeys']} | {r['windows_per_storey']} | {r['window_to_facade_ratio']:.3f} |")
    return results


if __name__ == "__main__":
    main()
