"""``count.py``'s pipeline as a callable for ``evaluate.py sequences=[...]`` (counting metrics).

``count_sequence(DIR)`` composes ``conf/count.yaml`` with ``sequence=DIR`` and the given
overrides, runs the same ``run_count`` a user runs, and returns its ``count.json`` dict.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Sequence

import numpy as np

from windowcount.structures import Detections


def ground_truth_detections(flight_dir: str | Path) -> dict[str, Detections]:
    """Every window annotated in a synthetic flight's ``annotations.json``, per image (boxes cut
    at the image extent; score 1, source ``given``): the detector-free input that tests the
    counting stage on its own."""
    ann = json.loads((Path(flight_dir) / "annotations.json").read_text())
    w, h = ann["image_size"]
    dets = {}
    for fr in ann["frames"]:
        quads = np.asarray([win["quad"] for win in fr["windows"]], dtype=np.float64).reshape(-1, 4, 2)
        lo = np.maximum(quads.min(axis=1), -0.5)
        hi = np.minimum(quads.max(axis=1), [w - 0.5, h - 0.5])
        keep = ((hi - lo) > 2).all(axis=1)  # windows (nearly) outside the frame are not seen
        dets[fr["image"]] = Detections.from_boxes(np.concatenate([lo, hi], axis=1)[keep], source="given")
    return dets


def gt_detections_csv(flight_dir: str | Path, out_csv: str | Path) -> Path:
    """:func:`ground_truth_detections` written with the one detections-CSV writer (count.py's
    ``detections=FILE``)."""
    from windowcount.detections_csv import write_detections_csv

    return write_detections_csv(out_csv, ground_truth_detections(flight_dir), decimals=3)


def count_sequence(sequence: str | Path, output_root: str | Path | None = None, ckpt: str | None = None,
                   detections: str | None = None, overrides: Sequence[str] = ()) -> dict:
    """Count one flight folder with count.py's pipeline; outputs go to ``output_root/<name>``.

    ``detections``: None runs the detector (``ckpt``, default the shipped model);
    ``"ground_truth"`` uses the flight's annotated boxes (synthetic flights), which measures
    the mapping and counting stage alone; any other string is a file name inside the folder.
    """
    from windowcount.pipelines.counting_pipeline import compose_count, run_count

    seq = Path(sequence)
    out = Path(output_root) / seq.name if output_root else seq / "count_eval"
    args = [f"sequence={seq}", f"output_dir={out}", "progress=false", *overrides]
    if ckpt:
        args.append(f"ckpt={ckpt}")
    if detections == "ground_truth":
        args.append(f"detections={gt_detections_csv(seq, out / 'ground_truth_boxes.csv')}")
    elif detections:
        args.append(f"detections={seq / detections}")
    return run_count(compose_count(args))
