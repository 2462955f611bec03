"""A synthetic flight's annotated windows as per-frame boxes: the detector-free input that
measures the counting stage alone (the demo, the counting tests and benchmarks), in memory or as
the detections CSV ``count detections=FILE`` reads.
"""
from __future__ import annotations

import json
from pathlib import Path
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
